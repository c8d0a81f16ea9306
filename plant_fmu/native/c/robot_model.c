/* DiamondRobot.fmu: plant_fmu/slave.py in C, forwarding to the generated robot model.
 *
 * The parameters are read from the FMU variables (through the generated map ec_robot_map.h, in
 * the robot's array order) at instantiation (the start values: Python builds Plant(PlantConfig()))
 * and at fmi2ExitInitializationMode; a failed initialization keeps the previous model, as the
 * Python slave keeps its previous Plant. Messages get the slave's prefix. */
#include <math.h>
#include <string.h>

#include "ec_model.h"
#include "ec_robot_map.h"

static const int REAL_PARAM_VARS[] = EC_ROBOT_REAL_PARAM_VARS;
static const int INT_PARAM_VARS[] = EC_ROBOT_INT_PARAM_VARS;
static const int BOOL_PARAM_VARS[] = EC_ROBOT_BOOL_PARAM_VARS;
static const int INPUT_VARS[] = EC_ROBOT_INPUT_VARS;
static const int OUTPUT_VARS[] = EC_ROBOT_OUTPUT_VARS;
static const int ACCELERATION_VARS[] = EC_ROBOT_ACCELERATION_VARS;

static int initialize(EcModel *m, const EcVars *v, char *msg, size_t n) {
    double real_params[ROBOT_N_REAL_PARAMS + 1];
    int int_params[ROBOT_N_INT_PARAMS + 1], bool_params[ROBOT_N_BOOL_PARAMS + 1], i, code;
    RobotModel fresh;
    for (i = 0; i < ROBOT_N_REAL_PARAMS; i++) real_params[i] = v->real[REAL_PARAM_VARS[i]];
    for (i = 0; i < ROBOT_N_INT_PARAMS; i++) int_params[i] = v->integer[INT_PARAM_VARS[i]];
    for (i = 0; i < ROBOT_N_BOOL_PARAMS; i++) bool_params[i] = v->boolean[BOOL_PARAM_VARS[i]];
    memset(&fresh, 0, sizeof fresh);
    code = robot_initialize(&fresh, real_params, int_params, bool_params, msg, n);
    if (code == ROBOT_OK) m->robot = fresh;
    return code;
}

void ec_model_reset(struct EcModel *m, EcVars *v) {
    char ignored[EC_MESSAGE_SIZE];
    memset(m, 0, sizeof *m);
    initialize(m, v, ignored, sizeof ignored);   /* the defaults are valid (tested) */
}

int ec_model_exit_init(struct EcModel *m, EcVars *v, char *msg, size_t n) {
    char inner[EC_MESSAGE_SIZE];
    if (initialize(m, v, inner, sizeof inner) != ROBOT_OK) {
        ec_format(msg, n, "FMU 'DiamondRobot' instance '%s': %s", v->instance_name, inner);
        return EC_ERROR;
    }
    m->me_mode = EC_ME_EVENT;   /* Model Exchange: initialization ends in event mode */
    m->me_time = v->start_time;
    return EC_OK;
}

int ec_model_do_step(struct EcModel *m, EcVars *v, double t, double h, char *msg, size_t n) {
    char inner[EC_MESSAGE_SIZE];
    double inputs[ROBOT_N_INPUTS];
    int i, code;
    for (i = 0; i < ROBOT_N_INPUTS; i++) inputs[i] = v->real[INPUT_VARS[i]];
    code = robot_do_step(&m->robot, t, h, inputs, inner, sizeof inner);
    if (code == ROBOT_OK) return EC_OK;
    ec_format(msg, n, "FMU 'DiamondRobot' instance '%s': %s", v->instance_name, inner);
    return code == ROBOT_DISCARD ? EC_DISCARD : EC_ERROR;
}

/* Model Exchange: the inputs act at once (co-simulation: from the next step on). */
int ec_robot_hold_inputs(struct EcModel *m, const EcVars *v, char *msg, size_t n) {
    double inputs[ROBOT_N_INPUTS];
    int i;
    for (i = 0; i < ROBOT_N_INPUTS; i++) inputs[i] = v->real[INPUT_VARS[i]];
    return robot_hold_inputs(&m->robot, inputs, msg, n);
}

void ec_model_outputs(struct EcModel *m, EcVars *v) {
    double outputs[ROBOT_N_OUTPUTS], dx[ROBOT_N_STATES];
    char ignored[EC_MESSAGE_SIZE];
    int i, code = ROBOT_OK;
    if (v->model_exchange) code = ec_robot_hold_inputs(m, v, ignored, sizeof ignored);
    robot_outputs(&m->robot, outputs);
    for (i = 0; i < ROBOT_N_OUTPUTS; i++) v->real[OUTPUT_VARS[i]] = outputs[i];
    /* the accelerations (FMU locals) at this state with the applied inputs; NaN where undefined */
    if (code != ROBOT_OK || robot_derivatives(&m->robot, dx, ignored, sizeof ignored) != ROBOT_OK)
        dx[2] = dx[3] = NAN;
    for (i = 0; i < ROBOT_N_ACCELERATIONS; i++) v->real[ACCELERATION_VARS[i]] = dx[2 + i];
}

void ec_model_free(struct EcModel *m) { (void)m; /* nothing allocated */ }

int ec_model_save(const struct EcModel *m, double *out, size_t cap) {
    int i;
    if (cap < 8) return -1;
    for (i = 0; i < 4; i++) out[i] = m->robot.held[i];
    out[4] = m->robot.phi;
    out[5] = m->robot.gamma;
    out[6] = m->robot.phi_dot;
    out[7] = m->robot.gamma_dot;
    return 8;
}

int ec_model_load(struct EcModel *m, const EcVars *v, int initialized, const double *in, size_t count,
                  char *msg, size_t n) {
    char inner[EC_MESSAGE_SIZE];
    size_t i;
    (void)initialized;   /* instantiation and initialization both build the robot from the parameters */
    for (i = 0; i < count; i++)
        if (!isfinite(in[i])) break;
    if (count != 8 || i < count) {
        ec_format(msg, n, "FMU 'DiamondRobot' instance '%s': the FMU state's model numbers are not 8 finite "
                  "numbers (%s)", v->instance_name, EC_MODEL_STATE_LAYOUT);
        return EC_ERROR;
    }
    if (initialize(m, v, inner, sizeof inner) != ROBOT_OK) {
        ec_format(msg, n, "FMU 'DiamondRobot' instance '%s': the FMU state has a bad parameter: %s",
                  v->instance_name, inner);
        return EC_ERROR;
    }
    for (i = 0; i < 4; i++) m->robot.held[i] = in[i];
    m->robot.phi = in[4];
    m->robot.gamma = in[5];
    m->robot.phi_dot = in[6];
    m->robot.gamma_dot = in[7];
    m->robot.kept = 0;
    return EC_OK;
}
