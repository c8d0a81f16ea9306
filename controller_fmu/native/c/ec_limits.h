/* Checks shared by the controller and saturation FMUs, mirroring controller_fmu/runtime/channels.py
 * (check_step, check_limits) and saturation.py (saturate), with the same messages. */
#ifndef EC_LIMITS_H
#define EC_LIMITS_H

#include <stddef.h>

/* 0 if h is a finite number > 0; else -1 and "<owner>: step size h is <h>; expected ..." */
int ec_check_step(double h, const char *owner, char *msg, size_t msg_len);
/* 0 and (*lower_out, *upper_out) if lower <= upper, neither NaN and some value admitted; else -1. */
int ec_check_limits(double lower, double upper, const char *owner, const char *lower_name,
                    const char *upper_name, double *lower_out, double *upper_out, char *msg, size_t msg_len);
/* value clamped to [lower, upper]; NaN stays NaN. */
double ec_saturate(double value, double lower, double upper);

#endif
