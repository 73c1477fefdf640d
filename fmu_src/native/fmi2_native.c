/*
 * FMI 2.0 co-simulation front of the native TruckCab.fmu (dist/native/TruckCab.fmu): the fmi2*
 * functions over the C model core (tc_model.h).  No Python anywhere: the binary needs only the C
 * runtime (libc, libm).  Written by hand (no library provides an FMI front for a given core);
 * only the FMI 2.0 standard headers (shipped with FMPy, fmpy/c-code) are used.
 *
 * What it guarantees, as the Python FMU's fmi2_bridge.c does:
 *  - The co-simulation state machine of the standard (section 4.2.4): instantiated ->
 *    initialization mode -> step mode -> terminated, plus error and fatal.  A function called in a
 *    state the standard does not list for it returns fmi2Error with one message naming the
 *    function, the state and the states it is allowed in, and changes nothing.
 *  - Every argument checked before the model sees it: the instance, NULL arrays with n > 0, value
 *    references (known, of the call's type, settable), times and step sizes finite (a step > 0),
 *    the GUID equal to the model description's (TC_GUID, compiled in; a mismatch names both).
 *  - A bad value (out of the range the model description declares, an unknown suspension, a
 *    non-finite input, a string that is not UTF-8) is fmi2Error with one log line naming the
 *    variable and its range, and nothing of the batch is set.
 *  - The outputs can be read in initialization mode (the static equilibrium for the parameters and
 *    inputs set so far: what the first step starts from); an output that is not finite is
 *    fmi2Error, never a NaN with status OK; after a step every output is checked finite.
 *  - A failure while computing (initialization, a step) puts the instance in the error state, from
 *    which fmi2Reset, fmi2SetFMUstate, the getters and fmi2FreeInstance lead on.
 *  - FMU state get/set/free/serialize/deserialize of the whole state (the core's image with this
 *    front's header: state-machine state, start time, time); several instances per process.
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

#include "fmi2Functions.h"
#include "fmi_native_common.h"
#include "fmi2_states.h"          /* the FMI 2.0 state machine: shared with the Python FMU's fmi2_bridge.c */

/* TC_GUID: the model description's guid, written by the build beside the sources
   (harness/native.py), so that the sources in the FMU's sources/ compile alone */
#ifndef TC_GUID
#include "fmu_guid.h"
#endif

#if defined(__GNUC__)
#define UNUSED __attribute__((unused))
#else
#define UNUSED
#endif


/* A state an FMU state may carry (what fmi2GetFMUstate can have been called in). */
static int storable_state(int s) { return s == S_INSTANTIATED || s == S_INIT || s == S_STEP || s == S_FAILED ||
                                          s == S_TERMINATED || s == S_ERROR; }

typedef struct {
    int state;
    fmi2CallbackFunctions host;
    char *name;
    FlCategories log;                /* fmi2SetDebugLogging's */
    fmi2Status worst;                /* worst status logged during the current call */
    double start_time, last_time;    /* fmi2SetupExperiment's start; fmi2LastSuccessfulTime */
    TcModel *m;
} Inst;

/* ------------------------------ logging ------------------------------ */
/* Warnings and errors always reach the host's logger; OK messages with debug logging on. */
static void report(Inst *x, fmi2Status status, const char *msg) {
    if (status > x->worst) x->worst = status;
    const char *cat = fl_status_category(status);
    if (x->host.logger && (status >= fmi2Warning || fl_category_on(&x->log, cat)))
        x->host.logger(x->host.componentEnvironment, x->name ? x->name : "", status, cat, "%s", msg);
}

static void reportf(Inst *x, fmi2Status status, const char *fmt, ...)
    NF_PRINTF(3, 4)
    ;
static void reportf(Inst *x, fmi2Status status, const char *fmt, ...) {
    char msg[1200];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    report(x, status, msg);
}

/* The call is not allowed in the current state: fmi2Error, nothing changes. */
static int refused_in_state(Inst *x, const char *fn, int allowed) {
    if (x->state & allowed) return 0;
    char list[300];
    fl_state_list(list, sizeof list, allowed, S_INSTANTIATED, S_FATAL, state_name);
    reportf(x, fmi2Error, "%s is not allowed in state %s (the FMI 2.0 standard allows it in: %s); nothing was done",
            fn, state_name(x->state), list);
    return 1;
}

static int bad_arg(Inst *x, int bad, const char *fn, const char *what) {
    if (bad) reportf(x, fmi2Error, "%s: %s; nothing was done", fn, what);
    return bad;
}

/* n > 0 with a NULL array */
static int null_array(Inst *x, const char *fn, const void *a, const char *name, size_t n) {
    if (n == 0 || a) return 0;
    reportf(x, fmi2Error, "%s: %s[] is NULL with n = %zu; nothing was done", fn, name, n);
    return 1;
}

/* Entry of every call on an instance: after fatal only fmi2FreeInstance works. */
#define BEGIN(c, FN, ALLOWED)                                                                           \
    Inst *x = (Inst *)(c);                                                                              \
    if (!x) return fmi2Error;                                                                           \
    x->worst = fmi2OK;                                                                                  \
    if (x->state == S_FATAL) {                                                                          \
        reportf(x, fmi2Fatal, "%s: the instance is unusable after a fatal error; free it", FN);         \
        return fmi2Fatal;                                                                               \
    }                                                                                                   \
    if (refused_in_state(x, FN, ALLOWED)) return fmi2Error

static int phase(const Inst *x) { return x->state & (S_INSTANTIATED | S_INIT) ? NF_BEFORE_INIT : NF_AFTER_INIT; }

static void free_inst(Inst *x) {
    if (x->m) tc_free(x->m);
    fl_categories_free(&x->log);
    free(x->name);
    free(x);
}

/* ----------------------------- the API ------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              UNUSED fmi2String resources, const fmi2CallbackFunctions *functions,
                              UNUSED fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions) return NULL;                  /* no logger to say why: the standard requires the functions */
    Inst *x = (Inst *)calloc(1, sizeof(Inst));
    if (!x) return NULL;
    x->state = S_INSTANTIATED;
    x->host = *functions;
    x->name = fl_strdup(instanceName ? instanceName : "");
    x->log.on = loggingOn;
    if (!x->name) { free(x); return NULL; }
    if (!instanceName || !*instanceName)
        reportf(x, fmi2Error, "fmi2Instantiate: instanceName is %s: the FMI 2.0 standard requires a non-empty string",
                instanceName ? "empty" : "a NULL pointer");
    else if (!guid)
        reportf(x, fmi2Error, "fmi2Instantiate: fmuGUID is a NULL pointer; this FMU's guid is %s", TC_GUID);
    else if (strcmp(guid, TC_GUID) != 0)
        reportf(x, fmi2Error, "fmi2Instantiate: fmuGUID \"%s\" is not this binary's guid \"%s\": the model "
                "description and the binary are of different builds", guid, TC_GUID);
    else if (fmuType != fmi2CoSimulation)
        reportf(x, fmi2Error, "fmi2Instantiate: %s supports co-simulation only (fmuType = %d)", MODEL_IDENTIFIER,
                (int)fmuType);
    else if (!(x->m = tc_new()))
        reportf(x, fmi2Error, "fmi2Instantiate: out of memory");
    if (x->worst >= fmi2Error) { free_inst(x); return NULL; }
    return (fmi2Component)x;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c) free_inst((Inst *)c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    BEGIN(c, "fmi2SetDebugLogging", A_LIVE);
    if (null_array(x, "fmi2SetDebugLogging", categories, "categories", n)) return fmi2Error;
    for (size_t i = 0; i < n; i++)
        if (!categories[i]) {
            reportf(x, fmi2Error, "fmi2SetDebugLogging: categories[%zu] is a NULL pointer; nothing was done", i);
            return fmi2Error;
        }
    if (!fl_categories_set(&x->log, loggingOn, n, categories)) {
        report(x, fmi2Error, "fmi2SetDebugLogging: out of memory");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) {
    BEGIN(c, "fmi2SetupExperiment", A_SETUP);
    char what[200];
    if (!isfinite(start)) {
        snprintf(what, sizeof what, "startTime = %g: must be finite", start);
        return bad_arg(x, 1, "fmi2SetupExperiment", what), fmi2Error;
    }
    if (stopDef && !(isfinite(stop) && stop >= start)) {
        snprintf(what, sizeof what, "stopTime = %g: must be finite and >= startTime = %g", stop, start);
        return bad_arg(x, 1, "fmi2SetupExperiment", what), fmi2Error;
    }
    if (tolDef && !(isfinite(tol) && tol > 0)) {
        snprintf(what, sizeof what, "tolerance = %g: must be finite and > 0", tol);
        return bad_arg(x, 1, "fmi2SetupExperiment", what), fmi2Error;
    }
    x->start_time = x->last_time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(c, "fmi2EnterInitializationMode", A_ENTER_INIT);
    x->state = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(c, "fmi2ExitInitializationMode", A_EXIT_INIT);
    NfErr e = {""};
    int r = tc_initialize(x->m, x->start_time, e.text, sizeof e.text);
    if (r < 0) {
        reportf(x, fmi2Error, "fmi2ExitInitializationMode: %s", e.text);
        x->state = S_ERROR;
        return fmi2Error;
    }
    if (r > 0) reportf(x, fmi2Warning, "fmi2ExitInitializationMode: %s", e.text);
    if (!nf_outputs_finite(x->m, &e)) {
        reportf(x, fmi2Error, "fmi2ExitInitializationMode: %s", e.text);
        x->state = S_ERROR;
        return fmi2Error;
    }
    x->state = S_STEP;
    x->last_time = x->start_time;
    return x->worst;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(c, "fmi2Terminate", A_TERMINATE);
    x->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(c, "fmi2Reset", A_LIVE);
    tc_reset(x->m);
    x->state = S_INSTANTIATED;
    x->start_time = x->last_time = 0.0;
    return fmi2OK;
}

/* ------------------------- typed getters/setters ------------------------ */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    BEGIN(c, "fmi2GetReal", A_GET);
    if (null_array(x, "fmi2GetReal", vr, "vr", n) || null_array(x, "fmi2GetReal", v, "value", n)) return fmi2Error;
    NfErr e;
    if (!nf_get_reals(x->m, vr, n, v, "Real", &e)) {
        reportf(x, fmi2Error, "fmi2GetReal: %s", e.text);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    BEGIN(c, "fmi2SetReal", A_SET);
    if (null_array(x, "fmi2SetReal", vr, "vr", n) || null_array(x, "fmi2SetReal", v, "value", n)) return fmi2Error;
    NfErr e;
    if (!nf_set_reals(x->m, phase(x), vr, n, v, "Real", &e)) {
        reportf(x, fmi2Error, "fmi2SetReal: %s", e.text);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    BEGIN(c, "fmi2GetInteger", A_GET);
    if (null_array(x, "fmi2GetInteger", vr, "vr", n) || null_array(x, "fmi2GetInteger", v, "value", n))
        return fmi2Error;
    NfErr e;
    if (!nf_all_readable(vr, n, "Integer", "Integer", &e)) {
        reportf(x, fmi2Error, "fmi2GetInteger: %s", e.text);
        return fmi2Error;
    }
    for (size_t i = 0; i < n; i++) v[i] = nf_get_integer(x->m, vr[i]);
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    BEGIN(c, "fmi2SetInteger", A_SET);
    if (null_array(x, "fmi2SetInteger", vr, "vr", n) || null_array(x, "fmi2SetInteger", v, "value", n))
        return fmi2Error;
    NfErr e;
    if (!nf_set_integers(x->m, phase(x), vr, n, v, "Integer", &e)) {
        reportf(x, fmi2Error, "fmi2SetInteger: %s", e.text);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    BEGIN(c, "fmi2GetBoolean", A_GET);
    if (null_array(x, "fmi2GetBoolean", vr, "vr", n) || null_array(x, "fmi2GetBoolean", v, "value", n))
        return fmi2Error;
    NfErr e;
    if (!nf_all_readable(vr, n, "Boolean", "Boolean", &e)) {
        reportf(x, fmi2Error, "fmi2GetBoolean: %s", e.text);
        return fmi2Error;
    }
    for (size_t i = 0; i < n; i++) v[i] = nf_get_boolean(x->m, vr[i]) ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    BEGIN(c, "fmi2SetBoolean", A_SET);
    if (null_array(x, "fmi2SetBoolean", vr, "vr", n) || null_array(x, "fmi2SetBoolean", v, "value", n))
        return fmi2Error;
    int small[64], *b = n <= 64 ? small : (int *)malloc(n * sizeof(int));
    if (!b) { report(x, fmi2Error, "fmi2SetBoolean: out of memory"); return fmi2Error; }
    for (size_t i = 0; i < n; i++) b[i] = v[i] != fmi2False;
    NfErr e;
    int ok = nf_set_booleans(x->m, phase(x), vr, n, b, "Boolean", &e);
    if (b != small) free(b);
    if (!ok) { reportf(x, fmi2Error, "fmi2SetBoolean: %s", e.text); return fmi2Error; }
    return fmi2OK;
}

/* The strings point into the core's own storage: valid until the variable is set again. */
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    BEGIN(c, "fmi2GetString", A_GET);
    if (null_array(x, "fmi2GetString", vr, "vr", n) || null_array(x, "fmi2GetString", v, "value", n))
        return fmi2Error;
    NfErr e;
    if (!nf_all_readable(vr, n, "String", "String", &e)) {
        reportf(x, fmi2Error, "fmi2GetString: %s", e.text);
        return fmi2Error;
    }
    for (size_t i = 0; i < n; i++) v[i] = tc_get_string(x->m, vr[i]);
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    BEGIN(c, "fmi2SetString", A_SET);
    if (null_array(x, "fmi2SetString", vr, "vr", n) || null_array(x, "fmi2SetString", v, "value", n))
        return fmi2Error;
    NfErr e;
    if (!nf_set_strings(x->m, phase(x), vr, n, v, "String", &e)) {
        reportf(x, fmi2Error, "fmi2SetString: %s", e.text);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, UNUSED fmi2Boolean noSetPrior) {
    BEGIN(c, "fmi2DoStep", A_DO_STEP);
    char what[200];
    if (!isfinite(t)) {
        snprintf(what, sizeof what, "currentCommunicationPoint = %g: must be finite", t);
        return bad_arg(x, 1, "fmi2DoStep", what), fmi2Error;
    }
    if (!(isfinite(h) && h > 0)) {
        snprintf(what, sizeof what, "communication step size = %g s: must be > 0 and finite", h);
        return bad_arg(x, 1, "fmi2DoStep", what), fmi2Error;
    }
    NfErr e = {""};
    if (tc_step(x->m, t, h, e.text, sizeof e.text) != 0 || !nf_outputs_finite(x->m, &e)) {
        reportf(x, fmi2Error, "fmi2DoStep: %s", e.text);
        x->state = S_ERROR;
        return fmi2Error;
    }
    x->last_time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN(c, "fmi2CancelStep", 0);            /* only while a step is in progress: never here */
    return fmi2Error;
}

/* ------------------------------ FMU state ----------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    BEGIN(c, "fmi2GetFMUstate", A_LIVE);
    if (bad_arg(x, !state, "fmi2GetFMUstate", "FMUstate is a NULL pointer")) return fmi2Error;
    NfErr e;
    NfState *s = nf_state_get(x->m, 2, x->state, x->start_time, x->last_time, &e);
    if (!s) { reportf(x, fmi2Error, "fmi2GetFMUstate: %s", e.text); return fmi2Error; }
    free(*state);                             /* a state given back is overwritten (NULL: a new one) */
    *state = (fmi2FMUstate)s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    BEGIN(c, "fmi2SetFMUstate", A_LIVE);
    if (bad_arg(x, !state, "fmi2SetFMUstate", "FMUstate is a NULL pointer")) return fmi2Error;
    const NfState *s = (const NfState *)state;
    NfErr e;
    if (!nf_header_ok(&s->h, nf_state_bytes(s), 2, storable_state, &e) || !nf_state_set(x->m, s, &e)) {
        reportf(x, fmi2Error, "fmi2SetFMUstate: %s; the instance is unchanged", e.text);
        return fmi2Error;
    }
    x->state = s->h.fmi_state;
    x->start_time = s->h.start_time;
    x->last_time = s->h.time;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    BEGIN(c, "fmi2FreeFMUstate", A_LIVE);
    if (bad_arg(x, !state, "fmi2FreeFMUstate", "FMUstate is a NULL pointer")) return fmi2Error;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    BEGIN(c, "fmi2SerializedFMUstateSize", A_LIVE);
    if (bad_arg(x, !state, "fmi2SerializedFMUstateSize", "FMUstate is a NULL pointer") ||
        bad_arg(x, !size, "fmi2SerializedFMUstateSize", "size is a NULL pointer"))
        return fmi2Error;
    *size = nf_state_bytes((const NfState *)state);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    BEGIN(c, "fmi2SerializeFMUstate", A_LIVE);
    if (bad_arg(x, !state, "fmi2SerializeFMUstate", "FMUstate is a NULL pointer") ||
        null_array(x, "fmi2SerializeFMUstate", bytes, "serializedState", size))
        return fmi2Error;
    size_t need = nf_state_bytes((const NfState *)state);
    if (size < need) {
        reportf(x, fmi2Error, "fmi2SerializeFMUstate: a buffer of %zu bytes, %zu needed; nothing was written",
                size, need);
        return fmi2Error;
    }
    memcpy(bytes, state, need);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    BEGIN(c, "fmi2DeSerializeFMUstate", A_LIVE);
    if (bad_arg(x, !state, "fmi2DeSerializeFMUstate", "FMUstate is a NULL pointer") ||
        null_array(x, "fmi2DeSerializeFMUstate", bytes, "serializedState", size))
        return fmi2Error;
    NfErr e;
    NfState *s = nf_state_from_bytes((const unsigned char *)bytes, size, 2, storable_state, &e);
    if (!s) { reportf(x, fmi2Error, "fmi2DeSerializeFMUstate: %s", e.text); return fmi2Error; }
    *state = (fmi2FMUstate)s;
    return fmi2OK;
}

/* ------------------------ not supported / status ----------------------- */
static fmi2Status unsupported(fmi2Component c, const char *fn, int allowed, const char *why) {
    BEGIN(c, fn, allowed);
    reportf(x, fmi2Error, "%s is not supported by %s%s%s", fn, MODEL_IDENTIFIER, why ? ": " : "", why ? why : "");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, UNUSED const fmi2ValueReference u[], UNUSED size_t nu,
                                        UNUSED const fmi2ValueReference z[], UNUSED size_t nz,
                                        UNUSED const fmi2Real dv[], UNUSED fmi2Real dz[]) {
    return unsupported(c, "fmi2GetDirectionalDerivative", A_GET, "providesDirectionalDerivative is false");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, UNUSED const fmi2ValueReference vr[], UNUSED size_t n,
                                       UNUSED const fmi2Integer order[], UNUSED const fmi2Real value[]) {
    return unsupported(c, "fmi2SetRealInputDerivatives", A_INPUT_DER, "pass road_v_* instead");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, UNUSED const fmi2ValueReference vr[], UNUSED size_t n,
                                        UNUSED const fmi2Integer order[], UNUSED fmi2Real value[]) {
    return unsupported(c, "fmi2GetRealOutputDerivatives", A_OUTPUT_DER, "maxOutputDerivativeOrder is 0");
}
fmi2Status fmi2GetStatus(fmi2Component c, UNUSED const fmi2StatusKind k, UNUSED fmi2Status *v) {
    return unsupported(c, "fmi2GetStatus", A_STATUS, "fmi2DoStep never returns fmi2Pending");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, UNUSED const fmi2StatusKind k, UNUSED fmi2Integer *v) {
    return unsupported(c, "fmi2GetIntegerStatus", A_STATUS, NULL);
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, UNUSED const fmi2StatusKind k, UNUSED fmi2Boolean *v) {
    return unsupported(c, "fmi2GetBooleanStatus", A_STATUS, "fmi2DoStep is synchronous and never terminates early");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, UNUSED const fmi2StatusKind k, UNUSED fmi2String *v) {
    return unsupported(c, "fmi2GetStringStatus", A_STATUS, NULL);
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    BEGIN(c, "fmi2GetRealStatus", A_STATUS);
    if (bad_arg(x, !v, "fmi2GetRealStatus", "value is a NULL pointer")) return fmi2Error;
    if (k != fmi2LastSuccessfulTime)
        return unsupported(c, "fmi2GetRealStatus", A_STATUS, "only fmi2LastSuccessfulTime is");
    *v = x->last_time;
    return fmi2OK;
}

/* ------------------------------ many steps in one call (not FMI) ------------------------------ */
#include "fmi_step_many.h"

static int set2(void *c, const unsigned *vr, size_t n, const double *v) { return fmi2SetReal(c, vr, n, v); }
static int step2(void *c, double t, double h) { return fmi2DoStep(c, t, h, fmi2True); }
static int get2(void *c, const unsigned *vr, size_t n, double *v) { return fmi2GetReal(c, vr, n, v); }

FMI2_Export int truckcab_step_many(fmi2Component c, const fmi2ValueReference in_vr[], size_t nin,
                                   const fmi2Real *inputs, size_t in_stride, const fmi2ValueReference out_vr[],
                                   size_t nout, fmi2Real *outputs, size_t out_stride, size_t first,
                                   size_t n, fmi2Real t0, fmi2Real h, size_t *done) {
    return tc_step_many_loop(c, set2, step2, get2, in_vr, nin, inputs, in_stride, out_vr, nout, outputs,
                             out_stride, first, n, t0, h, done);
}
