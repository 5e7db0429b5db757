/* The master's fixed-step loop in C, for the case that needs no Python between FMI calls.
 *
 * ``steps.py`` builds a ``struct plan`` from an execution and calls ``cosim_step_block`` for a block of
 * steps at a time (``library.py`` builds its ctypes structures from the fields this file declares and exports).  Per step it does what the Python path does
 * (``algorithms/fixed_step.py`` through ``Execution``'s primitives):
 * every instance in the algorithm's order gets its inputs (zero-order holds from the producers' newest
 * outputs, Jacobi: those at the step's start; then the perturbations added; then the sources and the pins
 * assigned), fmi2SetReal, fmi2DoStep and fmi2GetReal, each announced in the heartbeat and timed into the
 * instance's statistics; then the communication point's row (time, the outputs, the sources, the recorded
 * variables) goes into the sink and the row count after it (with an output interval, only the first row at
 * or after each multiple of it, as ``observers.OutputInterval`` passes them on); then the row is checked for
 * divergence.
 *
 * It computes no number: times, step lengths, source and perturbation values come from Python (the same
 * functions the Python path calls), and the only arithmetic is a perturbation's addition, the same IEEE
 * operation as Python's.  So the values are those of the Python path, bit for bit.
 *
 * The FMI functions are called with the GIL released (ctypes releases it for this call, as it does for
 * each FMI call of the Python path); pythonfmu's slaves and fmpy's logger take it back for their Python.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

#ifndef STEP_BLOCK_SOURCE
#define STEP_BLOCK_SOURCE ""
#endif

typedef int (*set_real_f)(void *, const unsigned int *, size_t, const double *);
typedef int (*do_step_f)(void *, double, double, int);
typedef int (*get_real_f)(void *, const unsigned int *, size_t, double *);

/* What C and Python share is declared here once.  Each structure is a list of fields X(structure, kind, name):
 * the C structure is made from it (a member of the kind's C type), and so is the table the library exports
 * (``cosim_step_block_fields``: structure, field, kind, offset, size), from which ``library.py`` builds its ctypes
 * structures, refusing a library whose offsets and sizes are not the ones ctypes gives those fields.  The
 * constants (outcome kinds, FMI function codes) are exported the same way (``cosim_step_block_constants``). */
#define CTYPE_I64 int64_t
#define CTYPE_F64 double
#define CTYPE_U32 unsigned int
#define CTYPE_VOID void *
#define CTYPE_HEARTBEAT struct heartbeat *
#define CTYPE_SET_REAL set_real_f
#define CTYPE_DO_STEP do_step_f
#define CTYPE_GET_REAL get_real_f
#define CTYPE_P_I64 int64_t *
#define CTYPE_P_VOLATILE_I64 volatile int64_t *
#define CTYPE_P_F64 double *
#define CTYPE_P_U32 unsigned int *
#define CTYPE_P_STATISTICS struct statistics *
#define CTYPE_P_INSTANCE struct instance *
#define CTYPE_P_RECORDED struct recorded *
#define MEMBER(structure, kind, name) CTYPE_##kind name;

/* the first words of ``heartbeat.Heartbeat`` (Python hands its address over, as a pointer; ``library.py`` checks
   these fields against the Python structure's) */
#define HEARTBEAT_FIELDS(X) \
    X(heartbeat, I64, call) \
    X(heartbeat, F64, time)
struct heartbeat { HEARTBEAT_FIELDS(MEMBER) };

/* ``heartbeat.CallStatistics``, for the calls of one block; Python adds them to the instance's */
#define STATISTICS_FIELDS(X) \
    X(statistics, I64, calls) \
    X(statistics, F64, total) \
    X(statistics, F64, slowest) \
    X(statistics, I64, slowest_function)       /* 0: none yet; else one of the FUNCTION_ codes below */ \
    X(statistics, F64, slowest_time)
struct statistics { STATISTICS_FIELDS(MEMBER) };

#define FUNCTIONS(X) X(FUNCTION_SET_REAL, 1) X(FUNCTION_DO_STEP, 2) X(FUNCTION_GET_REAL, 3)

/* one instance: its FMI functions, its ports' buffers, its newest samples, and how its inputs are fed, in this
   order: held (position, producer, column) triples, offsets (position, perturbation) pairs, sources (position,
   source) pairs, pins */
#define INSTANCE_FIELDS(X) \
    X(instance, HEARTBEAT, heartbeat)          /* where its calls are announced */ \
    X(instance, VOID, component) \
    X(instance, SET_REAL, set_real) \
    X(instance, DO_STEP, do_step) \
    X(instance, GET_REAL, get_real) \
    X(instance, I64, code_set)                 /* the heartbeat's codes of the three calls */ \
    X(instance, I64, code_step) \
    X(instance, I64, code_get) \
    X(instance, P_I64, errors_logged)          /* how many error or fatal messages the instance logged */ \
    X(instance, P_STATISTICS, statistics) \
    X(instance, I64, n_in) \
    X(instance, P_U32, in_references) \
    X(instance, P_F64, in_values) \
    X(instance, I64, n_out) \
    X(instance, P_U32, out_references) \
    X(instance, P_F64, out_values)             /* the newest outputs */ \
    X(instance, P_F64, out_start)              /* Jacobi: the outputs at the step's start */ \
    X(instance, P_F64, ring)                   /* the newest ``depth`` samples, sample k at k % depth */ \
    X(instance, I64, samples)                  /* samples taken in this block */ \
    X(instance, I64, n_held) \
    X(instance, P_I64, held) \
    X(instance, I64, n_offsets) \
    X(instance, P_I64, offsets) \
    X(instance, I64, n_sources) \
    X(instance, P_I64, sources) \
    X(instance, I64, n_pins) \
    X(instance, P_I64, pin_positions) \
    X(instance, P_F64, pin_values)
struct instance { INSTANCE_FIELDS(MEMBER) };

/* a recorded variable that is not a connected output: one fmi2GetReal of one value per row */
#define RECORDED_FIELDS(X) \
    X(recorded, I64, instance) \
    X(recorded, U32, reference)
struct recorded { RECORDED_FIELDS(MEMBER) };

/* the block: per step, its start time, length, end time (``at``, ``length``, ``end``); the sources at each step's
   start and at the last step's end (steps + 1 rows); the perturbations at each step's start.  The sink: rows of
   ``width`` cells; ``*count`` = count_base + the rows written, after each row.  An output interval (``thinned``):
   a row goes to the sink if its time >= ``threshold``, which then moves to the next multiple of ``interval`` from
   ``interval_start``, less ``slack`` */
#define PLAN_FIELDS(X) \
    X(plan, P_VOLATILE_I64, stop)              /* not 0: stop before the next step */ \
    X(plan, I64, jacobi) \
    X(plan, I64, depth) \
    X(plan, I64, n_instances) \
    X(plan, P_INSTANCE, instances) \
    X(plan, P_I64, order)                      /* the instances in stepping order */ \
    X(plan, I64, n_sources) \
    X(plan, I64, n_perturbations) \
    X(plan, I64, n_recorded) \
    X(plan, P_RECORDED, recorded) \
    X(plan, F64, bound)                        /* a row's value outside [-bound, bound] has diverged */ \
    X(plan, P_F64, at) \
    X(plan, P_F64, length) \
    X(plan, P_F64, end) \
    X(plan, P_F64, source_rows) \
    X(plan, P_F64, perturbation_rows) \
    X(plan, P_F64, cells) \
    X(plan, I64, width) \
    X(plan, P_I64, count) \
    X(plan, I64, count_base) \
    X(plan, P_F64, row)                        /* the communication point's row, before it goes to the sink */ \
    X(plan, I64, thinned) \
    X(plan, F64, interval) \
    X(plan, F64, interval_start) \
    X(plan, F64, slack) \
    X(plan, F64, threshold)
struct plan { PLAN_FIELDS(MEMBER) };

/* FAILED: a call of an instance's step; ROW_FAILED: a recorded variable's fmi2GetReal, after the step */
#define OUTCOME_KINDS(X) X(DONE, 0) X(STOPPED, 1) X(FAILED, 2) X(ROW_FAILED, 3) X(DIVERGED, 4)

/* where the block ended */
#define OUTCOME_FIELDS(X) \
    X(outcome, I64, kind) \
    X(outcome, I64, steps)                     /* the steps taken (all the instances stepped) */ \
    X(outcome, I64, rows)                      /* the rows written */ \
    X(outcome, I64, instance)                  /* FAILED: the instance (its index) and call */ \
    X(outcome, I64, function) \
    X(outcome, I64, status) \
    X(outcome, I64, errors_before)             /* FAILED in fmi2DoStep: its errors logged before the step */ \
    X(outcome, I64, column)                    /* DIVERGED: the first column outside the bound, its value, */ \
    X(outcome, F64, value)                     /* and the row's time */ \
    X(outcome, F64, time)
struct outcome { OUTCOME_FIELDS(MEMBER) };

#define ENUMERATOR(name, value) name = value,
enum { FUNCTIONS(ENUMERATOR) };
enum { OUTCOME_KINDS(ENUMERATOR) };

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void count_call(struct statistics *s, int64_t function, double elapsed, double time)
{
    s->calls += 1;
    s->total += elapsed;
    if (elapsed > s->slowest) {
        s->slowest = elapsed;
        s->slowest_function = function;
        s->slowest_time = time;
    }
}

static void fill_inputs(const struct plan *p, struct instance *in, int64_t step)
{
    double *values = in->in_values;
    for (int64_t k = 0; k < in->n_held; k++) {
        const int64_t *h = in->held + 3 * k;
        const struct instance *producer = p->instances + h[1];
        values[h[0]] = (p->jacobi ? producer->out_start : producer->out_values)[h[2]];
    }
    for (int64_t k = 0; k < in->n_offsets; k++)
        values[in->offsets[2 * k]] += p->perturbation_rows[step * p->n_perturbations + in->offsets[2 * k + 1]];
    for (int64_t k = 0; k < in->n_sources; k++)
        values[in->sources[2 * k]] = p->source_rows[step * p->n_sources + in->sources[2 * k + 1]];
    for (int64_t k = 0; k < in->n_pins; k++)
        values[in->pin_positions[k]] = in->pin_values[k];
}

/* fmi2SetReal, fmi2DoStep, fmi2GetReal; returns the failing call's function (0: none) */
static int64_t exchange(struct instance *in, double at, double length, int64_t *status, int64_t *errors_before)
{
    struct heartbeat *beat = in->heartbeat;
    struct statistics *s = in->statistics;
    double started;
    int result;
    if (in->n_in) {
        double before = beat->time;            /* the previous step's, as the Python path counts it */
        beat->call = in->code_set;
        started = now();
        result = in->set_real(in->component, in->in_references, (size_t)in->n_in, in->in_values);
        count_call(s, FUNCTION_SET_REAL, now() - started, before);
        if (result > 1) {
            *status = result;
            return FUNCTION_SET_REAL;
        }
    }
    beat->time = at;
    *errors_before = *in->errors_logged;
    beat->call = in->code_step;
    started = now();
    result = in->do_step(in->component, at, length, 1);
    count_call(s, FUNCTION_DO_STEP, now() - started, at);
    if (result > 1) {
        *status = result;
        return FUNCTION_DO_STEP;
    }
    if (in->n_out) {
        beat->call = in->code_get;
        started = now();
        result = in->get_real(in->component, in->out_references, (size_t)in->n_out, in->out_values);
        count_call(s, FUNCTION_GET_REAL, now() - started, at);
        if (result > 1) {
            *status = result;
            return FUNCTION_GET_REAL;
        }
    }
    return 0;
}

/* the row of the communication point after step ``step`` into ``p->row``; returns the failing call's function
   (0: none) */
static int64_t write_row(const struct plan *p, int64_t step, int64_t *failed, int64_t *status)
{
    double *row = p->row;
    int64_t c = 0;
    row[c++] = p->end[step];
    for (int64_t k = 0; k < p->n_instances; k++) {
        const struct instance *in = p->instances + k;
        memcpy(row + c, in->out_values, (size_t)in->n_out * sizeof(double));
        c += in->n_out;
    }
    memcpy(row + c, p->source_rows + (step + 1) * p->n_sources, (size_t)p->n_sources * sizeof(double));
    c += p->n_sources;
    for (int64_t k = 0; k < p->n_recorded; k++) {
        struct instance *in = p->instances + p->recorded[k].instance;
        in->heartbeat->call = in->code_get;
        double started = now();
        int result = in->get_real(in->component, &p->recorded[k].reference, 1, row + c++);
        count_call(in->statistics, FUNCTION_GET_REAL, now() - started, in->heartbeat->time);
        if (result > 1) {
            *failed = p->recorded[k].instance;
            *status = result;
            return FUNCTION_GET_REAL;
        }
    }
    return 0;
}

/* the row to the sink, if the output interval passes it on; returns the rows written so far */
static int64_t pass_on(struct plan *p, int64_t rows)
{
    double time = p->row[0];
    if (p->thinned) {
        if (!(time >= p->threshold))
            return rows;
        p->threshold = p->interval_start
            + (floor((time - p->interval_start + p->slack) / p->interval) + 1.0) * p->interval - p->slack;
    }
    memcpy(p->cells + rows * p->width, p->row, (size_t)p->width * sizeof(double));
    rows += 1;
    __atomic_store_n(p->count, p->count_base + rows, __ATOMIC_RELEASE);     /* after the row's cells */
    return rows;
}

void cosim_step_block(struct plan *p, int64_t steps, struct outcome *out)
{
    int64_t rows = 0;
    memset(out, 0, sizeof *out);
    for (int64_t step = 0; step < steps; step++) {
        out->steps = step;
        out->rows = rows;
        if (*p->stop) {
            out->kind = STOPPED;
            return;
        }
        if (p->jacobi)
            for (int64_t k = 0; k < p->n_instances; k++)
                memcpy(p->instances[k].out_start, p->instances[k].out_values,
                       (size_t)p->instances[k].n_out * sizeof(double));
        for (int64_t j = 0; j < p->n_instances; j++) {
            struct instance *in = p->instances + p->order[j];
            fill_inputs(p, in, step);
            int64_t function = exchange(in, p->at[step], p->length[step], &out->status, &out->errors_before);
            if (function) {
                out->kind = FAILED;
                out->instance = p->order[j];
                out->function = function;
                return;
            }
            memcpy(in->ring + (in->samples % p->depth) * in->n_out, in->out_values,
                   (size_t)in->n_out * sizeof(double));
            in->samples += 1;
        }
        out->steps = step + 1;
        int64_t function = write_row(p, step, &out->instance, &out->status);
        if (function) {
            out->kind = ROW_FAILED;
            out->function = function;
            return;
        }
        out->rows = rows = pass_on(p, rows);
        for (int64_t c = 1; c < p->width; c++) {
            if (!(p->row[c] >= -p->bound && p->row[c] <= p->bound)) {     /* NaN fails both */
                out->kind = DIVERGED;
                out->column = c - 1;
                out->value = p->row[c];
                out->time = p->row[0];
                return;
            }
        }
    }
    out->steps = steps;
    out->rows = rows;
    out->kind = DONE;
}

/* the SHA-256 of the source this library was built from (``setup.py`` defines it): ``library.py`` uses no
   library built from another step_block.c */
const char *cosim_step_block_source(void)
{
    return STEP_BLOCK_SOURCE;
}

/* every shared structure's fields, as ``library.py`` reads them (the kind's C type spelt out, which library.py
   compares with the ctypes type it gives the kind): ends with a row whose structure is NULL */
struct field {
    const char *structure, *name, *kind, *c_type;
    int64_t offset, size;
};

#define SPELT(text) #text
#define SPELT_OUT(text) SPELT(text)
#define FIELD(structure, kind, name) \
    {#structure, #name, #kind, SPELT_OUT(CTYPE_##kind), (int64_t)offsetof(struct structure, name), \
     (int64_t)sizeof(((struct structure *)0)->name)},
static const struct field FIELDS[] = {
    HEARTBEAT_FIELDS(FIELD) STATISTICS_FIELDS(FIELD) INSTANCE_FIELDS(FIELD) RECORDED_FIELDS(FIELD) PLAN_FIELDS(FIELD)
    OUTCOME_FIELDS(FIELD) {NULL, NULL, NULL, NULL, 0, 0},
};

const struct field *cosim_step_block_fields(void)
{
    return FIELDS;
}

/* each shared structure's size, by name (-1: no such structure) */
int64_t cosim_step_block_size(const char *structure)
{
    static const struct { const char *name; int64_t size; } sizes[] = {
        {"heartbeat", sizeof(struct heartbeat)}, {"statistics", sizeof(struct statistics)},
        {"instance", sizeof(struct instance)},
        {"recorded", sizeof(struct recorded)}, {"plan", sizeof(struct plan)}, {"outcome", sizeof(struct outcome)},
    };
    for (size_t k = 0; k < sizeof sizes / sizeof sizes[0]; k++)
        if (strcmp(sizes[k].name, structure) == 0)
            return sizes[k].size;
    return -1;
}

/* the shared constants (name, value): ends with a row whose name is NULL */
struct constant {
    const char *name;
    int64_t value;
};

#define CONSTANT(name, value) {#name, value},
static const struct constant CONSTANTS[] = {FUNCTIONS(CONSTANT) OUTCOME_KINDS(CONSTANT) {NULL, 0}};

const struct constant *cosim_step_block_constants(void)
{
    return CONSTANTS;
}
