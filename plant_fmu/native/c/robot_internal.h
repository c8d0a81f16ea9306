/* robot_internal.h: what the C files of the DiamondRobot model share (not its API: diamond_robot.h).
 * Built with -fvisibility=hidden: nothing here is exported from the FMU. */
#ifndef ROBOT_INTERNAL_H
#define ROBOT_INTERNAL_H

#include "diamond_robot.h"

#define ROBOT_INITIALIZED_MAGIC 0x526f626fUL

/* robot_text.c: a bounded text buffer (always NUL-terminated, truncated silently). */
typedef struct RobotText {
    char *buf;
    size_t cap;
    size_t len;
} RobotText;

void text_init(RobotText *t, char *buf, size_t cap);
void text_add(RobotText *t, const char *s);
void text_repr(RobotText *t, double x);        /* %.17g */
void text_g(RobotText *t, double x, int prec); /* %.<prec>g */
void text_int(RobotText *t, long value);

/* robot_dynamics.c. Why a step failed, in the order Python would raise. */
enum { ROBOT_FAIL_NONE = 0, ROBOT_FAIL_WORKSPACE, ROBOT_FAIL_ZERO_DIVISION, ROBOT_FAIL_DOMAIN };

typedef struct RobotFailure {
    int kind;
    double phi, gamma;      /* the pose, for ROBOT_FAIL_WORKSPACE */
} RobotFailure;

/* libm on constants through volatile pointers: never folded at compile time. */
double libm_sin(double x);
double libm_cos(double x);
double libm_pow(double x, double y);
/* check_workspace: 1 (and the message, if t is not NULL) if the pose violates the margin. */
int workspace_violated(const RobotModel *m, double phi, double gamma, double margin, RobotText *t);
/* dynamics_coefficients; factors[link] = (mass, com, inertia). */
void robot_coefficients(const RobotModel *m, const double factors[ROBOT_N_LINKS][3], int gravity_on,
                        RobotCoefficients *k);
/* make_terms_evaluator(robot, nominal)(phi, gamma, phi_dot, gamma_dot); 1 on failure. */
int robot_terms(const RobotModel *m, double phi, double gamma, double phi_dot, double gamma_dot,
                RobotTerms *out, RobotFailure *fail);
/* The applied torques with the held inputs; 1 on failure. */
int robot_torques(const RobotModel *m, const RobotTerms *t, double phi, double gamma, double phi_dot,
                  double gamma_dot, double *t1_out, double *t2_out, RobotFailure *fail);
/* 1 if robot_outputs kept the terms at exactly (bit for bit) this state. */
int robot_kept_at(const RobotModel *m, double phi, double gamma, double phi_dot, double gamma_dot);
/* Xddot(X, Xdot) with the held inputs; 1 on failure. */
int robot_acceleration(const RobotModel *m, double phi, double gamma, double phi_dot, double gamma_dot,
                       double *acc1, double *acc2, RobotFailure *fail);
/* One RK4 step of dt, in place; 1 on failure. */
int robot_rk4(const RobotModel *m, double *state, double dt, RobotFailure *fail);

#endif /* ROBOT_INTERNAL_H */
