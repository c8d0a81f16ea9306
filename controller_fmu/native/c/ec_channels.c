/* See ec_channels.h; the order of every sum is the Python runtime's. */
#include <math.h>
#include <string.h>

#include "ec_channels.h"
#include "ec_limits.h"
#include "eyecosim_fmi.h"

int ec_lti_init(EcLti *ch, const char *name, int n, const double *a, const double *b, const double *c,
                double d, double lower, double upper, char *msg, size_t msg_len) {
    memset(ch, 0, sizeof *ch);
    ch->name = name;
    ch->n = n;
    ch->a = a;
    ch->b = b;
    ch->c = c;
    ch->d = d;
    if (ec_check_limits(lower, upper, name, "u_min", "u_max", &ch->lower, &ch->upper, msg, msg_len) != 0)
        return -1;
    ch->limited = ch->lower > -INFINITY || ch->upper < INFINITY;
    return 0;
}

int ec_lti_set_step(EcLti *ch, double h, EcZohWork *w, char *msg, size_t msg_len) {
    int n = ch->n, m = n + 1, i, j;
    char inner[512], text[40];
    if (ec_check_step(h, ch->name, msg, msg_len) != 0) return -1;
    if (ch->has_step && h == ch->h) return 0;
    if (n > 0) {
        for (i = 0; i < m * m; i++) w->augmented[i] = 0.0;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) w->augmented[i * m + j] = ch->a[i * n + j] * h;
            w->augmented[i * m + n] = ch->b[i] * h;
        }
        if (ec_expm(w->augmented, m, w->exponential, &w->expm, inner, sizeof inner) != 0) {
            ec_format(msg, msg_len, "%s: zoh_discretize: %s", ch->name, inner);
            return -1;
        }
        for (i = 0; i < n; i++)
            for (j = 0; j <= n; j++) {
                double v = w->exponential[i * m + j];
                if (!isfinite(v)) {
                    ec_format_number(h, text, sizeof text);
                    ec_format(msg, msg_len, "%s: the ZOH discretization at h = %s overflows (not finite); "
                              "expected a controller whose exp(A h) is representable", ch->name, text);
                    return -1;
                }
            }
        for (i = 0; i < n; i++)
            for (j = 0; j <= n; j++) ch->adb[i * m + j] = w->exponential[i * m + j];
    }
    ch->h = h;
    ch->has_step = 1;
    return 0;
}

static double dot_c(const EcLti *ch, const double *x) {
    double s = 0.0;
    int j;
    for (j = 0; j < ch->n; j++) s += ch->c[j] * x[j];
    return s;
}

double ec_lti_output(const EcLti *ch, double e) {
    double u = ch->d * e + dot_c(ch, ch->x);
    if (ch->limited) {
        if (u > ch->upper) return ch->upper;
        if (u < ch->lower) return ch->lower;
    }
    return u;
}

int ec_lti_advance(EcLti *ch, double e, char *msg, size_t msg_len) {
    double candidate[EC_MAX_ORDER + 1];
    int n = ch->n, m = n + 1, i, j;
    char text[40];
    if (!ch->has_step) {
        ec_format(msg, msg_len, "%s: advance() called before set_step(h)", ch->name);
        return -1;
    }
    if (!(-INFINITY < e && e < INFINITY)) {
        ec_format_number(e, text, sizeof text);
        ec_format(msg, msg_len, "%s: input e = %s; expected a finite number", ch->name, text);
        return -1;
    }
    for (i = 0; i < n; i++) {   /* Ad x + Bd e, terms left to right, Bd e last */
        const double *row = ch->adb + (size_t)i * (size_t)m;
        double s = 0.0;
        for (j = 0; j < n; j++)
            if (row[j] != 0.0) s += row[j] * ch->x[j];
        if (row[n] != 0.0) s += row[n] * e;
        candidate[i] = s;
    }
    if (ch->limited) {
        double cx = dot_c(ch, ch->x), unclamped = ch->d * e + cx;
        if (unclamped > ch->upper || unclamped < ch->lower) {
            double moved = dot_c(ch, candidate) - cx;
            if ((unclamped > ch->upper && moved > 0) || (unclamped < ch->lower && moved < 0)) return 0;
        }
    }
    for (i = 0; i < n; i++) ch->x[i] = candidate[i];
    return 0;
}

int ec_pid_init(EcPid *ch, const char *name, double kp, double ki, double kd, double tf, double lower,
                double upper, char *msg, size_t msg_len) {
    memset(ch, 0, sizeof *ch);
    ch->name = name;
    ch->kp = kp;
    ch->ki = ki;
    ch->kd = kd;
    ch->tf = tf;
    ch->kd_over_tf = kd / tf;
    ch->feedthrough = kp + ch->kd_over_tf;
    if (ec_check_limits(lower, upper, name, "u_min", "u_max", &ch->lower, &ch->upper, msg, msg_len) != 0)
        return -1;
    ch->limited = ch->lower > -INFINITY || ch->upper < INFINITY;
    return 0;
}

int ec_pid_set_step(EcPid *ch, double h, char *msg, size_t msg_len) {
    if (ec_check_step(h, ch->name, msg, msg_len) != 0) return -1;
    if (!ch->has_step || h != ch->h) {
        ch->gain = -expm1(-h / ch->tf);
        ch->decay = exp(-h / ch->tf);
        ch->h = h;
        ch->has_step = 1;
    }
    return 0;
}

static double pid_unclamped(const EcPid *ch, double e) {
    return ch->feedthrough * e + ch->ki * ch->integral - ch->kd_over_tf * ch->filtered;
}

double ec_pid_output(const EcPid *ch, double e) {
    double u = pid_unclamped(ch, e);
    if (ch->limited) {
        if (u > ch->upper) return ch->upper;
        if (u < ch->lower) return ch->lower;
    }
    return u;
}

int ec_pid_advance(EcPid *ch, double e, char *msg, size_t msg_len) {
    int integrate = 1;
    char text[40];
    if (!ch->has_step) {
        ec_format(msg, msg_len, "%s: advance() called before set_step(h)", ch->name);
        return -1;
    }
    if (!isfinite(e)) {
        ec_format_number(e, text, sizeof text);
        ec_format(msg, msg_len, "%s: input e = %s; expected a finite number", ch->name, text);
        return -1;
    }
    if (ch->limited) {
        double u = pid_unclamped(ch, e), push = ch->ki * e;
        integrate = !((u > ch->upper && push > 0) || (u < ch->lower && push < 0));
    }
    if (integrate) ch->integral += ch->h * e;
    ch->filtered = ch->decay * ch->filtered + ch->gain * e;
    return 0;
}
