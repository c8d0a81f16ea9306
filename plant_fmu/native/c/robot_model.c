/* DiamondRobot.fmu: plant_fmu/slave.py in C, forwarding to the generated robot model.
 *
 * The parameters are read from the FMU variables (through the generated map ec_robot_map.h, in
 * the robot's array order) at instantiation (the start values: Python builds Plant(PlantConfig()))
 * and at fmi2ExitInitializationMode; a failed initialization keeps the previous model, as the
 * Python slave keeps its previous Plant. Messages get the slave's prefix. */
#include <string.h>

#include "ec_model.h"
#include "ec_robot_map.h"

static const int REAL_PARAM_VARS[] = EC_ROBOT_REAL_PARAM_VARS;
static const int INT_PARAM_VARS[] = EC_ROBOT_INT_PARAM_VARS;
static const int BOOL_PARAM_VARS[] = EC_ROBOT_BOOL_PARAM_VARS;
static const int INPUT_VARS[] = EC_ROBOT_INPUT_VARS;
static const int OUTPUT_VARS[] = EC_ROBOT_OUTPUT_VARS;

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
    memset(&m->robot, 0, sizeof m->robot);
    initialize(m, v, ignored, sizeof ignored);   /* the defaults are valid (tested) */
}

int ec_model_exit_init(struct EcModel *m, EcVars *v, char *msg, size_t n) {
    char inner[EC_MESSAGE_SIZE];
    if (initialize(m, v, inner, sizeof inner) != ROBOT_OK) {
        ec_format(msg, n, "FMU 'DiamondRobot' instance '%s': %s", v->instance_name, inner);
        return EC_ERROR;
    }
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

void ec_model_outputs(struct EcModel *m, EcVars *v) {
    double outputs[ROBOT_N_OUTPUTS];
    int i;
    robot_outputs(&m->robot, outputs);
    for (i = 0; i < ROBOT_N_OUTPUTS; i++) v->real[OUTPUT_VARS[i]] = outputs[i];
}

void ec_model_free(struct EcModel *m) { (void)m; /* nothing allocated */ }
