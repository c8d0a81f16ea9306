/* The sampled-data master loop (orchestrator.cosim.algorithms.Sampled) in C: the same FMI calls, in the
 * same order, on the same float64 value array, so a run gives bit-identical results to the Python loop.
 *
 * Why: through cffi's ABI mode one FMI call costs ~0.6 us, a paper-loop step makes 7 of them plus the
 * Python master's own work (~7 us a step, 0.85 us of it inside the FMUs). Here the whole run is one call.
 *
 * ec_run_gauss_seidel is orchestrator.cosim.algorithms.GaussSeidel the same way (each instance in order: its
 * inputs, fmi2DoStep, all its outputs; failed instances collected per step, none after fmi2Fatal).
 *
 * Both step k = k_begin ... n_steps-1 (0 for a whole run; a run resumed from a saved state,
 * orchestrator.cosim.checkpoint, starts at the step it was saved at, on the same grid t = t0 + k*h).
 *
 * Sampled, per step k (t = t0 + k*h; the Python loop's arithmetic, -ffp-contract=off):
 *   for every instance, in order: copies, references (table[k]), clamps (Python's min(max(v, lo), hi)),
 *     fmi2SetReal of its driven inputs, fmi2GetReal of its direct-feedthrough outputs (checked finite);
 *   at every interval-th k the value array is copied into the recorder's input row;
 *   fmi2DoStep(t, h, fmi2True) on every instance (the failures collected; after fmi2Fatal none follows);
 *   fmi2GetReal of every instance's other outputs at t_{k+1} (checked finite);
 *   at every interval-th k+1 the value array is copied into the recorder's output row.
 * The first failed call (status not OK/Warning) or non-finite value stops the loop; `ec_stop` says
 * where, and the Python side raises the error the Python loop would have raised. Every pointer, length
 * and index handed over is checked before the first call (EC_STOP_INVALID names what is wrong).
 * C99, libc and libm only.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* ---- shared with cffi (orchestrator/cosim/kernel.py reads the text between the markers) ---- */
/* cdef-begin */
typedef int (*ec_set_real)(void *, const unsigned int *, size_t, const double *);
typedef int (*ec_get_real)(void *, const unsigned int *, size_t, double *);
typedef int (*ec_do_step)(void *, double, double, int);

typedef struct {
    void *component;
    ec_set_real set_real;
    ec_get_real get_real;
    ec_do_step do_step;
    const unsigned int *in_vr;     size_t n_in;     double *in_values;
    const unsigned int *direct_vr; size_t n_direct; double *direct_values;
    const unsigned int *other_vr;  size_t n_other;  double *other_values;
    const unsigned int *out_vr;    size_t n_out;    double *out_values;   /* all read outputs (Gauss-Seidel) */
    size_t n_copies; const long *copies;                      /* (target, source) index pairs */
    size_t n_references; const long *reference_targets; const double *const *reference_tables;
    size_t reference_length;                                  /* entries of each table (t_0 ... t_N) */
    size_t n_clamps; const long *clamp_targets; const long *clamp_sources;
    const double *clamp_lower; const double *clamp_upper;
} ec_instance;

typedef struct {
    long k;          /* the step index the loop stopped in (n_steps when done) */
    int what;        /* one of the EC_STOP_* below */
    int instance;    /* the instance at fault (EC_STOP_SET, _DIRECT*, _OTHER*) */
    int status;      /* the status it returned */
    int n_failed;    /* EC_STOP_STEP: the failed instances, (index, status) pairs in `failed` */
} ec_stop;

enum { EC_STOP_DONE = 0, EC_STOP_SET = 1, EC_STOP_DIRECT = 2, EC_STOP_DIRECT_VALUE = 3, EC_STOP_STEP = 4,
       EC_STOP_OTHER = 5, EC_STOP_OTHER_VALUE = 6, EC_STOP_INVALID = 7 };

/* EC_STOP_INVALID: `status` says what is wrong (of `instance` where it names one); nothing was called */
enum { EC_BAD_RUN = 1, EC_BAD_RECORDER = 2, EC_BAD_FUNCTIONS = 3, EC_BAD_BUFFER = 4, EC_BAD_INDEX = 5,
       EC_BAD_TABLE = 6 };

void ec_run_sampled(const ec_instance *instances, size_t n_instances, double *values, size_t n_values,
                    double t0, double h, long k_begin, long n_steps, long interval,
                    double *recorded_inputs, double *recorded_outputs, size_t n_rows, int *failed, ec_stop *stop);

/* Gauss-Seidel: `failed` holds (index, EC_CALL_*, status) triples, one per failed instance */
enum { EC_CALL_SET = 0, EC_CALL_STEP = 1, EC_CALL_GET = 2 };
void ec_run_gauss_seidel(const ec_instance *instances, size_t n_instances, double *values, size_t n_values,
                         double t0, double h, long k_begin, long n_steps, long interval,
                         double *recorded_inputs, double *recorded_outputs, size_t n_rows, int *failed,
                         ec_stop *stop);
/* cdef-end */

#define EC_FAILED(status) ((status) > 1 || (status) < 0)  /* not fmi2OK / fmi2Warning */
#define EC_FATAL 4

static int all_finite(const double *x, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        if (!isfinite(x[i])) {
            return 0;
        }
    }
    return 1;
}

static void stop_at(ec_stop *stop, long k, int what, size_t instance, int status)
{
    stop->k = k;
    stop->what = what;
    stop->instance = (int)instance;
    stop->status = status;
}

static void drive_inputs(const ec_instance *inst, double *values, long k)
{
    for (size_t j = 0; j < inst->n_copies; ++j) {
        values[inst->copies[2 * j]] = values[inst->copies[2 * j + 1]];
    }
    for (size_t j = 0; j < inst->n_references; ++j) {
        values[inst->reference_targets[j]] = inst->reference_tables[j][k];
    }
    for (size_t j = 0; j < inst->n_clamps; ++j) {
        double v = values[inst->clamp_sources[j]];
        double lower = inst->clamp_lower[j], upper = inst->clamp_upper[j];
        double m = lower > v ? lower : v;          /* Python's max(v, lower): NaN stays NaN */
        values[inst->clamp_targets[j]] = upper < m ? upper : m;  /* min(m, upper) */
    }
}

/* get_real of n outputs into out, then their finiteness; 0 (and the stop) when either fails. */
static int read_outputs(const ec_instance *inst, size_t i, const unsigned int *vr, size_t n, double *out,
                        long k, int call_stop, int value_stop, ec_stop *stop)
{
    int status = inst->get_real(inst->component, vr, n, out);
    if (EC_FAILED(status)) {
        stop_at(stop, k, call_stop, i, status);
        return 0;
    }
    if (!all_finite(out, n)) {
        stop_at(stop, k, value_stop, i, 0);
        return 0;
    }
    return 1;
}

/* The inputs at t_k set and the direct outputs read, instance by instance; 0 when stopped. */
static int resolve_point(const ec_instance *instances, size_t n_instances, double *values, long k, ec_stop *stop)
{
    for (size_t i = 0; i < n_instances; ++i) {
        const ec_instance *inst = &instances[i];
        int status;
        drive_inputs(inst, values, k);
        if (inst->n_in) {
            status = inst->set_real(inst->component, inst->in_vr, inst->n_in, inst->in_values);
            if (EC_FAILED(status)) {
                stop_at(stop, k, EC_STOP_SET, i, status);
                return 0;
            }
        }
        if (inst->n_direct && !read_outputs(inst, i, inst->direct_vr, inst->n_direct, inst->direct_values, k,
                                            EC_STOP_DIRECT, EC_STOP_DIRECT_VALUE, stop)) {
            return 0;
        }
    }
    return 1;
}

/* fmi2DoStep on every instance from t, then the other outputs read at t_{k+1}; 0 when stopped. */
static int step_and_read(const ec_instance *instances, size_t n_instances, double t, double h, long k,
                         int *failed, ec_stop *stop)
{
    int n_failed = 0;
    for (size_t i = 0; i < n_instances; ++i) {
        int status = instances[i].do_step(instances[i].component, t, h, 1);
        if (EC_FAILED(status)) {
            failed[2 * n_failed] = (int)i;
            failed[2 * n_failed + 1] = status;
            ++n_failed;
            if (status >= EC_FATAL) {  /* FMI 2.0: after fmi2Fatal no further call this step */
                break;
            }
        }
    }
    if (n_failed) {
        stop_at(stop, k, EC_STOP_STEP, 0, 0);
        stop->n_failed = n_failed;
        return 0;
    }
    for (size_t i = 0; i < n_instances; ++i) {
        const ec_instance *inst = &instances[i];
        if (inst->n_other && !read_outputs(inst, i, inst->other_vr, inst->n_other, inst->other_values, k,
                                           EC_STOP_OTHER, EC_STOP_OTHER_VALUE, stop)) {
            return 0;
        }
    }
    return 1;
}

/* Whether values[lo:lo+n] lies inside the value array (n == 0: no pointer needed). */
static int inside(const double *part, size_t n, const double *values, size_t n_values)
{
    uintptr_t lo = (uintptr_t)part, start = (uintptr_t)values;
    if (n == 0) {
        return 1;
    }
    return part != NULL && values != NULL && lo >= start && (lo - start) % sizeof(double) == 0
           && (lo - start) / sizeof(double) <= n_values && n <= n_values - (lo - start) / sizeof(double);
}

static int indices_ok(const long *index, size_t n, size_t n_values)
{
    if (n && index == NULL) {
        return 0;
    }
    for (size_t j = 0; j < n; ++j) {
        if (index[j] < 0 || (size_t)index[j] >= n_values) {
            return 0;
        }
    }
    return 1;
}

/* 0 when the instance's pointers, lengths and indices are usable for n_steps steps, else an EC_BAD_*. */
static int check_instance(const ec_instance *inst, const double *values, size_t n_values, long n_steps)
{
    if (inst->component == NULL || inst->set_real == NULL || inst->get_real == NULL || inst->do_step == NULL) {
        return EC_BAD_FUNCTIONS;
    }
    if ((inst->n_in && inst->in_vr == NULL) || (inst->n_direct && inst->direct_vr == NULL)
        || (inst->n_other && inst->other_vr == NULL) || (inst->n_out && inst->out_vr == NULL)
        || !inside(inst->in_values, inst->n_in, values, n_values)
        || !inside(inst->out_values, inst->n_out, values, n_values)
        || !inside(inst->direct_values, inst->n_direct, values, n_values)
        || !inside(inst->other_values, inst->n_other, values, n_values)) {
        return EC_BAD_BUFFER;
    }
    if (inst->n_copies > n_values * n_values || !indices_ok(inst->copies, 2 * inst->n_copies, n_values)
        || !indices_ok(inst->reference_targets, inst->n_references, n_values)
        || !indices_ok(inst->clamp_targets, inst->n_clamps, n_values)
        || !indices_ok(inst->clamp_sources, inst->n_clamps, n_values)
        || (inst->n_clamps && (inst->clamp_lower == NULL || inst->clamp_upper == NULL))) {
        return EC_BAD_INDEX;
    }
    if (inst->n_references) {
        if (inst->reference_tables == NULL || inst->reference_length < (size_t)n_steps) {
            return EC_BAD_TABLE;
        }
        for (size_t j = 0; j < inst->n_references; ++j) {
            if (inst->reference_tables[j] == NULL) {
                return EC_BAD_TABLE;
            }
        }
    }
    return 0;
}

/* 1 when the run's arguments can be used; else `stop` says which is not. */
static int check_run(const ec_instance *instances, size_t n_instances, const double *values, size_t n_values,
                     long k_begin, long n_steps, long interval, const double *recorded_inputs, const double *recorded_outputs,
                     size_t n_rows, const int *failed, ec_stop *stop)
{
    if ((n_instances && (instances == NULL || failed == NULL)) || (n_values && values == NULL) || n_steps < 0
        || k_begin < 0 || k_begin > n_steps || interval < 1) {
        stop_at(stop, 0, EC_STOP_INVALID, 0, EC_BAD_RUN);
        return 0;
    }
    if (n_values && (recorded_inputs == NULL || recorded_outputs == NULL || (size_t)(n_steps / interval) >= n_rows)) {
        stop_at(stop, 0, EC_STOP_INVALID, 0, EC_BAD_RECORDER);
        return 0;
    }
    for (size_t i = 0; i < n_instances; ++i) {
        int problem = check_instance(&instances[i], values, n_values, n_steps);
        if (problem) {
            stop_at(stop, 0, EC_STOP_INVALID, i, problem);
            return 0;
        }
    }
    return 1;
}

void ec_run_sampled(const ec_instance *instances, size_t n_instances, double *values, size_t n_values,
                    double t0, double h, long k_begin, long n_steps, long interval,
                    double *recorded_inputs, double *recorded_outputs, size_t n_rows, int *failed, ec_stop *stop)
{
    size_t row_bytes = n_values * sizeof(double);
    if (stop == NULL) {
        return;
    }
    stop->n_failed = 0;
    if (!check_run(instances, n_instances, values, n_values, k_begin, n_steps, interval, recorded_inputs,
                   recorded_outputs, n_rows, failed, stop)) {
        return;
    }
    for (long k = k_begin; k < n_steps; ++k) {
        double t = t0 + (double)k * h;
        if (!resolve_point(instances, n_instances, values, k, stop)) {
            return;
        }
        if (row_bytes && k % interval == 0) {
            memcpy(recorded_inputs + (size_t)(k / interval) * n_values, values, row_bytes);
        }
        if (!step_and_read(instances, n_instances, t, h, k, failed, stop)) {
            return;
        }
        if (row_bytes && (k + 1) % interval == 0) {
            memcpy(recorded_outputs + (size_t)((k + 1) / interval) * n_values, values, row_bytes);
        }
    }
    stop_at(stop, n_steps, EC_STOP_DONE, 0, 0);
}


/* One Gauss-Seidel step of one instance: inputs, fmi2DoStep, all its outputs at t_{k+1}. A failed call
 * is appended to `failed` (1 returned); a non-finite output stops the run (-1); else 0. */
static int gauss_seidel_instance(const ec_instance *inst, size_t i, double *values, double t, double h, long k,
                                 int *failed, int n_failed, ec_stop *stop)
{
    int status, call = EC_CALL_SET;
    drive_inputs(inst, values, k);
    status = inst->n_in ? inst->set_real(inst->component, inst->in_vr, inst->n_in, inst->in_values) : 0;
    if (!EC_FAILED(status)) {
        call = EC_CALL_STEP;
        status = inst->do_step(inst->component, t, h, 1);
    }
    if (!EC_FAILED(status) && inst->n_out) {
        call = EC_CALL_GET;
        status = inst->get_real(inst->component, inst->out_vr, inst->n_out, inst->out_values);
        if (!EC_FAILED(status) && !all_finite(inst->out_values, inst->n_out)) {
            stop_at(stop, k, EC_STOP_OTHER_VALUE, i, 0);
            return -1;
        }
    }
    if (!EC_FAILED(status)) {
        return 0;
    }
    failed[3 * n_failed] = (int)i;
    failed[3 * n_failed + 1] = call;
    failed[3 * n_failed + 2] = status;
    return 1;
}

void ec_run_gauss_seidel(const ec_instance *instances, size_t n_instances, double *values, size_t n_values,
                         double t0, double h, long k_begin, long n_steps, long interval,
                         double *recorded_inputs, double *recorded_outputs, size_t n_rows, int *failed,
                         ec_stop *stop)
{
    size_t row_bytes = n_values * sizeof(double);
    if (stop == NULL) {
        return;
    }
    stop->n_failed = 0;
    if (!check_run(instances, n_instances, values, n_values, k_begin, n_steps, interval, recorded_inputs,
                   recorded_outputs, n_rows, failed, stop)) {
        return;
    }
    for (long k = k_begin; k < n_steps; ++k) {
        double t = t0 + (double)k * h;
        int n_failed = 0;
        for (size_t i = 0; i < n_instances; ++i) {
            int outcome = gauss_seidel_instance(&instances[i], i, values, t, h, k, failed, n_failed, stop);
            if (outcome < 0) {
                return;
            }
            if (outcome > 0 && failed[3 * n_failed++ + 2] >= EC_FATAL) {
                break;  /* FMI 2.0: after fmi2Fatal no further call this step */
            }
        }
        if (n_failed) {
            stop_at(stop, k, EC_STOP_STEP, 0, 0);
            stop->n_failed = n_failed;
            return;
        }
        if (row_bytes && k % interval == 0) {
            memcpy(recorded_inputs + (size_t)(k / interval) * n_values, values, row_bytes);
        }
        if (row_bytes && (k + 1) % interval == 0) {
            memcpy(recorded_outputs + (size_t)((k + 1) / interval) * n_values, values, row_bytes);
        }
    }
    stop_at(stop, n_steps, EC_STOP_DONE, 0, 0);
}
