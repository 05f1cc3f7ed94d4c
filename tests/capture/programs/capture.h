/* What every test program shares: a 64x64 double-buffered RGBA window with depth, stencil and
 * accumulation planes (freeglut), and the program's own image of its last frame, read back with
 * glReadPixels before the swap and written as a binary PPM (top row first) to the path given as the
 * program's first argument. Each program draws its frames from its display callback, then exits. */
#include <GL/freeglut.h>
#include <stdio.h>
#include <stdlib.h>

#define SIZE 64

static const char *image_path;

static void write_image(void)
{
    static unsigned char rgb[SIZE * SIZE * 3];
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, SIZE, SIZE, GL_RGB, GL_UNSIGNED_BYTE, rgb);
    FILE *f = fopen(image_path, "wb");
    if (!f) { perror(image_path); exit(1); }
    fprintf(f, "P6\n%d %d\n255\n", SIZE, SIZE);
    for (int y = SIZE - 1; y >= 0; y--)
        fwrite(rgb + y * SIZE * 3, 1, SIZE * 3, f);
    fclose(f);
}

static void open_window(int *argc, char **argv, void (*display)(void))
{
    glutInit(argc, argv);
    if (*argc < 2) { fprintf(stderr, "usage: %s IMAGE.ppm\n", argv[0]); exit(2); }
    image_path = argv[1];
    glutInitDisplayMode(GLUT_RGBA | GLUT_DOUBLE | GLUT_DEPTH | GLUT_STENCIL | GLUT_ACCUM);
    glutInitWindowSize(SIZE, SIZE);
    glutCreateWindow(argv[0]);
    fprintf(stderr, "GL_RENDERER %s\nGL_VERSION %s\n", glGetString(GL_RENDERER), glGetString(GL_VERSION));
    glutDisplayFunc(display);
}

/* The end of a frame: the program's image of the last one, then the swap. */
static void end_frame(int last)
{
    if (last) write_image();
    glutSwapBuffers();
    if (last) exit(0);
}

/* Sub-pixel sample offsets (a jittered 8-sample pattern, in pixels, from the centre). */
static const float JITTER[8][2] = {{-0.334818f, 0.435331f}, {0.286438f, -0.393495f}, {0.459462f, 0.141540f},
                                   {-0.414498f, -0.192829f}, {-0.183790f, 0.082102f}, {-0.079263f, -0.317383f},
                                   {0.102254f, 0.299133f}, {0.164216f, -0.054399f}};
