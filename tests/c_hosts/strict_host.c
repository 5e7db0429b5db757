/* A test-only FMI 2.0 host in C that makes the calls a plan names, allowed or not, and prints each status.

   Usage: strict_host BINARY GUID PLAN OUT

   BINARY is an FMU's extracted linux64 binary, GUID its guid.  PLAN has one call per line:
     instantiate URI | free | setup START | enter | exit | terminate | reset | step T H
     setreal VR VALUE | getreal VR | setinteger VR VALUE | getinteger VR | setboolean VR 0|1 | getboolean VR
     setstring VR TEXT | getstring VR | getstate | setstate | freestate | serialize | terminated | lasttime
     directional | cancel
   (getstate keeps one state; serialize serializes it, deserializes the bytes into a second and sets that one).
   OUT gets, per line of the plan, "<line> <call> <status>" (ok, warning, discard, error, fatal, pending; for
   instantiate "instance" or "null"; a get adds the value), and for each message the FMU logs
   "log <status> <category> <message>" (the category "NULL" when it gives none).  The host returns from main
   when the plan ends, as any program does, with 0 (the test runs it many times: an FMU must not abort it at
   exit).  It needs libpython loaded or loadable (`cosim host-env`). */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

static FILE *out;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    char text[4096];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    for (char *p = text; *p; p++)
        if (*p == '\n') *p = ' ';
    fprintf(out, "log %d %s %s\n", (int)status, category ? (*category ? category : "EMPTY") : "NULL", text);
}

static const char *named(fmi2Status status) {
    static const char *names[] = {"ok", "warning", "discard", "error", "fatal", "pending"};
    return status >= 0 && status <= 5 ? names[status] : "unknown";
}

static void *symbol(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "missing %s\n", name);
        exit(2);
    }
    return f;
}

int main(int argc, char **argv) {
    if (argc != 5) {
        fprintf(stderr, "usage: strict_host BINARY GUID PLAN OUT\n");
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 2;
    }
    FILE *plan = fopen(argv[3], "r");
    out = fopen(argv[4], "w");
    if (!plan || !out)
        return 2;
    fmi2InstantiateTYPE *instantiate = symbol(lib, "fmi2Instantiate");
    fmi2FreeInstanceTYPE *free_instance = symbol(lib, "fmi2FreeInstance");
    fmi2SetupExperimentTYPE *setup = symbol(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter = symbol(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *leave = symbol(lib, "fmi2ExitInitializationMode");
    fmi2TerminateTYPE *terminate = symbol(lib, "fmi2Terminate");
    fmi2ResetTYPE *reset = symbol(lib, "fmi2Reset");
    fmi2DoStepTYPE *step = symbol(lib, "fmi2DoStep");
    fmi2SetRealTYPE *set_real = symbol(lib, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = symbol(lib, "fmi2GetReal");
    fmi2SetIntegerTYPE *set_integer = symbol(lib, "fmi2SetInteger");
    fmi2GetIntegerTYPE *get_integer = symbol(lib, "fmi2GetInteger");
    fmi2SetBooleanTYPE *set_boolean = symbol(lib, "fmi2SetBoolean");
    fmi2GetBooleanTYPE *get_boolean = symbol(lib, "fmi2GetBoolean");
    fmi2SetStringTYPE *set_string = symbol(lib, "fmi2SetString");
    fmi2GetStringTYPE *get_string = symbol(lib, "fmi2GetString");
    fmi2GetFMUstateTYPE *get_state = symbol(lib, "fmi2GetFMUstate");
    fmi2SetFMUstateTYPE *set_state = symbol(lib, "fmi2SetFMUstate");
    fmi2FreeFMUstateTYPE *free_state = symbol(lib, "fmi2FreeFMUstate");
    fmi2SerializedFMUstateSizeTYPE *serialized_size = symbol(lib, "fmi2SerializedFMUstateSize");
    fmi2SerializeFMUstateTYPE *serialize = symbol(lib, "fmi2SerializeFMUstate");
    fmi2DeSerializeFMUstateTYPE *deserialize = symbol(lib, "fmi2DeSerializeFMUstate");
    fmi2GetBooleanStatusTYPE *boolean_status = symbol(lib, "fmi2GetBooleanStatus");
    fmi2GetRealStatusTYPE *real_status = symbol(lib, "fmi2GetRealStatus");
    fmi2GetDirectionalDerivativeTYPE *directional = symbol(lib, "fmi2GetDirectionalDerivative");
    fmi2CancelStepTYPE *cancel = symbol(lib, "fmi2CancelStep");

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = NULL;
    fmi2FMUstate state = NULL;
    char line[4096], text[4096];
    for (int n = 1; fgets(line, sizeof line, plan); n++) {
        line[strcspn(line, "\n")] = '\0';
        char call[64] = "";
        unsigned vr = 0;
        double a = 0, b = 0;
        int k = 0;
        sscanf(line, "%63s", call);
        fmi2Status status = fmi2OK;
        char value[4200] = "";
        if (!strcmp(call, "instantiate")) {
            c = instantiate("strict", fmi2CoSimulation, argv[2], line + strlen("instantiate "), &callbacks,
                            fmi2False, fmi2False);
            fprintf(out, "%d %s %s\n", n, call, c ? "instance" : "null");
            continue;
        } else if (!strcmp(call, "free")) {
            free_instance(c);
            c = NULL;
            fprintf(out, "%d free ok\n", n);
            continue;
        } else if (!strcmp(call, "setup") && sscanf(line, "%*s %lf", &a) == 1) {
            status = setup(c, fmi2False, 0.0, a, fmi2False, 0.0);
        } else if (!strcmp(call, "enter")) {
            status = enter(c);
        } else if (!strcmp(call, "exit")) {
            status = leave(c);
        } else if (!strcmp(call, "terminate")) {
            status = terminate(c);
        } else if (!strcmp(call, "reset")) {
            status = reset(c);
        } else if (!strcmp(call, "step") && sscanf(line, "%*s %lf %lf", &a, &b) == 2) {
            status = step(c, a, b, fmi2True);
        } else if (!strcmp(call, "setreal") && sscanf(line, "%*s %u %lf", &vr, &a) == 2) {
            status = set_real(c, &vr, 1, &a);
        } else if (!strcmp(call, "getreal") && sscanf(line, "%*s %u", &vr) == 1) {
            status = get_real(c, &vr, 1, &a);
            snprintf(value, sizeof value, " %.17g", a);
        } else if (!strcmp(call, "setinteger") && sscanf(line, "%*s %u %d", &vr, &k) == 2) {
            status = set_integer(c, &vr, 1, &k);
        } else if (!strcmp(call, "getinteger") && sscanf(line, "%*s %u", &vr) == 1) {
            status = get_integer(c, &vr, 1, &k);
            snprintf(value, sizeof value, " %d", k);
        } else if (!strcmp(call, "setboolean") && sscanf(line, "%*s %u %d", &vr, &k) == 2) {
            fmi2Boolean v = k;
            status = set_boolean(c, &vr, 1, &v);
        } else if (!strcmp(call, "getboolean") && sscanf(line, "%*s %u", &vr) == 1) {
            fmi2Boolean v = 0;
            status = get_boolean(c, &vr, 1, &v);
            snprintf(value, sizeof value, " %d", v);
        } else if (!strcmp(call, "setstring") && sscanf(line, "%*s %u %4000s", &vr, text) == 2) {
            fmi2String v = text;
            status = set_string(c, &vr, 1, &v);
        } else if (!strcmp(call, "getstring") && sscanf(line, "%*s %u", &vr) == 1) {
            fmi2String v = NULL;
            status = get_string(c, &vr, 1, &v);
            snprintf(value, sizeof value, " %s", v ? v : "(null)");
        } else if (!strcmp(call, "getstate")) {
            status = get_state(c, &state);
        } else if (!strcmp(call, "setstate")) {
            status = set_state(c, state);
        } else if (!strcmp(call, "freestate")) {
            status = free_state(c, &state);
        } else if (!strcmp(call, "serialize")) {
            size_t size = 0;
            fmi2FMUstate copy = NULL;
            status = serialized_size(c, state, &size);
            fmi2Byte *bytes = malloc(size ? size : 1);
            if (status == fmi2OK) status = serialize(c, state, bytes, size);
            if (status == fmi2OK) status = deserialize(c, bytes, size, &copy);
            if (status == fmi2OK) status = set_state(c, copy);
            if (copy) free_state(c, &copy);
            free(bytes);
        } else if (!strcmp(call, "terminated")) {
            fmi2Boolean v = 0;
            status = boolean_status(c, fmi2Terminated, &v);
            snprintf(value, sizeof value, " %d", v);
        } else if (!strcmp(call, "lasttime")) {
            status = real_status(c, fmi2LastSuccessfulTime, &a);
            snprintf(value, sizeof value, " %.17g", a);
        } else if (!strcmp(call, "directional")) {
            unsigned u = 0, z = 0;
            double du = 1, dz = 0;
            status = directional(c, &u, 1, &z, 1, &du, &dz);
        } else if (!strcmp(call, "cancel")) {
            status = cancel(c);
        } else {
            fprintf(stderr, "plan line %d: %s\n", n, line);
            return 2;
        }
        fprintf(out, "%d %s %s%s\n", n, call, named(status), value);
        fflush(out);
    }
    if (c)
        free_instance(c);
    fclose(out);
    return 0;
}
