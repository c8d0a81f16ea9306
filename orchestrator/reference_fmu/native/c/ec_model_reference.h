/* ec_model.h of Reference.fmu: the compiled signal and the time grid t_k = t0 + k h. */
#ifndef EC_MODEL_H
#define EC_MODEL_H

#include "ec_signal.h"
#include "eyecosim_fmi.h"

/* FMU state: the time grid (the signal is compiled again from the restored parameter). */
#define EC_MODEL_STATE_MAX 3
#define EC_MODEL_STATE_LAYOUT "reference v1: t0, h, k"

typedef struct EcModel {
    EcSignal signal;       /* the parameters' signal once fixed */
    int fixed;             /* fmi2ExitInitializationMode compiled the parameters into signal */
    double t0, h;
    long long k;
} EcModel;

#endif
