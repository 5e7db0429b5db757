/* A test-only FMI 2.0 co-simulation FMU in C: a stair that can end its own run.

   x (Real output) = the time; counter (Integer output) = whole seconds passed; ended (Boolean output).
   u (Real input) is integrated into integral (Real output).  level (Integer input) and enable (Boolean
   input) are latched by each step into twice_level (Integer output) and enabled (Boolean output).  From end_time on, fmi2DoStep returns
   fmi2Discard: with terminate = true it also says fmi2Terminated = true and logs no error (the FMU ends
   the run, as FMI 2.0 allows); with terminate = false it logs an error (a refused step).
   greeting (String parameter) names label (String output): "<greeting> <counter>", so it changes with time;
   note (String input) is latched by each step into heard (String output), as level is.
   The modelDescription (build.py) may declare canHandleVariableCommunicationStepSize="false": the
   FMU then logs an error for any step that differs from its first one.
   accumulate (Boolean parameter): the FMU keeps its own time as the sum of the steps it is given, as many
   exported FMUs do (20-sim's), rather than t + h; lag (Real output) is the master's t at the last step's start
   minus the FMU's own time then (0 when the steps add up to the communication points).
   stop_inside (Boolean parameter): a step that passes end_time ends at end_time, inside the step (the FMU
   integrates up to it, says fmi2Discard and fmi2Terminated, and fmi2LastSuccessfulTime = end_time), as
   Test-FMUs' Stair does. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_X, VR_COUNTER, VR_ENDED, VR_END_TIME, VR_TERMINATE, VR_U, VR_INTEGRAL, VR_LEVEL, VR_ENABLE,
       VR_TWICE_LEVEL, VR_ENABLED, VR_GREETING, VR_LABEL, VR_NOTE, VR_HEARD, VR_ACCUMULATE, VR_STOP_INSIDE,
       VR_LAG };

typedef struct {
    fmi2CallbackFunctions cb;
    fmi2String name;
    double time, end_time, u, integral, first_step, last_successful, lag;
    int terminate, terminated, strict_step, level, enable, twice_level, enabled, accumulate, stop_inside;
    char *greeting, *note, *heard;
    char label[300];      /* what fmi2GetString hands out for label: valid until the next call */
} Stair;

static void replace_text(char **field, const char *value) {
    char *copy = strdup(value ? value : "");     /* before the free: value may be the field's own text */
    free(*field);
    *field = copy;
}

static void say(Stair *s, fmi2Status status, const char *category, const char *message) {
    if (s->cb.logger) s->cb.logger(s->cb.componentEnvironment, s->name, status, category, message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Stair *s = calloc(1, sizeof(Stair));
    s->cb = *cb;
    s->name = strdup(name);
    s->end_time = 1e300;
    s->terminate = 1;
    s->first_step = -1.0;
    s->strict_step = STRICT_STEP;
    replace_text(&s->greeting, "stair");
    replace_text(&s->note, "");
    replace_text(&s->heard, "");
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    Stair *s = c;
    free((void *)s->name);
    free(s->greeting);
    free(s->note);
    free(s->heard);
    free(s);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop) {
    ((Stair *)c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Stair *s = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_X: value[i] = s->time; break;
        case VR_END_TIME: value[i] = s->end_time; break;
        case VR_U: value[i] = s->u; break;
        case VR_INTEGRAL: value[i] = s->integral; break;
        case VR_LAG: value[i] = s->lag; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    Stair *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_COUNTER) value[i] = (fmi2Integer)floor(s->time + 1e-9);
        else if (vr[i] == VR_LEVEL) value[i] = s->level;
        else if (vr[i] == VR_TWICE_LEVEL) value[i] = s->twice_level;
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    Stair *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_ENDED) value[i] = s->terminated;
        else if (vr[i] == VR_TERMINATE) value[i] = s->terminate;
        else if (vr[i] == VR_ENABLE) value[i] = s->enable;
        else if (vr[i] == VR_ENABLED) value[i] = s->enabled;
        else if (vr[i] == VR_ACCUMULATE) value[i] = s->accumulate;
        else if (vr[i] == VR_STOP_INSIDE) value[i] = s->stop_inside;
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    Stair *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_GREETING) value[i] = s->greeting;
        else if (vr[i] == VR_NOTE) value[i] = s->note;
        else if (vr[i] == VR_HEARD) value[i] = s->heard;
        else if (vr[i] == VR_LABEL) {
            snprintf(s->label, sizeof s->label, "%.200s %d", s->greeting, (int)floor(s->time + 1e-9));
            value[i] = s->label;
        } else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Stair *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_END_TIME) s->end_time = value[i];
        else if (vr[i] == VR_U) s->u = value[i];
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    Stair *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_LEVEL) return fmi2Error;
        s->level = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    Stair *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_TERMINATE) s->terminate = value[i];
        else if (vr[i] == VR_ENABLE) s->enable = value[i];
        else if (vr[i] == VR_ACCUMULATE) s->accumulate = value[i];
        else if (vr[i] == VR_STOP_INSIDE) s->stop_inside = value[i];
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    Stair *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_GREETING) replace_text(&s->greeting, value[i]);
        else if (vr[i] == VR_NOTE) replace_text(&s->note, value[i]);
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t na,
                                        const fmi2ValueReference b[], size_t nb, const fmi2Real dv[], fmi2Real r[]) { return fmi2Error; }

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], const fmi2Real value[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], fmi2Real value[]) { return fmi2Error; }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    Stair *s = c;
    char text[200];
    if (s->strict_step) {
        if (s->first_step < 0) s->first_step = h;
        else if (fabs(h - s->first_step) > 1e-12 * s->first_step) {
            snprintf(text, sizeof text, "a step of %g s at t = %g s; this FMU steps %g s only", h, t, s->first_step);
            say(s, fmi2Error, "logStatusError", text);
            return fmi2Error;
        }
    }
    if (t >= s->end_time - 1e-9) {
        s->last_successful = t;
        if (s->terminate) {
            s->terminated = 1;
            say(s, fmi2OK, "logEvents", "end_time reached: the FMU ends the simulation");
        } else {
            snprintf(text, sizeof text, "refusing the step at t = %g s", t);
            say(s, fmi2Error, "logStatusError", text);
        }
        return fmi2Discard;
    }
    s->lag = t - s->time;
    if (s->stop_inside && t + h > s->end_time + 1e-9) {     /* ends inside this step, at end_time */
        s->integral += s->u * (s->end_time - t);
        s->time = s->last_successful = s->end_time;
        s->terminated = 1;
        say(s, fmi2OK, "logEvents", "end_time reached inside the step: the FMU ends the simulation");
        return fmi2Discard;
    }
    s->integral += s->u * h;
    s->twice_level = 2 * s->level;
    s->enabled = s->enable;
    replace_text(&s->heard, s->note);
    s->time = s->accumulate ? s->time + h : t + h;
    s->last_successful = s->time;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Error;
    *v = ((Stair *)c)->last_successful;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (k != fmi2Terminated) return fmi2Error;
    *v = ((Stair *)c)->terminated;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Error; }
