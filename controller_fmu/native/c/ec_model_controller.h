/* ec_model.h of the controller FMUs (Hinf, MuFull, MuReduced, MuPaper, PID): two channels
 * (1 = phi, 2 = gamma) built from the spec constants in the generated ec_controller_spec.h. */
#ifndef EC_MODEL_H
#define EC_MODEL_H

#include "ec_channels.h"
#include "eyecosim_fmi.h"

/* FMU state (ec_model_save/ec_model_load): has_step, h, then the channels' states; the pythonfmu
 * slave (controller_fmu/slaves/controller_slave.py) writes the same layout. */
#define EC_STR(x) #x
#define EC_XSTR(x) EC_STR(x)
#if EC_KIND_PID
#define EC_MODEL_STATE_MAX 6
#define EC_MODEL_STATE_LAYOUT "controller pid v1: has_step, h, integral and filtered of channels 1 and 2"
#else
#define EC_MODEL_STATE_MAX (2 + 2 * EC_MAX_ORDER)
#define EC_MODEL_STATE_LAYOUT "controller lti v1: has_step, h, x of channel 1 (" EC_XSTR(EC_CH1_N) \
    ") and channel 2 (" EC_XSTR(EC_CH2_N) ")"
#endif

typedef struct EcModel {
    EcLti lti[2];
    EcPid pid[2];
    int has_step;      /* the slave's _h is not None */
    double h;
    EcZohWork zoh;
} EcModel;

#endif
