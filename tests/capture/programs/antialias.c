/* Jittered antialiasing with the accumulation buffer: 8 passes, each with the orthographic projection
 * shifted by a sub-pixel offset, accumulated at 1/8 and returned. The scene is drawn in immediate mode
 * with many of glVertex's and glColor's suffix forms. */
#include "capture.h"

static void scene(void)
{
    static const GLfloat v3[3] = {54.3f, 8.7f, 0.0f};
    static const GLfloat c3[3] = {0.9f, 0.8f, 0.1f};
    static const GLubyte c4ub[4] = {20, 200, 120, 255};
    glShadeModel(GL_SMOOTH);
    glBegin(GL_TRIANGLES);                     /* a smooth triangle */
    glColor3ub(255, 40, 0);   glVertex2f(5.3f, 6.1f);
    glColor4ubv(c4ub);        glVertex2d(40.7, 12.2);
    glColor3f(0.1f, 0.3f, 1.0f); glVertex3f(18.4f, 50.9f, 0.0f);
    glEnd();
    glShadeModel(GL_FLAT);
    glBegin(GL_QUADS);                         /* a flat, slanted quad */
    glColor3us(65535, 65535, 30000);
    glVertex2i(30, 30); glVertex2s(60, 36); glVertex2i(52, 61); glColor3d(0.2, 0.9, 0.4); glVertex2i(27, 55);
    glEnd();
    glShadeModel(GL_SMOOTH);
    glBegin(GL_TRIANGLE_FAN);                  /* a fan with pointer forms */
    glColor3fv(c3); glVertex3fv(v3);
    glColor4f(1.0f, 0.0f, 1.0f, 1.0f); glVertex2f(63.0f, 20.5f);
    glColor3b(127, 0, 64); glVertex4f(45.5f, 27.25f, 0.0f, 1.0f);
    glColor3i(0, 2147483647, 0); glVertex2f(38.1f, 3.3f);
    glEnd();
}

static void display(void)
{
    glClearColor(0.0f, 0.0f, 0.0f, 0.0f);
    glClearAccum(0.0f, 0.0f, 0.0f, 0.0f);
    glClear(GL_ACCUM_BUFFER_BIT);
    for (int i = 0; i < 8; i++) {
        glMatrixMode(GL_PROJECTION);
        glLoadIdentity();
        glOrtho(-JITTER[i][0], SIZE - JITTER[i][0], -JITTER[i][1], SIZE - JITTER[i][1], -1.0, 1.0);
        glMatrixMode(GL_MODELVIEW);
        glClear(GL_COLOR_BUFFER_BIT);
        scene();
        glAccum(GL_ACCUM, 1.0f / 8.0f);
    }
    glAccum(GL_RETURN, 1.0f);
    end_frame(1);
}

int main(int argc, char **argv)
{
    open_window(&argc, argv, display);
    glutMainLoop();
    return 0;
}
