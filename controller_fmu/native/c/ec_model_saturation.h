/* ec_model.h of Saturation.fmu: two clamps whose limits are taken at instantiation (start values),
 * at every output evaluation (initialization mode) and at fmi2ExitInitializationMode, as
 * controller_fmu/slaves/saturation_slave.py does. */
#ifndef EC_MODEL_H
#define EC_MODEL_H

#include "eyecosim_fmi.h"

/* FMU state: none beyond the variables (the limits are rebuilt from them). */
#define EC_MODEL_STATE_MAX 0
#define EC_MODEL_STATE_LAYOUT "saturation v1: no model state"

typedef struct EcModel {
    double lower[2], upper[2];
} EcModel;

#endif
