/*
 * FMI 2.0 status shim around the pythonfmu export library.
 *
 * Why this exists (measured with pythonfmu 0.7.0):
 *  - any Python exception becomes fmi2Fatal and destroys the Python instance,
 *    so a bad parameter can never be reported as fmi2Error;
 *  - every log message, errors included, is dropped unless the host turned
 *    debug logging on.
 * The shim forwards every FMI call to the pythonfmu library (loaded from the
 * same folder) and gives the host what the standard asks for:
 *  - the Python side reports a problem by logging it with status Warning or
 *    Error and returning normally; the shim returns the worst status logged
 *    during the call (so a rejected parameter gives fmi2Error);
 *  - messages with status >= Warning always reach the host's logger; OK
 *    messages only when the host enabled debug logging (and the category);
 *  - after a fatal error the instance refuses further calls instead of
 *    touching freed Python objects.
 * Written by hand: no library does this.  Headers are the FMI 2.0 standard
 * headers shipped with FMPy (fmpy/c-code).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define EXPORT __attribute__((visibility("default")))

#ifndef INNER_LIBRARY
#define INNER_LIBRARY "pythonfmu-export.so"
#endif

static struct {
    void *handle;
    fmi2GetTypesPlatformTYPE *GetTypesPlatform;
    fmi2GetVersionTYPE *GetVersion;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2DoStepTYPE *DoStep;
    fmi2GetRealStatusTYPE *GetRealStatus;
} inner;

typedef struct {
    fmi2Component c;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions mine;
    char *name;
    int logging_on;
    size_t n_categories;
    char **categories;
    fmi2Status worst;   /* worst status logged during the current call */
    int dead;           /* set after fmi2Fatal */
} Shim;

static void host_log(Shim *s, fmi2Status status, const char *category, const char *msg) {
    if (s->host.logger)
        s->host.logger(s->host.componentEnvironment, s->name, status, category, "%s", msg);
}

static int category_enabled(Shim *s, const char *category) {
    if (!s->logging_on) return 0;
    if (s->n_categories == 0) return 1;
    for (size_t i = 0; i < s->n_categories; i++)
        if (category && strcmp(category, s->categories[i]) == 0) return 1;
    return 0;
}

/* The logger handed to the pythonfmu library; componentEnvironment is our Shim. */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    (void)name;
    Shim *s = (Shim *)env;
    if (!s) return;
    if (status > s->worst) s->worst = status;
    if (status >= fmi2Warning || category_enabled(s, category))
        host_log(s, status, category, message);
}

static int load_inner(void) {
    if (inner.handle) return 1;
    Dl_info info;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) return 0;
    char path[4096];
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    size_t dir = slash ? (size_t)(slash - path + 1) : 0;
    snprintf(path + dir, sizeof path - dir, "%s", INNER_LIBRARY);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) return 0;
#define BIND(f) inner.f = (fmi2##f##TYPE *)dlsym(h, "fmi2" #f); if (!inner.f) return 0
    BIND(GetTypesPlatform); BIND(GetVersion); BIND(Instantiate); BIND(FreeInstance);
    BIND(SetupExperiment); BIND(EnterInitializationMode); BIND(ExitInitializationMode);
    BIND(Terminate); BIND(Reset); BIND(GetReal); BIND(GetInteger); BIND(GetBoolean);
    BIND(GetString); BIND(SetReal); BIND(SetInteger); BIND(SetBoolean); BIND(SetString);
    BIND(GetFMUstate); BIND(SetFMUstate); BIND(FreeFMUstate); BIND(SerializedFMUstateSize);
    BIND(SerializeFMUstate); BIND(DeSerializeFMUstate); BIND(DoStep); BIND(GetRealStatus);
#undef BIND
    inner.handle = h;
    return 1;
}

static fmi2Status finish(Shim *s, fmi2Status st) {
    if (st == fmi2Fatal) s->dead = 1;
    return st > s->worst ? st : s->worst;
}

/* Forward one call: reset the worst-status tracker, call, merge. */
#define FORWARD(c, call)                                                       \
    do {                                                                       \
        Shim *s_ = (Shim *)(c);                                                \
        if (!s_) return fmi2Error;                                             \
        if (s_->dead) {                                                        \
            host_log(s_, fmi2Fatal, "logStatusFatal",                          \
                     "instance is unusable after a fatal error; free it");     \
            return fmi2Fatal;                                                  \
        }                                                                      \
        s_->worst = fmi2OK;                                                    \
        return finish(s_, inner.call);                                         \
    } while (0)

EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
EXPORT const char *fmi2GetVersion(void) { return fmi2Version; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions) return NULL;
    Shim *s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    s->host = *functions;
    s->name = strdup(instanceName ? instanceName : "");
    s->logging_on = loggingOn;
    if (fmuType != fmi2CoSimulation) {
        host_log(s, fmi2Error, "logStatusError", "TruckCab supports co-simulation only");
        free(s->name); free(s);
        return NULL;
    }
    if (!load_inner()) {
        host_log(s, fmi2Fatal, "logStatusFatal", dlerror() ? dlerror() : "cannot load " INNER_LIBRARY);
        free(s->name); free(s);
        return NULL;
    }
    s->mine = *functions;
    s->mine.logger = shim_logger;
    s->mine.componentEnvironment = s;
    s->worst = fmi2OK;
    /* the library's own filter drops everything unless logging is on: we filter instead */
    s->c = inner.Instantiate(instanceName, fmuType, guid, resources, &s->mine, visible, fmi2True);
    if (!s->c || s->worst >= fmi2Error) {
        if (s->c) inner.FreeInstance(s->c);
        free(s->name); free(s);
        return NULL;
    }
    return (fmi2Component)s;
}

static void free_categories(Shim *s) {
    for (size_t i = 0; i < s->n_categories; i++) free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    Shim *s = (Shim *)c;
    if (!s) return;
    /* after a fatal error pythonfmu has already released its Python objects;
       freeing again would release them twice, so the inner instance is leaked */
    if (!s->dead) inner.FreeInstance(s->c);
    free_categories(s);
    free(s->name);
    free(s);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                                      const fmi2String categories[]) {
    Shim *s = (Shim *)c;
    if (!s) return fmi2Error;
    free_categories(s);
    s->logging_on = loggingOn;
    if (n > 0 && categories) {
        s->categories = (char **)calloc(n, sizeof(char *));
        if (!s->categories) return fmi2Error;
        for (size_t i = 0; i < n; i++) s->categories[i] = strdup(categories[i] ? categories[i] : "");
        s->n_categories = n;
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                                      fmi2Real start, fmi2Boolean stopDef, fmi2Real stop) {
    FORWARD(c, SetupExperiment(s_->c, tolDef, tol, start, stopDef, stop));
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD(c, EnterInitializationMode(s_->c)); }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD(c, ExitInitializationMode(s_->c)); }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { FORWARD(c, Terminate(s_->c)); }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { FORWARD(c, Reset(s_->c)); }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    FORWARD(c, GetReal(s_->c, vr, n, v));
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    FORWARD(c, GetInteger(s_->c, vr, n, v));
}
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    FORWARD(c, GetBoolean(s_->c, vr, n, v));
}
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    FORWARD(c, GetString(s_->c, vr, n, v));
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    FORWARD(c, SetReal(s_->c, vr, n, v));
}
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    FORWARD(c, SetInteger(s_->c, vr, n, v));
}
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    FORWARD(c, SetBoolean(s_->c, vr, n, v));
}
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    FORWARD(c, SetString(s_->c, vr, n, v));
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) { FORWARD(c, GetFMUstate(s_->c, state)); }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) { FORWARD(c, SetFMUstate(s_->c, state)); }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) { FORWARD(c, FreeFMUstate(s_->c, state)); }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    FORWARD(c, SerializedFMUstateSize(s_->c, state, size));
}
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    FORWARD(c, SerializeFMUstate(s_->c, state, bytes, size));
}
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate *state) {
    FORWARD(c, DeSerializeFMUstate(s_->c, bytes, size, state));
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    FORWARD(c, DoStep(s_->c, t, h, noSetPrior));
}

static fmi2Status unsupported(fmi2Component c, const char *what) {
    Shim *s = (Shim *)c;
    if (s) {
        char msg[160];
        snprintf(msg, sizeof msg, "%s is not supported by TruckCab", what);
        host_log(s, fmi2Error, "logStatusError", msg);
    }
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives (pass road_v_* instead)");
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)k; (void)v;
    return unsupported(c, "fmi2GetStatus");
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    FORWARD(c, GetRealStatus(s_->c, k, v));
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)k; (void)v;
    return unsupported(c, "fmi2GetIntegerStatus");
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)k; (void)v;
    return unsupported(c, "fmi2GetBooleanStatus");
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)k; (void)v;
    return unsupported(c, "fmi2GetStringStatus");
}
