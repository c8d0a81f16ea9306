/* ec_model.h of Saturation.fmu: two clamps whose limits are taken at instantiation (start values),
 * at every output evaluation (initialization mode) and at fmi2ExitInitializationMode, as
 * controller_fmu/slaves/saturation_slave.py does. */
#ifndef EC_MODEL_H
#define EC_MODEL_H

#include "eyecosim_fmi.h"

typedef struct EcModel {
    double lower[2], upper[2];
} EcModel;

#endif
