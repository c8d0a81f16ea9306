/* See ec_limits.h. */
#include <math.h>

#include "ec_limits.h"
#include "eyecosim_fmi.h"

#define LESS_EQUAL "\342\211\244" /* U+2264 as in the Python messages */

int ec_check_step(double h, const char *owner, char *msg, size_t msg_len) {
    char text[40];
    if (isfinite(h) && h > 0) return 0;
    ec_format_number(h, text, sizeof text);
    ec_format(msg, msg_len, "%s: step size h is %s; expected a finite number > 0", owner, text);
    return -1;
}

int ec_check_limits(double lower, double upper, const char *owner, const char *lower_name,
                    const char *upper_name, double *lower_out, double *upper_out, char *msg, size_t msg_len) {
    char a[40], b[40];
    if (isnan(lower) || isnan(upper)) {
        ec_format_number(isnan(lower) ? lower : upper, a, sizeof a);
        ec_format(msg, msg_len, "%s: limit %s is %s; expected a number or None", owner,
                  isnan(lower) ? lower_name : upper_name, a);
        return -1;
    }
    if (lower <= upper && lower != INFINITY && upper != -INFINITY) {
        *lower_out = lower;
        *upper_out = upper;
        return 0;
    }
    /* only an error formats the limits: formatting costs time, and this runs every step */
    ec_format_number(lower, a, sizeof a);
    ec_format_number(upper, b, sizeof b);
    if (!(lower <= upper)) {
        ec_format(msg, msg_len, "%s: limits %s = %s > %s = %s; expected %s " LESS_EQUAL " %s", owner,
                  lower_name, a, upper_name, b, lower_name, upper_name);
        return -1;
    }
    if (lower == INFINITY || upper == -INFINITY) {
        ec_format(msg, msg_len, "%s: limits [%s, %s] admit no value; expected %s < +inf and %s > -inf",
                  owner, a, b, lower_name, upper_name);
    }
    return -1;
}

double ec_saturate(double value, double lower, double upper) {
    if (value > upper) return upper;
    if (value < lower) return lower;
    return value;
}
