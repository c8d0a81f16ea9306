/* eyecosim native FMU: generic FMI 2.0 co-simulation glue (C99, libc and libm only).
 *
 * Nothing from the host is trusted: every pointer is checked for NULL, every value reference
 * against the generated tables (ec_variables.h), every call against the FMI state machine
 * (instantiated -> initialization -> step complete -> terminated; fmi2Reset goes back to
 * instantiated). Fixed parameters can be set only before fmi2ExitInitializationMode; outputs
 * never. Errors and discards are sent to functions->logger (if the host gave one) with the
 * category logStatusError / logStatusDiscard, and kept in the String output last_error (if the
 * model has one; the fmi2Get*Status queries only log, so last_error keeps the failure they are
 * asked about). Strings the host passes are copied; everything is freed in fmi2FreeInstance,
 * which accepts a partly built instance. Built with -fvisibility=hidden, only the fmi2 functions
 * are exported (FMI2_Export in fmi2Functions.h).
 */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "eyecosim_fmi_internal.h"

/* ------------------------------------------------------------------------------ states */
const char *ec_state_name(unsigned state) {
    switch (state) {
    case EC_INSTANTIATED: return "instantiated";
    case EC_INITIALIZATION: return "initialization mode";
    case EC_STEP_COMPLETE: return "step complete";
    case EC_TERMINATED: return "terminated";
    case EC_INIT_FAILED: return "failed initialization";
    default: return "unknown";
    }
}

void ec_state_refusal(unsigned state, unsigned allowed, char *buf, size_t n) {
    char expected[160] = "";
    unsigned bit, left = allowed & EC_ANY_STATE;
    size_t used;
    for (bit = 1u; bit <= EC_INIT_FAILED; bit <<= 1) {
        if (!(left & bit)) continue;
        left &= ~bit;
        used = strlen(expected);
        ec_format(expected + used, sizeof expected - used, "%s%s", used == 0 ? "" : left == 0 ? " or " : ", ",
                  ec_state_name(bit));
    }
    ec_format(buf, n, "called in state %s; expected %s%s", ec_state_name(state), expected,
              (allowed & (EC_INSTANTIATED | EC_INITIALIZATION)) ? "" : " (after fmi2ExitInitializationMode)");
}

fmi2Status ec_check_state(EcInstance *inst, const char *function, unsigned allowed) {
    char what[256];
    if (inst->state & allowed) return fmi2OK;
    ec_state_refusal(inst->state, allowed, what, sizeof what);
    return ec_fail_call(inst, function, what);
}

/* ------------------------------------------------------------------------------ helpers */
void ec_format(char *buf, size_t n, const char *format, ...) {
    va_list args;
    if (buf == NULL || n == 0) return;
    va_start(args, format);
    vsnprintf(buf, n, format, args);
    va_end(args);
    buf[n - 1] = '\0';
}

void ec_format_number(double x, char *buf, size_t n) {
    if (isnan(x)) ec_format(buf, n, "nan");   /* printf may write "-nan"; Python never does */
    else ec_format(buf, n, "%.17g", x);
}

double ec_time_tolerance(double a, double b) {
    double fa = fabs(a), fb = fabs(b);
    return 8.0 * DBL_EPSILON * (fa > fb ? fa : fb);
}

static char *copy_string(const char *text) {
    size_t length = strlen(text);
    char *copy = (char *)malloc(length + 1);
    if (copy != NULL) memcpy(copy, text, length + 1);
    return copy;
}

int ec_set_string(EcVars *v, int index, const char *value) {
    char *copy;
    if (v == NULL || index < 0 || index >= EC_N_STRING || value == NULL) return -1;
    copy = copy_string(value);
    if (copy == NULL) return -1;
    free(v->string[index]);
    v->string[index] = copy;
    return 0;
}

void ec_log(EcInstance *inst, fmi2Status status, const char *message) {
    const char *category = status == fmi2Discard ? "logStatusDiscard"
                         : status == fmi2Warning ? "logStatusWarning"
                         : status == fmi2Fatal ? "logStatusFatal"
                         : status == fmi2OK ? "logAll" : "logStatusError";
    if (inst == NULL || inst->logger == NULL) return;
    /* the message is data, never a format */
    inst->logger(inst->environment, inst->instance_name ? inst->instance_name : "", status, category,
                 "%s", message);
}

fmi2Status ec_fail(EcInstance *inst, fmi2Status status, const char *message) {
#if EC_LAST_ERROR_INDEX >= 0
    ec_set_string(&inst->vars, EC_LAST_ERROR_INDEX, message);
#endif
    ec_log(inst, status, message);
    return status;
}

fmi2Status ec_fail_call(EcInstance *inst, const char *function, const char *what) {
    ec_format(inst->message, sizeof inst->message, "FMU '%s' instance '%s': %s: %s", EC_MODEL_NAME,
              inst->instance_name, function, what);
    return ec_fail(inst, fmi2Error, inst->message);
}

fmi2Status ec_from_model(EcInstance *inst, int code) {
    if (code == EC_OK) return fmi2OK;
    return ec_fail(inst, code == EC_DISCARD ? fmi2Discard : fmi2Error, inst->message);
}

static void load_start_values(EcInstance *inst) {
    int i;
    for (i = 0; i < EC_N_REAL; i++) inst->vars.real[i] = EC_REAL_START[i];
    for (i = 0; i < EC_N_INTEGER; i++) inst->vars.integer[i] = EC_INTEGER_START[i];
    for (i = 0; i < EC_N_BOOLEAN; i++) inst->vars.boolean[i] = EC_BOOLEAN_START[i];
    inst->vars.start_time = 0.0;
}

/* fmi2OK if (vr, n, values) is a valid request; else the error is reported. */
fmi2Status ec_check_request(EcInstance *inst, const char *function, const fmi2ValueReference vr[],
                                size_t nvr, const void *values, int type, int setting) {
    size_t k;
    char what[256];
    if (nvr == 0) return fmi2OK;
    if (vr == NULL || values == NULL) {
        ec_format(what, sizeof what, "%s is NULL with nvr = %lu; expected arrays of nvr entries",
                  vr == NULL ? "the value reference array" : "the value array", (unsigned long)nvr);
        return ec_fail_call(inst, function, what);
    }
    if (nvr > (size_t)EC_N_VR * 64u + 1024u) {
        ec_format(what, sizeof what, "nvr = %lu; expected at most the number of variables",
                  (unsigned long)nvr);
        return ec_fail_call(inst, function, what);
    }
    for (k = 0; k < nvr; k++) {
        fmi2ValueReference r = vr[k];
        if (r >= (fmi2ValueReference)EC_N_VR || EC_VR_TYPE[r] != type) {
            ec_format(what, sizeof what, "valueReference %lu (entry %lu) is not a %s variable of this FMU",
                      (unsigned long)r, (unsigned long)k, EC_TYPE_NAME[type]);
            return ec_fail_call(inst, function, what);
        }
        if (setting) {
            int causality = EC_VR_CAUSALITY[r];
            if (causality == EC_OUTPUT || causality == EC_LOCAL) {
                ec_format(what, sizeof what, "variable '%s' (valueReference %lu) is an output; it cannot be set",
                          EC_VR_NAME[r], (unsigned long)r);
                return ec_fail_call(inst, function, what);
            }
            if (causality == EC_FIXED && !(inst->state & EC_MASK_fixed_parameter)) {
                ec_format(what, sizeof what, "variable '%s' (valueReference %lu) is a fixed parameter; it "
                          "cannot be set after initialization (state: %s)", EC_VR_NAME[r],
                          (unsigned long)r, ec_state_name(inst->state));
                return ec_fail_call(inst, function, what);
            }
        }
    }
    return fmi2OK;
}

void ec_refresh_outputs(EcInstance *inst) {
    if (inst->outputs_dirty) {
        ec_model_outputs(&inst->model, &inst->vars);
        inst->outputs_dirty = 0;
    }
}

/* ------------------------------------------------------------------------------ common */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t k;
    EC_INSTANCE_OR_ERROR(c);
    if (nCategories > 0 && categories == NULL)
        return ec_fail_call(inst, "fmi2SetDebugLogging", "categories is NULL with nCategories > 0");
    for (k = 0; k < nCategories; k++) {
        if (categories[k] == NULL)
            return ec_fail_call(inst, "fmi2SetDebugLogging", "a category is NULL");
    }
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

static void free_instance(EcInstance *inst) {
    int i;
    if (inst == NULL) return;
    if (inst->model_ready) ec_model_free(&inst->model);
    for (i = 0; i < EC_N_STRING; i++) free(inst->vars.string[i]);
    free(inst->instance_name);
    free(inst);
}

static int load_strings(EcInstance *inst) {
    int i;
    for (i = 0; i < EC_N_STRING; i++)
        if (ec_set_string(&inst->vars, i, EC_STRING_START[i]) != 0) return -1;
    return 0;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    EcInstance *inst;
    fmi2CallbackLogger logger = functions != NULL ? functions->logger : NULL;
    fmi2ComponentEnvironment environment = functions != NULL ? functions->componentEnvironment : NULL;
    const char *name = instanceName != NULL ? instanceName : "";
    char what[EC_MESSAGE_SIZE];
    (void)fmuResourceLocation;
    (void)visible;
    what[0] = '\0';
    if (instanceName == NULL || instanceName[0] == '\0')
        ec_format(what, sizeof what, "FMU '%s': fmi2Instantiate: instanceName is NULL or empty", EC_MODEL_NAME);
    else if (fmuType != fmi2CoSimulation && !(EC_MODEL_EXCHANGE && fmuType == fmi2ModelExchange))
        ec_format(what, sizeof what, "FMU '%s' instance '%s': fmi2Instantiate: fmuType is %d; this FMU "
                  "supports %s", EC_MODEL_NAME, name, (int)fmuType, EC_MODEL_EXCHANGE
                  ? "co-simulation (fmi2CoSimulation) and model exchange (fmi2ModelExchange)"
                  : "co-simulation (fmi2CoSimulation) only");
    else if (fmuGUID == NULL || strcmp(fmuGUID, EC_GUID) != 0)
        ec_format(what, sizeof what, "FMU '%s' instance '%s': fmi2Instantiate: GUID %s%s%s does not match "
                  "this binary's %s, the GUID of the variable table compiled into it (names, value references, "
                  "types, causalities, variabilities: fmibuild.native.guid): the model description is not this "
                  "binary's or its variables were changed", EC_MODEL_NAME, name, fmuGUID ? "'" : "", fmuGUID ? fmuGUID : "NULL",
                  fmuGUID ? "'" : "", EC_GUID);
    else if (functions == NULL)
        ec_format(what, sizeof what, "FMU '%s' instance '%s': fmi2Instantiate: functions is NULL",
                  EC_MODEL_NAME, name);
    if (what[0] != '\0') {
        if (logger != NULL) logger(environment, name, fmi2Error, "logStatusError", "%s", what);
        return NULL;
    }
    inst = (EcInstance *)calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    inst->vars.model_exchange = fmuType == fmi2ModelExchange;
    inst->logger = logger;
    inst->environment = environment;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->instance_name = copy_string(instanceName);
    if (inst->instance_name == NULL || load_strings(inst) != 0) {
        if (logger != NULL) logger(environment, name, fmi2Error, "logStatusError", "%s", "out of memory");
        free_instance(inst);
        return NULL;
    }
    inst->vars.instance_name = inst->instance_name;
    load_start_values(inst);
    ec_model_reset(&inst->model, &inst->vars);
    inst->model_ready = 1;
    inst->outputs_dirty = 1;
    inst->state = EC_INSTANTIATED;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free_instance((EcInstance *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    char what[256], start[40];
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if ((status = EC_CHECK_STATE(inst, fmi2SetupExperiment)) != fmi2OK) return status;
    if (!isfinite(startTime)) {
        ec_format_number(startTime, start, sizeof start);
        ec_format(what, sizeof what, "startTime is %s; expected a finite number", start);
        return ec_fail_call(inst, "fmi2SetupExperiment", what);
    }
    inst->vars.start_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    if ((status = EC_CHECK_STATE(inst, fmi2EnterInitializationMode)) != fmi2OK) return status;
    inst->state = EC_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    fmi2Status status;
    int code;
    EC_INSTANCE_OR_ERROR(c);
    if ((status = EC_CHECK_STATE(inst, fmi2ExitInitializationMode)) != fmi2OK) return status;
    inst->message[0] = '\0';
    code = ec_model_exit_init(&inst->model, &inst->vars, inst->message, sizeof inst->message);
    inst->outputs_dirty = 1;
    if (code != EC_OK) {
        inst->state = EC_INIT_FAILED;
        ec_format(inst->init_failure, sizeof inst->init_failure, "%s", inst->message);
        return ec_fail(inst, fmi2Error, inst->message);
    }
    inst->last_successful_time = inst->vars.start_time;
    inst->last_step = 0.0;
    inst->last_step_discarded = 0;
    inst->state = EC_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    if ((status = EC_CHECK_STATE(inst, fmi2Terminate)) != fmi2OK) return status;
    inst->state = EC_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    if ((status = EC_CHECK_STATE(inst, fmi2Reset)) != fmi2OK) return status;
    if (load_strings(inst) != 0) return ec_fail_call(inst, "fmi2Reset", "out of memory");
    load_start_values(inst);
    ec_model_free(&inst->model);
    ec_model_reset(&inst->model, &inst->vars);
    inst->outputs_dirty = 1;
    inst->init_failure[0] = '\0';
    inst->last_successful_time = 0.0;
    inst->last_step = 0.0;
    inst->last_step_discarded = 0;
    inst->state = EC_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------ get / set */
/* One body for the four fmi2Get* functions: the arrays have the element types of EcVars. */
static fmi2Status get_values(fmi2Component c, const char *function, unsigned allowed, int type,
                             const fmi2ValueReference vr[], size_t nvr, void *value) {
    size_t k;
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    if ((status = ec_check_state(inst, function, allowed)) != fmi2OK) return status;
    if ((status = ec_check_request(inst, function, vr, nvr, value, type, 0)) != fmi2OK) return status;
    if (nvr == 0) return fmi2OK;
    ec_refresh_outputs(inst);
    for (k = 0; k < nvr; k++) {
        int index = EC_VR_INDEX[vr[k]];
        switch (type) {
        case EC_TYPE_REAL: ((fmi2Real *)value)[k] = inst->vars.real[index]; break;
        case EC_TYPE_INTEGER: ((fmi2Integer *)value)[k] = inst->vars.integer[index]; break;
        case EC_TYPE_BOOLEAN: ((fmi2Boolean *)value)[k] = inst->vars.boolean[index]; break;
        default: ((fmi2String *)value)[k] = inst->vars.string[index]; break;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return get_values(c, "fmi2GetReal", EC_MASK_fmi2GetReal, EC_TYPE_REAL, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return get_values(c, "fmi2GetInteger", EC_MASK_fmi2GetInteger, EC_TYPE_INTEGER, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return get_values(c, "fmi2GetBoolean", EC_MASK_fmi2GetBoolean, EC_TYPE_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return get_values(c, "fmi2GetString", EC_MASK_fmi2GetString, EC_TYPE_STRING, vr, nvr, value);
}

/* One body for the four fmi2Set* functions; strings are checked (not NULL) before any is copied. */
static fmi2Status set_values(fmi2Component c, const char *function, unsigned allowed, int type,
                             const fmi2ValueReference vr[], size_t nvr, const void *value) {
    size_t k;
    fmi2Status status;
    char what[128];
    EC_INSTANCE_OR_ERROR(c);
    if ((status = ec_check_state(inst, function, allowed)) != fmi2OK) return status;
    if ((status = ec_check_request(inst, function, vr, nvr, value, type, 1)) != fmi2OK) return status;
    for (k = 0; type == EC_TYPE_STRING && k < nvr; k++) {
        if (((const fmi2String *)value)[k] == NULL) {
            ec_format(what, sizeof what, "value %lu is NULL; expected a string", (unsigned long)k);
            return ec_fail_call(inst, function, what);
        }
    }
    for (k = 0; k < nvr; k++) {
        int index = EC_VR_INDEX[vr[k]];
        switch (type) {
        case EC_TYPE_REAL: inst->vars.real[index] = ((const fmi2Real *)value)[k]; break;
        case EC_TYPE_INTEGER: inst->vars.integer[index] = ((const fmi2Integer *)value)[k]; break;
        case EC_TYPE_BOOLEAN: inst->vars.boolean[index] = ((const fmi2Boolean *)value)[k] ? 1 : 0; break;
        default:
            if (ec_set_string(&inst->vars, index, ((const fmi2String *)value)[k]) != 0)
                return ec_fail_call(inst, function, "out of memory");
        }
    }
    if (nvr > 0) inst->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return set_values(c, "fmi2SetReal", EC_MASK_fmi2SetReal, EC_TYPE_REAL, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return set_values(c, "fmi2SetInteger", EC_MASK_fmi2SetInteger, EC_TYPE_INTEGER, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return set_values(c, "fmi2SetBoolean", EC_MASK_fmi2SetBoolean, EC_TYPE_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return set_values(c, "fmi2SetString", EC_MASK_fmi2SetString, EC_TYPE_STRING, vr, nvr, value);
}

/* ------------------------------------------------------------------------------ stepping */
/* A step FMI forbids (FMI 2.0 sec. 4.2.4: currentCommunicationPoint is the last one plus the last
 * step; communicationStepSize > 0): the refusal's text into what, else "" (within
 * ec_time_tolerance, so that hosts stepping t_k = t0 + k H are not refused for their roundings). The
 * pythonfmu flavour makes the same checks with the same words (fmibuild/runtime/step_rules.py). */
static void step_refusal(const EcInstance *inst, double t, double h, char *what, size_t n) {
    char a[40], b[40], c[40];
    double expected = inst->last_successful_time, tolerance;
    what[0] = '\0';
    if (!isfinite(t)) {
        ec_format_number(t, a, sizeof a);
        ec_format(what, n, "currentCommunicationPoint is %s; expected a finite number", a);
    } else if (!(isfinite(h) && h > 0.0)) {
        ec_format_number(h, a, sizeof a);
        ec_format(what, n, "communicationStepSize is %s; expected a finite number > 0", a);
    } else {
        tolerance = ec_time_tolerance(expected, inst->last_step);
        if (fabs(t - expected) > tolerance) {
            ec_format_number(t, a, sizeof a);
            ec_format_number(expected, b, sizeof b);
            ec_format_number(tolerance, c, sizeof c);
            ec_format(what, n, "currentCommunicationPoint is %s; expected %s (the start time or the last "
                      "communication point plus the last step, within %s)", a, b, c);
        }
    }
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    char what[EC_MESSAGE_SIZE];
    fmi2Status status;
    int code;
    EC_INSTANCE_OR_ERROR(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst->state == EC_INIT_FAILED) {   /* logged; last_error keeps the failure itself */
        ec_format(inst->message, sizeof inst->message, "FMU '%s' instance '%s': fmi2DoStep: refused: "
                  "initialization failed: %s", EC_MODEL_NAME, inst->instance_name, inst->init_failure);
        ec_log(inst, fmi2Discard, inst->message);
        inst->last_step_discarded = 1;
        return fmi2Discard;
    }
    if (inst->vars.model_exchange)
        return ec_fail_call(inst, "fmi2DoStep", "this instance is model exchange (fmi2ModelExchange); "
                            "fmi2DoStep is co-simulation only");
    if ((status = EC_CHECK_STATE(inst, fmi2DoStep)) != fmi2OK) return status;
    step_refusal(inst, currentCommunicationPoint, communicationStepSize, what, sizeof what);
    if (what[0] != '\0') {
        ec_format(inst->message, sizeof inst->message, "FMU '%s' instance '%s': fmi2DoStep: %s", EC_MODEL_NAME,
                  inst->instance_name, what);
        inst->last_step_discarded = 1;
        return ec_fail(inst, fmi2Discard, inst->message);
    }
    inst->message[0] = '\0';
    code = ec_model_do_step(&inst->model, &inst->vars, currentCommunicationPoint, communicationStepSize,
                            inst->message, sizeof inst->message);
    inst->outputs_dirty = 1;
    if (code == EC_OK) {
        inst->last_successful_time = currentCommunicationPoint + communicationStepSize;
        inst->last_step = communicationStepSize;
    }
    inst->last_step_discarded = code == EC_DISCARD;
    return ec_from_model(inst, code);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    EC_INSTANCE_OR_ERROR(c);
    return ec_fail_call(inst, "fmi2CancelStep", "not supported (fmi2DoStep never runs asynchronously)");
}
