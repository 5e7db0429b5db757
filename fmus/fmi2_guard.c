/* fmi2_guard.c: the binary a host loads from each of this project's FMUs, in front of pythonfmu's runtime.

   pythonfmu 0.7.0 builds the FMUs and runs their Python slaves (its runtime is packed beside this binary, as
   binaries/linux64/<modelIdentifier>_pythonfmu.so); this layer is what a host talks to, and it keeps FMI 2.0's
   promises where that runtime does not (cosim/fmu_build.py compiles it with the FMU's variable table,
   guard_model.h, and puts it under the model identifier).  The contract, for any host:

   - fmi2Instantiate takes every valid file: URI of the resource folder (file:///p, file:/p, file://localhost/p,
     percent-encoding as UTF-8 bytes) and a plain absolute path; a missing or unreadable folder, another host or
     a malformed URI gives NULL with the reason logged, never a crash (the runtime decodes only %20 and crashes
     on anything else it cannot find).
   - Python: the interpreter is started here (Py_InitializeEx(0): no signal handlers) before the runtime
     starts it, so the runtime never finalizes it, and the runtime's state is released once at exit, before
     its own destructors run twice over it (the abort at a host's normal exit); libpython is loaded by its
     soname where the host has not loaded it.
   - every message has a category: the runtime's empty or NULL one becomes the status's (logStatusError, ...);
     the runtime's errors reach the host whatever its debug logging (the runtime logs them only with it on).
   - FMI 2.0's co-simulation state machine: a call not allowed in the instance's state, fmi2DoStep with a step
     that is not finite and > 0 or from a communication point that does not follow on from the last one
     reached (within 1e-9 of the step, plus rounding of the time), fmi2Set* on a variable FMI 2.0 does not let
     the host set in that state (an output, a calculated parameter, a fixed parameter or a start value after
     initialization), an unknown value reference or one of another type: each is fmi2Error with the reason
     logged, and the instance goes on as if the call had not been made.
   - the runtime's fmi2Fatal (a Python exception, after which it has released the slave) is reported as
     fmi2Error (the other instances are unaffected), and the instance then refuses every call but
     fmi2FreeInstance.
   - the sys.path entry the runtime adds at each instantiation is kept once per resource folder and removed
     with the folder's last instance.
   Not forwarded, and fmi2Error: directional derivatives, input and output derivatives, fmi2CancelStep (the
   FMUs declare none of them). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "fmi2Functions.h"

typedef enum { REAL, INTEGER, BOOLEAN, STRING } BaseType;
typedef enum { PARAMETER, CALCULATED_PARAMETER, INPUT, OUTPUT, LOCAL, INDEPENDENT } Causality;
typedef enum { CONSTANT, FIXED, TUNABLE, DISCRETE, CONTINUOUS } Variability;
typedef enum { NO_INITIAL, EXACT, APPROX, CALCULATED } Initial;
typedef struct {
    fmi2ValueReference vr;
    BaseType type;
    Causality causality;
    Variability variability;
    Initial initial;              /* the effective one: FMI 2.0's default where the XML gives none */
    const char *name;
} Variable;

/* GUARD_RUNTIME (the runtime's file name), GUARD_LIBPYTHON (its soname), VARIABLES, N_VARIABLES */
#include "guard_model.h"

/* -- the states of FMI 2.0's co-simulation state machine (stepInProgress never occurs: steps are synchronous) -- */
enum {
    INSTANTIATED = 1, INITIALIZATION = 2, STEP_COMPLETE = 4, STEP_IN_PROGRESS = 8, STEP_FAILED = 16,
    STEP_CANCELED = 32, TERMINATED = 64, ERROR = 128,
    BROKEN = 256          /* the runtime answered fmi2Fatal: it has released the slave */
};
/* where each call is allowed, as the FMI 2.0 Reference FMUs' fmi2Functions.c has it, and in the error state
   what FMI 2.0 allows there */
#define ANY_LIVE (INSTANTIATED | INITIALIZATION | STEP_COMPLETE | STEP_FAILED | STEP_CANCELED | TERMINATED | ERROR)
#define MASK_SETUP INSTANTIATED
#define MASK_ENTER INSTANTIATED
#define MASK_EXIT INITIALIZATION
#define MASK_TERMINATE (STEP_COMPLETE | STEP_FAILED)
#define MASK_GET (INITIALIZATION | STEP_COMPLETE | STEP_FAILED | STEP_CANCELED | TERMINATED | ERROR)
#define MASK_SET (INSTANTIATED | INITIALIZATION | STEP_COMPLETE)
#define MASK_STATE ANY_LIVE
#define MASK_DO_STEP STEP_COMPLETE
#define MASK_CANCEL STEP_IN_PROGRESS
#define MASK_STATUS (STEP_COMPLETE | STEP_IN_PROGRESS | STEP_FAILED | TERMINATED)
#define MASK_DIRECTIONAL (INITIALIZATION | STEP_COMPLETE | STEP_FAILED | STEP_CANCELED | TERMINATED | ERROR)
#define MASK_INPUT_DERIVATIVES (INSTANTIATED | INITIALIZATION | STEP_COMPLETE)
#define MASK_OUTPUT_DERIVATIVES (STEP_COMPLETE | STEP_FAILED | STEP_CANCELED | TERMINATED)

static const char *state_name(int state) {
    switch (state) {
    case INSTANTIATED: return "instantiated";
    case INITIALIZATION: return "initialization mode";
    case STEP_COMPLETE: return "stepComplete";
    case STEP_FAILED: return "stepFailed";
    case STEP_CANCELED: return "stepCanceled";
    case TERMINATED: return "terminated";
    case ERROR: return "error";
    default: return "broken";
    }
}

static void states_named(int mask, char *out, size_t size) {
    static const int states[] = {INSTANTIATED, INITIALIZATION, STEP_COMPLETE, STEP_IN_PROGRESS, STEP_FAILED,
                                 STEP_CANCELED, TERMINATED, ERROR};
    out[0] = '\0';
    for (size_t k = 0; k < sizeof states / sizeof states[0]; k++) {
        if (mask & states[k]) {
            const char *name = states[k] == STEP_IN_PROGRESS ? "stepInProgress" : state_name(states[k]);
            snprintf(out + strlen(out), size - strlen(out), "%s%s", out[0] ? ", " : "", name);
        }
    }
}

/* -- the runtime ------------------------------------------------------------------------------------------ */
static struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetDebugLoggingTYPE *setDebugLogging;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2GetStringTYPE *getString;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2GetFMUstateTYPE *getFMUstate;
    fmi2SetFMUstateTYPE *setFMUstate;
    fmi2FreeFMUstateTYPE *freeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *serializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *serializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *deSerializeFMUstate;
    fmi2DoStepTYPE *doStep;
    fmi2GetStatusTYPE *getStatus;
    fmi2GetRealStatusTYPE *getRealStatus;
    fmi2GetIntegerStatusTYPE *getIntegerStatus;
    fmi2GetBooleanStatusTYPE *getBooleanStatus;
    fmi2GetStringStatusTYPE *getStringStatus;
    void (*finalize)(void);
} rt;

/* the Python C API this layer calls, found in the process (no libpython is linked) */
static struct {
    int (*isInitialized)(void);
    int (*gilEnsure)(void);
    void (*gilRelease)(int);
    void *(*importModule)(const char *);
    void *(*getAttr)(void *, const char *);
    void *(*decodeFs)(const char *);
    ptrdiff_t (*count)(void *, void *);
    ptrdiff_t (*index)(void *, void *);
    int (*delItem)(void *, ptrdiff_t);
    void (*decRef)(void *);
    void (*errClear)(void);
} py;

static pthread_once_t loaded = PTHREAD_ONCE_INIT;
static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static char load_error[PATH_MAX + 1024];
static const Variable *by_vr[4][256];         /* per base type, a value reference's variable where vr < 256 */

static void release_runtime(void) {
    /* before the runtime's two destructors of its interpreter state run at exit: once here, so both find it
       empty (without it, 16 of 260 Compliance Checker runs aborted after finishing) */
    rt.finalize();
}

static void *python_symbol(const char *name) {
    return dlsym(RTLD_DEFAULT, name);
}

static int python_ready(void) {
    if (!python_symbol("Py_IsInitialized") && !dlopen(GUARD_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL)) {
        snprintf(load_error, sizeof load_error, "no Python in this process, and %s cannot be loaded (%s): start "
                 "the host with libpython on its library path, as `cosim host-env` prints it", GUARD_LIBPYTHON,
                 dlerror());
        return 0;
    }
#define FIND(field, name) *(void **)&py.field = python_symbol(name)
    FIND(isInitialized, "Py_IsInitialized");
    FIND(gilEnsure, "PyGILState_Ensure");
    FIND(gilRelease, "PyGILState_Release");
    FIND(importModule, "PyImport_ImportModule");
    FIND(getAttr, "PyObject_GetAttrString");
    FIND(decodeFs, "PyUnicode_DecodeFSDefault");
    FIND(count, "PySequence_Count");
    FIND(index, "PySequence_Index");
    FIND(delItem, "PySequence_DelItem");
    FIND(decRef, "Py_DecRef");
    FIND(errClear, "PyErr_Clear");
#undef FIND
    void (*initialize)(int) = (void (*)(int))python_symbol("Py_InitializeEx");
    void *(*save)(void) = (void *(*)(void))python_symbol("PyEval_SaveThread");
    if (!py.isInitialized || !initialize || !save || !py.gilEnsure || !py.delItem || !py.decRef) {
        snprintf(load_error, sizeof load_error, "the Python in this process lacks its C API");
        return 0;
    }
    if (!py.isInitialized()) {           /* started here, never finalized: the runtime sees it running */
        initialize(0);
        save();
    }
    return 1;
}

static void load(void) {
    Dl_info self;
    if (!dladdr((void *)&load, &self) || !self.dli_fname) {
        snprintf(load_error, sizeof load_error, "cannot find this FMU's binary in the process");
        return;
    }
    char path[PATH_MAX];
    const char *slash = strrchr(self.dli_fname, '/');
    int folder = slash ? (int)(slash - self.dli_fname) : 1;
    snprintf(path, sizeof path, "%.*s/%s", folder, slash ? self.dli_fname : ".", GUARD_RUNTIME);
    if (!python_ready())
        return;
    void *library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        snprintf(load_error, sizeof load_error, "cannot load pythonfmu's runtime %s: %s", path, dlerror());
        return;
    }
#define BIND(field, name) *(void **)&rt.field = dlsym(library, name)
    BIND(instantiate, "fmi2Instantiate");
    BIND(freeInstance, "fmi2FreeInstance");
    BIND(setDebugLogging, "fmi2SetDebugLogging");
    BIND(setupExperiment, "fmi2SetupExperiment");
    BIND(enterInitializationMode, "fmi2EnterInitializationMode");
    BIND(exitInitializationMode, "fmi2ExitInitializationMode");
    BIND(terminate, "fmi2Terminate");
    BIND(reset, "fmi2Reset");
    BIND(getReal, "fmi2GetReal");
    BIND(getInteger, "fmi2GetInteger");
    BIND(getBoolean, "fmi2GetBoolean");
    BIND(getString, "fmi2GetString");
    BIND(setReal, "fmi2SetReal");
    BIND(setInteger, "fmi2SetInteger");
    BIND(setBoolean, "fmi2SetBoolean");
    BIND(setString, "fmi2SetString");
    BIND(getFMUstate, "fmi2GetFMUstate");
    BIND(setFMUstate, "fmi2SetFMUstate");
    BIND(freeFMUstate, "fmi2FreeFMUstate");
    BIND(serializedFMUstateSize, "fmi2SerializedFMUstateSize");
    BIND(serializeFMUstate, "fmi2SerializeFMUstate");
    BIND(deSerializeFMUstate, "fmi2DeSerializeFMUstate");
    BIND(doStep, "fmi2DoStep");
    BIND(getStatus, "fmi2GetStatus");
    BIND(getRealStatus, "fmi2GetRealStatus");
    BIND(getIntegerStatus, "fmi2GetIntegerStatus");
    BIND(getBooleanStatus, "fmi2GetBooleanStatus");
    BIND(getStringStatus, "fmi2GetStringStatus");
    BIND(finalize, "finalizePythonInterpreter");
#undef BIND
    void **first = (void **)&rt, **last = (void **)&rt.getStringStatus;
    for (void **f = first; f <= last; f++) {
        if (!*f) {
            snprintf(load_error, sizeof load_error, "pythonfmu's runtime %s lacks an FMI function", path);
            return;
        }
    }
    if (rt.finalize)
        atexit(release_runtime);       /* registered after the runtime's own: it runs before them */
    for (size_t k = 0; k < N_VARIABLES; k++)
        if (VARIABLES[k].vr < 256)
            by_vr[VARIABLES[k].type][VARIABLES[k].vr] = &VARIABLES[k];
}

/* -- an instance -------------------------------------------------------------------------------------------- */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;          /* the host's callbacks, copied */
    fmi2CallbackFunctions callbacks;     /* the runtime's: this layer's logger, memory from the host or libc */
    char *name;
    char *resources;                     /* the folder the runtime was given (its sys.path entry) */
    char *alias;                         /* a folder of a link to the resources, where their path has "%20" */
    int state;
    int logging;                         /* the host's debug logging: the runtime's OK messages pass only then */
    double start;                        /* fmi2SetupExperiment's start time */
    double time;                         /* the last communication point reached */
} Guard;

static const char *category_of(fmi2Status status) {
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static void emit(const fmi2CallbackFunctions *host, const char *name, fmi2Status status, const char *category,
                 const char *text) {
    if (host && host->logger)
        host->logger(host->componentEnvironment, name ? name : "", status,
                     category && *category ? category : category_of(status), "%s", text);
}

static void say(const Guard *g, fmi2Status status, const char *format, ...) {
    char text[2048];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    emit(&g->host, g->name, status, NULL, text);
}

/* the runtime's logger: its message, formatted, with a category.  The runtime always logs (it logs its errors
   only with debug logging on, and a host would lose the reason of a failure); its OK messages reach the host
   only when the host asked for debug logging, and its fmi2Fatal ones are fmi2Error, as the call's status. */
static void runtime_logger(fmi2ComponentEnvironment environment, fmi2String name, fmi2Status status,
                           fmi2String category, fmi2String message, ...) {
    const Guard *g = environment;
    if (status == fmi2OK && !g->logging)
        return;
    char text[4096];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    if (status == fmi2Fatal)
        status = fmi2Error;
    emit(&g->host, name, status, category, text);
}

static void *runtime_calloc(size_t n, size_t size) { return calloc(n, size); }
static void runtime_free(void *p) { free(p); }

static char *copy(const char *text) {
    size_t n = strlen(text) + 1;
    char *out = malloc(n);
    if (out)
        memcpy(out, text, n);
    return out;
}

static void release(Guard *g) {
    if (g->alias) {
        char link[PATH_MAX];
        snprintf(link, sizeof link, "%s/resources", g->alias);
        unlink(link);
        rmdir(g->alias);
    }
    free(g->alias);
    free(g->resources);
    free(g->name);
    free(g);
}

/* -- the resource folder --------------------------------------------------------------------------------------- */
static int hex(char c) {
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

/* ``location`` as a folder's path (malloc'ed), or NULL with the reason in ``why`` */
static char *resource_folder(const char *location, char *why, size_t size) {
    if (!location || !*location) {
        snprintf(why, size, "no fmuResourceLocation given (this FMU's resources hold its Python slave)");
        return NULL;
    }
    const char *path = location;
    if (strncasecmp(location, "file:", 5) == 0) {
        path = location + 5;
        if (strncmp(path, "//", 2) == 0) {                        /* file://authority/path */
            const char *end = strchr(path + 2, '/');
            size_t authority = end ? (size_t)(end - path - 2) : strlen(path + 2);
            if (authority && !(authority == 9 && strncasecmp(path + 2, "localhost", 9) == 0)) {
                snprintf(why, size, "fmuResourceLocation %s names the host '%.*s': only this machine's files can "
                         "be read", location, (int)authority, path + 2);
                return NULL;
            }
            path = end ? end : "/";
        }
    }
    if (path[0] != '/') {
        snprintf(why, size, "fmuResourceLocation %s is no file: URI of an absolute path", location);
        return NULL;
    }
    char *folder = malloc(strlen(path) + 1), *out = folder;
    if (!folder) {
        snprintf(why, size, "out of memory");
        return NULL;
    }
    for (const char *p = path; *p; p++) {
        if (*p == '%' && path != location) {                 /* a URI's percent-encoding: UTF-8 bytes */
            int high = hex(p[1]), low = high < 0 ? -1 : hex(p[2]);
            if (low < 0 || (high == 0 && low == 0)) {
                snprintf(why, size, "fmuResourceLocation %s: '%%' is not followed by two hex digits of a byte other "
                         "than 0", location);
                free(folder);
                return NULL;
            }
            *out++ = (char)(high * 16 + low);
            p += 2;
        } else {
            *out++ = *p;
        }
    }
    *out = '\0';
    while (out > folder + 1 && out[-1] == '/')
        *--out = '\0';
    struct stat st;
    if (stat(folder, &st) != 0 || !S_ISDIR(st.st_mode) || access(folder, R_OK | X_OK) != 0) {
        snprintf(why, size, "the resource folder %s (fmuResourceLocation %s) is not a folder this process can read: "
                 "%s", folder, location, stat(folder, &st) != 0 ? strerror(errno) :
                 !S_ISDIR(st.st_mode) ? "not a folder" : strerror(EACCES));
        free(folder);
        return NULL;
    }
    return folder;
}

/* the sys.path entry the runtime adds for ``folder``: kept once while an instance uses it, removed after */
static void sys_path_entry(const char *folder, int keep) {
    int gil = py.gilEnsure();
    void *sys = py.importModule("sys"), *path = sys ? py.getAttr(sys, "path") : NULL;
    void *entry = py.decodeFs(folder);
    if (path && entry) {
        for (ptrdiff_t n = py.count(path, entry); n > keep; n--) {
            ptrdiff_t k = py.index(path, entry);
            if (k < 0 || py.delItem(path, k) != 0)
                break;
        }
    }
    py.errClear();
    if (entry) py.decRef(entry);
    if (path) py.decRef(path);
    if (sys) py.decRef(sys);
    py.gilRelease(gil);
}

static struct { char *folder; int instances; } folders[64];

static void folder_used(const char *folder, int change) {
    pthread_mutex_lock(&lock);
    int k = 0, free_slot = -1;
    for (; k < 64; k++) {
        if (folders[k].folder && strcmp(folders[k].folder, folder) == 0)
            break;
        if (!folders[k].folder && free_slot < 0)
            free_slot = k;
    }
    if (k == 64 && change > 0 && free_slot >= 0) {
        k = free_slot;
        folders[k].folder = copy(folder);
        folders[k].instances = 0;
    }
    int instances = 0;
    if (k < 64) {
        instances = folders[k].instances += change;
        if (instances <= 0) {
            free(folders[k].folder);
            folders[k].folder = NULL;
            instances = 0;
        }
    }
    pthread_mutex_unlock(&lock);               /* not held while waiting for the GIL */
    sys_path_entry(folder, instances > 0 ? 1 : 0);
}

/* -- the checks ----------------------------------------------------------------------------------------------- */
static int allowed(Guard *g, int mask, const char *function) {
    if (g->state & mask)
        return 1;
    if (g->state == BROKEN) {
        say(g, fmi2Error, "%s: refused: an earlier call failed fatally in the FMU's runtime, which has released "
            "this instance; free it and instantiate another", function);
    } else {
        char states[256];
        states_named(mask, states, sizeof states);
        say(g, fmi2Error, "%s: not allowed in state %s (FMI 2.0 allows it in: %s)", function,
            state_name(g->state), states);
    }
    return 0;
}

static const char *type_name(BaseType type) {
    return type == REAL ? "Real" : type == INTEGER ? "Integer" : type == BOOLEAN ? "Boolean" : "String";
}

static const Variable *variable_of(BaseType type, fmi2ValueReference vr) {
    if (vr < 256)
        return by_vr[type][vr];
    for (size_t k = 0; k < N_VARIABLES; k++)
        if (VARIABLES[k].type == type && VARIABLES[k].vr == vr)
            return &VARIABLES[k];
    return NULL;
}

/* why ``v`` may not be set in ``state`` (FMI 2.0's table of the co-simulation state machine), or NULL */
static const char *not_settable(const Variable *v, int state) {
    if (v->causality == INPUT)
        return NULL;
    if (v->variability == CONSTANT)
        return "a constant, which no host may set";
    if (v->causality == CALCULATED_PARAMETER)
        return "a calculated parameter, which no host may set";
    int start_value = v->initial == EXACT || v->initial == APPROX;
    if (state == INSTANTIATED)
        return start_value ? NULL : "computed by the FMU (initial calculated), which no host may set";
    if (v->causality == OUTPUT)
        return start_value ? "an output whose start value is set before fmi2EnterInitializationMode only" :
               "an output, which no host may set";
    if (state == INITIALIZATION)
        return v->initial == EXACT ? NULL : "computed by the FMU (initial not exact) once initialization begins";
    if (v->causality == PARAMETER)
        return v->variability == TUNABLE ? NULL : "a fixed parameter, which is set before "
               "fmi2ExitInitializationMode only";
    return start_value ? "a start value (initial exact), which is set before fmi2ExitInitializationMode only" :
           "computed by the FMU (initial calculated), which no host may set";
}

static int references_fit(Guard *g, const fmi2ValueReference vr[], size_t nvr, const void *values, BaseType type,
                          int setting, const char *function) {
    if (nvr && (!vr || !values)) {
        say(g, fmi2Error, "%s: %zu values asked for with a NULL array", function, nvr);
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        const Variable *v = variable_of(type, vr[i]);
        if (!v) {
            const Variable *other = NULL;
            for (BaseType t = REAL; t <= STRING && !other; t++)
                other = t == type ? NULL : variable_of(t, vr[i]);
            if (other)
                say(g, fmi2Error, "%s: value reference %u is the %s variable %s, not %s", function, vr[i],
                    type_name(other->type), other->name, type_name(type));
            else
                say(g, fmi2Error, "%s: no %s variable has value reference %u", function, type_name(type), vr[i]);
            return 0;
        }
        const char *why = setting ? not_settable(v, g->state) : NULL;
        if (why) {
            say(g, fmi2Error, "%s: %s is %s (FMI 2.0; the instance is in state %s)", function, v->name, why,
                state_name(g->state));
            return 0;
        }
        if (setting && type == STRING && !((const fmi2String *)values)[i]) {
            say(g, fmi2Error, "%s: a NULL text for %s", function, v->name);
            return 0;
        }
    }
    return 1;
}

/* the runtime's answer: an error leaves the instance in the error state; fmi2Fatal is fmi2Error here */
static fmi2Status answered(Guard *g, fmi2Status status, const char *function) {
    if (status == fmi2Error) {
        g->state = ERROR;
    } else if (status == fmi2Fatal) {
        g->state = BROKEN;
        say(g, fmi2Warning, "%s failed: the FMU's runtime released this instance (fmi2Fatal there, reported as "
            "fmi2Error: the other instances go on); free it", function);
        return fmi2Error;
    }
    return status;
}

/* -- FMI 2.0 ---------------------------------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging) {
    if (!functions)
        return NULL;
    if (type != fmi2CoSimulation) {
        emit(functions, name, fmi2Error, NULL, "fmi2Instantiate: this FMU is for co-simulation only");
        return NULL;
    }
    pthread_once(&loaded, load);
    if (load_error[0]) {
        emit(functions, name, fmi2Error, NULL, load_error);
        return NULL;
    }
    char why[2048];
    Guard *g = calloc(1, sizeof *g);
    if (!g || !(g->name = copy(name ? name : ""))) {
        free(g);
        emit(functions, name, fmi2Error, NULL, "fmi2Instantiate: out of memory");
        return NULL;
    }
    g->host = *functions;
    g->callbacks.logger = runtime_logger;
    g->callbacks.allocateMemory = functions->allocateMemory ? functions->allocateMemory : runtime_calloc;
    g->callbacks.freeMemory = functions->freeMemory ? functions->freeMemory : runtime_free;
    g->callbacks.stepFinished = NULL;
    g->callbacks.componentEnvironment = g;
    g->resources = resource_folder(location, why, sizeof why);
    if (!g->resources) {
        emit(functions, name, fmi2Error, NULL, why);
        release(g);
        return NULL;
    }
    char uri[PATH_MAX + 16];
    if (strstr(g->resources, "%20")) {        /* the runtime reads "%20" as a space: give it a link's path */
        char folder[] = "/tmp/cosim_fmu_XXXXXX", link[PATH_MAX];
        if (!mkdtemp(folder) || snprintf(link, sizeof link, "%s/resources", folder) < 0 ||
            symlink(g->resources, link) != 0) {
            emit(functions, name, fmi2Error, NULL, "fmi2Instantiate: cannot make a link to the resource folder");
            release(g);
            return NULL;
        }
        g->alias = copy(folder);
        free(g->resources);
        g->resources = copy(link);
    }
    snprintf(uri, sizeof uri, "file://%s", g->resources);
    g->logging = logging;
    g->inner = rt.instantiate(g->name, type, guid, uri, &g->callbacks, visible, fmi2True);
    if (!g->inner) {
        release(g);
        return NULL;
    }
    folder_used(g->resources, +1);
    g->state = INSTANTIATED;
    return g;
}

void fmi2FreeInstance(fmi2Component c) {
    Guard *g = c;
    if (!g)
        return;
    if (g->state != BROKEN)
        rt.freeInstance(g->inner);
    folder_used(g->resources, -1);
    release(g);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    Guard *g = c;
    if (!g || !allowed(g, ANY_LIVE, "fmi2SetDebugLogging"))
        return fmi2Error;
    fmi2Status status = answered(g, rt.setDebugLogging(g->inner, fmi2True, on ? n : 0, categories),
                                 "fmi2SetDebugLogging");
    if (status <= fmi2Warning)
        g->logging = on;
    return status;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop) {
    Guard *g = c;
    if (!g || !allowed(g, MASK_SETUP, "fmi2SetupExperiment"))
        return fmi2Error;
    if (!isfinite(start) || (stop_defined && !(stop >= start)) || (tolerance_defined && !(tolerance > 0))) {
        say(g, fmi2Error, "fmi2SetupExperiment: expected a finite start time, a stop time not before it and a "
            "tolerance > 0, got start %g, stop %g (%s), tolerance %g (%s)", start, stop,
            stop_defined ? "defined" : "undefined", tolerance, tolerance_defined ? "defined" : "undefined");
        return fmi2Error;
    }
    fmi2Status status = answered(g, rt.setupExperiment(g->inner, tolerance_defined, tolerance, start, stop_defined,
                                                       stop), "fmi2SetupExperiment");
    if (status <= fmi2Warning)
        g->start = start;
    return status;
}

/* a call that moves the state machine: allowed in ``mask``, the runtime's ``call``, then state ``next``; the
   time of the last communication point reached starts anew at the start time */
#define MOVE(function, mask, call, next)                                                                      \
    fmi2Status fmi2##function(fmi2Component c) {                                                              \
        Guard *g = c;                                                                                         \
        if (!g || !allowed(g, mask, "fmi2" #function))                                                        \
            return fmi2Error;                                                                                 \
        fmi2Status status = answered(g, rt.call(g->inner), "fmi2" #function);                                 \
        if (status <= fmi2Warning) {                                                                          \
            g->state = next;                                                                                  \
            if (next == INSTANTIATED)                                                                         \
                g->start = 0.0;                                                                               \
            g->time = g->start;                                                                               \
        }                                                                                                     \
        return status;                                                                                        \
    }
MOVE(EnterInitializationMode, MASK_ENTER, enterInitializationMode, INITIALIZATION)
MOVE(ExitInitializationMode, MASK_EXIT, exitInitializationMode, STEP_COMPLETE)
MOVE(Terminate, MASK_TERMINATE, terminate, TERMINATED)
MOVE(Reset, ANY_LIVE, reset, INSTANTIATED)

#define GET(TYPE, KIND, FIELD)                                                                                \
    fmi2Status fmi2Get##TYPE(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2##TYPE value[]) { \
        Guard *g = c;                                                                                         \
        if (!g || !allowed(g, MASK_GET, "fmi2Get" #TYPE) ||                                                   \
            !references_fit(g, vr, nvr, value, KIND, 0, "fmi2Get" #TYPE))                                     \
            return fmi2Error;                                                                                 \
        return nvr ? answered(g, rt.FIELD(g->inner, vr, nvr, value), "fmi2Get" #TYPE) : fmi2OK;               \
    }
#define SET(TYPE, KIND, FIELD)                                                                                \
    fmi2Status fmi2Set##TYPE(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,                      \
                             const fmi2##TYPE value[]) {                                                      \
        Guard *g = c;                                                                                         \
        if (!g || !allowed(g, MASK_SET, "fmi2Set" #TYPE) ||                                                   \
            !references_fit(g, vr, nvr, value, KIND, 1, "fmi2Set" #TYPE))                                     \
            return fmi2Error;                                                                                 \
        return nvr ? answered(g, rt.FIELD(g->inner, vr, nvr, value), "fmi2Set" #TYPE) : fmi2OK;               \
    }
GET(Real, REAL, getReal)
GET(Integer, INTEGER, getInteger)
GET(Boolean, BOOLEAN, getBoolean)
GET(String, STRING, getString)
SET(Real, REAL, setReal)
SET(Integer, INTEGER, setInteger)
SET(Boolean, BOOLEAN, setBoolean)
SET(String, STRING, setString)

/* -- the FMU state: the runtime's, with this layer's state machine and time -------------------------------------- */
#define SAVED_MAGIC 0x63736d67u          /* "csmg" */
typedef struct {
    unsigned magic;
    int state;
    double start, time;
    fmi2FMUstate inner;
} Saved;
#define SAVED_HEADER (sizeof(unsigned) + sizeof(int) + 2 * sizeof(double))

static Saved *saved_of(Guard *g, fmi2FMUstate state, const char *function) {
    Saved *saved = state;
    if (!saved || saved->magic != SAVED_MAGIC) {
        say(g, fmi2Error, "%s: not an FMU state of this FMU", function);
        return NULL;
    }
    return saved;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Guard *g = c;
    if (!g || !allowed(g, MASK_STATE, "fmi2GetFMUstate"))
        return fmi2Error;
    if (!state) {
        say(g, fmi2Error, "fmi2GetFMUstate: a NULL pointer for the state");
        return fmi2Error;
    }
    Saved *saved = *state;
    if (saved && !saved_of(g, saved, "fmi2GetFMUstate"))
        return fmi2Error;
    if (saved) {                       /* overwritten: the runtime makes a new state, so free the old one */
        rt.freeFMUstate(g->inner, &saved->inner);
    } else if (!(saved = calloc(1, sizeof *saved))) {
        say(g, fmi2Error, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    saved->magic = SAVED_MAGIC;
    saved->inner = NULL;
    fmi2Status status = answered(g, rt.getFMUstate(g->inner, &saved->inner), "fmi2GetFMUstate");
    if (status > fmi2Warning) {
        free(saved);
        *state = NULL;
        return status;
    }
    saved->state = g->state;
    saved->start = g->start;
    saved->time = g->time;
    *state = saved;
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Guard *g = c;
    if (!g || !allowed(g, MASK_STATE, "fmi2SetFMUstate"))
        return fmi2Error;
    Saved *saved = saved_of(g, state, "fmi2SetFMUstate");
    if (!saved)
        return fmi2Error;
    fmi2Status status = answered(g, rt.setFMUstate(g->inner, saved->inner), "fmi2SetFMUstate");
    if (status <= fmi2Warning) {
        g->state = saved->state;
        g->start = saved->start;
        g->time = saved->time;
    }
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Guard *g = c;
    if (!g || !allowed(g, MASK_STATE, "fmi2FreeFMUstate"))
        return fmi2Error;
    if (!state || !*state)
        return fmi2OK;
    Saved *saved = saved_of(g, *state, "fmi2FreeFMUstate");
    if (!saved)
        return fmi2Error;
    fmi2Status status = answered(g, rt.freeFMUstate(g->inner, &saved->inner), "fmi2FreeFMUstate");
    saved->magic = 0;
    free(saved);
    *state = NULL;
    return status;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    Guard *g = c;
    if (!g || !allowed(g, MASK_STATE, "fmi2SerializedFMUstateSize"))
        return fmi2Error;
    Saved *saved = saved_of(g, state, "fmi2SerializedFMUstateSize");
    size_t inner = 0;
    if (!saved || !size)
        return fmi2Error;
    fmi2Status status = answered(g, rt.serializedFMUstateSize(g->inner, saved->inner, &inner),
                                 "fmi2SerializedFMUstateSize");
    *size = SAVED_HEADER + inner;
    return status;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    Guard *g = c;
    if (!g || !allowed(g, MASK_STATE, "fmi2SerializeFMUstate"))
        return fmi2Error;
    Saved *saved = saved_of(g, state, "fmi2SerializeFMUstate");
    if (!saved || !bytes || size < SAVED_HEADER) {
        if (saved)
            say(g, fmi2Error, "fmi2SerializeFMUstate: a buffer of %zu bytes, less than fmi2SerializedFMUstateSize "
                "gives", size);
        return fmi2Error;
    }
    memcpy(bytes, &saved->magic, sizeof(unsigned));
    memcpy(bytes + sizeof(unsigned), &saved->state, sizeof(int));
    memcpy(bytes + sizeof(unsigned) + sizeof(int), &saved->start, sizeof(double));
    memcpy(bytes + sizeof(unsigned) + sizeof(int) + sizeof(double), &saved->time, sizeof(double));
    return answered(g, rt.serializeFMUstate(g->inner, saved->inner, bytes + SAVED_HEADER, size - SAVED_HEADER),
                    "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    Guard *g = c;
    if (!g || !allowed(g, MASK_STATE, "fmi2DeSerializeFMUstate"))
        return fmi2Error;
    unsigned magic = 0;
    if (bytes && size >= SAVED_HEADER)
        memcpy(&magic, bytes, sizeof magic);
    if (!state || magic != SAVED_MAGIC) {
        say(g, fmi2Error, "fmi2DeSerializeFMUstate: these %zu bytes are no FMU state this FMU serialized", size);
        return fmi2Error;
    }
    Saved *saved = calloc(1, sizeof *saved);
    if (!saved)
        return fmi2Error;
    saved->magic = SAVED_MAGIC;
    memcpy(&saved->state, bytes + sizeof(unsigned), sizeof(int));
    memcpy(&saved->start, bytes + sizeof(unsigned) + sizeof(int), sizeof(double));
    memcpy(&saved->time, bytes + sizeof(unsigned) + sizeof(int) + sizeof(double), sizeof(double));
    fmi2Status status = answered(g, rt.deSerializeFMUstate(g->inner, bytes + SAVED_HEADER, size - SAVED_HEADER,
                                                           &saved->inner), "fmi2DeSerializeFMUstate");
    if (status > fmi2Warning) {
        free(saved);
        return status;
    }
    *state = saved;
    return status;
}

/* -- stepping ---------------------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Guard *g = c;
    if (!g || !allowed(g, MASK_DO_STEP, "fmi2DoStep"))
        return fmi2Error;
    if (!isfinite(h) || !(h > 0.0)) {
        say(g, fmi2Error, "fmi2DoStep: the communication step must be a finite number > 0, got %.17g", h);
        return fmi2Error;
    }
    if (!isfinite(t) || fabs(t - g->time) > 1e-9 * h + 8 * DBL_EPSILON * fabs(t)) {
        say(g, fmi2Error, "fmi2DoStep: the communication point t = %.17g s does not follow on from the last one "
            "reached, %.17g s (FMI 2.0: a step starts where the last one ended)", t, g->time);
        return fmi2Error;
    }
    fmi2Status status = answered(g, rt.doStep(g->inner, t, h, no_set_prior), "fmi2DoStep");
    if (status <= fmi2Warning) {
        g->time = t + h;
    } else if (status == fmi2Discard) {
        g->state = STEP_FAILED;
    }
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Guard *g = c;
    if (g)
        allowed(g, MASK_CANCEL, "fmi2CancelStep");        /* never in progress: a step returns when it is done */
    return fmi2Error;
}

#define STATUS(TYPE, FIELD, VALUE)                                                                            \
    fmi2Status fmi2Get##TYPE##Status(fmi2Component c, const fmi2StatusKind kind, VALUE *value) {              \
        Guard *g = c;                                                                                         \
        if (!g || !allowed(g, MASK_STATUS, "fmi2Get" #TYPE "Status"))                                        \
            return fmi2Error;                                                                                 \
        if (!value) {                                                                                         \
            say(g, fmi2Error, "fmi2Get" #TYPE "Status: a NULL pointer for the value");                       \
            return fmi2Error;                                                                                 \
        }                                                                                                     \
        fmi2Status status = rt.FIELD(g->inner, kind, value);                                                  \
        return status == fmi2Fatal ? answered(g, status, "fmi2Get" #TYPE "Status") : status;                  \
    }
STATUS(, getStatus, fmi2Status)
STATUS(Real, getRealStatus, fmi2Real)
STATUS(Integer, getIntegerStatus, fmi2Integer)
STATUS(Boolean, getBooleanStatus, fmi2Boolean)
STATUS(String, getStringStatus, fmi2String)

/* -- what the FMUs do not provide --------------------------------------------------------------------------------- */
static fmi2Status unsupported(fmi2Component c, int mask, const char *function) {
    Guard *g = c;
    if (g && allowed(g, mask, function))
        say(g, fmi2Error, "%s: this FMU does not provide it (its modelDescription declares none)", function);
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    return unsupported(c, MASK_DIRECTIONAL, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, MASK_INPUT_DERIVATIVES, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, MASK_OUTPUT_DERIVATIVES, "fmi2GetRealOutputDerivatives");
}
