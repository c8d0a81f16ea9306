/* Reference.fmu: orchestrator/reference_fmu/slave.py in C. Output r = signal(t0 + k h); the typed
 * parameters are read and checked at fmi2ExitInitializationMode and fixed from then on (before, each
 * output refresh reads the current ones, as the Python getter does). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ec_model.h"
#include "ec_number.h"

static void parameters_of(const EcVars *v, EcParameters *p) {
    p->kind = v->integer[EC_INTEGER_kind];
    p->channel = v->integer[EC_INTEGER_channel];
    p->deviation = v->boolean[EC_BOOLEAN_deviation];
    p->value = v->real[EC_REAL_value];
    p->time = v->real[EC_REAL_time];
    p->initial = v->real[EC_REAL_initial];
    p->amplitude = v->real[EC_REAL_amplitude];
    p->offset = v->real[EC_REAL_offset];
    p->frequency_hz = v->real[EC_REAL_frequency_hz];
    p->phase_deg = v->real[EC_REAL_phase_deg];
    p->start_time = v->real[EC_REAL_start_time];
    p->stop_time = v->real[EC_REAL_stop_time];
    p->slope = v->real[EC_REAL_slope];
    p->half_angle_deg = v->real[EC_REAL_half_angle_deg];
    p->period = v->real[EC_REAL_period];
    p->phi0_deg = v->real[EC_REAL_phi0_deg];
    p->gamma0_deg = v->real[EC_REAL_gamma0_deg];
    p->ramp_time = v->real[EC_REAL_ramp_time];
}

/* Compile the current parameters into *s: 0, or -1 with the slave's message (prefixed). */
static int compile_current(const EcVars *v, EcSignal *s, char *msg, size_t n) {
    EcParameters p;
    double *times = NULL, *values = NULL;
    char inner[EC_MESSAGE_SIZE];
    int status = 0;
    memset(&p, 0, sizeof p);
    memset(s, 0, sizeof *s);
    parameters_of(v, &p);
    if (p.kind == EC_MULTISTEP || p.kind == EC_CSV) {
        status = ec_read_table("times", v->string[EC_STRING_times], &times, &p.n_times, inner, sizeof inner);
        if (status == 0)
            status = ec_read_table("values", v->string[EC_STRING_values], &values, &p.n_values, inner, sizeof inner);
        p.times = times;
        p.values = values;
    }
    if (status == 0) status = ec_signal_compile(s, &p, inner, sizeof inner);
    free(times);
    free(values);
    if (status != 0) ec_format(msg, n, "FMU 'Reference' instance '%s': bad %s", v->instance_name, inner);
    return status;
}

void ec_model_reset(struct EcModel *m, EcVars *v) {
    memset(m, 0, sizeof *m);
    m->t0 = v->start_time;
}

void ec_model_free(struct EcModel *m) {
    ec_signal_free(&m->signal);
    m->fixed = 0;
}

int ec_model_exit_init(struct EcModel *m, EcVars *v, char *msg, size_t n) {
    m->t0 = v->start_time;   /* setup_experiment: the grid starts at the start time */
    m->h = 0.0;
    m->k = 0;
    ec_signal_free(&m->signal);
    m->fixed = 0;
    if (compile_current(v, &m->signal, msg, n) != 0) return EC_ERROR;
    m->fixed = 1;
    return EC_OK;
}

int ec_model_do_step(struct EcModel *m, EcVars *v, double t, double h, char *msg, size_t n) {
    double tolerance = 1e-9 * fabs(h);
    int on_grid = m->h > 0.0 && fabs(h - m->h) <= tolerance && fabs(t - (m->t0 + (double)m->k * m->h)) <= tolerance;
    (void)v; (void)msg; (void)n;
    if (!on_grid) {
        m->t0 = t;
        m->h = h;
        m->k = 0;
    }
    m->k += 1;
    return EC_OK;
}

void ec_model_outputs(struct EcModel *m, EcVars *v) {
    char ignored[EC_MESSAGE_SIZE];
    double t = m->t0 + (double)m->k * m->h;
    EcSignal current;
    if (m->fixed) {
        v->real[EC_REAL_r] = isfinite(t) ? ec_signal_value(&m->signal, t) : NAN;
        return;
    }
    t = v->start_time;   /* not stepped yet: t0 is the experiment's start (set_experiment in Python) */
    if (compile_current(v, &current, ignored, sizeof ignored) != 0) {
        v->real[EC_REAL_r] = 0.0;   /* as the Python getter: 0 until fmi2ExitInitializationMode names the error */
        return;
    }
    v->real[EC_REAL_r] = isfinite(t) ? ec_signal_value(&current, t) : NAN;
    ec_signal_free(&current);
}

int ec_model_save(const struct EcModel *m, double *out, size_t cap) {
    if (cap < 3) return -1;
    out[0] = m->t0;
    out[1] = m->h;
    out[2] = (double)m->k;
    return 3;
}

int ec_model_load(struct EcModel *m, const EcVars *v, int initialized, const double *in, size_t count,
                  char *msg, size_t n) {
    (void)initialized;
    if (count != 3 || !isfinite(in[0]) || !isfinite(in[1]) || !(in[1] >= 0.0) || !(in[2] >= 0.0)
        || !(in[2] <= 9007199254740992.0) || in[2] != floor(in[2])) {
        ec_format(msg, n, "FMU 'Reference' instance '%s': the FMU state's model numbers are not t0, h >= 0 "
                  "and an integer k >= 0 (reference v1: t0, h, k)", v->instance_name);
        return EC_ERROR;
    }
    m->t0 = in[0];
    m->h = in[1];
    m->k = (long long)in[2];
    return EC_OK;
}
