/*
 * FMI 3.0 co-simulation front of the native TruckCab.fmu (dist/native/fmi3/TruckCab.fmu): the fmi3*
 * functions over the C model core (tc_model.h), the FMI 3.0 twin of fmi2_native.c.  No Python: the
 * binary needs only the C runtime.  Written by hand; only the FMI 3.0 standard headers (fmpy/c-code).
 *
 *  - The co-simulation state machine without event mode, configuration mode or clocks:
 *      Instantiated --EnterInitializationMode--> Initialization Mode --ExitInitializationMode-->
 *      Step Mode --Terminate--> Terminated;  fmi3Reset from any state back to Instantiated;
 *      a failure while computing (initialization, a step) -> the error state, from which the getters,
 *      the FMU-state functions, fmi3Reset and fmi3FreeInstance lead on; fmi3Fatal is never returned.
 *    fmi3Get*: Instantiated, Initialization Mode, Step Mode, Terminated, error; fmi3Set*: Instantiated,
 *    Initialization Mode, Step Mode (a fixed parameter only before initialization); fmi3DoStep: Step Mode.
 *    A call in another state: fmi3Error with one message naming the function, the state and the states
 *    it is allowed in; nothing happens.
 *  - Every pointer, array length (nValues must equal nValueReferences: every variable is a scalar),
 *    time, step size and value reference is checked before the model sees it; the instantiation
 *    token must be the model description's (TC_GUID, compiled in; a mismatch names both).
 *  - Types: Float64, Int32, Boolean, String as the model description declares; the independent variable
 *    `time` (value reference TC_N_VARS) is read from the front's clock and never set; the other
 *    types have no variables (fmi3Error naming the value reference).
 *  - Outputs are computable in Initialization Mode (the static equilibrium the first step starts
 *    from); an output that is not finite is fmi3Error; after a step every output is checked finite.
 *  - Logging through the fmi3LogMessageCallback: warnings and errors always, OK messages with
 *    loggingOn (and the category enabled).
 */
/* MinGW-w64: its own C99 printf (%zu), linked statically; set before any system header */
#if defined(__MINGW32__) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmi_native_common.h"

/* TC_GUID: the model description's instantiationToken, written by the build beside the sources
   (harness/native.py), so that the sources in the FMU's sources/ compile alone */
#ifndef TC_GUID
#include "fmu_guid.h"
#endif
#define TIME_VR ((fmi3ValueReference)TC_N_VARS)   /* the one after the model's last value reference */

#if defined(__GNUC__)
#define UNUSED __attribute__((unused))
#else
#define UNUSED
#endif

enum { S_INSTANTIATED = 1, S_INIT = 2, S_STEP = 4, S_TERMINATED = 8, S_ERROR = 16 };
#define ANY_STATE (S_INSTANTIATED | S_INIT | S_STEP | S_TERMINATED | S_ERROR)
#define GET_STATES (S_INSTANTIATED | S_INIT | S_STEP | S_TERMINATED | S_ERROR)
#define SET_STATES (S_INSTANTIATED | S_INIT | S_STEP)

static const char *state_name(int s) {
    switch (s) {
    case S_INSTANTIATED: return "Instantiated";
    case S_INIT: return "Initialization Mode";
    case S_STEP: return "Step Mode";
    case S_TERMINATED: return "Terminated";
    default: return "error (after a failed initialization or step)";
    }
}

static int storable_state(int s) {
    return s == S_INSTANTIATED || s == S_INIT || s == S_STEP || s == S_TERMINATED || s == S_ERROR;
}

typedef struct {
    fmi3LogMessageCallback log_message;
    fmi3InstanceEnvironment env;
    char *name;
    FlCategories log;               /* fmi3SetDebugLogging's */
    int state;
    fmi3Status worst;
    double start_time, time;        /* fmi3EnterInitializationMode's start; the independent variable */
    TcModel *m;
} Inst;

/* ------------------------------ logging ------------------------------ */
static void note(Inst *x, fmi3Status status, const char *msg) {
    if (status > x->worst) x->worst = status;
    const char *cat = fl_status_category(status);
    if (x->log_message && (status >= fmi3Warning || fl_category_on(&x->log, cat))) x->log_message(x->env, status, cat, msg);
}

static void notef(Inst *x, fmi3Status status, const char *fmt, ...)
    NF_PRINTF(3, 4)
    ;
/* The core's messages name FMI 2.0 functions in a few places (fmi2DoStep, fmi2Reset): renamed as
   fmu_src/fmi_plumbing.fmi3_names does, so every message names this front's functions. */
static void fmi3_names(const char *in, char *out, size_t n) {
    static const char *const from[] = {"SetReal", "GetReal", "GetFMUstate", "SetFMUstate", "SetupExperiment"};
    static const char *const to[] = {"SetFloat64", "GetFloat64", "GetFMUState", "SetFMUState",
                                     "EnterInitializationMode"};
    size_t k = 0;
    while (*in && k + 1 < n) {
        if (!strncmp(in, "fmi2", 4)) {
            const char *rest = in + 4, *name = NULL;
            size_t len = 0;
            for (size_t i = 0; i < sizeof from / sizeof *from; i++)
                if (!strncmp(rest, from[i], strlen(from[i]))) { name = to[i]; len = strlen(from[i]); }
            k += (size_t)snprintf(out + k, n - k, "fmi3%s", name ? name : "");
            in = rest + len;
            if (k >= n) { k = n - 1; break; }
            continue;
        }
        out[k++] = *in++;
    }
    out[k] = 0;
}

static void notef(Inst *x, fmi3Status status, const char *fmt, ...) {
    char msg[1200], named[1300];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    fmi3_names(msg, named, sizeof named);
    note(x, status, named);
}

static int refused_in_state(Inst *x, const char *fn, int allowed) {
    if (x->state & allowed) return 0;
    char where[200];
    fl_state_list(where, sizeof where, allowed, S_INSTANTIATED, S_ERROR, state_name);
    notef(x, fmi3Error, "%s is not allowed in state %s (FMI 3.0 allows it in: %s); nothing was done", fn,
          state_name(x->state), where);
    return 1;
}

static int null_array(Inst *x, const char *fn, const void *a, const char *name, const char *nname, size_t n) {
    if (n == 0 || a) return 0;
    notef(x, fmi3Error, "%s: %s[] is NULL with %s = %zu; nothing was done", fn, name, nname, n);
    return 1;
}

static int null_pointer(Inst *x, const char *fn, const void *p, const char *name) {
    if (p) return 0;
    notef(x, fmi3Error, "%s: %s is a NULL pointer; nothing was done", fn, name);
    return 1;
}

#define BEGIN(inst, FN, ALLOWED)                                                                        \
    Inst *x = (Inst *)(inst);                                                                           \
    if (!x) return fmi3Error;                                                                           \
    x->worst = fmi3OK;                                                                                  \
    if (refused_in_state(x, FN, ALLOWED)) return fmi3Error

static int phase(const Inst *x) { return x->state & (S_INSTANTIATED | S_INIT) ? NF_BEFORE_INIT : NF_AFTER_INIT; }

static void free_inst(Inst *x) {
    if (x->m) tc_free(x->m);
    fl_categories_free(&x->log);
    free(x->name);
    free(x);
}

/* ------------------------------- the API ------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN(instance, "fmi3SetDebugLogging", ANY_STATE);
    if (null_array(x, "fmi3SetDebugLogging", categories, "categories", "nCategories", nCategories)) return fmi3Error;
    for (size_t i = 0; i < nCategories; i++)
        if (!categories[i]) {
            notef(x, fmi3Error, "fmi3SetDebugLogging: categories[%zu] is a NULL pointer; nothing was done", i);
            return fmi3Error;
        }
    if (!fl_categories_set(&x->log, loggingOn, nCategories, categories)) {
        note(x, fmi3Error, "fmi3SetDebugLogging: out of memory");
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         UNUSED fmi3String resourcePath, UNUSED fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         UNUSED fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         UNUSED fmi3IntermediateUpdateCallback intermediateUpdate) {
    Inst *x = (Inst *)calloc(1, sizeof(Inst));
    if (!x) return NULL;
    x->log_message = logMessage;
    x->env = instanceEnvironment;
    x->name = fl_strdup(instanceName ? instanceName : "");
    x->log.on = loggingOn;
    x->state = S_INSTANTIATED;
    if (!x->name) { free(x); return NULL; }
    if (!instanceName || !*instanceName)
        notef(x, fmi3Error, "fmi3InstantiateCoSimulation: instanceName is %s: FMI 3.0 requires a non-empty string",
              instanceName ? "empty" : "a NULL pointer");
    else if (!instantiationToken)
        notef(x, fmi3Error, "fmi3InstantiateCoSimulation: instantiationToken is a NULL pointer; this FMU's is %s",
              TC_GUID);
    else if (strcmp(instantiationToken, TC_GUID) != 0)
        notef(x, fmi3Error, "fmi3InstantiateCoSimulation: instantiationToken \"%s\" is not this binary's \"%s\": "
              "the model description and the binary are of different builds", instantiationToken, TC_GUID);
    else if (eventModeUsed)
        notef(x, fmi3Error, "fmi3InstantiateCoSimulation: %s has no event mode (hasEventMode = false): "
              "instantiate with eventModeUsed = false", MODEL_IDENTIFIER);
    else if (nRequiredIntermediateVariables > 0)
        notef(x, fmi3Error, "fmi3InstantiateCoSimulation: %s provides no intermediate update: "
              "requiredIntermediateVariables must be empty (nRequiredIntermediateVariables = %zu%s)",
              MODEL_IDENTIFIER, nRequiredIntermediateVariables,
              requiredIntermediateVariables ? "" : ", and the array is NULL");
    else if (!(x->m = tc_new()))
        notef(x, fmi3Error, "fmi3InstantiateCoSimulation: out of memory");
    if (x->worst >= fmi3Error) { free_inst(x); return NULL; }
    return (fmi3Instance)x;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (instance) free_inst((Inst *)instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN(instance, "fmi3EnterInitializationMode", S_INSTANTIATED);
    const char *fn = "fmi3EnterInitializationMode";
    if (!isfinite(startTime)) {
        notef(x, fmi3Error, "%s: startTime = %g: must be finite; nothing was done", fn, startTime);
        return fmi3Error;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        notef(x, fmi3Error, "%s: stopTime = %g: must be finite and >= startTime = %g; nothing was done", fn,
              stopTime, startTime);
        return fmi3Error;
    }
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0)) {
        notef(x, fmi3Error, "%s: tolerance = %g: must be finite and > 0; nothing was done", fn, tolerance);
        return fmi3Error;
    }
    x->start_time = x->time = startTime;
    x->state = S_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(instance, "fmi3ExitInitializationMode", S_INIT);
    NfErr e = {""};
    int r = tc_initialize(x->m, x->start_time, e.text, sizeof e.text);
    if (r > 0) notef(x, fmi3Warning, "fmi3ExitInitializationMode: %s", e.text);
    if (r < 0 || !nf_outputs_finite(x->m, &e)) {
        notef(x, fmi3Error, "fmi3ExitInitializationMode: %s", e.text);
        x->state = S_ERROR;
        return fmi3Error;
    }
    x->state = S_STEP;
    return x->worst;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(instance, "fmi3Terminate", S_STEP);
    x->state = S_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(instance, "fmi3Reset", ANY_STATE);
    tc_reset(x->m);
    x->state = S_INSTANTIATED;
    x->start_time = x->time = 0.0;
    return fmi3OK;
}

/* ------------------------------- values ------------------------------- */
static int counts_match(Inst *x, const char *fn, size_t nvr, size_t nv) {
    if (nvr == nv) return 1;
    notef(x, fmi3Error, "%s: nValues = %zu for nValueReferences = %zu (every variable of %s is a scalar); "
          "nothing was done", fn, nv, nvr, MODEL_IDENTIFIER);
    return 0;
}

/* The common checks of a get/set call: arrays, counts. */
#define VALUE_ARGS(FN, VR, NVR, V, NV)                                                                  \
    (null_array(x, FN, VR, "valueReferences", "nValueReferences", NVR) ||                               \
     null_array(x, FN, V, "values", "nValues", NV) || !counts_match(x, FN, NVR, NV))

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[],
                          size_t nv) {
    BEGIN(instance, "fmi3GetFloat64", GET_STATES);
    if (VALUE_ARGS("fmi3GetFloat64", vr, nvr, v, nv)) return fmi3Error;
    NfErr e;
    size_t k = 0;
    while (k < nvr && vr[k] != TIME_VR) k++;
    if (k == nvr) {                           /* no `time`: the model's values in one call */
        if (nf_get_reals(x->m, vr, nvr, v, "Float64", &e)) return fmi3OK;
        notef(x, fmi3Error, "fmi3GetFloat64: %s", e.text);
        return fmi3Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == TIME_VR) { v[i] = x->time; continue; }
        if (!nf_get_reals(x->m, &vr[i], 1, &v[i], "Float64", &e)) {
            notef(x, fmi3Error, "fmi3GetFloat64: %s", e.text);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[],
                          size_t nv) {
    BEGIN(instance, "fmi3SetFloat64", SET_STATES);
    if (VALUE_ARGS("fmi3SetFloat64", vr, nvr, v, nv)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] == TIME_VR) {
            notef(x, fmi3Error, "fmi3SetFloat64: time (value reference %u) is the independent variable and cannot "
                  "be set; nothing was set", vr[i]);
            return fmi3Error;
        }
    NfErr e;
    if (!nf_set_reals(x->m, phase(x), vr, nvr, v, "Float64", &e)) {
        notef(x, fmi3Error, "fmi3SetFloat64: %s", e.text);
        return fmi3Error;
    }
    return fmi3OK;
}

/* A value reference that is `time` where another type is asked: its own message. */
static int time_of_other_type(Inst *x, const char *fn, const fmi3ValueReference vr[], size_t n) {
    for (size_t i = 0; i < n; i++)
        if (vr[i] == TIME_VR) {
            notef(x, fmi3Error, "%s: value reference %u (time) is a Float64 variable; nothing was done", fn, vr[i]);
            return 1;
        }
    return 0;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean v[],
                          size_t nv) {
    BEGIN(instance, "fmi3GetBoolean", GET_STATES);
    if (VALUE_ARGS("fmi3GetBoolean", vr, nvr, v, nv) || time_of_other_type(x, "fmi3GetBoolean", vr, nvr))
        return fmi3Error;
    NfErr e;
    if (!nf_all_readable(vr, nvr, "Boolean", "Boolean", &e)) {
        notef(x, fmi3Error, "fmi3GetBoolean: %s", e.text);
        return fmi3Error;
    }
    for (size_t i = 0; i < nvr; i++) v[i] = nf_get_boolean(x->m, vr[i]) ? fmi3True : fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean v[],
                          size_t nv) {
    BEGIN(instance, "fmi3SetBoolean", SET_STATES);
    if (VALUE_ARGS("fmi3SetBoolean", vr, nvr, v, nv) || time_of_other_type(x, "fmi3SetBoolean", vr, nvr))
        return fmi3Error;
    int small[64], *b = nvr <= 64 ? small : (int *)malloc(nvr * sizeof(int));
    if (!b) { note(x, fmi3Error, "fmi3SetBoolean: out of memory"); return fmi3Error; }
    for (size_t i = 0; i < nvr; i++) b[i] = v[i] ? 1 : 0;
    NfErr e;
    int ok = nf_set_booleans(x->m, phase(x), vr, nvr, b, "Boolean", &e);
    if (b != small) free(b);
    if (!ok) { notef(x, fmi3Error, "fmi3SetBoolean: %s", e.text); return fmi3Error; }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 v[],
                        size_t nv) {
    BEGIN(instance, "fmi3GetInt32", GET_STATES);
    if (VALUE_ARGS("fmi3GetInt32", vr, nvr, v, nv) || time_of_other_type(x, "fmi3GetInt32", vr, nvr))
        return fmi3Error;
    NfErr e;
    if (!nf_all_readable(vr, nvr, "Integer", "Int32", &e)) {
        notef(x, fmi3Error, "fmi3GetInt32: %s", e.text);
        return fmi3Error;
    }
    for (size_t i = 0; i < nvr; i++) v[i] = nf_get_integer(x->m, vr[i]);
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 v[],
                        size_t nv) {
    BEGIN(instance, "fmi3SetInt32", SET_STATES);
    if (VALUE_ARGS("fmi3SetInt32", vr, nvr, v, nv) || time_of_other_type(x, "fmi3SetInt32", vr, nvr))
        return fmi3Error;
    NfErr e;
    if (!nf_set_integers(x->m, phase(x), vr, nvr, v, "Int32", &e)) {
        notef(x, fmi3Error, "fmi3SetInt32: %s", e.text);
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String v[],
                         size_t nv) {
    BEGIN(instance, "fmi3GetString", GET_STATES);
    if (VALUE_ARGS("fmi3GetString", vr, nvr, v, nv) || time_of_other_type(x, "fmi3GetString", vr, nvr))
        return fmi3Error;
    NfErr e;
    if (!nf_all_readable(vr, nvr, "String", "String", &e)) {
        notef(x, fmi3Error, "fmi3GetString: %s", e.text);
        return fmi3Error;
    }
    for (size_t i = 0; i < nvr; i++) v[i] = tc_get_string(x->m, vr[i]);
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3String v[],
                         size_t nv) {
    BEGIN(instance, "fmi3SetString", SET_STATES);
    if (VALUE_ARGS("fmi3SetString", vr, nvr, v, nv) || time_of_other_type(x, "fmi3SetString", vr, nvr))
        return fmi3Error;
    NfErr e;
    if (!nf_set_strings(x->m, phase(x), vr, nvr, v, "String", &e)) {
        notef(x, fmi3Error, "fmi3SetString: %s", e.text);
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      UNUSED fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    BEGIN(instance, "fmi3DoStep", S_STEP);
    const char *fn = "fmi3DoStep";
    if (null_pointer(x, fn, eventHandlingNeeded, "eventHandlingNeeded") ||
        null_pointer(x, fn, terminateSimulation, "terminateSimulation") ||
        null_pointer(x, fn, earlyReturn, "earlyReturn") ||
        null_pointer(x, fn, lastSuccessfulTime, "lastSuccessfulTime"))
        return fmi3Error;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = x->time;
    if (!isfinite(t)) {
        notef(x, fmi3Error, "%s: currentCommunicationPoint = %g: must be finite; nothing was done", fn, t);
        return fmi3Error;
    }
    if (!(isfinite(h) && h > 0)) {
        notef(x, fmi3Error, "%s: communication step size = %g s: must be > 0 and finite; nothing was done", fn, h);
        return fmi3Error;
    }
    NfErr e = {""};
    if (tc_step(x->m, t, h, e.text, sizeof e.text) != 0 || !nf_outputs_finite(x->m, &e)) {
        notef(x, fmi3Error, "%s: %s", fn, e.text);
        x->state = S_ERROR;
        return fmi3Error;
    }
    x->time = t + h;
    *lastSuccessfulTime = x->time;
    return fmi3OK;
}

/* ------------------------------ FMU state ------------------------------ */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(instance, "fmi3GetFMUState", ANY_STATE);
    if (null_pointer(x, "fmi3GetFMUState", FMUState, "FMUState")) return fmi3Error;
    NfErr e;
    NfState *s = nf_state_get(x->m, 3, x->state, x->start_time, x->time, &e);
    if (!s) { notef(x, fmi3Error, "fmi3GetFMUState: %s", e.text); return fmi3Error; }
    free(*FMUState);                          /* a state given back is overwritten (NULL: a new one) */
    *FMUState = (fmi3FMUState)s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN(instance, "fmi3SetFMUState", ANY_STATE);
    if (null_pointer(x, "fmi3SetFMUState", FMUState, "FMUState")) return fmi3Error;
    const NfState *s = (const NfState *)FMUState;
    NfErr e;
    if (!nf_header_ok(&s->h, nf_state_bytes(s), 3, storable_state, &e) || !nf_state_set(x->m, s, &e)) {
        notef(x, fmi3Error, "fmi3SetFMUState: %s; the instance is unchanged", e.text);
        return fmi3Error;
    }
    x->state = s->h.fmi_state;
    x->start_time = s->h.start_time;
    x->time = s->h.time;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(instance, "fmi3FreeFMUState", ANY_STATE);
    if (null_pointer(x, "fmi3FreeFMUState", FMUState, "FMUState")) return fmi3Error;
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN(instance, "fmi3SerializedFMUStateSize", ANY_STATE);
    if (null_pointer(x, "fmi3SerializedFMUStateSize", FMUState, "FMUState") ||
        null_pointer(x, "fmi3SerializedFMUStateSize", size, "size"))
        return fmi3Error;
    *size = nf_state_bytes((const NfState *)FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    BEGIN(instance, "fmi3SerializeFMUState", ANY_STATE);
    if (null_pointer(x, "fmi3SerializeFMUState", FMUState, "FMUState") ||
        null_array(x, "fmi3SerializeFMUState", serializedState, "serializedState", "size", size))
        return fmi3Error;
    size_t need = nf_state_bytes((const NfState *)FMUState);
    if (size < need) {
        notef(x, fmi3Error, "fmi3SerializeFMUState: a buffer of %zu bytes, %zu needed; nothing was written", size,
              need);
        return fmi3Error;
    }
    memcpy(serializedState, FMUState, need);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    BEGIN(instance, "fmi3DeserializeFMUState", ANY_STATE);
    if (null_pointer(x, "fmi3DeserializeFMUState", FMUState, "FMUState") ||
        null_array(x, "fmi3DeserializeFMUState", serializedState, "serializedState", "size", size))
        return fmi3Error;
    NfErr e;
    NfState *s = nf_state_from_bytes((const unsigned char *)serializedState, size, 3, storable_state, &e);
    if (!s) { notef(x, fmi3Error, "fmi3DeserializeFMUState: %s", e.text); return fmi3Error; }
    *FMUState = (fmi3FMUState)s;
    return fmi3OK;
}

/* ------------------------- not supported here ------------------------- */
static fmi3Status unsupported(fmi3Instance instance, const char *fn, const char *why) {
    Inst *x = (Inst *)instance;
    if (!x) return fmi3Error;
    x->worst = fmi3OK;
    notef(x, fmi3Error, "%s is not supported by %s%s%s", fn, MODEL_IDENTIFIER, why ? ": " : "", why ? why : "");
    return fmi3Error;
}

/* A type without variables: OK for no value references (with valid arrays), else fmi3Error naming the first. */
static fmi3Status no_such_type(fmi3Instance instance, const char *fn, int allowed, const fmi3ValueReference vr[],
                               size_t nvr, const void *v, size_t nv) {
    BEGIN(instance, fn, allowed);
    if (VALUE_ARGS(fn, vr, nvr, v, nv)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    const TcVarInfo *var = vr[0] == TIME_VR ? NULL : nf_var(vr[0]);
    notef(x, fmi3Error, "%s: value reference %u%s%s%s is not a variable of this type (%s has Float64, Boolean, "
          "Int32 and String variables only); nothing was done", fn, vr[0], var || vr[0] == TIME_VR ? " (" : "",
          vr[0] == TIME_VR ? "time" : var ? var->name : "", var || vr[0] == TIME_VR ? ")" : "", MODEL_IDENTIFIER);
    return fmi3Error;
}

#define NO_TYPE(T, CT)                                                                                    \
    fmi3Status fmi3Get##T(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, CT v[], size_t nv) { \
        return no_such_type(i, "fmi3Get" #T, GET_STATES, vr, nvr, v, nv);                                 \
    }                                                                                                     \
    fmi3Status fmi3Set##T(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const CT v[],       \
                          size_t nv) {                                                                    \
        return no_such_type(i, "fmi3Set" #T, SET_STATES, vr, nvr, v, nv);                                 \
    }
NO_TYPE(Float32, fmi3Float32)
NO_TYPE(Int8, fmi3Int8)
NO_TYPE(UInt8, fmi3UInt8)
NO_TYPE(Int16, fmi3Int16)
NO_TYPE(UInt16, fmi3UInt16)
NO_TYPE(UInt32, fmi3UInt32)
NO_TYPE(Int64, fmi3Int64)
NO_TYPE(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, size_t sizes[], fmi3Binary v[],
                         size_t nv) {
    if (i && nvr && !sizes) return unsupported(i, "fmi3GetBinary", "valueSizes is a NULL pointer");
    return no_such_type(i, "fmi3GetBinary", GET_STATES, vr, nvr, v, nv);
}
fmi3Status fmi3SetBinary(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                         const fmi3Binary v[], size_t nv) {
    if (i && nvr && !sizes) return unsupported(i, "fmi3SetBinary", "valueSizes is a NULL pointer");
    return no_such_type(i, "fmi3SetBinary", SET_STATES, vr, nvr, v, nv);
}
fmi3Status fmi3GetClock(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, fmi3Clock v[]) {
    return no_such_type(i, "fmi3GetClock", GET_STATES, vr, nvr, v, nvr);
}
fmi3Status fmi3SetClock(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock v[]) {
    return no_such_type(i, "fmi3SetClock", SET_STATES, vr, nvr, v, nvr);
}

#define NOT_SUPPORTED(NAME, WHY, PARAMS) \
    fmi3Status NAME PARAMS { return unsupported(i, #NAME, WHY); }
/* ------------------------------ many steps in one call (not FMI) ------------------------------ */
#include "fmi_step_many.h"

static int set3(void *c, const unsigned *vr, size_t n, const double *v) { return fmi3SetFloat64(c, vr, n, v, n); }
static int step3(void *c, double t, double h) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    return fmi3DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last);
}
static int get3(void *c, const unsigned *vr, size_t n, double *v) { return fmi3GetFloat64(c, vr, n, v, n); }

FMI3_Export int truckcab_step_many(fmi3Instance c, const fmi3ValueReference in_vr[], size_t nin,
                                   const fmi3Float64 *inputs, size_t in_stride, const fmi3ValueReference out_vr[],
                                   size_t nout, fmi3Float64 *outputs, size_t out_stride, size_t first,
                                   size_t n, fmi3Float64 t0, fmi3Float64 h, size_t *done) {
    return tc_step_many_loop(c, set3, step3, get3, in_vr, nin, inputs, in_stride, out_vr, nout, outputs,
                             out_stride, first, n, t0, h, done);
}

#include "fmi3_unsupported.h"
