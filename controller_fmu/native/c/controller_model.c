/* The controller FMU model: controller_fmu/slaves/controller_slave.py in C.
 *
 * Inputs r1, r2, y1, y2; outputs u_i = K_i(s)(r_i - y_i); parameters limits_on, u_min_i, u_max_i
 * (read at fmi2ExitInitializationMode). The spec (A, B, C, D or the PID gains) is baked in as
 * constants by controller_fmu/native (generated from the spec JSON). */
#include <math.h>

#include "ec_model.h"

static const double A1[] = EC_CH1_A, B1[] = EC_CH1_B, C1[] = EC_CH1_C;
static const double A2[] = EC_CH2_A, B2[] = EC_CH2_B, C2[] = EC_CH2_C;

/* Python builds a new bank and keeps the old one if that fails: so do we (temporaries). */
static int make_channels(EcModel *m, int limited, const EcVars *v, char *msg, size_t n) {
    EcLti lti[2];
    EcPid pid[2];
    double lo1 = -INFINITY, hi1 = INFINITY, lo2 = -INFINITY, hi2 = INFINITY;
    if (limited) {
        lo1 = v->real[EC_REAL_u_min1];
        hi1 = v->real[EC_REAL_u_max1];
        lo2 = v->real[EC_REAL_u_min2];
        hi2 = v->real[EC_REAL_u_max2];
    }
#if EC_KIND_PID
    (void)A1; (void)B1; (void)C1; (void)A2; (void)B2; (void)C2;
    (void)lti;
    if (ec_pid_init(&pid[0], EC_CH1_NAME, EC_CH1_KP, EC_CH1_KI, EC_CH1_KD, EC_CH1_TF, lo1, hi1, msg, n) != 0 ||
        ec_pid_init(&pid[1], EC_CH2_NAME, EC_CH2_KP, EC_CH2_KI, EC_CH2_KD, EC_CH2_TF, lo2, hi2, msg, n) != 0)
        return -1;
    m->pid[0] = pid[0];
    m->pid[1] = pid[1];
#else
    (void)pid;
    if (ec_lti_init(&lti[0], EC_CH1_NAME, EC_CH1_N, A1, B1, C1, EC_CH1_D, lo1, hi1, msg, n) != 0 ||
        ec_lti_init(&lti[1], EC_CH2_NAME, EC_CH2_N, A2, B2, C2, EC_CH2_D, lo2, hi2, msg, n) != 0)
        return -1;
    m->lti[0] = lti[0];
    m->lti[1] = lti[1];
#endif
    return 0;
}

void ec_model_reset(struct EcModel *m, EcVars *v) {
    char ignored[EC_MESSAGE_SIZE];
    make_channels(m, 0, v, ignored, sizeof ignored);   /* unlimited channels cannot fail */
    m->has_step = 0;
}

int ec_model_exit_init(struct EcModel *m, EcVars *v, char *msg, size_t n) {
    char inner[EC_MESSAGE_SIZE];
    if (make_channels(m, v->boolean[EC_BOOLEAN_limits_on], v, inner, sizeof inner) != 0) {
        ec_format(msg, n, "FMU '%s' instance '%s': bad parameter: %s", EC_MODEL_NAME, v->instance_name, inner);
        return EC_ERROR;
    }
    m->has_step = 0;
    return EC_OK;
}

static int set_step(EcModel *m, double h, char *msg, size_t n) {
#if EC_KIND_PID
    if (ec_pid_set_step(&m->pid[0], h, msg, n) != 0 || ec_pid_set_step(&m->pid[1], h, msg, n) != 0) return -1;
#else
    if (ec_lti_set_step(&m->lti[0], h, &m->zoh, msg, n) != 0 || ec_lti_set_step(&m->lti[1], h, &m->zoh, msg, n) != 0)
        return -1;
#endif
    m->h = h;
    m->has_step = 1;
    return 0;
}

/* The discretization held is reused while h equals its step within ec_time_tolerance(t, h): a host
 * stepping t_k = t0 + k H hands over steps that differ from H in the last bits (issue 18 item 6);
 * the pythonfmu slave makes the same comparison. */
static int step_channels(EcModel *m, const EcVars *v, double t, double h, char *msg, size_t n) {
    double e1 = v->real[EC_REAL_r1] - v->real[EC_REAL_y1], e2 = v->real[EC_REAL_r2] - v->real[EC_REAL_y2];
    if (!m->has_step || !(fabs(h - m->h) <= ec_time_tolerance(t, m->h))) {
        if (set_step(m, h, msg, n) != 0) return -1;
    }
#if EC_KIND_PID
    if (ec_pid_advance(&m->pid[0], e1, msg, n) != 0) return -1;
    return ec_pid_advance(&m->pid[1], e2, msg, n);
#else
    if (ec_lti_advance(&m->lti[0], e1, msg, n) != 0) return -1;
    return ec_lti_advance(&m->lti[1], e2, msg, n);
#endif
}

int ec_model_do_step(struct EcModel *m, EcVars *v, double t, double h, char *msg, size_t n) {
    char inner[EC_MESSAGE_SIZE], time[40];
    if (step_channels(m, v, t, h, inner, sizeof inner) != 0) {
        ec_format_number(t, time, sizeof time);
        ec_format(msg, n, "FMU '%s' instance '%s' at t = %s: %s", EC_MODEL_NAME, v->instance_name, time, inner);
        return EC_DISCARD;
    }
    return EC_OK;
}

void ec_model_outputs(struct EcModel *m, EcVars *v) {
    double e1 = v->real[EC_REAL_r1] - v->real[EC_REAL_y1], e2 = v->real[EC_REAL_r2] - v->real[EC_REAL_y2];
#if EC_KIND_PID
    v->real[EC_REAL_u1] = ec_pid_output(&m->pid[0], e1);
    v->real[EC_REAL_u2] = ec_pid_output(&m->pid[1], e2);
#else
    v->real[EC_REAL_u1] = ec_lti_output(&m->lti[0], e1);
    v->real[EC_REAL_u2] = ec_lti_output(&m->lti[1], e2);
#endif
}

void ec_model_free(struct EcModel *m) { (void)m; /* nothing allocated */ }

/* ------------------------------------------------------------------------------ FMU state */
int ec_model_save(const struct EcModel *m, double *out, size_t cap) {
    size_t count = 2;
#if EC_KIND_PID
    if (cap < 6) return -1;
    out[2] = m->pid[0].integral; out[3] = m->pid[0].filtered;
    out[4] = m->pid[1].integral; out[5] = m->pid[1].filtered;
    count = 6;
#else
    size_t i;
    if (cap < 2 + (size_t)m->lti[0].n + (size_t)m->lti[1].n) return -1;
    for (i = 0; i < (size_t)m->lti[0].n; i++) out[count++] = m->lti[0].x[i];
    for (i = 0; i < (size_t)m->lti[1].n; i++) out[count++] = m->lti[1].x[i];
#endif
    out[0] = m->has_step ? 1.0 : 0.0;
    out[1] = m->has_step ? m->h : 0.0;
    return (int)count;
}

/* 1 if channel i has the limits the parameters give (limited: after initialization with limits_on). */
static int has_limits(const EcModel *m, int i, double lower, double upper) {
#if EC_KIND_PID
    return m->pid[i].lower == lower && m->pid[i].upper == upper;
#else
    return m->lti[i].lower == lower && m->lti[i].upper == upper;
#endif
}

int ec_model_load(struct EcModel *m, const EcVars *v, int initialized, const double *in, size_t count,
                  char *msg, size_t n) {
    int limited = initialized && v->boolean[EC_BOOLEAN_limits_on];
    size_t expected = EC_KIND_PID ? 6 : 2 + (size_t)EC_CH1_N + (size_t)EC_CH2_N, i;
    char inner[EC_MESSAGE_SIZE];
    const char *prefix = "FMU '" EC_MODEL_NAME "'";
    if (count != expected) {
        ec_format(msg, n, "%s instance '%s': the FMU state holds %lu model numbers; expected %lu (%s)", prefix,
                  v->instance_name, (unsigned long)count, (unsigned long)expected, EC_MODEL_STATE_LAYOUT);
        return EC_ERROR;
    }
    for (i = 0; i < count; i++)
        if (!isfinite(in[i]) || (i == 0 && in[0] != 0.0 && in[0] != 1.0) || (i == 1 && in[0] == 1.0 && !(in[1] > 0.0))) {
            ec_format(msg, n, "%s instance '%s': the FMU state's model number %lu is %s, not valid (%s)", prefix,
                      v->instance_name, (unsigned long)i, isfinite(in[i]) ? "out of range" : "not finite",
                      EC_MODEL_STATE_LAYOUT);
            return EC_ERROR;
        }
    if (!has_limits(m, 0, limited ? v->real[EC_REAL_u_min1] : -INFINITY, limited ? v->real[EC_REAL_u_max1] : INFINITY) ||
        !has_limits(m, 1, limited ? v->real[EC_REAL_u_min2] : -INFINITY, limited ? v->real[EC_REAL_u_max2] : INFINITY)) {
        if (make_channels(m, limited, v, inner, sizeof inner) != 0) {
            ec_format(msg, n, "%s instance '%s': the FMU state has a bad parameter: %s", prefix, v->instance_name,
                      inner);
            return EC_ERROR;
        }
        m->has_step = 0;
    }
    if (in[0] == 0.0) m->has_step = 0;
    else if ((!m->has_step || m->h != in[1]) && set_step(m, in[1], inner, sizeof inner) != 0) {
        ec_format(msg, n, "%s instance '%s': the FMU state's step: %s", prefix, v->instance_name, inner);
        return EC_ERROR;
    }
#if EC_KIND_PID
    m->pid[0].integral = in[2]; m->pid[0].filtered = in[3];
    m->pid[1].integral = in[4]; m->pid[1].filtered = in[5];
#else
    for (i = 0; i < (size_t)m->lti[0].n; i++) m->lti[0].x[i] = in[2 + i];
    for (i = 0; i < (size_t)m->lti[1].n; i++) m->lti[1].x[i] = in[2 + (size_t)m->lti[0].n + i];
#endif
    return EC_OK;
}
