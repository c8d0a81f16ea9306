/* eyecosim native FMU: the glue's private interface (not for model code).
 *
 * The instance struct, the FMI state machine and the checks every fmi2 function makes, shared by
 * the glue's C files (eyecosim_fmi.c: co-simulation and the common functions; a Model Exchange file
 * may add its own functions on the same instance). Everything declared here is internal: the build
 * uses -fvisibility=hidden, so only the fmi2 functions are exported.
 */
#ifndef EYECOSIM_FMI_INTERNAL_H
#define EYECOSIM_FMI_INTERNAL_H

#include <stddef.h>

#include "fmi2Functions.h"
#define EC_GLUE_TABLES
#include "ec_model.h"

/* A model that also implements Model Exchange (its own C file with the ME fmi2 functions on this
 * instance) defines EC_MODEL_EXCHANGE 1 in its ec_model.h. */
#ifndef EC_MODEL_EXCHANGE
#define EC_MODEL_EXCHANGE 0
#endif

/* The FMI states, one bit each, so that a function's allowed states are one mask. */
#define EC_INSTANTIATED 0x01u
#define EC_INITIALIZATION 0x02u
#define EC_STEP_COMPLETE 0x04u
#define EC_TERMINATED 0x08u
#define EC_INIT_FAILED 0x10u   /* fmi2ExitInitializationMode failed: only terminate, reset, free */
#define EC_ANY_STATE (EC_INSTANTIATED | EC_INITIALIZATION | EC_STEP_COMPLETE | EC_TERMINATED | EC_INIT_FAILED)

/* The states in which each function may be called (FMI 2.0 sec. 4.2.4, co-simulation). Get and set
 * are answered in every state, as the pythonfmu flavour does; a fixed parameter is refused after
 * initialization by ec_check_request (EC_MASK_fixed_parameter). fmi2DoStep after a failed
 * initialization gets its own refusal (it names the failure). */
#define EC_MASK_fmi2SetDebugLogging EC_ANY_STATE
#define EC_MASK_fmi2SetupExperiment EC_INSTANTIATED
#define EC_MASK_fmi2EnterInitializationMode EC_INSTANTIATED
#define EC_MASK_fmi2ExitInitializationMode EC_INITIALIZATION
#define EC_MASK_fmi2Terminate (EC_STEP_COMPLETE | EC_INIT_FAILED)
#define EC_MASK_fmi2Reset EC_ANY_STATE
#define EC_MASK_fmi2GetReal EC_ANY_STATE
#define EC_MASK_fmi2GetInteger EC_ANY_STATE
#define EC_MASK_fmi2GetBoolean EC_ANY_STATE
#define EC_MASK_fmi2GetString EC_ANY_STATE
#define EC_MASK_fmi2SetReal EC_ANY_STATE
#define EC_MASK_fmi2SetInteger EC_ANY_STATE
#define EC_MASK_fmi2SetBoolean EC_ANY_STATE
#define EC_MASK_fmi2SetString EC_ANY_STATE
#define EC_MASK_fixed_parameter (EC_INSTANTIATED | EC_INITIALIZATION)
#define EC_MASK_fmi2DoStep EC_STEP_COMPLETE
#define EC_MASK_fmi2GetStatus (EC_STEP_COMPLETE | EC_TERMINATED)
#define EC_MASK_fmi2GetRealStatus EC_MASK_fmi2GetStatus
#define EC_MASK_fmi2GetIntegerStatus EC_MASK_fmi2GetStatus
#define EC_MASK_fmi2GetBooleanStatus EC_MASK_fmi2GetStatus
#define EC_MASK_fmi2GetStringStatus EC_MASK_fmi2GetStatus
#define EC_MASK_fmi2GetFMUstate EC_ANY_STATE
#define EC_MASK_fmi2SetFMUstate EC_ANY_STATE
#define EC_MASK_fmi2FreeFMUstate EC_ANY_STATE
#define EC_MASK_fmi2SerializedFMUstateSize EC_ANY_STATE
#define EC_MASK_fmi2SerializeFMUstate EC_ANY_STATE
#define EC_MASK_fmi2DeSerializeFMUstate EC_ANY_STATE

typedef struct EcInstance {
    EcVars vars;
    EcModel model;
    unsigned state;                /* one of the EC_* state bits */
    int outputs_dirty;
    int model_ready;   /* ec_model_reset has run: ec_model_free is due */
    int logging_on;
    double last_successful_time;   /* start time after initialization, t + h after each fmi2OK step */
    double last_step;              /* h of the last fmi2OK step (0 before the first) */
    int last_step_discarded;       /* the last fmi2DoStep was fmi2Discard: fmi2Terminated answers fmi2True */
    char *instance_name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    char message[EC_MESSAGE_SIZE];
    char init_failure[EC_MESSAGE_SIZE];
} EcInstance;

/* The name of a state bit, as messages word it ("step complete"). */
const char *ec_state_name(unsigned state);
/* fmi2OK if the instance's state is in allowed; else "<function>: called in state S; expected A or B"
 * is reported (ec_fail_call). EC_CHECK_STATE(inst, fmi2X) uses the mask EC_MASK_fmi2X. */
fmi2Status ec_check_state(EcInstance *inst, const char *function, unsigned allowed);
#define EC_CHECK_STATE(inst, function) ec_check_state(inst, #function, EC_MASK_##function)
/* The text "called in state S; expected A or B" of a refused call into buf. */
void ec_state_refusal(unsigned state, unsigned allowed, char *buf, size_t n);
/* Send a message to the host's logger (if any) with the category of status; never a format. */
void ec_log(EcInstance *inst, fmi2Status status, const char *message);
/* Report a failure: the message goes to the logger and to last_error; returns status. */
fmi2Status ec_fail(EcInstance *inst, fmi2Status status, const char *message);
/* Report "FMU '<model>' instance '<name>': <function>: <what>" as fmi2Error. */
fmi2Status ec_fail_call(EcInstance *inst, const char *function, const char *what);
/* A model hook's code as an fmi2Status (the model wrote inst->message). */
fmi2Status ec_from_model(EcInstance *inst, int code);
/* fmi2OK if (vr, nvr, values) is a valid get (setting = 0) or set (setting = 1) of this type. */
fmi2Status ec_check_request(EcInstance *inst, const char *function, const fmi2ValueReference vr[],
                            size_t nvr, const void *values, int type, int setting);
/* Run ec_model_outputs if an input, parameter or the state changed since the last read. */
void ec_refresh_outputs(EcInstance *inst);

#define EC_INSTANCE_OR_ERROR(c) EcInstance *inst = (EcInstance *)(c); if (inst == NULL) return fmi2Error

#endif
