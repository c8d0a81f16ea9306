/* eyecosim native FMU glue: the fmi2Get*Status queries and the functions this FMU does not support.
 *
 * FMI 2.0 sec. 4.2.3. fmi2DoStep runs synchronously (never fmi2Pending), so the two kinds a slave
 * with synchronous steps can answer are fmi2LastSuccessfulTime (fmi2GetRealStatus) and
 * fmi2Terminated (fmi2GetBooleanStatus: fmi2True while the last fmi2DoStep was discarded, as the
 * pythonfmu flavour answers after a discard, so a host that retries only a non-terminated slave stops
 * instead of retrying a deterministic refusal forever (fmusim 0.0.39 did); a host may still retry
 * with other inputs or a smaller step, and a successful step sets it back to fmi2False). Every other
 * kind, or a kind asked of the wrong function, "cannot be retrieved by the slave": fmi2Discard. A
 * NULL value or a query outside step complete / terminated is fmi2Error. Either is logged only:
 * last_error keeps the failure of the step (or initialization) the host is asking about.
 */
#include "eyecosim_fmi_internal.h"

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
static fmi2Status query_refused(EcInstance *inst, fmi2Status status, const char *function, const char *what) {
    char message[EC_MESSAGE_SIZE];
    ec_format(message, sizeof message, "FMU '%s' instance '%s': %s: %s", EC_MODEL_NAME, inst->instance_name,
              function, what);
    ec_log(inst, status, message);
    return status;
}

/* One body for the five queries: fmi2OK with *value set if this function answers kind s
 * (answered_kind; -1: none), else the refusal. */
static fmi2Status query(fmi2Component c, const char *function, fmi2StatusKind s, int answered_kind,
                        void *value) {
    char what[EC_MESSAGE_SIZE];
    const char *kind = status_kind_name(s);
    EC_INSTANCE_OR_ERROR(c);
    if (value == NULL)
        return query_refused(inst, fmi2Error, function, "value is NULL; expected a pointer to receive the status");
    if (!(inst->state & EC_MASK_fmi2GetStatus)) {
        ec_state_refusal(inst->state, EC_MASK_fmi2GetStatus, what, sizeof what);
        return query_refused(inst, fmi2Error, function, what);
    }
    if (kind != NULL && (int)s == answered_kind) {
        if (s == fmi2LastSuccessfulTime) *(fmi2Real *)value = inst->last_successful_time;
        else *(fmi2Boolean *)value = inst->last_step_discarded ? fmi2True : fmi2False;
        return fmi2OK;
    }
    if (kind == NULL)
        ec_format(what, sizeof what, "status kind %d is not an fmi2StatusKind", (int)s);
    else if (s == fmi2DoStepStatus || s == fmi2PendingStatus)
        ec_format(what, sizeof what, "status kind %s is not available (fmi2DoStep runs synchronously and "
                  "never returns fmi2Pending)", kind);
    else
        ec_format(what, sizeof what, "status kind %s is not available here; ask %s", kind,
                  s == fmi2LastSuccessfulTime ? "fmi2GetRealStatus" : "fmi2GetBooleanStatus");
    return query_refused(inst, fmi2Discard, function, what);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    return query(c, "fmi2GetStatus", s, -1, value);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    return query(c, "fmi2GetRealStatus", s, fmi2LastSuccessfulTime, value);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    return query(c, "fmi2GetIntegerStatus", s, -1, value);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    return query(c, "fmi2GetBooleanStatus", s, fmi2Terminated, value);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    return query(c, "fmi2GetStringStatus", s, -1, value);
}

/* ------------------------------------------------------------------------------ not supported */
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
