/* Motion blur with the accumulation buffer (section 4.1): two frames, each 6 passes at 6 times in the
 * shutter interval, accumulated at 1/6. Moving shapes are drawn from client arrays: glDrawArrays with
 * packed arrays, glDrawElements, and glDrawArrays of an interleaved array (a stride). */
#include "capture.h"

static const GLfloat square_xy[8] = {-6, -6, 6, -6, 6, 6, -6, 6};
static const GLubyte square_rgba[16] = {255, 60, 0, 255, 255, 200, 0, 255, 120, 255, 0, 255, 255, 0, 90, 255};
static const GLfloat tri_xy[6] = {0, 10, -9, -7, 9, -7};
static const GLfloat tri_rgb[9] = {0.2f, 0.6f, 1.0f, 0.9f, 0.9f, 0.9f, 0.1f, 0.1f, 0.8f};
static const GLushort tri_index[3] = {2, 0, 1};
static const struct vertex { GLfloat xy[2]; GLubyte rgba[4]; } diamond[5] = {  /* interleaved, with a stride */
    {{0, 0}, {255, 255, 255, 255}}, {{8, 0}, {0, 200, 255, 255}}, {{0, 8}, {255, 0, 200, 255}},
    {{-8, 0}, {100, 255, 0, 255}}, {{0, -8}, {255, 128, 0, 255}}};

static void scene(float t)
{
    glEnableClientState(GL_VERTEX_ARRAY);
    glEnableClientState(GL_COLOR_ARRAY);
    glPushMatrix();
    glTranslatef(14.0f + 30.0f * t, 44.0f, 0.0f);
    glVertexPointer(2, GL_FLOAT, 0, square_xy);
    glColorPointer(4, GL_UNSIGNED_BYTE, 0, square_rgba);
    glDrawArrays(GL_QUADS, 0, 4);
    glPopMatrix();
    glPushMatrix();
    glTranslatef(46.0f, 40.0f - 24.0f * t, 0.0f);
    glRotatef(90.0f * t, 0.0f, 0.0f, 1.0f);
    glVertexPointer(2, GL_FLOAT, 0, tri_xy);
    glColorPointer(3, GL_FLOAT, 0, tri_rgb);
    glDrawElements(GL_TRIANGLES, 3, GL_UNSIGNED_SHORT, tri_index);
    glPopMatrix();
    glPushMatrix();
    glTranslatef(12.0f + 8.0f * t, 14.0f + 6.0f * t, 0.0f);
    glScalef(0.6f, 0.6f, 1.0f);
    glVertexPointer(2, GL_FLOAT, sizeof(struct vertex), &diamond[0].xy);
    glColorPointer(4, GL_UNSIGNED_BYTE, sizeof(struct vertex), &diamond[0].rgba);
    glDrawArrays(GL_TRIANGLE_FAN, 0, 5);
    glPopMatrix();
    glDisableClientState(GL_COLOR_ARRAY);
    glDisableClientState(GL_VERTEX_ARRAY);
}

static void display(void)
{
    glMatrixMode(GL_PROJECTION);
    glLoadIdentity();
    glOrtho(0, SIZE, 0, SIZE, -1, 1);
    glMatrixMode(GL_MODELVIEW);
    glLoadIdentity();
    for (int frame = 0; frame < 2; frame++) {
        glClear(GL_ACCUM_BUFFER_BIT);
        for (int i = 0; i < 6; i++) {
            glClear(GL_COLOR_BUFFER_BIT);
            scene(0.5f * frame + (i + 0.5f) / 12.0f);
            glAccum(GL_ACCUM, 1.0f / 6.0f);
        }
        glAccum(GL_RETURN, 1.0f);
        end_frame(frame == 1);
    }
}

int main(int argc, char **argv)
{
    open_window(&argc, argv, display);
    glutMainLoop();
    return 0;
}
