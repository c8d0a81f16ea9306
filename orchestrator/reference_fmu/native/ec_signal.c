/* See ec_signal.h. Mirrors signals.py: math.radians(x) = x * (pi / 180), 2.0 * math.pi * f, bisect_right,
 * Python's float % (sign of the divisor), min/max keeping the first argument on ties. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ec_json.h"
#include "ec_signal.h"
#include "eyecosim_fmi.h"

#define PI 3.141592653589793
#define RADIANS(x) ((x) * (PI / 180.0))

enum { CONSTANT, STEP, MULTISTEP, SINE, RAMP, CONE, CSV, N_KINDS };
static const char *const KIND_NAMES[N_KINDS] = {"constant", "step", "multistep", "sine", "ramp", "cone", "csv"};

static const char *type_name(const EcJson *v) {
    switch (v->type) {
    case EC_JSON_NULL: return "NoneType";
    case EC_JSON_FALSE: case EC_JSON_TRUE: return "bool";
    case EC_JSON_INTEGER: return "int";
    case EC_JSON_NUMBER: return "float";
    case EC_JSON_STRING: return "str";
    case EC_JSON_ARRAY: return "list";
    default: return "dict";
    }
}

/* Python's repr of a str (single quotes unless it holds ' and no "); declared in ec_signal.h. */
void ec_repr_string(const char *s, char *out, size_t n) {
    size_t k = 0;
    char quote = (strchr(s, '\'') && !strchr(s, '"')) ? '"' : '\'';
    if (n < 8) { if (n) out[0] = '\0'; return; }
    out[k++] = quote;
    for (; *s && k + 6 < n; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '\\' || c == (unsigned char)quote) { out[k++] = '\\'; out[k++] = (char)c; }
        else if (c == '\n') { out[k++] = '\\'; out[k++] = 'n'; }
        else if (c == '\r') { out[k++] = '\\'; out[k++] = 'r'; }
        else if (c == '\t') { out[k++] = '\\'; out[k++] = 't'; }
        else if (c < 0x20 || c == 0x7f) { ec_format(out + k, n - k, "\\x%02x", c); k += 4; }
        else out[k++] = (char)c;
    }
    out[k++] = quote;
    out[k] = '\0';
}

typedef struct Ctx {
    const char *kind;
    char *msg;
    size_t msg_len;
} Ctx;

static int fail_kind(Ctx *c, const char *text) {
    char kind[80];
    ec_repr_string(c->kind, kind, sizeof kind);
    ec_format(c->msg, c->msg_len, "reference kind %s: %s", kind, text);
    return -1;
}

/* float(value) as Python does it for JSON values. */
static int to_float(Ctx *c, const EcJson *v, double *out) {
    char text[600];
    switch (v->type) {
    case EC_JSON_NUMBER: case EC_JSON_INTEGER: *out = v->number; return 0;
    case EC_JSON_TRUE: *out = 1.0; return 0;
    case EC_JSON_FALSE: *out = 0.0; return 0;
    case EC_JSON_STRING: {
        char *end;
        const char *s = v->string;
        while (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r') s++;
        *out = strtod(s, &end);
        while (*end == ' ' || *end == '\t' || *end == '\n' || *end == '\r') end++;
        if (end != s && *end == '\0' && !(s[0] == '0' && (s[1] == 'x' || s[1] == 'X'))) return 0;
        {
            char quoted[500];
            ec_repr_string(v->string, quoted, sizeof quoted);
            ec_format(text, sizeof text, "could not convert string to float: %s", quoted);
        }
        return fail_kind(c, text);
    }
    default:
        ec_format(text, sizeof text, "float() argument must be a string or a real number, not '%s'", type_name(v));
        return fail_kind(c, text);
    }
}

static int subscript_error(Ctx *c, const EcJson *params, int with_kind) {
    char text[200];
    if (params->type == EC_JSON_ARRAY) ec_format(text, sizeof text, "list indices must be integers or slices, not str");
    else if (params->type == EC_JSON_STRING) ec_format(text, sizeof text, "string indices must be integers, not 'str'");
    else ec_format(text, sizeof text, "'%s' object is not subscriptable", type_name(params));
    if (with_kind) return fail_kind(c, text);
    ec_format(c->msg, c->msg_len, "%s", text);
    return -1;
}

static const EcJson *param(Ctx *c, const EcJson *params, const char *name) {
    const EcJson *v = ec_json_get(params, name);
    if (v == NULL) {
        char text[200], quoted[100];
        ec_repr_string(name, quoted, sizeof quoted);
        ec_format(text, sizeof text, "parameter %s is missing", quoted);
        fail_kind(c, text);
    }
    return v;
}

static int number(Ctx *c, const EcJson *params, const char *name, double *out) {
    const EcJson *v = param(c, params, name);
    return v == NULL ? -1 : to_float(c, v, out);
}

static int truthy(const EcJson *v) {
    switch (v->type) {
    case EC_JSON_NULL: case EC_JSON_FALSE: return 0;
    case EC_JSON_TRUE: return 1;
    case EC_JSON_NUMBER: case EC_JSON_INTEGER: return v->number != 0.0;
    case EC_JSON_STRING: return v->string[0] != '\0';
    default: return v->count != 0;
    }
}

/* [float(v) for v in p[name]], with `first` prepended (multistep levels) if has_first. */
static int number_list(Ctx *c, const EcJson *params, const char *name, int has_first, double first,
                       double **out, size_t *count) {
    const EcJson *v = param(c, params, name);
    size_t i, offset = has_first ? 1 : 0;
    char text[200];
    if (v == NULL) return -1;
    if (v->type != EC_JSON_ARRAY) {
        if (v->type == EC_JSON_STRING) {
            ec_format(text, sizeof text, "could not convert string to float: (a character of %s)", name);
        } else if (v->type == EC_JSON_OBJECT) {
            ec_format(text, sizeof text, "could not convert string to float: (a key of %s)", name);
        } else {
            ec_format(text, sizeof text, "'%s' object is not iterable", type_name(v));
        }
        return fail_kind(c, text);
    }
    *out = (double *)malloc((v->count + offset + 1) * sizeof(double));
    if (*out == NULL) return fail_kind(c, "out of memory");
    if (has_first) (*out)[0] = first;
    for (i = 0; i < v->count; i++)
        if (to_float(c, &v->items[i], &(*out)[i + offset]) != 0) return -1;
    *count = v->count + offset;
    return 0;
}

static int compile_kind(Ctx *c, int kind, const EcJson *params, EcSignal *s) {
    double *p = s->p;
    if (params->type != EC_JSON_OBJECT) return subscript_error(c, params, 1);
    switch (kind) {
    case CONSTANT:
        return number(c, params, "value", &p[0]);
    case STEP:
        if (number(c, params, "time", &p[0]) || number(c, params, "initial", &p[1]) ||
            number(c, params, "initial", &p[2]) || number(c, params, "amplitude", &p[3]))
            return -1;
        p[2] = p[2] + p[3];   /* after = initial + amplitude */
        return 0;
    case MULTISTEP: {
        double initial;
        if (number_list(c, params, "times", 0, 0.0, &s->times, &s->n_times)) return -1;
        if (number(c, params, "initial", &initial)) return -1;
        if (number_list(c, params, "values", 1, initial, &s->values, &s->n_values)) return -1;
        return 0;
    }
    case SINE:
        if (number(c, params, "offset", &p[0]) || number(c, params, "amplitude", &p[1]) ||
            number(c, params, "frequency_hz", &p[2]) || number(c, params, "phase_deg", &p[3]))
            return -1;
        p[2] = 2.0 * PI * p[2];
        p[3] = RADIANS(p[3]);
        return 0;
    case RAMP:
        if (number(c, params, "start_time", &p[0]) || number(c, params, "initial", &p[1]) ||
            number(c, params, "slope", &p[2]))
            return -1;
        p[3] = INFINITY;
        if (ec_json_get(params, "stop_time") != NULL && number(c, params, "stop_time", &p[3])) return -1;
        return 0;
    case CONE: {
        double phi0, gamma0, half, period, phase, ramp;
        const EcJson *channel, *deviation;
        if (number(c, params, "phi0_deg", &phi0) || number(c, params, "gamma0_deg", &gamma0) ||
            number(c, params, "half_angle_deg", &half) || number(c, params, "period", &period) ||
            number(c, params, "phase_deg", &phase) || number(c, params, "ramp_time", &ramp))
            return -1;
        channel = param(c, params, "channel");
        if (channel == NULL) return -1;
        deviation = param(c, params, "deviation");
        if (deviation == NULL) return -1;
        phi0 = RADIANS(phi0);
        gamma0 = RADIANS(gamma0);
        p[0] = phi0; p[1] = gamma0; p[2] = RADIANS(half); p[3] = period; p[4] = RADIANS(phase); p[5] = ramp;
        s->gamma_channel = channel->type == EC_JSON_STRING && strcmp(channel->string, "gamma") == 0;
        s->deviation = truthy(deviation);
        /* d0 = tool axis, e_gamma, e_phi */
        p[6] = sin(gamma0) * cos(phi0); p[7] = sin(gamma0) * sin(phi0); p[8] = cos(gamma0);
        p[9] = cos(gamma0) * cos(phi0); p[10] = cos(gamma0) * sin(phi0); p[11] = -sin(gamma0);
        p[12] = -sin(phi0); p[13] = cos(phi0); p[14] = 0.0;
        return 0;
    }
    default: { /* CSV */
        char text[120];
        if (number_list(c, params, "times", 0, 0.0, &s->times, &s->n_times)) return -1;
        if (number_list(c, params, "values", 0, 0.0, &s->values, &s->n_values)) return -1;
        if (s->n_times != s->n_values || s->n_times == 0) {
            /* Python raises RuntimeSignalError inside the kind, which runtime_signal wraps once more */
            ec_format(text, sizeof text, "reference kind 'csv': %lu times but %lu values",
                      (unsigned long)s->n_times, (unsigned long)s->n_values);
            return fail_kind(c, text);
        }
        return 0;
    }
    }
}

void ec_signal_free(EcSignal *s) {
    if (s == NULL) return;
    free(s->times);
    free(s->values);
    memset(s, 0, sizeof *s);
}

int ec_signal_compile(const char *text, EcSignal *out, char *msg, size_t msg_len) {
    EcJson doc;
    const EcJson *kind, *params;
    char inner[600];
    int k, status = -1;
    Ctx c;
    memset(out, 0, sizeof *out);
    if (ec_json_parse(text, &doc, inner, sizeof inner) != 0) {
        ec_format(msg, msg_len, "%s", inner);
        return -1;
    }
    c.msg = msg;
    c.msg_len = msg_len;
    c.kind = "";
    if (doc.type != EC_JSON_OBJECT) {
        subscript_error(&c, &doc, 0);
        goto done;
    }
    kind = ec_json_get(&doc, "kind");
    if (kind == NULL) { ec_format(msg, msg_len, "'kind'"); goto done; }
    params = ec_json_get(&doc, "params");
    if (params == NULL) { ec_format(msg, msg_len, "'params'"); goto done; }
    for (k = 0; k < N_KINDS; k++)
        if (kind->type == EC_JSON_STRING && strcmp(kind->string, KIND_NAMES[k]) == 0) break;
    if (k == N_KINDS) {
        char shown[200];
        if (kind->type == EC_JSON_STRING) ec_repr_string(kind->string, shown, sizeof shown);
        else ec_format(shown, sizeof shown, "(a JSON %s)", type_name(kind));
        ec_format(msg, msg_len, "unknown reference kind %s; expected one of constant, step, multistep, sine, "
                  "ramp, cone, csv", shown);
        goto done;
    }
    c.kind = KIND_NAMES[k];
    out->kind = k;
    status = compile_kind(&c, k, params, out);
done:
    if (status != 0) ec_signal_free(out);
    ec_json_free(&doc);
    return status;
}

/* bisect.bisect_right(a, x) exactly as CPython (binary search, also on unsorted lists). */
static size_t bisect_right(const double *a, size_t n, double x) {
    size_t lo = 0, hi = n;
    while (lo < hi) {
        size_t mid = (lo + hi) / 2;
        if (x < a[mid]) hi = mid;
        else lo = mid + 1;
    }
    return lo;
}

static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

static double py_mod(double x, double y) {   /* Python's float % */
    double mod = fmod(x, y);
    if (mod != 0.0) {
        if ((y < 0) != (mod < 0)) mod += y;
    } else {
        mod = copysign(0.0, y);
    }
    return mod;
}

double ec_signal_value(const EcSignal *s, double t) {
    const double *p = s->p;
    switch (s->kind) {
    case CONSTANT: return p[0];
    case STEP: return t >= p[0] ? p[2] : p[1];
    case MULTISTEP: {
        size_t i = bisect_right(s->times, s->n_times, t);
        return i < s->n_values ? s->values[i] : NAN;
    }
    case SINE: return p[0] + p[1] * sin(p[2] * t + p[3]);
    case RAMP: return p[1] + p[2] * (py_min(py_max(t, p[0]), p[3]) - p[0]);
    case CONE: {
        double psi = p[5] > 0 ? p[2] * py_min(py_max(t / p[5], 0.0), 1.0) : p[2];
        double theta = 2.0 * PI * t / p[3] + p[4], cs = cos(theta), sn = sin(theta), d[3];
        int i;
        for (i = 0; i < 3; i++) {
            double radial = cs * p[9 + i] + sn * p[12 + i];
            d[i] = cos(psi) * p[6 + i] + sin(psi) * radial;
        }
        if (s->gamma_channel) {
            double gamma = acos(py_min(py_max(d[2], -1.0), 1.0));
            return s->deviation ? gamma - p[1] : gamma;
        } else {
            double phi = atan2(d[1], d[0]);
            phi = p[0] + py_mod(phi - p[0] + PI, 2.0 * PI) - PI;
            return s->deviation ? phi - p[0] : phi;
        }
    }
    default: { /* CSV */
        size_t n = s->n_times, i;
        double weight;
        if (t <= s->times[0]) return s->values[0];
        if (t >= s->times[n - 1]) return s->values[n - 1];
        i = bisect_right(s->times, n, t) - 1;
        weight = (t - s->times[i]) / (s->times[i + 1] - s->times[i]);
        return s->values[i] + weight * (s->values[i + 1] - s->values[i]);
    }
    }
}
