/* robot_text.c: the messages of the DiamondRobot model (diamond_robot.c): a bounded text buffer and
 * numbers as the Python flavour formats them (%.17g, %.6g), with '.' in any locale. C99, libc. */
#include "robot_internal.h"

#include <math.h>
#include <stdio.h>

void text_init(RobotText *t, char *buf, size_t cap)
{
    t->buf = buf;
    t->cap = buf != NULL ? cap : 0;
    t->len = 0;
    if (t->cap > 0) {
        t->buf[0] = '\0';
    }
}

void text_add(RobotText *t, const char *s)
{
    if (t->cap == 0) {
        return;
    }
    while (*s != '\0' && t->len + 1 < t->cap) {
        t->buf[t->len++] = *s++;
    }
    t->buf[t->len] = '\0';
}

size_t robot_format_g(double x, int prec, char *buf, size_t len)
{
    char text[64];
    size_t k = 0;
    const char *p;
    int in_point = 0;
    if (buf == NULL || len == 0) {
        return 0;
    }
    if (isnan(x)) {   /* printf may write "-nan"; Python writes "nan" */
        snprintf(text, sizeof text, "nan");
    } else {
        snprintf(text, sizeof text, "%.*g", prec, x);
    }
    /* the locale's decimal point (one or more bytes that are no digit, sign, 'e' or letter of
     * inf) becomes '.' */
    for (p = text; *p != '\0' && k + 1 < len; p++) {
        int plain = (*p >= '0' && *p <= '9') || *p == '-' || *p == '+' || (*p >= 'a' && *p <= 'z');
        if (plain) {
            buf[k++] = *p;
            in_point = 0;
        } else if (!in_point) {
            buf[k++] = '.';
            in_point = 1;
        }
    }
    buf[k] = '\0';
    return k;
}

void text_repr(RobotText *t, double x)   /* a number that reads back exactly: %.17g */
{
    char buf[64];
    robot_format_g(x, 17, buf, sizeof buf);
    text_add(t, buf);
}

void text_g(RobotText *t, double x, int prec)
{
    char buf[64];
    robot_format_g(x, prec, buf, sizeof buf);
    text_add(t, buf);
}

void text_int(RobotText *t, long value)
{
    char buf[32];
    snprintf(buf, sizeof buf, "%ld", value);
    text_add(t, buf);
}

