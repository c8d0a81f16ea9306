/* diamond_robot.h: the ARAS-Diamond robot model (DiamondRobot.fmu) in C99.
 *
 * Hand-written; its data (parameter, input and output counts, indices, names and defaults, the
 * data sheet, the parameter table, Python's constants) is the generated robot_data.h
 * (plant_fmu.native.generate from PlantConfig, INPUT_INFO, OUTPUT_INFO and the data sheet).
 *
 * A plain, caller-owned model: no malloc, no mutable globals, no I/O, libc + libm only.
 *   robot_initialize  validate the parameters (PlantConfig.validate), build the model, set the
 *                     initial state (call it again to reset);
 *   robot_do_step     one communication step of h with the inputs held (Plant.do_step);
 *   robot_outputs     the outputs at the current state, in robot_output_names order (it keeps the
 *                     dynamics terms it evaluates there, which the next robot_do_step's first RK4
 *                     stage needs at the same state: computed once, the same numbers).
 * Return codes ROBOT_OK / ROBOT_DISCARD / ROBOT_ERROR are where the Python flavour returns
 * fmi2OK / fmi2Discard / fmi2Error; msg receives the Python flavour's message (numbers as %.17g /
 * %.6g, with '.' whatever the locale) without its
 * "FMU 'DiamondRobot' instance '<name>': " prefix (always NUL-terminated, truncated to msg_len).
 */
#ifndef DIAMOND_ROBOT_H
#define DIAMOND_ROBOT_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ROBOT_OK 0
#define ROBOT_DISCARD 1
#define ROBOT_ERROR 2

/* The data sheet's link record and one row of the parameter table (robot_data.h fills them). */
typedef struct RobotLinkData {
    const char *name;
    double mass;            /* kg */
    double com_distance;    /* m */
    double com_arc;         /* rad */
    double inertia_com[3];  /* kg m^2 */
} RobotLinkData;

enum { ROBOT_TYPE_REAL = 0, ROBOT_TYPE_INTEGER = 1, ROBOT_TYPE_BOOLEAN = 2 };

typedef struct RobotParamCheck {
    int type;               /* ROBOT_TYPE_* */
    int index;              /* into real_params / int_params / bool_params */
    const char *name;
    int has_min, has_max;
    double min, max;
    const char *range;      /* robot._range_text of the parameter */
} RobotParamCheck;

#include "robot_data.h"

/* The 14 coefficients through which one robot's parameters enter the fast dynamics
 * (plant_fmu.dynamics.DynamicsCoefficients) and their doubles used in M'. */
typedef struct RobotCoefficients {
    double m0, m1, m2, n0, n1, n2, e0, e1, f0, f1, hz, kb, kc, kd;
    double two_m2, two_n2, two_e1, two_hz;
} RobotCoefficients;

/* The dynamics terms at one state (M_phiphi, M_phigamma, M_gammagamma, h_phi, h_gamma, A', and the
 * nominal model's hats; make_terms_evaluator). */
typedef struct RobotTerms {
    double m11, m12, m22, h1, h2, a1, n11, n12, n22, nh1, nh2;
} RobotTerms;

typedef struct RobotModel {
    unsigned long initialized;   /* ROBOT_INITIALIZED_MAGIC after a successful robot_initialize */
    double real_params[ROBOT_REAL_DIM];
    int int_params[ROBOT_INT_DIM];
    int bool_params[ROBOT_BOOL_DIM];
    /* the mechanism (FastGeometry / make_terms_evaluator constants) */
    double alpha, beta, sa, ca, sb, cb, sasb, cb_ca, ca_cb, k_low, low, high;
    double gx, gy, gz;
    RobotCoefficients robot;     /* the (perturbed) robot */
    RobotCoefficients model;     /* the nominal model of the IDC */
    /* the plant (Plant._make_model constants) */
    int setpoint, limit1, limit2, friction, substeps;
    double phi0, gamma0, kp1, kp2, kd1, kd2, tmax1, tmax2, b1, b2, f1, f2;
    double insertion_depth, margin, gamma_low, gamma_high;
    /* the substep rule (Plant: _scales, _rest_rate, _speed_rate, _torque_rate, _error_speed) */
    int gravity_on;
    double viscous, scale_low, scale_high, scale_gravity, rest_rate, speed_rate, torque_rate, error_speed;
    double held[4];              /* phi*, gamma*, tau_cmd1, tau_cmd2 of the last step */
    double phi, gamma, phi_dot, gamma_dot;
    /* robot_outputs' terms at the state kept_at = (phi, gamma, phi_dot, gamma_dot), if kept */
    int kept;
    double kept_at[4];
    RobotTerms kept_terms;
} RobotModel;

int robot_initialize(RobotModel *m, const double *real_params, const int *int_params,
                     const int *bool_params, char *msg, size_t msg_len);
int robot_do_step(RobotModel *m, double t, double h, const double *inputs, char *msg, size_t msg_len);
void robot_outputs(RobotModel *m, double *outputs);

/* x as printf's %.<prec>g with '.' as the decimal point in any locale and "nan" for every NaN
 * (Python's format(x, '.<prec>g')) into buf (NUL-terminated, truncated to len); returns its length. */
size_t robot_format_g(double x, int prec, char *buf, size_t len);

/* Model Exchange (robot_state.c; robot_me.c is the FMI face). The continuous state
 * x = (phi, gamma, phi_dot, gamma_dot), in robot_state_names order (robot_data.h), is the model's
 * own state; robot_acceleration_names are the FMU's locals for d(phi_dot)/dt, d(gamma_dot)/dt. */
#define ROBOT_N_EVENT_INDICATORS 2
/* hold the inputs (robot_input_names order) for the derivatives and outputs; ROBOT_ERROR if one is
 * not finite */
int robot_hold_inputs(RobotModel *m, const double *inputs, char *msg, size_t msg_len);
void robot_get_state(const RobotModel *m, double *x);
/* ROBOT_ERROR (state unchanged) if an entry is not finite */
int robot_set_state(RobotModel *m, const double *x, char *msg, size_t msg_len);
/* dx/dt at the state with the held inputs; ROBOT_DISCARD where the dynamics cannot be evaluated */
int robot_derivatives(RobotModel *m, double *dx, char *msg, size_t msg_len);
/* z = (gamma - (low + margin), (high - margin) - gamma): both > 0 inside the singularity margin */
void robot_event_indicators(const RobotModel *m, double *z);
/* 1 (and the co-simulation step's message) if the state is within the singularity margin */
int robot_margin_violated(const RobotModel *m, char *msg, size_t msg_len);
/* Exact directional derivatives (robot_jacobian.c) at the state with the held inputs: for the seed
 * (dx, du) of the state and the inputs, d(dx/dt) and d(outputs) (robot_output_names order). */
int robot_directional(RobotModel *m, const double *dx, const double *du, double *d_derivatives,
                      double *d_outputs, char *msg, size_t msg_len);

#ifdef __cplusplus
}
#endif

#endif /* DIAMOND_ROBOT_H */
