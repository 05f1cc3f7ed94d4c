/* Lighting: freeglut's solid sphere and torus (drawn from client arrays, which apitrace records as
 * blobs) under a directional and a positional light, a specular material, glColorMaterial for the
 * torus, an orthographic projection, and a small image written with glRasterPos and glDrawPixels. */
#include "capture.h"

static void display(void)
{
    static const GLfloat sun[4] = {0.4f, 0.7f, 1.0f, 0.0f}, lamp[4] = {-1.5f, -0.5f, 1.5f, 1.0f};
    static const GLfloat lamp_colour[4] = {0.9f, 0.6f, 0.3f, 1.0f}, white[4] = {1, 1, 1, 1};
    static const GLfloat sphere_diffuse[4] = {0.2f, 0.4f, 0.9f, 1.0f};
    static GLubyte checker[8][8][3];
    for (int y = 0; y < 8; y++)
        for (int x = 0; x < 8; x++)
            for (int c = 0; c < 3; c++) checker[y][x][c] = ((x ^ y) & 1) ? 255 : 40 * c;
    glMatrixMode(GL_PROJECTION);
    glLoadIdentity();
    glOrtho(-1.2, 1.2, -1.2, 1.2, -3.0, 3.0);
    glMatrixMode(GL_MODELVIEW);
    glLoadIdentity();
    glClearColor(0.1f, 0.1f, 0.1f, 1.0f);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glEnable(GL_DEPTH_TEST);
    glEnable(GL_LIGHTING);
    glEnable(GL_LIGHT0);
    glEnable(GL_LIGHT1);
    glLightfv(GL_LIGHT0, GL_POSITION, sun);
    glLightfv(GL_LIGHT1, GL_POSITION, lamp);
    glLightfv(GL_LIGHT1, GL_DIFFUSE, lamp_colour);
    glLightf(GL_LIGHT1, GL_LINEAR_ATTENUATION, 0.2f);
    glMaterialfv(GL_FRONT, GL_DIFFUSE, sphere_diffuse);
    glMaterialfv(GL_FRONT, GL_SPECULAR, white);
    glMaterialf(GL_FRONT, GL_SHININESS, 24.0f);
    glPushMatrix();
    glTranslatef(-0.35f, 0.3f, 0.0f);
    glutSolidSphere(0.55, 14, 8);
    glPopMatrix();
    glColorMaterial(GL_FRONT, GL_AMBIENT_AND_DIFFUSE);
    glEnable(GL_COLOR_MATERIAL);
    glColor3f(0.9f, 0.5f, 0.1f);
    glPushMatrix();
    glTranslatef(0.45f, -0.4f, 0.0f);
    glRotatef(60.0f, 1.0f, 0.0f, 0.0f);
    glutSolidTorus(0.15, 0.4, 8, 14);
    glPopMatrix();
    glDisable(GL_COLOR_MATERIAL);
    glDisable(GL_LIGHTING);
    glDisable(GL_DEPTH_TEST);
    glMatrixMode(GL_PROJECTION);
    glLoadIdentity();
    glOrtho(0, SIZE, 0, SIZE, -1, 1);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glRasterPos2i(52, 3);
    glDrawPixels(8, 8, GL_RGB, GL_UNSIGNED_BYTE, checker);
    end_frame(1);
}

int main(int argc, char **argv)
{
    open_window(&argc, argv, display);
    glutMainLoop();
    return 0;
}
