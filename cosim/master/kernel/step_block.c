/* The master's fixed-step loop in C, for the case that needs no Python between FMI calls.
 *
 * ``steps.py`` builds a ``struct plan`` from an execution and calls ``cosim_step_block`` for a block of
 * steps at a time (``library.py`` declares these structures for ctypes).  Per step it does what the Python path does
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
#include <stdint.h>
#include <string.h>
#include <time.h>

#ifndef STEP_BLOCK_SOURCE
#define STEP_BLOCK_SOURCE ""
#endif

typedef int (*set_real_f)(void *, const unsigned int *, size_t, const double *);
typedef int (*do_step_f)(void *, double, double, int);
typedef int (*get_real_f)(void *, const unsigned int *, size_t, double *);

/* the first words of ``heartbeat.Heartbeat`` */
struct heartbeat {
    int64_t call;
    double time;
};

/* ``heartbeat.CallStatistics``, for the calls of one block; Python adds them to the instance's */
struct statistics {
    int64_t calls;
    double total;
    double slowest;
    int64_t slowest_function;           /* 0: none yet; else one of the FUNCTION_ codes below */
    double slowest_time;
};

enum { FUNCTION_SET_REAL = 1, FUNCTION_DO_STEP = 2, FUNCTION_GET_REAL = 3 };

struct instance {
    struct heartbeat *heartbeat;               /* where its calls are announced */
    void *component;
    set_real_f set_real;
    do_step_f do_step;
    get_real_f get_real;
    int64_t code_set, code_step, code_get;     /* the heartbeat's codes of the three calls */
    const int64_t *errors_logged;              /* how many error or fatal messages the instance logged */
    struct statistics *statistics;
    int64_t n_in;
    const unsigned int *in_references;
    double *in_values;
    int64_t n_out;
    const unsigned int *out_references;
    double *out_values;                        /* the newest outputs */
    double *out_start;                         /* Jacobi: the outputs at the step's start */
    double *ring;                              /* the newest ``depth`` samples, sample k at k % depth */
    int64_t samples;                           /* samples taken in this block */
    /* the inputs' feeds, applied in this order */
    int64_t n_held;
    const int64_t *held;                       /* (position, producer, column) triples */
    int64_t n_offsets;
    const int64_t *offsets;                    /* (position, perturbation) pairs */
    int64_t n_sources;
    const int64_t *sources;                    /* (position, source) pairs */
    int64_t n_pins;
    const int64_t *pin_positions;
    const double *pin_values;
};

/* a recorded variable that is not a connected output: one fmi2GetReal of one value per row */
struct recorded {
    int64_t instance;
    unsigned int reference;
};

struct plan {
    volatile const int64_t *stop;              /* not 0: stop before the next step */
    int64_t jacobi;
    int64_t depth;
    int64_t n_instances;
    struct instance *instances;
    const int64_t *order;                      /* the instances in stepping order */
    int64_t n_sources, n_perturbations, n_recorded;
    const struct recorded *recorded;
    double bound;                              /* a row's value outside [-bound, bound] has diverged */
    /* the block: per step, its start time, length, end time; the sources at each step's start and at the
       last step's end (steps + 1 rows); the perturbations at each step's start */
    const double *at, *length, *end;
    const double *source_rows;
    const double *perturbation_rows;
    /* the sink: rows of 1 + columns cells; ``*count`` = count_base + the rows written, after each row */
    double *cells;
    int64_t width;
    int64_t *count;
    int64_t count_base;
    double *row;                               /* the communication point's row, before it goes to the sink */
    /* an output interval (``thinned``): a row goes to the sink if its time >= ``threshold``, which then moves
       to the next multiple of ``interval`` from ``interval_start``, less ``slack`` */
    int64_t thinned;
    double interval, interval_start, slack, threshold;
};

/* FAILED: a call of an instance's step; ROW_FAILED: a recorded variable's fmi2GetReal, after the step */
enum { DONE = 0, STOPPED = 1, FAILED = 2, ROW_FAILED = 3, DIVERGED = 4 };

/* where the block ended */
struct outcome {
    int64_t kind;
    int64_t steps;                             /* the steps taken (all the instances stepped) */
    int64_t rows;                              /* the rows written */
    int64_t instance;                          /* FAILED: the instance (its index) and call */
    int64_t function;
    int64_t status;
    int64_t errors_before;                     /* FAILED in fmi2DoStep: its errors logged before the step */
    int64_t column;                            /* DIVERGED: the first column outside the bound, its value, */
    double value;                              /* and the row's time */
    double time;
};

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

/* the structures' sizes, which ``library.py`` compares with its own declarations: a library built from an
   older source is refused, not called with the wrong layout */
int64_t cosim_step_block_layout(int64_t which)
{
    switch (which) {
    case 0: return (int64_t)sizeof(struct plan);
    case 1: return (int64_t)sizeof(struct instance);
    case 2: return (int64_t)sizeof(struct outcome);
    case 3: return (int64_t)sizeof(struct statistics);
    case 4: return (int64_t)sizeof(struct recorded);
    default: return -1;
    }
}
