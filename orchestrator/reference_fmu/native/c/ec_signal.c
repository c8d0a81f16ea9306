/* See ec_signal.h. Mirrors reference_formulas.py: math.radians(x) = x * (pi / 180), 2.0 * math.pi * f,
 * bisect_right, Python's float % (sign of the divisor), max/min keeping the first argument on ties. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ec_number.h"
#include "ec_signal.h"

#define PI 3.141592653589793
#define RADIANS(x) ((x) * (PI / 180.0))
#define SWITCH_TOLERANCE 1e-9

/* reference_formulas.reached: the earliest t at which switch time s counts as reached. */
static double reached(double s) {
    double scale = fabs(s);
    return s - SWITCH_TOLERANCE * (1.0 > scale ? 1.0 : scale);   /* max(1.0, abs(s)) */
}

static int fail_number(char *msg, size_t n, const char *name, double x, const char *expected) {
    char shown[40];
    ec_write_number(x, shown, sizeof shown);
    snprintf(msg, n, "parameter '%s' = %s; expected %s", name, shown, expected);
    return -1;
}

static int check_table(const EcParameters *p, char *msg, size_t n) {
    size_t i, k;
    char a[40], b[40];
    if (p->n_times == 0) {
        snprintf(msg, n, "parameter 'times' is empty; expected at least one number");
        return -1;
    }
    if (p->n_values != p->n_times) {
        snprintf(msg, n, "parameter 'values' has length %lu; expected %lu (the length of 'times')",
                 (unsigned long)p->n_values, (unsigned long)p->n_times);
        return -1;
    }
    for (k = 0; k < 2; k++) {
        const char *name = k == 0 ? "times" : "values";
        const double *table = k == 0 ? p->times : p->values;
        for (i = 0; i < p->n_times; i++)
            if (!isfinite(table[i])) {
                ec_write_number(table[i], a, sizeof a);
                snprintf(msg, n, "parameter '%s': %s[%lu] = %s; expected a finite number", name, name,
                         (unsigned long)i, a);
                return -1;
            }
    }
    for (i = 1; i < p->n_times; i++)
        if (!(p->times[i] > p->times[i - 1])) {
            ec_write_number(p->times[i], a, sizeof a);
            ec_write_number(p->times[i - 1], b, sizeof b);
            snprintf(msg, n, "parameter 'times': times[%lu] = %s after times[%lu] = %s; expected strictly "
                     "increasing times", (unsigned long)i, a, (unsigned long)(i - 1), b);
            return -1;
        }
    return 0;
}

/* reference_formulas.check_parameters, in its order. */
static int check(const EcParameters *p, char *msg, size_t n) {
    const char *const names[] = {"value", "time", "initial", "amplitude", "offset", "frequency_hz", "phase_deg",
                                 "start_time", "stop_time", "slope", "half_angle_deg", "period", "phi0_deg",
                                 "gamma0_deg", "ramp_time"};
    const double reals[] = {p->value, p->time, p->initial, p->amplitude, p->offset, p->frequency_hz, p->phase_deg,
                            p->start_time, p->stop_time, p->slope, p->half_angle_deg, p->period, p->phi0_deg,
                            p->gamma0_deg, p->ramp_time};
    size_t i;
    if (p->kind < 1 || p->kind > EC_N_KINDS) {
        snprintf(msg, n, "parameter 'kind' = %d; expected 1 (constant), 2 (step), 3 (multistep), 4 (sine), "
                 "5 (ramp), 6 (cone), 7 (csv)", p->kind);
        return -1;
    }
    for (i = 0; i < sizeof reals / sizeof reals[0]; i++)
        if (!isfinite(reals[i])) return fail_number(msg, n, names[i], reals[i], "a finite number");
    switch (p->kind) {
    case EC_MULTISTEP: case EC_CSV: return check_table(p, msg, n);
    case EC_SINE: return p->frequency_hz > 0.0 ? 0 : fail_number(msg, n, "frequency_hz", p->frequency_hz, "> 0");
    case EC_RAMP:
        if (!(p->stop_time > p->start_time)) {
            char start[40], expected[60];
            ec_write_number(p->start_time, start, sizeof start);
            snprintf(expected, sizeof expected, "> start_time = %s", start);
            return fail_number(msg, n, "stop_time", p->stop_time, expected);
        }
        return 0;
    case EC_CONE:
        if (p->channel != 1 && p->channel != 2) {
            snprintf(msg, n, "parameter 'channel' = %d; expected 1 (phi) or 2 (gamma)", p->channel);
            return -1;
        }
        if (!(p->half_angle_deg > 0.0)) return fail_number(msg, n, "half_angle_deg", p->half_angle_deg, "> 0");
        if (!(p->period > 0.0)) return fail_number(msg, n, "period", p->period, "> 0");
        if (!(p->ramp_time >= 0.0)) return fail_number(msg, n, "ramp_time", p->ramp_time, ">= 0");
        return 0;
    default: return 0;
    }
}

static double *allocate(size_t count) {
    return (double *)malloc((count ? count : 1) * sizeof(double));
}

static int compile_tables(EcSignal *s, const EcParameters *p, char *msg, size_t n) {
    size_t i, count = p->n_times;
    if (count > ((size_t)-1) / sizeof(double) - 1) {
        snprintf(msg, n, "parameter 'times': too many numbers");
        return -1;
    }
    s->times = allocate(count);
    s->values = allocate(count + 1);
    s->slopes = allocate(count);
    if (s->times == NULL || s->values == NULL || s->slopes == NULL) {
        snprintf(msg, n, "parameter 'times': out of memory for %lu numbers", (unsigned long)count);
        return -1;
    }
    s->n = count;
    if (p->kind == EC_MULTISTEP) {   /* thresholds and levels [initial, values...] */
        s->values[0] = p->initial;
        for (i = 0; i < count; i++) {
            s->times[i] = reached(p->times[i]);
            s->values[i + 1] = p->values[i];
        }
        return 0;
    }
    memcpy(s->times, p->times, count * sizeof(double));
    memcpy(s->values, p->values, count * sizeof(double));
    for (i = 0; i + 1 < count; i++) s->slopes[i] = (s->values[i + 1] - s->values[i]) / (s->times[i + 1] - s->times[i]);
    return 0;
}

int ec_signal_compile(EcSignal *s, const EcParameters *p, char *msg, size_t n_msg) {
    double *q = s->p;
    memset(s, 0, sizeof *s);
    if (check(p, msg, n_msg) != 0) return -1;
    s->kind = p->kind;
    switch (p->kind) {
    case EC_CONSTANT: case EC_STEP: {   /* piecewise constant, as multistep: no threshold / one */
        size_t n = p->kind == EC_STEP ? 1 : 0;
        s->times = allocate(1);
        s->values = allocate(2);
        if (s->times == NULL || s->values == NULL) {
            ec_signal_free(s);
            snprintf(msg, n_msg, "parameter 'kind': out of memory");
            return -1;
        }
        s->n = n;
        s->times[0] = reached(p->time);
        s->values[0] = n ? p->initial : p->value;
        s->values[1] = p->initial + p->amplitude;
        break;
    }
    case EC_SINE:
        q[0] = p->offset; q[1] = p->amplitude; q[2] = 2.0 * PI * p->frequency_hz; q[3] = RADIANS(p->phase_deg);
        break;
    case EC_RAMP: q[0] = p->start_time; q[1] = p->stop_time; q[2] = p->initial; q[3] = p->slope; break;
    case EC_CONE: {
        double phi0 = RADIANS(p->phi0_deg), gamma0 = RADIANS(p->gamma0_deg);
        q[0] = phi0; q[1] = gamma0; q[2] = RADIANS(p->half_angle_deg); q[3] = p->period;
        q[4] = RADIANS(p->phase_deg); q[5] = p->ramp_time;
        q[6] = sin(gamma0) * cos(phi0); q[7] = sin(gamma0) * sin(phi0); q[8] = cos(gamma0);      /* d0 */
        q[9] = cos(gamma0) * cos(phi0); q[10] = cos(gamma0) * sin(phi0); q[11] = -sin(gamma0);   /* e_gamma */
        q[12] = -sin(phi0); q[13] = cos(phi0); q[14] = 0.0;                                       /* e_phi */
        s->gamma_channel = p->channel == 2;
        s->deviation = p->deviation != 0;
        break;
    }
    default:
        if (compile_tables(s, p, msg, n_msg) != 0) {
            ec_signal_free(s);
            return -1;
        }
    }
    return 0;
}

void ec_signal_free(EcSignal *s) {
    if (s == NULL) return;
    free(s->times);
    free(s->values);
    free(s->slopes);
    memset(s, 0, sizeof *s);
}

/* bisect.bisect_right(a, x) exactly as CPython. */
static size_t bisect_right(const double *a, size_t n, double x) {
    size_t lo = 0, hi = n;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (x < a[mid]) hi = mid;
        else lo = mid + 1;
    }
    return lo;
}

static double py_mod(double x, double y) {   /* Python's float % */
    double mod = fmod(x, y);
    if (mod != 0.0) {
        if ((y < 0) != (mod < 0)) mod += y;
    } else {
        mod = copysign(0.0, y);
    }
    return mod;
}

static double cone(const double *q, int gamma_channel, int deviation, double t) {
    double psi, theta, c, sn, cos_psi, sin_psi;
    if (q[5] > 0.0) {
        psi = t / q[5];
        psi = 0.0 > psi ? 0.0 : psi;
        psi = q[2] * (1.0 < psi ? 1.0 : psi);
    } else {
        psi = q[2];
    }
    theta = 2.0 * PI * t / q[3] + q[4];
    c = cos(theta); sn = sin(theta); cos_psi = cos(psi); sin_psi = sin(psi);
    if (gamma_channel) {
        double dz = cos_psi * q[8] + sin_psi * (c * q[11] + sn * q[14]);
        double gamma = acos(-1.0 > dz ? -1.0 : 1.0 < dz ? 1.0 : dz);
        return deviation ? gamma - q[1] : gamma;
    } else {
        double dx = cos_psi * q[6] + sin_psi * (c * q[9] + sn * q[12]);
        double dy = cos_psi * q[7] + sin_psi * (c * q[10] + sn * q[13]);
        double phi = atan2(dy, dx);
        phi = q[0] + py_mod(phi - q[0] + PI, 2.0 * PI) - PI;
        return deviation ? phi - q[0] : phi;
    }
}

double ec_signal_value(const EcSignal *s, double t) {
    const double *q = s->p;
    switch (s->kind) {
    case EC_CONSTANT: case EC_STEP: case EC_MULTISTEP: return s->values[bisect_right(s->times, s->n, t)];
    case EC_SINE: return q[0] + q[1] * sin(q[2] * t + q[3]);
    case EC_RAMP: {
        double held = q[0] > t ? q[0] : t;
        held = q[1] < held ? q[1] : held;
        return q[2] + q[3] * (held - q[0]);
    }
    case EC_CONE: return cone(q, s->gamma_channel, s->deviation, t);
    case EC_CSV: {
        size_t j;
        if (t <= s->times[0]) return s->values[0];
        if (!(t < s->times[s->n - 1])) return s->values[s->n - 1];
        j = bisect_right(s->times, s->n, t) - 1;
        if (s->times[j] == t) return s->values[j];
        return s->slopes[j] * (t - s->times[j]) + s->values[j];
    }
    default: return NAN;
    }
}
