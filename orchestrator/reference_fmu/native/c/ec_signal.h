/* The reference kinds in C: orchestrator/cosim/reference_formulas.py operation by operation (the same
 * checks with the same messages, the same switching rule, the same formulas in the same order). */
#ifndef EC_SIGNAL_H
#define EC_SIGNAL_H

#include <stddef.h>

enum { EC_CONSTANT = 1, EC_STEP, EC_MULTISTEP, EC_SINE, EC_RAMP, EC_CONE, EC_CSV, EC_N_KINDS = EC_CSV };

/* The typed parameters (Reference.fmu's variables); the tables are the caller's. */
typedef struct EcParameters {
    int kind, channel, deviation;
    double value, time, initial, amplitude, offset, frequency_hz, phase_deg, start_time, stop_time, slope,
        half_angle_deg, period, phi0_deg, gamma0_deg, ramp_time;
    const double *times, *values;
    size_t n_times, n_values;
} EcParameters;

typedef struct EcSignal {
    int kind;
    double p[16];
    double *times, *values, *slopes;   /* constant, step, multistep: thresholds and levels; csv: the table */
    size_t n;
    int gamma_channel, deviation;
} EcSignal;

/* Check p (reference_formulas.check_parameters) and compile it into *s: 0, or -1 with the message
 * naming the bad parameter. *s owns copies of the tables; ec_signal_free releases them. */
int ec_signal_compile(EcSignal *s, const EcParameters *p, char *msg, size_t msg_len);
double ec_signal_value(const EcSignal *s, double t);
void ec_signal_free(EcSignal *s);

#endif
