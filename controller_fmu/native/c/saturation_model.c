/* Saturation.fmu: out_i = clamp(in_i, lower_i, upper_i), no state; a NaN input reads as NaN, and a
 * step with a NaN or +-inf input is discarded (as in Python). */
#include <math.h>

#include "ec_limits.h"
#include "ec_model.h"

/* New limits only if both pairs are valid (Python keeps its old blocks otherwise). */
static int make_blocks(EcModel *m, const EcVars *v, char *msg, size_t n) {
    EcModel fresh;
    if (ec_check_limits(v->real[EC_REAL_lower1], v->real[EC_REAL_upper1], "channel 1 (lower1, upper1)",
                        "lower", "upper", &fresh.lower[0], &fresh.upper[0], msg, n) != 0 ||
        ec_check_limits(v->real[EC_REAL_lower2], v->real[EC_REAL_upper2], "channel 2 (lower2, upper2)",
                        "lower", "upper", &fresh.lower[1], &fresh.upper[1], msg, n) != 0)
        return -1;
    *m = fresh;
    return 0;
}

void ec_model_reset(struct EcModel *m, EcVars *v) {
    char ignored[EC_MESSAGE_SIZE];
    make_blocks(m, v, ignored, sizeof ignored);   /* the start values are valid limits */
}

int ec_model_exit_init(struct EcModel *m, EcVars *v, char *msg, size_t n) {
    char inner[EC_MESSAGE_SIZE];
    if (make_blocks(m, v, inner, sizeof inner) != 0) {
        ec_format(msg, n, "FMU 'Saturation' instance '%s': bad parameter: %s", v->instance_name, inner);
        return EC_ERROR;
    }
    return EC_OK;
}

/* Stateless: nothing to advance; a NaN or +-inf input discards the step, named as in Python. */
int ec_model_do_step(struct EcModel *m, EcVars *v, double t, double h, char *msg, size_t n) {
    static const int INPUT[2] = {EC_REAL_in1, EC_REAL_in2};
    char time[40], value[40];
    int i;
    (void)m; (void)h;
    for (i = 0; i < 2; i++) {
        if (isfinite(v->real[INPUT[i]])) continue;
        ec_format_number(t, time, sizeof time);
        ec_format_number(v->real[INPUT[i]], value, sizeof value);
        ec_format(msg, n, "FMU 'Saturation' instance '%s' at t = %s: channel %d (lower%d, upper%d): input in%d = "
                  "%s; expected a finite number", v->instance_name, time, i + 1, i + 1, i + 1, i + 1, value);
        return EC_DISCARD;
    }
    return EC_OK;
}

void ec_model_outputs(struct EcModel *m, EcVars *v) {
    /* In initialization mode the host may read out_i after setting lower_i/upper_i (FMI 2.0 3.2.3:
     * outputs answer the current parameters); a bad pair keeps the old limits (exit_init reports
     * it). After initialization the parameters are fixed, so this rebuilds the same limits. */
    char ignored[EC_MESSAGE_SIZE];
    make_blocks(m, v, ignored, sizeof ignored);
    v->real[EC_REAL_out1] = ec_saturate(v->real[EC_REAL_in1], m->lower[0], m->upper[0]);
    v->real[EC_REAL_out2] = ec_saturate(v->real[EC_REAL_in2], m->lower[1], m->upper[1]);
}

void ec_model_free(struct EcModel *m) { (void)m; /* nothing allocated */ }

int ec_model_save(const struct EcModel *m, double *out, size_t cap) {
    (void)m; (void)out; (void)cap;
    return 0;
}

int ec_model_load(struct EcModel *m, const EcVars *v, int initialized, const double *in, size_t count,
                  char *msg, size_t n) {
    char inner[EC_MESSAGE_SIZE];
    (void)in;
    if (count != 0) {
        ec_format(msg, n, "FMU 'Saturation' instance '%s': the FMU state holds %lu model numbers; expected 0",
                  v->instance_name, (unsigned long)count);
        return EC_ERROR;
    }
    /* in initialization mode a bad pair keeps the old limits (as ec_model_outputs does) */
    if (make_blocks(m, v, inner, sizeof inner) != 0 && initialized) {
        ec_format(msg, n, "FMU 'Saturation' instance '%s': the FMU state has a bad parameter: %s", v->instance_name,
                  inner);
        return EC_ERROR;
    }
    return EC_OK;
}
