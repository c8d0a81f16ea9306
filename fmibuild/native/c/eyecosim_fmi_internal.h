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

enum EcState { EC_INSTANTIATED, EC_INITIALIZATION, EC_STEP_COMPLETE, EC_TERMINATED, EC_INIT_FAILED };

typedef struct EcInstance {
    EcVars vars;
    EcModel model;
    enum EcState state;
    int outputs_dirty;
    int model_ready;   /* ec_model_reset has run: ec_model_free is due */
    int logging_on;
    double last_successful_time;   /* start time after initialization, t + h after each fmi2OK step */
    int last_step_discarded;       /* the last fmi2DoStep was fmi2Discard: fmi2Terminated answers fmi2True */
    char *instance_name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    char message[EC_MESSAGE_SIZE];
    char init_failure[EC_MESSAGE_SIZE];
} EcInstance;

/* The name of a state, as messages word it ("step complete"). */
const char *ec_state_name(enum EcState state);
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
