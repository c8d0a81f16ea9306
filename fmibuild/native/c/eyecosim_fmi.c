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
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "eyecosim_fmi_internal.h"

static const char *const STATE_NAME[] = {"instantiated", "initialization mode", "step complete",
                                         "terminated", "failed initialization"};

const char *ec_state_name(enum EcState state) { return STATE_NAME[state]; }

/* ------------------------------------------------------------------------------ helpers */
void ec_format(char *buf, size_t n, const char *format, ...) {
    va_list args;
    if (buf == NULL || n == 0) return;
    va_start(args, format);
    vsnprintf(buf, n, format, args);
    va_end(args);
    buf[n - 1] = '\0';
}

void ec_repr_double(double x, char *buf, size_t n) {
    char digits[40], mantissa[24];
    int precision, exponent = 0, count = 0, i, pos = 0;
    const char *p;
    if (buf == NULL || n == 0) return;
    if (isnan(x)) { ec_format(buf, n, "nan"); return; }
    if (isinf(x)) { ec_format(buf, n, x > 0 ? "inf" : "-inf"); return; }
    if (x == 0.0) { ec_format(buf, n, signbit(x) ? "-0.0" : "0.0"); return; }
    for (precision = 1; precision <= 17; precision++) {
        snprintf(digits, sizeof digits, "%.*e", precision - 1, x);
        if (strtod(digits, NULL) == x) break;
    }
    /* digits = [-]d[.ddd]e[+-]XX: collect the significant digits and the exponent */
    for (p = digits; *p && *p != 'e'; p++)
        if (*p >= '0' && *p <= '9' && count < (int)sizeof mantissa - 1) mantissa[count++] = *p;
    mantissa[count] = '\0';
    if (*p == 'e') exponent = atoi(p + 1);
    while (count > 1 && mantissa[count - 1] == '0') mantissa[--count] = '\0';
    {
        char out[64];
        if (x < 0) out[pos++] = '-';
        if (exponent >= -5 + 1 && exponent < 16) {   /* Python: fixed notation for -4 <= exp < 16 */
            if (exponent < 0) {
                out[pos++] = '0'; out[pos++] = '.';
                for (i = 0; i < -exponent - 1; i++) out[pos++] = '0';
                for (i = 0; i < count; i++) out[pos++] = mantissa[i];
            } else {
                for (i = 0; i <= exponent; i++) out[pos++] = i < count ? mantissa[i] : '0';
                out[pos++] = '.';
                if (count > exponent + 1) {
                    for (i = exponent + 1; i < count; i++) out[pos++] = mantissa[i];
                } else {
                    out[pos++] = '0';
                }
            }
            out[pos] = '\0';
        } else {
            out[pos++] = mantissa[0];
            if (count > 1) {
                out[pos++] = '.';
                for (i = 1; i < count; i++) out[pos++] = mantissa[i];
            }
            snprintf(out + pos, sizeof out - (size_t)pos, "e%c%02d", exponent < 0 ? '-' : '+',
                     exponent < 0 ? -exponent : exponent);
        }
        ec_format(buf, n, "%s", out);
    }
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
            if (causality == EC_FIXED && inst->state != EC_INSTANTIATED && inst->state != EC_INITIALIZATION) {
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
                  "this binary's %s", EC_MODEL_NAME, name, fmuGUID ? "'" : "", fmuGUID ? fmuGUID : "NULL",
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
    EC_INSTANCE_OR_ERROR(c);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (inst->state != EC_INSTANTIATED) {
        ec_format(what, sizeof what, "called in state %s; expected instantiated", ec_state_name(inst->state));
        return ec_fail_call(inst, "fmi2SetupExperiment", what);
    }
    if (!isfinite(startTime)) {
        ec_repr_double(startTime, start, sizeof start);
        ec_format(what, sizeof what, "startTime is %s; expected a finite number", start);
        return ec_fail_call(inst, "fmi2SetupExperiment", what);
    }
    inst->vars.start_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    char what[256];
    EC_INSTANCE_OR_ERROR(c);
    if (inst->state != EC_INSTANTIATED) {
        ec_format(what, sizeof what, "called in state %s; expected instantiated", ec_state_name(inst->state));
        return ec_fail_call(inst, "fmi2EnterInitializationMode", what);
    }
    inst->state = EC_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    char what[256];
    int code;
    EC_INSTANCE_OR_ERROR(c);
    if (inst->state != EC_INITIALIZATION) {
        ec_format(what, sizeof what, "called in state %s; expected initialization mode",
                  ec_state_name(inst->state));
        return ec_fail_call(inst, "fmi2ExitInitializationMode", what);
    }
    inst->message[0] = '\0';
    code = ec_model_exit_init(&inst->model, &inst->vars, inst->message, sizeof inst->message);
    inst->outputs_dirty = 1;
    if (code != EC_OK) {
        inst->state = EC_INIT_FAILED;
        ec_format(inst->init_failure, sizeof inst->init_failure, "%s", inst->message);
        return ec_fail(inst, fmi2Error, inst->message);
    }
    inst->last_successful_time = inst->vars.start_time;
    inst->last_step_discarded = 0;
    inst->state = EC_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    char what[256];
    EC_INSTANCE_OR_ERROR(c);
    if (inst->state != EC_STEP_COMPLETE && inst->state != EC_INIT_FAILED) {
        ec_format(what, sizeof what, "called in state %s; expected step complete", ec_state_name(inst->state));
        return ec_fail_call(inst, "fmi2Terminate", what);
    }
    inst->state = EC_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    EC_INSTANCE_OR_ERROR(c);
    if (load_strings(inst) != 0) return ec_fail_call(inst, "fmi2Reset", "out of memory");
    load_start_values(inst);
    ec_model_free(&inst->model);
    ec_model_reset(&inst->model, &inst->vars);
    inst->outputs_dirty = 1;
    inst->init_failure[0] = '\0';
    inst->last_successful_time = 0.0;
    inst->last_step_discarded = 0;
    inst->state = EC_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------ get / set */
#define GET_BODY(TYPE_CODE, FIELD, FUNCTION)                                                      \
    size_t k;                                                                                     \
    fmi2Status status;                                                                            \
    EC_INSTANCE_OR_ERROR(c);                                                                         \
    status = ec_check_request(inst, FUNCTION, vr, nvr, value, TYPE_CODE, 0);                         \
    if (status != fmi2OK) return status;                                                          \
    if (nvr == 0) return fmi2OK;                                                                  \
    ec_refresh_outputs(inst);                                                                        \
    for (k = 0; k < nvr; k++) value[k] = inst->vars.FIELD[EC_VR_INDEX[vr[k]]];                    \
    return fmi2OK

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    GET_BODY(EC_TYPE_REAL, real, "fmi2GetReal");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    GET_BODY(EC_TYPE_INTEGER, integer, "fmi2GetInteger");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    GET_BODY(EC_TYPE_BOOLEAN, boolean, "fmi2GetBoolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    GET_BODY(EC_TYPE_STRING, string, "fmi2GetString");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t k;
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = ec_check_request(inst, "fmi2SetReal", vr, nvr, value, EC_TYPE_REAL, 1);
    if (status != fmi2OK) return status;
    for (k = 0; k < nvr; k++) inst->vars.real[EC_VR_INDEX[vr[k]]] = value[k];
    inst->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    size_t k;
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = ec_check_request(inst, "fmi2SetInteger", vr, nvr, value, EC_TYPE_INTEGER, 1);
    if (status != fmi2OK) return status;
    for (k = 0; k < nvr; k++) inst->vars.integer[EC_VR_INDEX[vr[k]]] = value[k];
    inst->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    size_t k;
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = ec_check_request(inst, "fmi2SetBoolean", vr, nvr, value, EC_TYPE_BOOLEAN, 1);
    if (status != fmi2OK) return status;
    for (k = 0; k < nvr; k++) inst->vars.boolean[EC_VR_INDEX[vr[k]]] = value[k] ? 1 : 0;
    inst->outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    size_t k;
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = ec_check_request(inst, "fmi2SetString", vr, nvr, value, EC_TYPE_STRING, 1);
    if (status != fmi2OK) return status;
    for (k = 0; k < nvr; k++) {
        if (value[k] == NULL) {
            char what[128];
            ec_format(what, sizeof what, "value %lu is NULL; expected a string", (unsigned long)k);
            return ec_fail_call(inst, "fmi2SetString", what);
        }
    }
    for (k = 0; k < nvr; k++)
        if (ec_set_string(&inst->vars, EC_VR_INDEX[vr[k]], value[k]) != 0)
            return ec_fail_call(inst, "fmi2SetString", "out of memory");
    inst->outputs_dirty = 1;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------ stepping */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    char what[EC_MESSAGE_SIZE];
    int code;
    EC_INSTANCE_OR_ERROR(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst->state == EC_INIT_FAILED) {   /* logged; last_error keeps the failure itself */
        ec_format(inst->message, sizeof inst->message, "FMU '%s' instance '%s': fmi2DoStep: refused: "
                  "initialization failed: %s", EC_MODEL_NAME, inst->instance_name, inst->init_failure);
        ec_log(inst, fmi2Error, inst->message);
        return fmi2Error;
    }
    if (inst->vars.model_exchange)
        return ec_fail_call(inst, "fmi2DoStep", "this instance is model exchange (fmi2ModelExchange); "
                            "fmi2DoStep is co-simulation only");
    if (inst->state != EC_STEP_COMPLETE) {
        ec_format(what, sizeof what, "called in state %s; expected step complete (after "
                  "fmi2ExitInitializationMode)", ec_state_name(inst->state));
        return ec_fail_call(inst, "fmi2DoStep", what);
    }
    inst->message[0] = '\0';
    code = ec_model_do_step(&inst->model, &inst->vars, currentCommunicationPoint, communicationStepSize,
                            inst->message, sizeof inst->message);
    inst->outputs_dirty = 1;
    if (code == EC_OK) inst->last_successful_time = currentCommunicationPoint + communicationStepSize;
    inst->last_step_discarded = code == EC_DISCARD;
    return ec_from_model(inst, code);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    EC_INSTANCE_OR_ERROR(c);
    return ec_fail_call(inst, "fmi2CancelStep", "not supported (fmi2DoStep never runs asynchronously)");
}

/* ------------------------------------------------------------------------------ not supported */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    EC_INSTANCE_OR_ERROR(c);
    (void)state;
    return ec_fail_call(inst, "fmi2GetFMUstate", "not supported (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    EC_INSTANCE_OR_ERROR(c);
    (void)state;
    return ec_fail_call(inst, "fmi2SetFMUstate", "not supported (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    EC_INSTANCE_OR_ERROR(c);
    (void)state;
    return ec_fail_call(inst, "fmi2FreeFMUstate", "not supported (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    EC_INSTANCE_OR_ERROR(c);
    (void)state; (void)size;
    return ec_fail_call(inst, "fmi2SerializedFMUstateSize", "not supported (canSerializeFMUstate is false)");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    EC_INSTANCE_OR_ERROR(c);
    (void)state; (void)bytes; (void)size;
    return ec_fail_call(inst, "fmi2SerializeFMUstate", "not supported (canSerializeFMUstate is false)");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    EC_INSTANCE_OR_ERROR(c);
    (void)bytes; (void)size; (void)state;
    return ec_fail_call(inst, "fmi2DeSerializeFMUstate", "not supported (canSerializeFMUstate is false)");
}

#if !EC_MODEL_EXCHANGE   /* a model exchange model defines it (exact directional derivatives) */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    EC_INSTANCE_OR_ERROR(c);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return ec_fail_call(inst, "fmi2GetDirectionalDerivative", "not supported (providesDirectionalDerivative is false)");
}
#endif

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    EC_INSTANCE_OR_ERROR(c);
    (void)vr; (void)nvr; (void)order; (void)value;
    return ec_fail_call(inst, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    EC_INSTANCE_OR_ERROR(c);
    (void)vr; (void)nvr; (void)order; (void)value;
    return ec_fail_call(inst, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder is 0)");
}

/* ------------------------------------------------------------------------------ status queries */
/* FMI 2.0 sec. 4.2.3. fmi2DoStep runs synchronously (never fmi2Pending), so the two kinds a slave
 * with synchronous steps can answer are fmi2LastSuccessfulTime (fmi2GetRealStatus) and
 * fmi2Terminated (fmi2GetBooleanStatus: fmi2True while the last fmi2DoStep was discarded, as the
 * pythonfmu flavour answers after a discard, so a host that retries only a non-terminated slave stops
 * instead of retrying a deterministic refusal forever (fmusim 0.0.39 did); a host may still retry
 * with other inputs or a smaller step, and a successful step sets it back to fmi2False). Every other kind, or a kind asked of the wrong
 * function, "cannot be retrieved by the slave": fmi2Discard. A NULL value or a query outside step
 * complete / terminated is fmi2Error. Either is logged only: last_error keeps the failure of the
 * step (or initialization) the host is asking about. */
static const char *status_kind_name(fmi2StatusKind s) {
    switch (s) {
    case fmi2DoStepStatus: return "fmi2DoStepStatus";
    case fmi2PendingStatus: return "fmi2PendingStatus";
    case fmi2LastSuccessfulTime: return "fmi2LastSuccessfulTime";
    case fmi2Terminated: return "fmi2Terminated";
    default: return NULL;
    }
}

/* A refused status query: logged only (last_error keeps the step's or initialization's failure). */
static fmi2Status query_error(EcInstance *inst, const char *function, const char *what) {
    char message[EC_MESSAGE_SIZE];
    ec_format(message, sizeof message, "FMU '%s' instance '%s': %s: %s", EC_MODEL_NAME, inst->instance_name,
              function, what);
    ec_log(inst, fmi2Error, message);
    return fmi2Error;
}

/* fmi2OK if the query may be answered (value not NULL, state step complete or terminated). */
static fmi2Status check_status_query(EcInstance *inst, const char *function, const void *value) {
    char what[256];
    if (value == NULL)
        return query_error(inst, function, "value is NULL; expected a pointer to receive the status");
    if (inst->state != EC_STEP_COMPLETE && inst->state != EC_TERMINATED) {
        ec_format(what, sizeof what, "called in state %s; expected step complete or terminated (after "
                  "fmi2ExitInitializationMode)", ec_state_name(inst->state));
        return query_error(inst, function, what);
    }
    return fmi2OK;
}

static fmi2Status status_unavailable(EcInstance *inst, const char *function, fmi2StatusKind s,
                                     const char *answered_by) {
    char message[EC_MESSAGE_SIZE];
    const char *kind = status_kind_name(s);
    if (kind == NULL)
        ec_format(message, sizeof message, "FMU '%s' instance '%s': %s: status kind %d is not an "
                  "fmi2StatusKind", EC_MODEL_NAME, inst->instance_name, function, (int)s);
    else if (s == fmi2DoStepStatus || s == fmi2PendingStatus)
        ec_format(message, sizeof message, "FMU '%s' instance '%s': %s: status kind %s is not available "
                  "(fmi2DoStep runs synchronously and never returns fmi2Pending)", EC_MODEL_NAME,
                  inst->instance_name, function, kind);
    else
        ec_format(message, sizeof message, "FMU '%s' instance '%s': %s: status kind %s is not available "
                  "here; ask %s", EC_MODEL_NAME, inst->instance_name, function, kind, answered_by);
    ec_log(inst, fmi2Discard, message);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_status_query(inst, "fmi2GetStatus", value);
    if (status != fmi2OK) return status;
    return status_unavailable(inst, "fmi2GetStatus", s,
                              s == fmi2LastSuccessfulTime ? "fmi2GetRealStatus" : "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_status_query(inst, "fmi2GetRealStatus", value);
    if (status != fmi2OK) return status;
    if (s != fmi2LastSuccessfulTime) return status_unavailable(inst, "fmi2GetRealStatus", s, "fmi2GetBooleanStatus");
    *value = inst->last_successful_time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_status_query(inst, "fmi2GetIntegerStatus", value);
    if (status != fmi2OK) return status;
    return status_unavailable(inst, "fmi2GetIntegerStatus", s,
                              s == fmi2LastSuccessfulTime ? "fmi2GetRealStatus" : "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_status_query(inst, "fmi2GetBooleanStatus", value);
    if (status != fmi2OK) return status;
    if (s != fmi2Terminated) return status_unavailable(inst, "fmi2GetBooleanStatus", s, "fmi2GetRealStatus");
    *value = inst->last_step_discarded ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    status = check_status_query(inst, "fmi2GetStringStatus", value);
    if (status != fmi2OK) return status;
    return status_unavailable(inst, "fmi2GetStringStatus", s,
                              s == fmi2LastSuccessfulTime ? "fmi2GetRealStatus" : "fmi2GetBooleanStatus");
}
