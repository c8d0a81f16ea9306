/* ec_model.h of the controller FMUs (Hinf, MuFull, MuReduced, MuPaper, PID): two channels
 * (1 = phi, 2 = gamma) built from the spec constants in the generated ec_controller_spec.h. */
#ifndef EC_MODEL_H
#define EC_MODEL_H

#include "ec_channels.h"
#include "eyecosim_fmi.h"

typedef struct EcModel {
    EcLti lti[2];
    EcPid pid[2];
    int has_step;      /* the slave's _h is not None */
    double h;
    EcZohWork zoh;
} EcModel;

#endif
