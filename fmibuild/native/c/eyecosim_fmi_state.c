/* eyecosim native FMU glue: FMU state (fmi2GetFMUstate ... fmi2DeSerializeFMUstate, FMI 2.0 sec. 2.1.8).
 *
 * A state (EcSnapshot) holds the variables, the glue's own state (FMI state, times, the failure of
 * initialization) and the model's state as ec_model_save writes it. Getting a state into an existing
 * one reuses its memory (no allocation unless a string changed), so a save + restore of a controller
 * costs well under a microsecond (benchmarks/fmu_state.py).
 *
 * The serialized form is ours, little-endian whatever the CPU, and is what the pythonfmu flavour
 * writes too (fmibuild/runtime/fmu_state.py), so a state moves between processes and flavours:
 *   "ECFMUST\0", u32 format version (1), u32 total size,
 *   str model name, str GUID (of the variable table), str model state layout,
 *   u32 FMI state bit, u32 last step discarded, f64 start time, last successful time, last step,
 *   u32 counts of Real, Integer, Boolean, String variables and of model doubles,
 *   f64 reals, i32 integers, u8 booleans, str strings, str failure of initialization, f64 model,
 *   u64 FNV-1a hash of everything before it.
 * (str = u32 length + UTF-8 bytes, no NUL.) Everything read back is checked: a state of another FMU,
 * layout or version, truncated, resized or corrupted is fmi2Error with a message naming what is wrong.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "eyecosim_fmi_internal.h"

#define EC_STATE_MAGIC "ECFMUST"   /* 8 bytes with its NUL */
#define EC_STATE_VERSION 1u
#define EC_STATE_MAX_STRING (1u << 20)
#define EC_SNAPSHOT_TAG 0x53544154u

typedef struct EcSnapshot {
    unsigned tag;   /* EC_SNAPSHOT_TAG while alive: a pointer the host hands back is checked */
    const EcInstance *owner;
    unsigned state;
    int last_step_discarded;
    double start_time, last_successful_time, last_step;
    double real[EC_N_REAL + 1];
    int integer[EC_N_INTEGER + 1];
    int boolean[EC_N_BOOLEAN + 1];
    char *string[EC_N_STRING + 1];
    char *init_failure;
    size_t n_model;
    double model[EC_MODEL_STATE_MAX + 1];
} EcSnapshot;

static int replace_text(char **slot, const char *text) {
    size_t n = strlen(text);
    char *copy;
    if (*slot != NULL && strcmp(*slot, text) == 0) return 0;
    copy = (char *)malloc(n + 1);
    if (copy == NULL) return -1;
    memcpy(copy, text, n + 1);
    free(*slot);
    *slot = copy;
    return 0;
}

static void free_snapshot(EcSnapshot *s) {
    int i;
    if (s == NULL) return;
    for (i = 0; i < EC_N_STRING; i++) free(s->string[i]);
    free(s->init_failure);
    s->tag = 0;
    free(s);
}

/* The snapshot the host handed back, or NULL after reporting why it is not one of ours. */
static EcSnapshot *checked(EcInstance *inst, const char *function, fmi2FMUstate state) {
    EcSnapshot *s = (EcSnapshot *)state;
    if (s == NULL) {
        ec_fail_call(inst, function, "FMUstate is NULL; expected a state from fmi2GetFMUstate or "
                     "fmi2DeSerializeFMUstate");
        return NULL;
    }
    if (s->tag != EC_SNAPSHOT_TAG || s->owner != inst) {
        ec_fail_call(inst, function, "FMUstate was not made by this instance (fmi2GetFMUstate or "
                     "fmi2DeSerializeFMUstate of this instance), or was freed");
        return NULL;
    }
    return s;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    EcSnapshot *s;
    int i, count;
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    if ((status = EC_CHECK_STATE(inst, fmi2GetFMUstate)) != fmi2OK) return status;
    if (state == NULL) return ec_fail_call(inst, "fmi2GetFMUstate", "FMUstate is NULL; expected a pointer");
    if (*state != NULL) {
        if ((s = checked(inst, "fmi2GetFMUstate", *state)) == NULL) return fmi2Error;
    } else {
        s = (EcSnapshot *)calloc(1, sizeof *s);
        if (s == NULL) return ec_fail_call(inst, "fmi2GetFMUstate", "out of memory");
        s->tag = EC_SNAPSHOT_TAG;
        s->owner = inst;
    }
    count = ec_model_save(&inst->model, s->model, EC_MODEL_STATE_MAX);
    for (i = 0; i < EC_N_STRING && count >= 0; i++)
        if (replace_text(&s->string[i], inst->vars.string[i]) != 0) count = -2;
    if (count >= 0 && replace_text(&s->init_failure, inst->init_failure) != 0) count = -2;
    if (count < 0) {
        if (*state == NULL) free_snapshot(s);
        return ec_fail_call(inst, "fmi2GetFMUstate", count == -2 ? "out of memory"
                            : "the model's state is larger than EC_MODEL_STATE_MAX (a bug of the model)");
    }
    s->n_model = (size_t)count;
    memcpy(s->real, inst->vars.real, sizeof s->real);
    memcpy(s->integer, inst->vars.integer, sizeof s->integer);
    memcpy(s->boolean, inst->vars.boolean, sizeof s->boolean);
    s->start_time = inst->vars.start_time;
    s->state = inst->state;
    s->last_step_discarded = inst->last_step_discarded;
    s->last_successful_time = inst->last_successful_time;
    s->last_step = inst->last_step;
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    EcSnapshot *s;
    int i, code;
    fmi2Status status;
    EC_INSTANCE_OR_ERROR(c);
    if ((status = EC_CHECK_STATE(inst, fmi2SetFMUstate)) != fmi2OK) return status;
    if ((s = checked(inst, "fmi2SetFMUstate", state)) == NULL) return fmi2Error;
    for (i = 0; i < EC_N_STRING; i++)
        if (replace_text(&inst->vars.string[i], s->string[i]) != 0)
            return ec_fail_call(inst, "fmi2SetFMUstate", "out of memory");
    memcpy(inst->vars.real, s->real, sizeof s->real);
    memcpy(inst->vars.integer, s->integer, sizeof s->integer);
    memcpy(inst->vars.boolean, s->boolean, sizeof s->boolean);
    inst->vars.start_time = s->start_time;
    inst->state = s->state;
    inst->last_step_discarded = s->last_step_discarded;
    inst->last_successful_time = s->last_successful_time;
    inst->last_step = s->last_step;
    ec_format(inst->init_failure, sizeof inst->init_failure, "%s", s->init_failure);
    inst->outputs_dirty = 1;
    inst->message[0] = '\0';
    code = ec_model_load(&inst->model, &inst->vars, (s->state & (EC_STEP_COMPLETE | EC_TERMINATED)) != 0,
                         s->model, s->n_model, inst->message, sizeof inst->message);
    if (code != EC_OK) {   /* the model could not take it: refuse every step until fmi2Reset */
        inst->state = EC_INIT_FAILED;
        ec_format(inst->init_failure, sizeof inst->init_failure, "%s", inst->message);
        return ec_fail(inst, fmi2Error, inst->message);
    }
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    EcSnapshot *s;
    EC_INSTANCE_OR_ERROR(c);
    if (state == NULL) return ec_fail_call(inst, "fmi2FreeFMUstate", "FMUstate is NULL; expected a pointer");
    if (*state == NULL) return fmi2OK;   /* FMI 2.0: freeing NULL is a no-op */
    if ((s = checked(inst, "fmi2FreeFMUstate", *state)) == NULL) return fmi2Error;
    free_snapshot(s);
    *state = NULL;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------ serialization */
typedef struct EcWriter { unsigned char *p; size_t at, size; uint64_t hash; } EcWriter;

static void put_byte(EcWriter *w, unsigned char b) {
    if (w->p != NULL && w->at < w->size) w->p[w->at] = b;
    w->hash = (w->hash ^ b) * 1099511628211ull;
    w->at++;
}

static void put_u(EcWriter *w, uint64_t x, int bytes) {
    int i;
    for (i = 0; i < bytes; i++) put_byte(w, (unsigned char)(x >> (8 * i)));
}

static void put_f64(EcWriter *w, double x) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    put_u(w, bits, 8);
}

static void put_str(EcWriter *w, const char *text) {
    size_t n = strlen(text), i;
    put_u(w, n, 4);
    for (i = 0; i < n; i++) put_byte(w, (unsigned char)text[i]);
}

/* Writes the state to w->p (or only counts, p = NULL); w->at is the size afterwards. */
static void write_state(EcWriter *w, const EcSnapshot *s) {
    int i;
    size_t k;
    for (i = 0; i < 8; i++) put_byte(w, (unsigned char)EC_STATE_MAGIC[i]);
    put_u(w, EC_STATE_VERSION, 4);
    put_u(w, w->size, 4);   /* the caller's total size (computed by a counting pass first) */
    put_str(w, EC_MODEL_NAME);
    put_str(w, EC_GUID);
    put_str(w, EC_MODEL_STATE_LAYOUT);
    put_u(w, s->state, 4);
    put_u(w, (uint64_t)s->last_step_discarded, 4);
    put_f64(w, s->start_time);
    put_f64(w, s->last_successful_time);
    put_f64(w, s->last_step);
    put_u(w, EC_N_REAL, 4); put_u(w, EC_N_INTEGER, 4); put_u(w, EC_N_BOOLEAN, 4); put_u(w, EC_N_STRING, 4);
    put_u(w, s->n_model, 4);
    for (i = 0; i < EC_N_REAL; i++) put_f64(w, s->real[i]);
    for (i = 0; i < EC_N_INTEGER; i++) put_u(w, (uint32_t)s->integer[i], 4);
    for (i = 0; i < EC_N_BOOLEAN; i++) put_byte(w, (unsigned char)(s->boolean[i] != 0));
    for (i = 0; i < EC_N_STRING; i++) put_str(w, s->string[i]);
    put_str(w, s->init_failure);
    for (k = 0; k < s->n_model; k++) put_f64(w, s->model[k]);
    put_u(w, w->hash, 8);
}

static size_t serialized_size(const EcSnapshot *s) {
    EcWriter w = {NULL, 0, 0, 14695981039346656037ull};
    write_state(&w, s);
    return w.at;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    EcSnapshot *s;
    EC_INSTANCE_OR_ERROR(c);
    if (size == NULL) return ec_fail_call(inst, "fmi2SerializedFMUstateSize", "size is NULL; expected a pointer");
    if ((s = checked(inst, "fmi2SerializedFMUstateSize", state)) == NULL) return fmi2Error;
    *size = serialized_size(s);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    EcSnapshot *s;
    EcWriter w = {NULL, 0, 0, 14695981039346656037ull};
    char what[256];
    size_t needed;
    EC_INSTANCE_OR_ERROR(c);
    if ((s = checked(inst, "fmi2SerializeFMUstate", state)) == NULL) return fmi2Error;
    needed = serialized_size(s);
    if (bytes == NULL || size != needed) {
        ec_format(what, sizeof what, "%s with size %lu; expected %lu bytes (fmi2SerializedFMUstateSize)",
                  bytes == NULL ? "bytes is NULL" : "bytes given", (unsigned long)size, (unsigned long)needed);
        return ec_fail_call(inst, "fmi2SerializeFMUstate", what);
    }
    w.p = (unsigned char *)bytes;
    w.size = size;
    write_state(&w, s);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------ deserialization */
typedef struct EcReader {
    const unsigned char *p;
    size_t at, size;
    uint64_t hash;
    char *what;   /* the first problem found ("" while none) */
    size_t what_len;
} EcReader;

static int take(EcReader *r, size_t n, const char *field) {
    if (r->what[0] != '\0') return 0;
    if (n > r->size - r->at) {
        ec_format(r->what, r->what_len, "the state ends inside %s (byte %lu of %lu): truncated", field,
                  (unsigned long)r->at, (unsigned long)r->size);
        return 0;
    }
    return 1;
}

static uint64_t get_u(EcReader *r, int bytes, const char *field) {
    uint64_t x = 0;
    int i;
    if (!take(r, (size_t)bytes, field)) return 0;
    for (i = 0; i < bytes; i++) {
        unsigned char b = r->p[r->at++];
        r->hash = (r->hash ^ b) * 1099511628211ull;
        x |= (uint64_t)b << (8 * i);
    }
    return x;
}

static double get_f64(EcReader *r, const char *field) {
    uint64_t bits = get_u(r, 8, field);
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

/* A string field, copied (NULL after a problem, reported in r->what). */
static char *get_str(EcReader *r, const char *field) {
    uint64_t n = get_u(r, 4, field);
    size_t i;
    char *text;
    if (r->what[0] != '\0') return NULL;
    if (n > EC_STATE_MAX_STRING || !take(r, (size_t)n, field)) {
        if (r->what[0] == '\0')
            ec_format(r->what, r->what_len, "%s is %lu bytes long; expected at most %lu", field,
                      (unsigned long)n, (unsigned long)EC_STATE_MAX_STRING);
        return NULL;
    }
    text = (char *)malloc((size_t)n + 1);
    if (text == NULL) {
        ec_format(r->what, r->what_len, "out of memory");
        return NULL;
    }
    for (i = 0; i < (size_t)n; i++) {
        text[i] = (char)get_u(r, 1, field);
        if (text[i] == '\0') {
            ec_format(r->what, r->what_len, "%s contains a NUL byte", field);
            free(text);
            return NULL;
        }
    }
    text[n] = '\0';
    return text;
}

/* The string field must equal expected (what names the FMU or layout this binary has). */
static void expect_str(EcReader *r, const char *field, const char *expected) {
    char *text = get_str(r, field);
    if (text != NULL && strcmp(text, expected) != 0)
        ec_format(r->what, r->what_len, "the state's %s is '%.200s'; this FMU's is '%s'", field, text, expected);
    free(text);
}

static void expect_count(EcReader *r, const char *field, uint64_t expected) {
    uint64_t n = get_u(r, 4, field);
    if (r->what[0] == '\0' && n != expected)
        ec_format(r->what, r->what_len, "the state has %lu %s; this FMU has %lu", (unsigned long)n, field,
                  (unsigned long)expected);
}

static void read_header(EcReader *r) {
    uint64_t version, total;
    int i;
    for (i = 0; i < 8 && take(r, 1, "the magic"); i++)
        if ((char)get_u(r, 1, "the magic") != EC_STATE_MAGIC[i]) {
            ec_format(r->what, r->what_len, "not an eyecosim FMU state (it does not start with \"ECFMUST\")");
            return;
        }
    version = get_u(r, 4, "the format version");
    if (r->what[0] == '\0' && version != EC_STATE_VERSION) {
        ec_format(r->what, r->what_len, "format version %lu; this FMU reads version %u", (unsigned long)version,
                  EC_STATE_VERSION);
        return;
    }
    total = get_u(r, 4, "the size");
    if (r->what[0] == '\0' && total != r->size) {
        ec_format(r->what, r->what_len, "the state says it is %lu bytes, but %lu were given (truncated or "
                  "resized)", (unsigned long)total, (unsigned long)r->size);
        return;
    }
    expect_str(r, "model name", EC_MODEL_NAME);
    expect_str(r, "GUID", EC_GUID);
    expect_str(r, "model state layout", EC_MODEL_STATE_LAYOUT);
}

static void read_body(EcReader *r, EcSnapshot *s) {
    uint64_t n_model, bits;
    int i;
    size_t k;
    bits = get_u(r, 4, "the FMI state");
    s->state = (unsigned)bits;
    if (r->what[0] == '\0' && (bits == 0 || (bits & (bits - 1)) != 0 || !(bits & EC_ANY_STATE)))
        ec_format(r->what, r->what_len, "FMI state %lu is not a state of this FMU", (unsigned long)bits);
    s->last_step_discarded = get_u(r, 4, "the discard flag") != 0;
    s->start_time = get_f64(r, "the start time");
    s->last_successful_time = get_f64(r, "the last successful time");
    s->last_step = get_f64(r, "the last step");
    expect_count(r, "Real variables", EC_N_REAL);
    expect_count(r, "Integer variables", EC_N_INTEGER);
    expect_count(r, "Boolean variables", EC_N_BOOLEAN);
    expect_count(r, "String variables", EC_N_STRING);
    n_model = get_u(r, 4, "the model state count");
    if (r->what[0] == '\0' && n_model > EC_MODEL_STATE_MAX)
        ec_format(r->what, r->what_len, "the model state has %lu numbers; this FMU's has at most %d",
                  (unsigned long)n_model, EC_MODEL_STATE_MAX);
    if (r->what[0] != '\0') return;
    s->n_model = (size_t)n_model;
    for (i = 0; i < EC_N_REAL; i++) s->real[i] = get_f64(r, "a Real variable");
    for (i = 0; i < EC_N_INTEGER; i++) s->integer[i] = (int)(int32_t)(uint32_t)get_u(r, 4, "an Integer variable");
    for (i = 0; i < EC_N_BOOLEAN; i++) s->boolean[i] = get_u(r, 1, "a Boolean variable") != 0;
    for (i = 0; i < EC_N_STRING && r->what[0] == '\0'; i++) s->string[i] = get_str(r, "a String variable");
    if (r->what[0] == '\0') s->init_failure = get_str(r, "the failure of initialization");
    for (k = 0; k < s->n_model; k++) s->model[k] = get_f64(r, "the model state");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    char what[512] = "";
    EcReader r;
    EcSnapshot *s;
    uint64_t hash;
    EC_INSTANCE_OR_ERROR(c);
    if (state == NULL) return ec_fail_call(inst, "fmi2DeSerializeFMUstate", "FMUstate is NULL; expected a pointer");
    if (bytes == NULL && size > 0)
        return ec_fail_call(inst, "fmi2DeSerializeFMUstate", "bytes is NULL with size > 0");
    s = (EcSnapshot *)calloc(1, sizeof *s);
    if (s == NULL) return ec_fail_call(inst, "fmi2DeSerializeFMUstate", "out of memory");
    s->tag = EC_SNAPSHOT_TAG;
    s->owner = inst;
    r.p = (const unsigned char *)bytes;
    r.at = 0;
    r.size = size;
    r.hash = 14695981039346656037ull;
    r.what = what;
    r.what_len = sizeof what;
    read_header(&r);
    read_body(&r, s);
    hash = r.hash;
    if (what[0] == '\0' && get_u(&r, 8, "the checksum") != hash)
        ec_format(what, sizeof what, "the checksum does not match the content (corrupted)");
    if (what[0] == '\0' && r.at != size)
        ec_format(what, sizeof what, "%lu bytes follow the state's end (resized)", (unsigned long)(size - r.at));
    if (what[0] != '\0') {
        free_snapshot(s);
        return ec_fail_call(inst, "fmi2DeSerializeFMUstate", what);
    }
    /* FMI 2.0: a non-NULL *FMUstate is a state of ours for re-use; it is replaced */
    if (*state != NULL && ((EcSnapshot *)*state)->tag == EC_SNAPSHOT_TAG && ((EcSnapshot *)*state)->owner == inst)
        free_snapshot((EcSnapshot *)*state);
    *state = s;
    return fmi2OK;
}
