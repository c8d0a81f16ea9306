/* robot_me.c: FMI 2.0 Model Exchange of DiamondRobot.fmu, on the glue's instance
 * (eyecosim_fmi_internal.h; the glue has instantiation, initialization, get/set, terminate, reset).
 *
 * The continuous states are x = (phi, gamma, phi_dot, gamma_dot) (outputs of the FMU), their
 * derivatives (phi_dot, gamma_dot, phi_ddot, gamma_ddot) come from robot_state.c (the dynamics
 * robot_do_step integrates), with the inputs acting at once. The singularity margin gives two event
 * indicators; where the state reaches it, fmi2CompletedIntegratorStep and fmi2NewDiscreteStates set
 * terminateSimulation and report (fmi2Warning, logger and last_error) the message a co-simulation
 * step gets when it is discarded there. Directional derivatives are exact (robot_jacobian.c).
 * Every call is checked: the instance type and mode, NULL arrays, the number of states and event
 * indicators, non-finite states, seeds and inputs; a refusal is fmi2Error (a state where the dynamics
 * cannot be evaluated: fmi2Discard) with a message naming the function, never a crash. */
#include <math.h>
#include <string.h>

#include "eyecosim_fmi_internal.h"
#include "ec_robot_map.h"

static const int INPUT_VARS[] = EC_ROBOT_INPUT_VARS;
static const int OUTPUT_VARS[] = EC_ROBOT_OUTPUT_VARS;
static const int STATE_VARS[] = EC_ROBOT_STATE_VARS;
static const int ACCELERATION_VARS[] = EC_ROBOT_ACCELERATION_VARS;

enum { ALLOW_EVENT = 1, ALLOW_CONTINUOUS = 2, ALLOW_TERMINATED = 4, ALLOW_CS = 8 };

static const char *mode_name(const EcInstance *inst) {
    if (inst->state != EC_STEP_COMPLETE) return ec_state_name(inst->state);
    return inst->model.me_mode == EC_ME_CONTINUOUS ? "continuous-time mode" : "event mode";
}

/* fmi2OK if `function` may run on this instance now (allowed: ALLOW_* bits); else the error. */
static fmi2Status check_mode(EcInstance *inst, const char *function, int allowed, const char *expected) {
    char what[256];
    int ok;
    if (!inst->vars.model_exchange && !(allowed & ALLOW_CS))
        return ec_fail_call(inst, function, "this instance is co-simulation (fmi2CoSimulation); the "
                            "function is model exchange only");
    if (inst->state == EC_STEP_COMPLETE)
        ok = !inst->vars.model_exchange || (inst->model.me_mode == EC_ME_EVENT ? (allowed & ALLOW_EVENT)
                                                                              : (allowed & ALLOW_CONTINUOUS));
    else
        ok = inst->state == EC_TERMINATED && (allowed & ALLOW_TERMINATED);
    if (ok) return fmi2OK;
    ec_format(what, sizeof what, "called in %s; expected %s", mode_name(inst), expected);
    return ec_fail_call(inst, function, what);
}

static fmi2Status check_array(EcInstance *inst, const char *function, const void *array, size_t n,
                              size_t expected, const char *what_it_is) {
    char what[256];
    if (n != expected) {
        ec_format(what, sizeof what, "the count is %lu; expected %lu (%s)", (unsigned long)n,
                  (unsigned long)expected, what_it_is);
        return ec_fail_call(inst, function, what);
    }
    if (array == NULL) return ec_fail_call(inst, function, "the array is NULL");
    return fmi2OK;
}

/* A model code as an fmi2Status, the model's message prefixed with the function. */
static fmi2Status model_failure(EcInstance *inst, const char *function, int code, const char *inner) {
    ec_format(inst->message, sizeof inst->message, "FMU '%s' instance '%s': %s: %s", EC_MODEL_NAME,
              inst->instance_name, function, inner);
    return ec_fail(inst, code == ROBOT_DISCARD ? fmi2Discard : fmi2Error, inst->message);
}

/* terminateSimulation where the state is within the singularity margin (reported as a warning). */
static fmi2Boolean margin_reached(EcInstance *inst, const char *function) {
    char inner[EC_MESSAGE_SIZE];
    if (!robot_margin_violated(&inst->model.robot, inner, sizeof inner)) return fmi2False;
    ec_format(inst->message, sizeof inst->message, "FMU '%s' instance '%s': %s at t = %.17g s: %s; "
              "terminateSimulation", EC_MODEL_NAME, inst->instance_name, function, inst->model.me_time, inner);
    ec_fail(inst, fmi2Warning, inst->message);
    return fmi2True;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_mode(inst, "fmi2EnterEventMode", ALLOW_EVENT | ALLOW_CONTINUOUS, "continuous-time mode");
    if (status != fmi2OK) return status;
    inst->model.me_mode = EC_ME_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_mode(inst, "fmi2NewDiscreteStates", ALLOW_EVENT, "event mode");
    if (status != fmi2OK) return status;
    if (info == NULL) return ec_fail_call(inst, "fmi2NewDiscreteStates", "eventInfo is NULL");
    memset(info, 0, sizeof *info);   /* no discrete states, no time events, states unchanged */
    info->terminateSimulation = margin_reached(inst, "fmi2NewDiscreteStates");
    return info->terminateSimulation ? fmi2Warning : fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_mode(inst, "fmi2EnterContinuousTimeMode", ALLOW_EVENT, "event mode");
    if (status != fmi2OK) return status;
    inst->model.me_mode = EC_ME_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    status = check_mode(inst, "fmi2CompletedIntegratorStep", ALLOW_CONTINUOUS, "continuous-time mode");
    if (status != fmi2OK) return status;
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return ec_fail_call(inst, "fmi2CompletedIntegratorStep", "enterEventMode or terminateSimulation is NULL");
    *enterEventMode = fmi2False;
    *terminateSimulation = margin_reached(inst, "fmi2CompletedIntegratorStep");
    return *terminateSimulation ? fmi2Warning : fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    fmi2Status status;
    char what[128];
    EC_INSTANCE_OR_ERROR(c);
    status = check_mode(inst, "fmi2SetTime", ALLOW_EVENT | ALLOW_CONTINUOUS, "event or continuous-time mode");
    if (status != fmi2OK) return status;
    if (!isfinite(time)) {
        ec_format(what, sizeof what, "time = %.17g; expected a finite number", time);
        return ec_fail_call(inst, "fmi2SetTime", what);
    }
    inst->model.me_time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    char inner[EC_MESSAGE_SIZE];
    fmi2Status status;
    int code;
    EC_INSTANCE_OR_ERROR(c);
    status = check_mode(inst, "fmi2SetContinuousStates", ALLOW_CONTINUOUS, "continuous-time mode");
    if (status == fmi2OK)
        status = check_array(inst, "fmi2SetContinuousStates", x, nx, ROBOT_N_STATES, "phi, gamma, phi_dot, gamma_dot");
    if (status != fmi2OK) return status;
    code = robot_set_state(&inst->model.robot, x, inner, sizeof inner);
    if (code != ROBOT_OK) return model_failure(inst, "fmi2SetContinuousStates", code, inner);
    inst->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_mode(inst, "fmi2GetContinuousStates", ALLOW_EVENT | ALLOW_CONTINUOUS | ALLOW_TERMINATED,
                        "event or continuous-time mode (after fmi2ExitInitializationMode)");
    if (status == fmi2OK)
        status = check_array(inst, "fmi2GetContinuousStates", x, nx, ROBOT_N_STATES, "phi, gamma, phi_dot, gamma_dot");
    if (status != fmi2OK) return status;
    robot_get_state(&inst->model.robot, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t k;
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_array(inst, "fmi2GetNominalsOfContinuousStates", x_nominal, nx, ROBOT_N_STATES,
                         "phi, gamma, phi_dot, gamma_dot");
    if (status != fmi2OK) return status;
    for (k = 0; k < nx; k++) x_nominal[k] = 1.0;   /* rad and rad/s of order one */
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    char inner[EC_MESSAGE_SIZE];
    fmi2Status status;
    int code;
    EC_INSTANCE_OR_ERROR(c);
    status = check_mode(inst, "fmi2GetDerivatives", ALLOW_EVENT | ALLOW_CONTINUOUS | ALLOW_TERMINATED,
                        "event or continuous-time mode (after fmi2ExitInitializationMode)");
    if (status == fmi2OK)
        status = check_array(inst, "fmi2GetDerivatives", derivatives, nx, ROBOT_N_STATES,
                             "d/dt of phi, gamma, phi_dot, gamma_dot");
    if (status != fmi2OK) return status;
    code = ec_robot_hold_inputs(&inst->model, &inst->vars, inner, sizeof inner);
    if (code == ROBOT_OK) code = robot_derivatives(&inst->model.robot, derivatives, inner, sizeof inner);
    if (code != ROBOT_OK) return model_failure(inst, "fmi2GetDerivatives", code, inner);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_mode(inst, "fmi2GetEventIndicators", ALLOW_EVENT | ALLOW_CONTINUOUS | ALLOW_TERMINATED,
                        "event or continuous-time mode (after fmi2ExitInitializationMode)");
    if (status == fmi2OK)
        status = check_array(inst, "fmi2GetEventIndicators", eventIndicators, ni, ROBOT_N_EVENT_INDICATORS,
                             "the distances of gamma to the singularity margin's two ends");
    if (status != fmi2OK) return status;
    robot_event_indicators(&inst->model.robot, eventIndicators);
    return fmi2OK;
}

/* The k of `vr` in `vars` (n entries) if it is a Real variable there; else -1. */
static int position(fmi2ValueReference vr, const int *vars, int n) {
    int k;
    if (vr >= (fmi2ValueReference)EC_N_VR || EC_VR_TYPE[vr] != EC_TYPE_REAL) return -1;
    for (k = 0; k < n; k++)
        if (EC_VR_INDEX[vr] == vars[k]) return k;
    return -1;
}

/* The seed (dx, du) from the knowns; fmi2OK or the error. */
static fmi2Status seed(EcInstance *inst, const fmi2ValueReference known[], size_t n, const fmi2Real dv[],
                       double *dx, double *du) {
    char what[256];
    size_t j;
    for (j = 0; j < n; j++) {
        int s = position(known[j], STATE_VARS, ROBOT_N_STATES), u = position(known[j], INPUT_VARS, ROBOT_N_INPUTS);
        if (!isfinite(dv[j])) {
            ec_format(what, sizeof what, "dvKnown[%lu] = %.17g; expected a finite number", (unsigned long)j, dv[j]);
            return ec_fail_call(inst, "fmi2GetDirectionalDerivative", what);
        }
        if (s < 0 && u < 0) {
            ec_format(what, sizeof what, "vKnown_ref[%lu] = %lu is not a state or an input; the knowns are "
                      "phi, gamma, phi_dot, gamma_dot, u1, u2, tau_cmd1, tau_cmd2", (unsigned long)j,
                      (unsigned long)known[j]);
            return ec_fail_call(inst, "fmi2GetDirectionalDerivative", what);
        }
        if (s >= 0) dx[s] += dv[j];
        else du[u] += dv[j];
    }
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    static const char *const function = "fmi2GetDirectionalDerivative";
    double dx[ROBOT_N_STATES] = {0.0}, du[ROBOT_N_INPUTS] = {0.0}, d_der[ROBOT_N_STATES], d_out[ROBOT_N_OUTPUTS];
    char inner[EC_MESSAGE_SIZE], what[256];
    fmi2Status status;
    size_t j;
    int code = ROBOT_OK;
    EC_INSTANCE_OR_ERROR(c);
    status = check_mode(inst, function, ALLOW_EVENT | ALLOW_CONTINUOUS | ALLOW_TERMINATED | ALLOW_CS,
                        "after fmi2ExitInitializationMode");
    if (status != fmi2OK) return status;
    if ((nKnown > 0 && (vKnown_ref == NULL || dvKnown == NULL)) || (nUnknown > 0 && (vUnknown_ref == NULL
                                                                                    || dvUnknown == NULL)))
        return ec_fail_call(inst, function, "an array is NULL with a nonzero count");
    if (nKnown > (size_t)EC_N_VR || nUnknown > (size_t)EC_N_VR)
        return ec_fail_call(inst, function, "nKnown or nUnknown exceeds the number of variables");
    status = seed(inst, vKnown_ref, nKnown, dvKnown, dx, du);
    if (status != fmi2OK) return status;
    if (inst->vars.model_exchange) code = ec_robot_hold_inputs(&inst->model, &inst->vars, inner, sizeof inner);
    if (code == ROBOT_OK) code = robot_directional(&inst->model.robot, dx, du, d_der, d_out, inner, sizeof inner);
    if (code != ROBOT_OK) return model_failure(inst, function, code, inner);
    for (j = 0; j < nUnknown; j++) {
        int o = position(vUnknown_ref[j], OUTPUT_VARS, ROBOT_N_OUTPUTS);
        int a = position(vUnknown_ref[j], ACCELERATION_VARS, ROBOT_N_ACCELERATIONS);
        if (o < 0 && a < 0) {
            ec_format(what, sizeof what, "vUnknown_ref[%lu] = %lu is not an output or a state derivative",
                      (unsigned long)j, (unsigned long)vUnknown_ref[j]);
            return ec_fail_call(inst, function, what);
        }
        dvUnknown[j] = o >= 0 ? d_out[o] : d_der[2 + a];
    }
    return fmi2OK;
}
