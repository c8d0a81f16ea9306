/* The reference kinds of orchestrator/reference_fmu/signals.py in C (same formulas, same order):
 * constant, step, multistep, sine, ramp, cone, csv, from the JSON {"kind": ..., "params": {...}}. */
#ifndef EC_SIGNAL_H
#define EC_SIGNAL_H

#include <stddef.h>

typedef struct EcSignal {
    int kind;
    double p[16];
    double *times, *values;   /* multistep (values = levels) and csv tables, malloc'ed */
    size_t n_times, n_values;
    int gamma_channel, deviation;
} EcSignal;

/* Compile the JSON text; 0 on success, else -1 with the Python flavour's exception text. */
int ec_signal_compile(const char *text, EcSignal *out, char *msg, size_t msg_len);
double ec_signal_value(const EcSignal *s, double t);
void ec_signal_free(EcSignal *s);
/* Python's repr of the NUL-terminated string s into out[n] (truncated, always NUL-terminated). */
void ec_repr_string(const char *s, char *out, size_t n);

#endif
