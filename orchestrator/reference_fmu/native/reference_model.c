/* Reference.fmu: orchestrator/reference_fmu/slave.py in C. Output r = signal(t0 + k h), the String
 * parameter `signal` compiled lazily (when it changed) and at fmi2ExitInitializationMode. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ec_model.h"

static char *copy_text(const char *text) {
    size_t n = strlen(text);
    char *copy = (char *)malloc(n + 1);
    if (copy != NULL) memcpy(copy, text, n + 1);
    return copy;
}

/* 0 if the current `signal` is compiled; else -1 with the slave's message. */
static int compile_signal(EcModel *m, const EcVars *v, char *msg, size_t n) {
    const char *text = v->string[EC_STRING_signal];
    char inner[EC_MESSAGE_SIZE], shown[EC_MESSAGE_SIZE / 2];
    if (m->compiled_text != NULL && strcmp(m->compiled_text, text) == 0 && !m->failed) return 0;
    ec_signal_free(&m->signal);
    free(m->compiled_text);
    m->compiled_text = copy_text(text);
    m->compiled = 0;
    m->failed = 1;
    if (m->compiled_text == NULL) {
        ec_format(msg, n, "FMU 'Reference' instance '%s': out of memory", v->instance_name);
        return -1;
    }
    if (ec_signal_compile(text, &m->signal, inner, sizeof inner) != 0) {
        ec_repr_string(text, shown, sizeof shown);
        ec_format(msg, n, "FMU 'Reference' instance '%s': bad parameter 'signal' %s: %s", v->instance_name,
                  shown, inner);
        return -1;
    }
    m->compiled = 1;
    m->failed = 0;
    return 0;
}

void ec_model_reset(struct EcModel *m, EcVars *v) {
    memset(m, 0, sizeof *m);
    m->t0 = v->start_time;
}

void ec_model_free(struct EcModel *m) {
    ec_signal_free(&m->signal);
    free(m->compiled_text);
    m->compiled_text = NULL;
    m->compiled = 0;
}

int ec_model_exit_init(struct EcModel *m, EcVars *v, char *msg, size_t n) {
    m->t0 = v->start_time;   /* setup_experiment: the grid starts at the start time */
    m->h = 0.0;
    m->k = 0;
    return compile_signal(m, v, msg, n) == 0 ? EC_OK : EC_ERROR;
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
    if (compile_signal(m, v, ignored, sizeof ignored) != 0) {
        v->real[EC_REAL_r] = NAN;   /* the Python getter raises here; the message came at initialization */
        return;
    }
    v->real[EC_REAL_r] = ec_signal_value(&m->signal, m->t0 + (double)m->k * m->h);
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
