/* Depth of field with the accumulation buffer (section 4.2 of Haeberli and Akeley): 8 passes, each
 * with the eye moved across a lens aperture and the frustum sheared so that the plane at the focal
 * distance stays put. The scene is three flat squares at different depths, each in its own display
 * list, drawn through one list that calls the three with glCallLists. */
#include "capture.h"

enum { SQUARES = 1, NEAR_SQUARE = 2 };

static void square(float x, float y, float z, float s)
{
    glBegin(GL_QUADS);
    glVertex3f(x - s, y - s, z); glVertex3f(x + s, y - s, z); glVertex3f(x + s, y + s, z); glVertex3f(x - s, y + s, z);
    glEnd();
}

static void lists(void)
{
    glNewList(NEAR_SQUARE, GL_COMPILE);
    glColor3f(1.0f, 0.2f, 0.1f); square(-0.35f, -0.3f, -2.0f, 0.35f);
    glEndList();
    glNewList(NEAR_SQUARE + 1, GL_COMPILE);
    glColor3f(0.2f, 0.9f, 0.2f); square(0.1f, 0.05f, -3.0f, 0.5f);   /* in focus */
    glEndList();
    glNewList(NEAR_SQUARE + 2, GL_COMPILE);
    glColor3f(0.2f, 0.4f, 1.0f); square(0.5f, 0.6f, -5.0f, 1.0f);
    glEndList();
    static const GLubyte which[3] = {0, 1, 2};
    glNewList(SQUARES, GL_COMPILE);
    glListBase(NEAR_SQUARE);
    glCallLists(3, GL_UNSIGNED_BYTE, which);
    glEndList();
}

static void display(void)
{
    const float aperture = 0.08f, focus = 3.0f, near = 1.0f, far = 10.0f, half = 0.5f;
    lists();
    glEnable(GL_DEPTH_TEST);
    glShadeModel(GL_FLAT);
    glClearColor(0.05f, 0.05f, 0.05f, 0.0f);
    glClear(GL_ACCUM_BUFFER_BIT);
    for (int i = 0; i < 8; i++) {
        float dx = aperture * JITTER[i][0], dy = aperture * JITTER[i][1];
        glMatrixMode(GL_PROJECTION);
        glLoadIdentity();
        glFrustum(-half - dx * near / focus, half - dx * near / focus, -half - dy * near / focus,
                  half - dy * near / focus, near, far);
        glMatrixMode(GL_MODELVIEW);
        glLoadIdentity();
        glTranslatef(-dx, -dy, 0.0f);
        glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
        glCallList(SQUARES);
        glAccum(i == 0 ? GL_LOAD : GL_ACCUM, 1.0f / 8.0f);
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
