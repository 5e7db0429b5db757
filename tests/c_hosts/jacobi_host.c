/* A test-only FMI 2.0 co-simulation host in C: fixed-step Jacobi over FMUs loaded by dlopen.

   Usage: jacobi_host SYSTEM SOURCES OUT

   SYSTEM (written by host.py from the master's own system) names the instances in order, each with its
   extracted folder, binary, parameters, connected outputs and inputs, and what the run records.  SOURCES
   holds the source values (references, disturbances) at every communication point, one line per point.
   OUT gets one line per communication point: the time and each recorded output, as C99 hex floats.

   The order of the calls is the master's (cosim/master/execution.py, algorithms/fixed_step.py):
   - every binary is opened, then each instance in turn is instantiated, gets its parameters, is set up
     and enters initialization mode;
   - as many exchanges as there are instances, then exit initialization mode, then one more exchange: in
     an exchange each instance in turn gets its inputs from the newest outputs and its outputs are read;
   - each step (Jacobi): every instance gets the outputs of the previous communication point and the
     sources at the step's start, then all step, then all outputs are read.
   The time of point n is start + n * step, as the master's time base computes it, and each fmi2DoStep gets
   the difference of its two points' times as its step, as the master gives it.
   This host needs libpython loaded before the FMUs (they do not link it): `cosim host-env`. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>
#include <string.h>
#include "fmi2FunctionTypes.h"

enum { MAX_INSTANCES = 8, MAX_PORT = 64, MAX_VALUES = 512, MAX_SOURCES = 64, MAX_RECORD = 16, LINE = 4096 };

typedef struct {
    char kind;                       /* r, i, b or s */
    fmi2ValueReference vr;
    double real;
    int integer;
    char *text;
} Value;

typedef struct {
    char name[256], guid[256], directory[LINE], binary[LINE];
    Value values[MAX_VALUES];
    size_t n_values, n_outputs, n_inputs;
    fmi2ValueReference outputs[MAX_PORT], inputs[MAX_PORT];
    /* input k: from instance feed_instance[k]'s output column feed_column[k], or source feed_source[k] */
    int feed_instance[MAX_PORT], feed_column[MAX_PORT], feed_source[MAX_PORT];
    double output_values[MAX_PORT], input_values[MAX_PORT];
    fmi2Component component;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization;
    fmi2ExitInitializationModeTYPE *exit_initialization;
    fmi2TerminateTYPE *terminate;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2DoStepTYPE *do_step;
} Instance;

static Instance instances[MAX_INSTANCES];
static size_t n_instances, n_sources, n_record, steps;
static int record_instance[MAX_RECORD], record_column[MAX_RECORD];
static double start, step, stop;

static void fail(const char *what, const char *detail) {
    fprintf(stderr, "jacobi_host: %s: %s\n", what, detail);
    exit(1);
}

static void check(fmi2Status status, const Instance *instance, const char *function) {
    static const char *names[] = {"ok", "warning", "discard", "error", "fatal", "pending"};
    if (status > fmi2Warning) {
        fprintf(stderr, "jacobi_host: instance %s: %s returned %s\n", instance->name, function,
                status <= fmi2Pending ? names[status] : "an unknown status");
        exit(1);
    }
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    if (status == fmi2OK) return;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%d] %s: ", (int)status, name);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

static void *symbol(void *library, const char *name, const char *binary) {
    void *found = dlsym(library, name);
    if (!found) fail(binary, dlerror());
    return found;
}

static void open_binary(Instance *in) {
    void *lib = dlopen(in->binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) fail("dlopen", dlerror());
    in->instantiate = symbol(lib, "fmi2Instantiate", in->binary);
    in->free_instance = symbol(lib, "fmi2FreeInstance", in->binary);
    in->setup_experiment = symbol(lib, "fmi2SetupExperiment", in->binary);
    in->enter_initialization = symbol(lib, "fmi2EnterInitializationMode", in->binary);
    in->exit_initialization = symbol(lib, "fmi2ExitInitializationMode", in->binary);
    in->terminate = symbol(lib, "fmi2Terminate", in->binary);
    in->get_real = symbol(lib, "fmi2GetReal", in->binary);
    in->set_real = symbol(lib, "fmi2SetReal", in->binary);
    in->set_integer = symbol(lib, "fmi2SetInteger", in->binary);
    in->set_boolean = symbol(lib, "fmi2SetBoolean", in->binary);
    in->set_string = symbol(lib, "fmi2SetString", in->binary);
    in->do_step = symbol(lib, "fmi2DoStep", in->binary);
}

static char *rest(char *text) {                 /* the rest of a line, without its newline */
    text[strcspn(text, "\n")] = '\0';
    return text;
}

static void read_system(const char *path) {
    FILE *file = fopen(path, "r");
    if (!file) fail(path, "cannot open");
    char line[LINE], key[32];
    Instance *in = NULL;
    while (fgets(line, sizeof line, file)) {
        int used = 0;
        if (sscanf(line, "%31s %n", key, &used) != 1) continue;
        char *arg = line + used;
        unsigned vr;
        if (!strcmp(key, "start")) start = strtod(arg, NULL);
        else if (!strcmp(key, "step")) step = strtod(arg, NULL);
        else if (!strcmp(key, "stop")) stop = strtod(arg, NULL);
        else if (!strcmp(key, "steps")) steps = strtoul(arg, NULL, 10);
        else if (!strcmp(key, "sources")) n_sources = strtoul(arg, NULL, 10);
        else if (!strcmp(key, "instance")) {
            if (n_instances == MAX_INSTANCES) fail(path, "too many instances");
            in = &instances[n_instances++];
            snprintf(in->name, sizeof in->name, "%s", rest(arg));
        } else if (!strcmp(key, "record")) {
            if (n_record == MAX_RECORD) fail(path, "too many recorded outputs");
            sscanf(arg, "%d %d", &record_instance[n_record], &record_column[n_record]);
            n_record++;
        } else if (!in) fail(path, "a value before the first instance");
        else if (!strcmp(key, "guid")) snprintf(in->guid, sizeof in->guid, "%s", rest(arg));
        else if (!strcmp(key, "directory")) snprintf(in->directory, sizeof in->directory, "%s", rest(arg));
        else if (!strcmp(key, "binary")) snprintf(in->binary, sizeof in->binary, "%s", rest(arg));
        else if (!strcmp(key, "output")) {
            if (in->n_outputs == MAX_PORT) fail(path, "too many outputs");
            in->outputs[in->n_outputs++] = strtoul(arg, NULL, 10);
        } else if (!strcmp(key, "input")) {
            size_t k = in->n_inputs++;
            char from[16];
            int a = -1, b = -1;
            if (k == MAX_PORT || sscanf(arg, "%u %15s %d %d", &vr, from, &a, &b) < 3) fail(path, line);
            in->inputs[k] = vr;
            in->feed_instance[k] = !strcmp(from, "connection") ? a : -1;
            in->feed_column[k] = b;
            in->feed_source[k] = !strcmp(from, "source") ? a : -1;
        } else {                                     /* real, integer, boolean or string VR VALUE */
            if (in->n_values == MAX_VALUES) fail(path, "too many parameter values");
            Value *v = &in->values[in->n_values++];
            if (sscanf(arg, "%u %n", &vr, &used) != 1) fail(path, line);
            v->kind = key[0];
            v->vr = vr;
            arg += used;
            if (v->kind == 'r') v->real = strtod(arg, NULL);
            else if (v->kind == 'i' || v->kind == 'b') v->integer = (int)strtol(arg, NULL, 10);
            else if (v->kind == 's') v->text = strdup(rest(arg));
            else fail(path, line);
        }
    }
    fclose(file);
}

static void read_outputs(Instance *in) {
    if (in->n_outputs) check(in->get_real(in->component, in->outputs, in->n_outputs, in->output_values), in, "fmi2GetReal");
}

static void set_inputs(Instance *in, const double *sources) {
    for (size_t k = 0; k < in->n_inputs; k++)
        in->input_values[k] = in->feed_source[k] >= 0 ? sources[in->feed_source[k]]
                                                      : instances[in->feed_instance[k]].output_values[in->feed_column[k]];
    if (in->n_inputs) check(in->set_real(in->component, in->inputs, in->n_inputs, in->input_values), in, "fmi2SetReal");
}

static void exchange(const double *sources) {      /* initialization: each in turn, from the newest outputs */
    for (size_t i = 0; i < n_instances; i++) {
        set_inputs(&instances[i], sources);
        read_outputs(&instances[i]);
    }
}

static void read_sources(FILE *file, double *sources) {
    for (size_t k = 0; k < n_sources; k++)
        if (fscanf(file, "%lf", &sources[k]) != 1) fail("sources", "fewer values than the points need");
}

static void write_point(FILE *out, double time) {
    fprintf(out, "%a", time);
    for (size_t r = 0; r < n_record; r++)
        fprintf(out, " %a", instances[record_instance[r]].output_values[record_column[r]]);
    fputc('\n', out);
}

int main(int argc, char **argv) {
    if (argc != 4) fail("usage", "jacobi_host SYSTEM SOURCES OUT");
    read_system(argv[1]);
    FILE *source_file = fopen(argv[2], "r"), *out = fopen(argv[3], "w");
    if (!source_file || !out) fail("files", "cannot open the sources or the output file");
    double sources[MAX_SOURCES];
    if (n_sources > MAX_SOURCES) fail(argv[1], "too many sources");
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

    for (size_t i = 0; i < n_instances; i++) open_binary(&instances[i]);
    for (size_t i = 0; i < n_instances; i++) {
        Instance *in = &instances[i];
        char resources[LINE + 32];
        snprintf(resources, sizeof resources, "file://%s/resources", in->directory);
        in->component = in->instantiate(in->name, fmi2CoSimulation, in->guid, resources, &callbacks, fmi2False, fmi2True);
        if (!in->component) fail(in->name, "fmi2Instantiate returned NULL");
        for (size_t k = 0; k < in->n_values; k++) {
            Value *v = &in->values[k];
            fmi2Boolean flag = v->integer != 0;
            if (v->kind == 'r') check(in->set_real(in->component, &v->vr, 1, &v->real), in, "fmi2SetReal");
            else if (v->kind == 'i') check(in->set_integer(in->component, &v->vr, 1, &v->integer), in, "fmi2SetInteger");
            else if (v->kind == 'b') check(in->set_boolean(in->component, &v->vr, 1, &flag), in, "fmi2SetBoolean");
            else check(in->set_string(in->component, &v->vr, 1, (fmi2String *)&v->text), in, "fmi2SetString");
        }
        check(in->setup_experiment(in->component, fmi2False, 0.0, start, fmi2True, stop), in, "fmi2SetupExperiment");
        check(in->enter_initialization(in->component), in, "fmi2EnterInitializationMode");
    }
    read_sources(source_file, sources);
    for (size_t i = 0; i < n_instances; i++) read_outputs(&instances[i]);
    for (size_t i = 0; i < n_instances; i++) exchange(sources);
    for (size_t i = 0; i < n_instances; i++)
        check(instances[i].exit_initialization(instances[i].component), &instances[i], "fmi2ExitInitializationMode");
    exchange(sources);
    write_point(out, start);

    for (size_t n = 0; n < steps; n++) {
        double time = start + (double)n * step, next = start + (double)(n + 1) * step;
        if (n > 0) read_sources(source_file, sources);
        for (size_t i = 0; i < n_instances; i++) set_inputs(&instances[i], sources);
        for (size_t i = 0; i < n_instances; i++)
            check(instances[i].do_step(instances[i].component, time, next - time, fmi2True), &instances[i],
                  "fmi2DoStep");
        for (size_t i = 0; i < n_instances; i++) read_outputs(&instances[i]);
        write_point(out, start + (double)(n + 1) * step);
    }
    fclose(out);
    for (size_t i = 0; i < n_instances; i++) {
        check(instances[i].terminate(instances[i].component), &instances[i], "fmi2Terminate");
        instances[i].free_instance(instances[i].component);
    }
    /* pythonfmu 0.7.0 releases its interpreter state twice at process exit (README, "pythonfmu 0.7.0's
       traps"), which corrupts the heap after all the work is done in some runs: leave without exit handlers. */
    fflush(NULL);
    _exit(0);
}
