/* eyecosim native FMU support: the interface between the generic FMI 2.0 co-simulation glue
 * (eyecosim_fmi.c) and one model (model.c + its generated ec_variables.h).
 *
 * C99, libc and libm only. The glue owns the variable values (EcVars), checks every host pointer,
 * length, value reference and the FMI state machine, and calls the model's four hooks:
 *   ec_model_reset      at fmi2Instantiate and fmi2Reset, after the start values are loaded
 *   ec_model_exit_init  at fmi2ExitInitializationMode (parameters are final)
 *   ec_model_do_step    at fmi2DoStep
 *   ec_model_outputs    before any output is read after a set or a step (outputs are computed lazily)
 *   ec_model_free       before fmi2Reset re-runs ec_model_reset and at fmi2FreeInstance: release
 *                       what the model allocated (the model struct itself is the glue's)
 * Each returns EC_OK, EC_DISCARD or EC_ERROR and writes the complete message (already prefixed
 * with the FMU and instance names, as the Python flavour words it) into msg.
 */
#ifndef EYECOSIM_FMI_H
#define EYECOSIM_FMI_H

#include <stddef.h>

#include "ec_variables.h"

#define EC_OK 0
#define EC_DISCARD 1
#define EC_ERROR 2

#define EC_MESSAGE_SIZE 1024

typedef struct EcVars {
    double real[EC_N_REAL + 1];
    int integer[EC_N_INTEGER + 1];
    int boolean[EC_N_BOOLEAN + 1];
    char *string[EC_N_STRING + 1];   /* owned by the glue, never NULL after instantiation */
    const char *instance_name;       /* owned by the glue */
    double start_time;               /* from fmi2SetupExperiment (0 if not called) */
    int model_exchange;              /* instantiated as fmi2ModelExchange (EC_MODEL_EXCHANGE models) */
} EcVars;

/* Python's repr() of a float ("0.001", "1e-05", "nan", "-inf", "1.0"): messages word numbers
 * exactly as the Python flavour does. */
void ec_repr_double(double x, char *buf, size_t n);
/* snprintf into buf that always NUL-terminates (truncates silently). */
void ec_format(char *buf, size_t n, const char *format, ...);
/* Replace a String variable's value (copied); returns 0 on success, -1 when out of memory. */
int ec_set_string(EcVars *v, int index, const char *value);

/* The model's hooks (model.c); struct EcModel is defined in the model's ec_model.h. */
struct EcModel;
void ec_model_reset(struct EcModel *m, EcVars *v);
int ec_model_exit_init(struct EcModel *m, EcVars *v, char *msg, size_t n);
int ec_model_do_step(struct EcModel *m, EcVars *v, double t, double h, char *msg, size_t n);
void ec_model_outputs(struct EcModel *m, EcVars *v);
void ec_model_free(struct EcModel *m);

#endif
