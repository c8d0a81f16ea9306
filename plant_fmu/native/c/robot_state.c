/* robot_state.c: the DiamondRobot model as an ODE, for FMI Model Exchange (robot_me.c).
 *
 * The continuous state x = (phi, gamma, phi_dot, gamma_dot) is the model's own state, the one
 * robot_do_step integrates; its derivative (phi_dot, gamma_dot, Xddot) comes from the same
 * robot_acceleration as every RK4 stage of robot_do_step, with the inputs held at their current
 * values (robot_hold_inputs: the same held[] a co-simulation step sets at its start). The
 * singularity margin is the pair of event indicators z = (gamma - (low + margin), (high - margin) -
 * gamma): the run ends where a co-simulation step is discarded, with the same message. */
#define ROBOT_MODEL_DATA   /* robot_data.h: also Python's error texts */
/* no FMA contraction, whatever the flags (before the includes: the headers' inline code too) */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#elif defined(_MSC_VER)
#pragma fp_contract(off)
#endif
#include "robot_internal.h"

#include <math.h>

static int usable(const RobotModel *m, const void *array, const char *function, RobotText *t)
{
    if (m == NULL || m->initialized != ROBOT_INITIALIZED_MAGIC) {
        text_add(t, function);
        text_add(t, ": the model is not initialized (robot_initialize failed or was not called)");
        return 0;
    }
    if (array == NULL) {
        text_add(t, function);
        text_add(t, ": the array pointer is NULL");
        return 0;
    }
    return 1;
}

int robot_hold_inputs(RobotModel *m, const double *inputs, char *msg, size_t msg_len)
{
    RobotText t;
    int k;
    text_init(&t, msg, msg_len);
    if (!usable(m, inputs, "robot_hold_inputs", &t)) {
        return ROBOT_ERROR;
    }
    for (k = 0; k < ROBOT_N_INPUTS; k++) {
        if (!isfinite(inputs[k])) {
            text_add(&t, "input ");
            text_add(&t, robot_input_names[k]);
            text_add(&t, " = ");
            text_repr(&t, inputs[k]);
            text_add(&t, "; expected a finite number");
            return ROBOT_ERROR;
        }
    }
    m->held[0] = m->phi0 + inputs[ROBOT_INPUT_U1];
    m->held[1] = m->gamma0 + inputs[ROBOT_INPUT_U2];
    m->held[2] = inputs[ROBOT_INPUT_TAU_CMD1];
    m->held[3] = inputs[ROBOT_INPUT_TAU_CMD2];
    return ROBOT_OK;
}

void robot_get_state(const RobotModel *m, double *x)
{
    if (m == NULL || x == NULL || m->initialized != ROBOT_INITIALIZED_MAGIC) {
        return;
    }
    x[0] = m->phi;
    x[1] = m->gamma;
    x[2] = m->phi_dot;
    x[3] = m->gamma_dot;
}

int robot_set_state(RobotModel *m, const double *x, char *msg, size_t msg_len)
{
    RobotText t;
    int k;
    text_init(&t, msg, msg_len);
    if (!usable(m, x, "robot_set_state", &t)) {
        return ROBOT_ERROR;
    }
    for (k = 0; k < ROBOT_N_STATES; k++) {
        if (!isfinite(x[k])) {
            text_add(&t, "state ");
            text_add(&t, robot_state_names[k]);
            text_add(&t, " = ");
            text_repr(&t, x[k]);
            text_add(&t, "; expected a finite number (the state is unchanged)");
            return ROBOT_ERROR;
        }
    }
    m->phi = x[0];
    m->gamma = x[1];
    m->phi_dot = x[2];
    m->gamma_dot = x[3];
    return ROBOT_OK;
}

int robot_derivatives(RobotModel *m, double *dx, char *msg, size_t msg_len)
{
    RobotText t;
    RobotFailure fail;
    double acc1, acc2;
    text_init(&t, msg, msg_len);
    if (!usable(m, dx, "robot_derivatives", &t)) {
        return ROBOT_ERROR;
    }
    fail.kind = ROBOT_FAIL_NONE;
    fail.phi = fail.gamma = 0.0;
    if (robot_acceleration(m, m->phi, m->gamma, m->phi_dot, m->gamma_dot, &acc1, &acc2, &fail)
        || !(isfinite(acc1) && isfinite(acc2))) {
        text_add(&t, "the derivatives at phi = ");
        text_g(&t, m->phi, 6);
        text_add(&t, " rad, gamma = ");
        text_g(&t, m->gamma, 6);
        text_add(&t, " rad cannot be evaluated: ");
        if (fail.kind == ROBOT_FAIL_WORKSPACE) {
            workspace_violated(m, fail.phi, fail.gamma, 0.0, &t);
        } else if (fail.kind == ROBOT_FAIL_NONE) {
            text_add(&t, "the acceleration is not finite");
        } else {
            text_add(&t, fail.kind == ROBOT_FAIL_ZERO_DIVISION ? ROBOT_ZERO_DIVISION_MESSAGE : ROBOT_DOMAIN_MESSAGE);
        }
        return ROBOT_DISCARD;
    }
    dx[0] = m->phi_dot;
    dx[1] = m->gamma_dot;
    dx[2] = acc1;
    dx[3] = acc2;
    return ROBOT_OK;
}

void robot_event_indicators(const RobotModel *m, double *z)
{
    if (m == NULL || z == NULL || m->initialized != ROBOT_INITIALIZED_MAGIC) {
        return;
    }
    z[0] = m->gamma - m->gamma_low;
    z[1] = m->gamma_high - m->gamma;
}

int robot_margin_violated(const RobotModel *m, char *msg, size_t msg_len)
{
    RobotText t;
    text_init(&t, msg, msg_len);
    if (m == NULL || m->initialized != ROBOT_INITIALIZED_MAGIC) {
        return 0;
    }
    if (m->gamma_low < m->gamma && m->gamma < m->gamma_high) {
        return 0;
    }
    return workspace_violated(m, m->phi, m->gamma, m->margin, &t);
}
