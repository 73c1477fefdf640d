/*
 * The FMI 2.0 co-simulation state machine from a plain C host: every fmi2 function
 * in every state this host can reach, and every argument check, on a fresh instance
 * each time.  No FMI library, no Python.  Compiled by tests/test_hostile_states.py.
 *
 *   fmi2_states LIB RESOURCES_URI GUID VR_REAL_OUTPUT VR_BREAKS_INIT VALUE_BREAKS_INIT [VR,VR,...]
 *
 * LIB: the FMU's binaries/linux64/<id>.so; VR_BREAKS_INIT set to VALUE_BREAKS_INIT in
 * initialization mode makes fmi2ExitInitializationMode fail (the way to the error state).
 * Output, one line per call:
 *   CALL <function> <state> <status> <the last message logged during the call>
 *   ARG <case> <status> <message>
 * With the list of every Real output's value reference (last argument), first, in every state:
 *   OUTPUTS <state> <status> <how many of the values read are NaN> <the last message logged>
 * States: instantiated init step terminated error.  Exit 0 unless the host itself failed.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *C;
typedef unsigned int VR;
typedef int St;
typedef struct {
    void (*logger)(void *, const char *, St, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, St);
    void *componentEnvironment;
} Callbacks;

static char last[2048];
static void logger(void *env, const char *name, St status, const char *category, const char *message, ...) {
    (void)env; (void)name; (void)status; (void)category;
    va_list ap;
    va_start(ap, message);
    vsnprintf(last, sizeof last, message, ap);
    va_end(ap);
    for (char *p = last; *p; p++)
        if (*p == '\n' || *p == '\t') *p = ' ';
}
static Callbacks cb = {logger, calloc, free, NULL, NULL};

static void *lib;
static void *f(const char *name) {
    void *p = dlsym(lib, name);
    if (!p) { fprintf(stderr, "fmi2_states: %s missing\n", name); exit(2); }
    return p;
}
#define FN(T, name) ((T)f(name))

typedef C (*InstF)(const char *, int, const char *, const char *, const Callbacks *, int, int);
typedef void (*FreeF)(C);
typedef St (*LogF)(C, int, size_t, const char *const *);
typedef St (*SetupF)(C, int, double, double, int, double);
typedef St (*ModeF)(C);
typedef St (*GetRF)(C, const VR *, size_t, double *);
typedef St (*SetRF)(C, const VR *, size_t, const double *);
typedef St (*GetIF)(C, const VR *, size_t, int *);
typedef St (*SetIF)(C, const VR *, size_t, const int *);
typedef St (*GetSF)(C, const VR *, size_t, const char **);
typedef St (*SetSF)(C, const VR *, size_t, const char *const *);
typedef St (*StepF)(C, double, double, int);
typedef St (*GetStateF)(C, void **);
typedef St (*SetStateF)(C, void *);
typedef St (*SizeF)(C, void *, size_t *);
typedef St (*SerF)(C, void *, char *, size_t);
typedef St (*DeserF)(C, const char *, size_t, void **);
typedef St (*DirF)(C, const VR *, size_t, const VR *, size_t, const double *, double *);
typedef St (*DerF)(C, const VR *, size_t, const int *, const double *);
typedef St (*ODerF)(C, const VR *, size_t, const int *, double *);
typedef St (*StatusF)(C, int, void *);

static const char *lib_uri, *guid;
static VR vr_out, vr_break;
static double break_value;
static const char *STATES[] = {"instantiated", "init", "step", "terminated", "error"};

static C fresh(void) {
    C c = FN(InstF, "fmi2Instantiate")("states", 1, guid, lib_uri, &cb, 0, 0);
    if (!c) { fprintf(stderr, "fmi2_states: fmi2Instantiate failed: %s\n", last); exit(2); }
    return c;
}

/* a fresh instance in state s (index into STATES) */
static C in_state(int s) {
    C c = fresh();
    if (s == 0) return c;
    FN(SetupF, "fmi2SetupExperiment")(c, 0, 0.0, 0.0, 0, 0.0);
    FN(ModeF, "fmi2EnterInitializationMode")(c);
    if (s == 1) return c;
    if (s == 4) {
        FN(SetRF, "fmi2SetReal")(c, &vr_break, 1, &break_value);
        if (FN(ModeF, "fmi2ExitInitializationMode")(c) < 3) { fprintf(stderr, "fmi2_states: no error state\n"); exit(2); }
        return c;
    }
    FN(ModeF, "fmi2ExitInitializationMode")(c);
    if (s == 2) return c;
    FN(StepF, "fmi2DoStep")(c, 0.0, 0.001, 1);
    FN(ModeF, "fmi2Terminate")(c);
    return c;
}

static void *saved;                 /* an FMU state of the instance, for the state functions */
static char blob[1 << 20];
static size_t blob_n;

static St call(C c, const char *name) {
    double r[1] = {0};
    int i[1] = {0};
    const char *s[1] = {NULL};
    void *st = NULL;
    size_t n = 0;
    if (!strcmp(name, "fmi2SetDebugLogging")) return FN(LogF, name)(c, 0, 0, NULL);
    if (!strcmp(name, "fmi2SetupExperiment")) return FN(SetupF, name)(c, 0, 0.0, 0.0, 0, 0.0);
    if (!strcmp(name, "fmi2EnterInitializationMode") || !strcmp(name, "fmi2ExitInitializationMode") ||
        !strcmp(name, "fmi2Terminate") || !strcmp(name, "fmi2Reset") || !strcmp(name, "fmi2CancelStep"))
        return FN(ModeF, name)(c);
    if (!strcmp(name, "fmi2GetReal")) return FN(GetRF, name)(c, &vr_out, 1, r);
    if (!strcmp(name, "fmi2SetReal")) return FN(SetRF, name)(c, NULL, 0, NULL);
    if (!strcmp(name, "fmi2GetInteger")) return FN(GetIF, name)(c, NULL, 0, i);
    if (!strcmp(name, "fmi2SetInteger")) return FN(SetIF, name)(c, NULL, 0, NULL);
    if (!strcmp(name, "fmi2GetBoolean")) return FN(GetIF, name)(c, NULL, 0, i);
    if (!strcmp(name, "fmi2SetBoolean")) return FN(SetIF, name)(c, NULL, 0, NULL);
    if (!strcmp(name, "fmi2GetString")) return FN(GetSF, name)(c, NULL, 0, s);
    if (!strcmp(name, "fmi2SetString")) return FN(SetSF, name)(c, NULL, 0, NULL);
    if (!strcmp(name, "fmi2DoStep")) return FN(StepF, name)(c, 0.0, 0.001, 1);
    if (!strcmp(name, "fmi2GetFMUstate")) {
        St x = FN(GetStateF, name)(c, &st);
        if (st) FN(GetStateF, "fmi2FreeFMUstate")(c, &st);
        return x;
    }
    if (!strcmp(name, "fmi2SetFMUstate")) return FN(SetStateF, name)(c, saved);
    if (!strcmp(name, "fmi2FreeFMUstate")) return FN(GetStateF, name)(c, &st);      /* *state NULL: ignored */
    if (!strcmp(name, "fmi2SerializedFMUstateSize")) return FN(SizeF, name)(c, saved, &n);
    if (!strcmp(name, "fmi2SerializeFMUstate")) return FN(SerF, name)(c, saved, blob, sizeof blob);
    if (!strcmp(name, "fmi2DeSerializeFMUstate")) {
        St x = FN(DeserF, name)(c, blob, blob_n, &st);
        if (st) FN(GetStateF, "fmi2FreeFMUstate")(c, &st);
        return x;
    }
    if (!strcmp(name, "fmi2GetDirectionalDerivative")) return FN(DirF, name)(c, NULL, 0, NULL, 0, NULL, NULL);
    if (!strcmp(name, "fmi2SetRealInputDerivatives")) return FN(DerF, name)(c, NULL, 0, NULL, NULL);
    if (!strcmp(name, "fmi2GetRealOutputDerivatives")) return FN(ODerF, name)(c, NULL, 0, NULL, NULL);
    if (!strcmp(name, "fmi2GetRealStatus")) return FN(StatusF, name)(c, 2, r);         /* fmi2LastSuccessfulTime */
    if (!strcmp(name, "fmi2GetStatus") || !strcmp(name, "fmi2GetIntegerStatus") ||
        !strcmp(name, "fmi2GetBooleanStatus") || !strcmp(name, "fmi2GetStringStatus"))
        return FN(StatusF, name)(c, 0, i);
    fprintf(stderr, "fmi2_states: unknown function %s\n", name);
    exit(2);
}

static const char *FUNCS[] = {
    "fmi2SetDebugLogging", "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
    "fmi2Terminate", "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
    "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2DoStep", "fmi2GetFMUstate",
    "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus",
    "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus"};

static void arg(const char *what, St s) { printf("ARG %s %d %s\n", what, s, last); last[0] = 0; }

/* fmi2GetReal of every output (comma-separated value references) in every state, NaN counted */
static void read_outputs(const char *list) {
    VR vrs[512];
    double vals[512];
    size_t n = 0;
    for (const char *p = list; *p && n < 512; n++) {
        char *end;
        vrs[n] = (VR)strtoul(p, &end, 10);
        p = *end == ',' ? end + 1 : end;
    }
    for (int s = 0; s < 5; s++) {
        C c = in_state(s);
        for (size_t k = 0; k < n; k++) vals[k] = 0.0;
        last[0] = 0;
        St st = FN(GetRF, "fmi2GetReal")(c, vrs, n, vals);
        int nan = 0;
        for (size_t k = 0; k < n; k++) nan += isnan(vals[k]) != 0;
        printf("OUTPUTS %s %d %d %s\n", STATES[s], st, nan, last);
        FN(FreeF, "fmi2FreeInstance")(c);
    }
}

int main(int argc, char **argv) {
    if (argc != 7 && argc != 8) {
        fprintf(stderr, "usage: fmi2_states LIB URI GUID VR_OUT VR_BREAK VALUE [VR,VR,...]\n");
        return 2;
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "fmi2_states: %s\n", dlerror()); return 2; }
    lib_uri = argv[2];
    guid = argv[3];
    vr_out = (VR)strtoul(argv[4], NULL, 10);
    vr_break = (VR)strtoul(argv[5], NULL, 10);
    break_value = strtod(argv[6], NULL);
    FreeF free_instance = FN(FreeF, "fmi2FreeInstance");
    if (argc == 8) read_outputs(argv[7]);

    for (size_t k = 0; k < sizeof FUNCS / sizeof *FUNCS; k++) {
        for (int s = 0; s < 5; s++) {
            C c = fresh();                       /* a state and its bytes, taken in state instantiated */
            FN(GetStateF, "fmi2GetFMUstate")(c, &saved);
            size_t n = 0;
            FN(SizeF, "fmi2SerializedFMUstateSize")(c, saved, &n);
            blob_n = n < sizeof blob ? n : sizeof blob;
            FN(SerF, "fmi2SerializeFMUstate")(c, saved, blob, blob_n);
            FN(GetStateF, "fmi2FreeFMUstate")(c, &saved);
            free_instance(c);
            c = in_state(s);
            FN(DeserF, "fmi2DeSerializeFMUstate")(c, blob, blob_n, &saved);   /* allowed in every live state */
            last[0] = 0;
            St st = call(c, FUNCS[k]);
            printf("CALL %s %s %d %s\n", FUNCS[k], STATES[s], st, last);
            if (saved) FN(GetStateF, "fmi2FreeFMUstate")(c, &saved);
            saved = NULL;
            free_instance(c);
        }
    }

    /* arguments the standard does not allow */
    C c = in_state(2);
    double v = 0.0;
    int iv = 0;
    const char *sv = NULL;
    arg("GetReal_vr_NULL", FN(GetRF, "fmi2GetReal")(c, NULL, 1, &v));
    arg("GetReal_value_NULL", FN(GetRF, "fmi2GetReal")(c, &vr_out, 1, NULL));
    arg("SetReal_vr_NULL", FN(SetRF, "fmi2SetReal")(c, NULL, 1, &v));
    arg("SetReal_value_NULL", FN(SetRF, "fmi2SetReal")(c, &vr_break, 1, NULL));
    arg("GetInteger_value_NULL", FN(GetIF, "fmi2GetInteger")(c, &vr_out, 1, NULL));
    arg("SetInteger_vr_NULL", FN(SetIF, "fmi2SetInteger")(c, NULL, 1, &iv));
    arg("GetBoolean_vr_NULL", FN(GetIF, "fmi2GetBoolean")(c, NULL, 1, &iv));
    arg("SetBoolean_value_NULL", FN(SetIF, "fmi2SetBoolean")(c, &vr_out, 1, NULL));
    arg("GetString_value_NULL", FN(GetSF, "fmi2GetString")(c, &vr_out, 1, NULL));
    arg("SetString_value_NULL", FN(SetSF, "fmi2SetString")(c, &vr_out, 1, NULL));
    arg("SetString_item_NULL", FN(SetSF, "fmi2SetString")(c, &vr_out, 1, &sv));
    arg("DoStep_h_negative", FN(StepF, "fmi2DoStep")(c, 0.0, -0.001, 1));
    arg("DoStep_h_zero", FN(StepF, "fmi2DoStep")(c, 0.0, 0.0, 1));
    arg("DoStep_h_nan", FN(StepF, "fmi2DoStep")(c, 0.0, NAN, 1));
    arg("DoStep_t_inf", FN(StepF, "fmi2DoStep")(c, INFINITY, 0.001, 1));
    arg("GetFMUstate_NULL", FN(GetStateF, "fmi2GetFMUstate")(c, NULL));
    arg("SetFMUstate_NULL", FN(SetStateF, "fmi2SetFMUstate")(c, NULL));
    arg("FreeFMUstate_NULL", FN(GetStateF, "fmi2FreeFMUstate")(c, NULL));
    arg("SerializedFMUstateSize_state_NULL", FN(SizeF, "fmi2SerializedFMUstateSize")(c, NULL, (size_t *)&v));
    void *st = NULL;
    FN(GetStateF, "fmi2GetFMUstate")(c, &st);
    arg("SerializedFMUstateSize_size_NULL", FN(SizeF, "fmi2SerializedFMUstateSize")(c, st, NULL));
    arg("SerializeFMUstate_bytes_NULL", FN(SerF, "fmi2SerializeFMUstate")(c, st, NULL, 10));
    arg("DeSerializeFMUstate_bytes_NULL", FN(DeserF, "fmi2DeSerializeFMUstate")(c, NULL, 10, &st));
    arg("DeSerializeFMUstate_state_NULL", FN(DeserF, "fmi2DeSerializeFMUstate")(c, blob, blob_n, NULL));
    FN(GetStateF, "fmi2FreeFMUstate")(c, &st);
    arg("SetDebugLogging_categories_NULL", FN(LogF, "fmi2SetDebugLogging")(c, 1, 2, NULL));
    arg("GetRealStatus_value_NULL", FN(StatusF, "fmi2GetRealStatus")(c, 2, NULL));
    arg("after_the_bad_arguments_DoStep", FN(StepF, "fmi2DoStep")(c, 0.0, 0.001, 1));   /* nothing changed */
    free_instance(c);
    C c0 = in_state(0);
    arg("SetupExperiment_start_nan", FN(SetupF, "fmi2SetupExperiment")(c0, 0, 0.0, NAN, 0, 0.0));
    arg("SetupExperiment_stop_before_start", FN(SetupF, "fmi2SetupExperiment")(c0, 0, 0.0, 1.0, 1, 0.5));
    arg("SetupExperiment_tolerance_negative", FN(SetupF, "fmi2SetupExperiment")(c0, 1, -1e-6, 0.0, 0, 0.0));
    free_instance(c0);
    /* NULL component: every function returns fmi2Error and does not crash */
    St worst_null = 3;
    for (size_t k = 0; k < sizeof FUNCS / sizeof *FUNCS; k++) {
        St x = call(NULL, FUNCS[k]);
        if (x != 3) { worst_null = x; printf("ARG NULL_component_%s %d\n", FUNCS[k], x); }
    }
    printf("ARG NULL_component_all %d ok\n", worst_null);
    free_instance(NULL);
    C none = FN(InstF, "fmi2Instantiate")(NULL, 1, guid, lib_uri, &cb, 0, 0);
    printf("ARG Instantiate_name_NULL %d %s\n", none ? 0 : 3, last);
    none = FN(InstF, "fmi2Instantiate")("x", 1, NULL, lib_uri, &cb, 0, 0);
    printf("ARG Instantiate_guid_NULL %d %s\n", none ? 0 : 3, last);
    none = FN(InstF, "fmi2Instantiate")("x", 1, guid, lib_uri, NULL, 0, 0);
    printf("ARG Instantiate_callbacks_NULL %d\n", none ? 0 : 3);
    none = FN(InstF, "fmi2Instantiate")("x", 0, guid, lib_uri, &cb, 0, 0);
    printf("ARG Instantiate_model_exchange %d %s\n", none ? 0 : 3, last);
    return 0;
}
