/* LTI and PID controller channels, mirroring controller_fmu/runtime/lti.py, pid.py and zoh.py:
 *   u_k = C x_k + D e_k (clamped if limited)      output()
 *   x_{k+1} = Ad x_k + Bd e_k (anti-windup hold)   advance()
 * with (Ad, Bd) the exact ZOH of (A, B) at step h, computed by ec_expm of [[A h, B h], [0, 0]]
 * when the step size changes. EC_MAX_ORDER (largest channel order) comes from the generated
 * ec_controller_spec.h. */
#ifndef EC_CHANNELS_H
#define EC_CHANNELS_H

#include <stddef.h>

#include "ec_controller_spec.h"
#define EC_LINALG_MAX (EC_MAX_ORDER + 1)
#include "ec_linalg.h"

typedef struct EcLti {
    const char *name;          /* "channel 1 (phi)" */
    int n;
    const double *a, *b, *c;   /* row-major n x n, n x 1, 1 x n */
    double d;
    double lower, upper;
    int limited;
    int has_step;
    double h;
    double x[EC_MAX_ORDER + 1];
    double adb[(EC_MAX_ORDER + 1) * (EC_MAX_ORDER + 2)];   /* rows [Ad_i | Bd_i] */
} EcLti;

typedef struct EcPid {
    const char *name;
    double kp, ki, kd, tf, kd_over_tf, feedthrough;
    double lower, upper;
    int limited;
    int has_step;
    double h, decay, gain;
    double integral, filtered;
} EcPid;

typedef struct EcZohWork {
    EcExpmWork expm;
    double augmented[EC_LINALG_MAX * EC_LINALG_MAX];
    double exponential[EC_LINALG_MAX * EC_LINALG_MAX];
} EcZohWork;

/* Zero state, no step, limits from lower/upper (+-INFINITY = none). -1 with msg on bad limits. */
int ec_lti_init(EcLti *ch, const char *name, int n, const double *a, const double *b, const double *c,
                double d, double lower, double upper, char *msg, size_t msg_len);
int ec_lti_set_step(EcLti *ch, double h, EcZohWork *w, char *msg, size_t msg_len);
double ec_lti_output(const EcLti *ch, double e);
int ec_lti_advance(EcLti *ch, double e, char *msg, size_t msg_len);

int ec_pid_init(EcPid *ch, const char *name, double kp, double ki, double kd, double tf, double lower,
                double upper, char *msg, size_t msg_len);
int ec_pid_set_step(EcPid *ch, double h, char *msg, size_t msg_len);
double ec_pid_output(const EcPid *ch, double e);
int ec_pid_advance(EcPid *ch, double e, char *msg, size_t msg_len);

#endif
