/* What archsim does not import: a textured quad, a line, and glArrayElement of user arrays. Its capture is for the import summary and
 * --strict, not for an image comparison. */
#include "capture.h"

static void display(void)
{
    static const GLubyte texels[2][2][3] = {{{255, 0, 0}, {0, 255, 0}}, {{0, 0, 255}, {255, 255, 255}}};
    GLuint texture;
    glMatrixMode(GL_PROJECTION);
    glLoadIdentity();
    glOrtho(0, SIZE, 0, SIZE, -1, 1);
    glMatrixMode(GL_MODELVIEW);
    glClear(GL_COLOR_BUFFER_BIT);
    glColor3f(0.5f, 0.5f, 0.5f);
    glBegin(GL_TRIANGLES);
    glVertex2f(2, 2); glVertex2f(30, 4); glVertex2f(10, 28);
    glEnd();
    glGenTextures(1, &texture);
    glBindTexture(GL_TEXTURE_2D, texture);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB, 2, 2, 0, GL_RGB, GL_UNSIGNED_BYTE, texels);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glEnable(GL_TEXTURE_2D);
    glBegin(GL_QUADS);
    glTexCoord2f(0, 0); glVertex2f(32, 32); glTexCoord2f(1, 0); glVertex2f(60, 32);
    glTexCoord2f(1, 1); glVertex2f(60, 60); glTexCoord2f(0, 1); glVertex2f(32, 60);
    glEnd();
    glDisable(GL_TEXTURE_2D);
    static const GLfloat xy[6] = {34, 2, 62, 4, 50, 28};
    glEnableClientState(GL_VERTEX_ARRAY);   /* apitrace records no user arrays for glArrayElement */
    glVertexPointer(2, GL_FLOAT, 0, xy);
    glBegin(GL_TRIANGLES);
    glArrayElement(0); glArrayElement(1); glArrayElement(2);
    glEnd();
    glDisableClientState(GL_VERTEX_ARRAY);
    glBegin(GL_LINES);
    glVertex2f(2, 60); glVertex2f(28, 34);
    glEnd();
    end_frame(1);
}

int main(int argc, char **argv)
{
    open_window(&argc, argv, display);
    glutMainLoop();
    return 0;
}
