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
 *   ec_model_save       at fmi2GetFMUstate: the model's state (beyond the variables) as doubles
 *   ec_model_load       at fmi2SetFMUstate: rebuild the model from the restored variables and those
 *                       doubles (EC_MODEL_STATE_LAYOUT in ec_model.h names their layout)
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

/* A number in a message: printf's "%.17g" (17 significant digits: it reads back exactly), "nan" for
 * every NaN. The Python flavour words numbers with format(x, ".17g"), which gives the same text. */
void ec_format_number(double x, char *buf, size_t n);
/* The bound within which two times or step sizes of a host count as equal: 8 DBL_EPSILON max(|a|, |b|).
 * A host stepping t_k = t0 + k H (FMPy, fmusim, libcosim's integer time) hands over t_k and h_k that
 * differ from t_{k-1} + h_{k-1} and from H by at most about 2.5 ulp of max(|t|, |t0|, |H|) (the
 * roundings of k H, of t0 + k H and of t_{k+1} - t_k); 8 DBL_EPSILON covers that with a margin and is
 * still 10^-11 relative of a 1 ms step at t = 1000 s. docs/interfaces.md derives it. */
double ec_time_tolerance(double a, double b);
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
/* The model's state beyond the variables into out (at most cap doubles); returns how many, or -1 if
 * more than cap are needed. */
int ec_model_save(const struct EcModel *m, double *out, size_t cap);
/* Rebuild the model from the (restored) variables and count doubles of ec_model_save; initialized is
 * 1 after fmi2ExitInitializationMode. EC_OK, or EC_ERROR with the message in msg. */
int ec_model_load(struct EcModel *m, const EcVars *v, int initialized, const double *in, size_t count,
                  char *msg, size_t n);

#endif
