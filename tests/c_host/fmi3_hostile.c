/*
 * A hostile FMI 3.0 co-simulation host in plain C: every function called with the arguments
 * the standard forbids (NULL pointers, NULL arrays with counts > 0, nValues != nValueReferences,
 * counts beyond any array, zero/negative/NaN/infinite times and step sizes, unknown and
 * mistyped value references, unknown log categories, FMU states that are NULL, garbage, freed
 * or freed twice, a freed or garbage instance, a wrong or NULL instantiation token), in each
 * state it can reach.  No FMI library, no Python.  Compiled by tests/test_hostile_fmu_api.py.
 *
 *   fmi3_hostile LIB RESOURCE_PATH TOKEN VR_FLOAT64 VR_STRING
 *
 * Output, one line per call:  CASE <state> <name> <status> <the last message logged>
 * (status 3 = fmi3Error; for an instantiation 0 means an instance was returned, 3 NULL).
 * The last line is END: a host killed by a signal (SIGSEGV) never prints it.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

static char last[4096];
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)status; (void)category;
    snprintf(last, sizeof last, "%s", message ? message : "");
    for (char *p = last; *p; p++)
        if (*p == '\n' || *p == '\t') *p = ' ';
}

static void *lib;
static void *f(const char *name) {
    void *p = dlsym(lib, name);
    if (!p) { fprintf(stderr, "fmi3_hostile: %s missing\n", name); exit(2); }
    return p;
}
#define FN(T) ((fmi3##T##TYPE *)f("fmi3" #T))

static const char *res, *token, *state_name = "none";
static fmi3ValueReference vr_f, vr_s;

static void out(const char *name, int status) {
    printf("CASE %s %s %d %s\n", state_name, name, status, last);
    fflush(stdout);
    last[0] = 0;
}

static fmi3Instance make(const char *name, const char *tok, const char *path, fmi3LogMessageCallback log) {
    return FN(InstantiateCoSimulation)(name, tok, path, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
                                        log, NULL);
}

/* a fresh instance in state s: 0 Instantiated, 1 Initialization Mode, 2 Step Mode, 3 Terminated */
static fmi3Instance in_state(int s) {
    static const char *const names[] = {"instantiated", "init", "step", "terminated"};
    fmi3Instance c = make("hostile", token, res, logger);
    if (!c) { fprintf(stderr, "fmi3_hostile: instantiation failed: %s\n", last); exit(2); }
    state_name = names[s];
    if (s >= 1) FN(EnterInitializationMode)(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    if (s >= 2) FN(ExitInitializationMode)(c);
    if (s >= 3) FN(Terminate)(c);
    last[0] = 0;
    return c;
}

static void bad_calls(fmi3Instance c) {
    fmi3Float64 v[2] = {0.0, 0.0};
    fmi3Int32 iv[1] = {0};
    fmi3String sv[1] = {NULL};
    fmi3Boolean b1 = 0, b2 = 0, b3 = 0;
    fmi3Float64 lt = 0.0;
    fmi3ValueReference unknown = 999999, two[2] = {vr_f, vr_f};
    size_t sizes[1] = {0};
    fmi3Binary bins[1] = {NULL};
    fmi3Clock clk[1] = {0};
    out("GetFloat64_vr_NULL", FN(GetFloat64)(c, NULL, 1, v, 1));
    out("GetFloat64_values_NULL", FN(GetFloat64)(c, &vr_f, 1, NULL, 1));
    out("GetFloat64_nValues_mismatch", FN(GetFloat64)(c, two, 2, v, 1));
    out("GetFloat64_n_huge", FN(GetFloat64)(c, &vr_f, SIZE_MAX, v, SIZE_MAX));
    out("GetFloat64_vr_unknown", FN(GetFloat64)(c, &unknown, 1, v, 1));
    out("GetFloat64_vr_string", FN(GetFloat64)(c, &vr_s, 1, v, 1));
    out("GetInt32_vr_float64", FN(GetInt32)(c, &vr_f, 1, iv, 1));
    out("GetString_values_NULL", FN(GetString)(c, &vr_s, 1, NULL, 1));
    out("SetFloat64_vr_NULL", FN(SetFloat64)(c, NULL, 1, v, 1));
    out("SetFloat64_values_NULL", FN(SetFloat64)(c, &vr_f, 1, NULL, 1));
    out("SetFloat64_vr_unknown", FN(SetFloat64)(c, &unknown, 1, v, 1));
    out("SetFloat64_vr_string", FN(SetFloat64)(c, &vr_s, 1, v, 1));
    out("SetString_item_NULL", FN(SetString)(c, &vr_s, 1, sv, 1));
    out("SetInt32_vr_NULL", FN(SetInt32)(c, NULL, 1, iv, 1));
    out("SetBoolean_values_NULL", FN(SetBoolean)(c, &vr_f, 1, NULL, 1));
    out("GetFloat32_vr_NULL", FN(GetFloat32)(c, NULL, 1, NULL, 1));
    out("GetUInt64_vr_float64", FN(GetUInt64)(c, &vr_f, 1, (fmi3UInt64 *)v, 1));
    out("GetBinary_sizes_NULL", FN(GetBinary)(c, &vr_f, 1, NULL, bins, 1));
    out("SetBinary_values_NULL", FN(SetBinary)(c, &vr_f, 1, sizes, NULL, 1));
    out("GetClock_values_NULL", FN(GetClock)(c, &vr_f, 1, NULL));
    out("SetClock_vr_NULL", FN(SetClock)(c, NULL, 1, clk));
    out("DoStep_h_zero", FN(DoStep)(c, 0.0, 0.0, fmi3True, &b1, &b2, &b3, &lt));
    out("DoStep_h_negative", FN(DoStep)(c, 0.0, -1e-3, fmi3True, &b1, &b2, &b3, &lt));
    out("DoStep_h_nan", FN(DoStep)(c, 0.0, NAN, fmi3True, &b1, &b2, &b3, &lt));
    out("DoStep_h_inf", FN(DoStep)(c, 0.0, INFINITY, fmi3True, &b1, &b2, &b3, &lt));
    out("DoStep_t_nan", FN(DoStep)(c, NAN, 1e-3, fmi3True, &b1, &b2, &b3, &lt));
    out("DoStep_t_inf", FN(DoStep)(c, -INFINITY, 1e-3, fmi3True, &b1, &b2, &b3, &lt));
    out("DoStep_t_plus_h_overflow", FN(DoStep)(c, 1e308, 1e308, fmi3True, &b1, &b2, &b3, &lt));
    out("DoStep_eventHandlingNeeded_NULL", FN(DoStep)(c, 0.0, 1e-3, fmi3True, NULL, &b2, &b3, &lt));
    out("DoStep_terminateSimulation_NULL", FN(DoStep)(c, 0.0, 1e-3, fmi3True, &b1, NULL, &b3, &lt));
    out("DoStep_earlyReturn_NULL", FN(DoStep)(c, 0.0, 1e-3, fmi3True, &b1, &b2, NULL, &lt));
    out("DoStep_lastSuccessfulTime_NULL", FN(DoStep)(c, 0.0, 1e-3, fmi3True, &b1, &b2, &b3, NULL));
    out("EnterInitializationMode_start_nan", FN(EnterInitializationMode)(c, fmi3False, 0.0, NAN, fmi3False, 0.0));
    out("EnterInitializationMode_stop_before_start",
        FN(EnterInitializationMode)(c, fmi3False, 0.0, 1.0, fmi3True, 0.5));
    out("EnterInitializationMode_stop_inf", FN(EnterInitializationMode)(c, fmi3False, 0.0, 0.0, fmi3True, INFINITY));
    out("EnterInitializationMode_tolerance_negative",
        FN(EnterInitializationMode)(c, fmi3True, -1e-6, 0.0, fmi3False, 0.0));
    out("EnterInitializationMode_tolerance_nan", FN(EnterInitializationMode)(c, fmi3True, NAN, 0.0, fmi3False, 0.0));
    const char *cats_null[1] = {NULL}, *cats_bad[1] = {"logNoSuchCategory"};
    out("SetDebugLogging_categories_NULL", FN(SetDebugLogging)(c, fmi3True, 2, NULL));
    out("SetDebugLogging_category_item_NULL", FN(SetDebugLogging)(c, fmi3True, 1, cats_null));
    out("SetDebugLogging_category_unknown", FN(SetDebugLogging)(c, fmi3True, 1, cats_bad));
    /* FMU states */
    static int not_a_state;
    fmi3FMUState st = NULL, garbage = (fmi3FMUState)&not_a_state;
    out("GetFMUState_NULL", FN(GetFMUState)(c, NULL));
    fmi3FMUState g2 = garbage;
    out("GetFMUState_overwrite_garbage", FN(GetFMUState)(c, &g2));
    out("SetFMUState_NULL", FN(SetFMUState)(c, NULL));
    out("SetFMUState_garbage", FN(SetFMUState)(c, garbage));
    out("FreeFMUState_NULL_pointer", FN(FreeFMUState)(c, NULL));
    out("FreeFMUState_garbage", FN(FreeFMUState)(c, &g2));
    size_t n = 0;
    out("SerializedFMUStateSize_state_NULL", FN(SerializedFMUStateSize)(c, NULL, &n));
    out("SerializedFMUStateSize_state_garbage", FN(SerializedFMUStateSize)(c, garbage, &n));
    FN(GetFMUState)(c, &st);
    fmi3FMUState freed = st;
    out("SerializedFMUStateSize_size_NULL", FN(SerializedFMUStateSize)(c, st, NULL));
    out("SerializeFMUState_buffer_NULL", FN(SerializeFMUState)(c, st, NULL, 100));
    char small[4];
    out("SerializeFMUState_buffer_too_small", FN(SerializeFMUState)(c, st, (fmi3Byte *)small, sizeof small));
    fmi3FMUState d = NULL;
    out("DeserializeFMUState_bytes_NULL", FN(DeserializeFMUState)(c, NULL, 10, &d));
    out("DeserializeFMUState_FMUState_NULL", FN(DeserializeFMUState)(c, (const fmi3Byte *)"{}", 2, NULL));
    out("DeserializeFMUState_size_huge", FN(DeserializeFMUState)(c, (const fmi3Byte *)"{}", SIZE_MAX, &d));
    out("DeserializeFMUState_garbage_then_Set", FN(DeserializeFMUState)(c, (const fmi3Byte *)"\xff{x", 3, &d) ? 9
        : FN(SetFMUState)(c, d));
    FN(FreeFMUState)(c, &d);
    FN(FreeFMUState)(c, &st);
    out("SetFMUState_freed", FN(SetFMUState)(c, freed));
    fmi3FMUState again = freed;
    out("FreeFMUState_twice", FN(FreeFMUState)(c, &again));
    out("SerializeFMUState_freed", FN(SerializeFMUState)(c, freed, (fmi3Byte *)small, sizeof small));
    /* not supported here: the instance is checked, nothing else happens */
    out("EnterEventMode", FN(EnterEventMode)(c));
    out("GetDirectionalDerivative_NULL", FN(GetDirectionalDerivative)(c, NULL, 1, NULL, 1, NULL, 1, NULL, 1));
}

int main(int argc, char **argv) {
    if (argc != 6) { fprintf(stderr, "usage: fmi3_hostile LIB RESOURCE_PATH TOKEN VR_FLOAT64 VR_STRING\n"); return 2; }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "fmi3_hostile: %s\n", dlerror()); return 2; }
    res = argv[2];
    token = argv[3];
    vr_f = (fmi3ValueReference)strtoul(argv[4], NULL, 10);
    vr_s = (fmi3ValueReference)strtoul(argv[5], NULL, 10);
    fmi3FreeInstanceTYPE *free_instance = FN(FreeInstance);

    /* instantiation: each refused with a message, and no instance */
    state_name = "none";
    char wrong[512];
    snprintf(wrong, sizeof wrong, "%s-not", token);
    fmi3Instance x;
    x = make(NULL, token, res, logger); out("Instantiate_name_NULL", x ? 0 : 3); free_instance(x);
    x = make("", token, res, logger); out("Instantiate_name_empty", x ? 0 : 3); free_instance(x);
    x = make(" \t", token, res, logger); out("Instantiate_name_blank", x ? 0 : 3); free_instance(x);
    x = make("h", NULL, res, logger); out("Instantiate_token_NULL", x ? 0 : 3); free_instance(x);
    x = make("h", "", res, logger); out("Instantiate_token_empty", x ? 0 : 3); free_instance(x);
    x = make("h", wrong, res, logger); out("Instantiate_token_wrong", x ? 0 : 3); free_instance(x);
    x = make("h", wrong, res, NULL); out("Instantiate_token_wrong_no_logger", x ? 0 : 3); free_instance(x);
    x = make("h", token, NULL, logger); out("Instantiate_resourcePath_NULL", x ? 0 : 3); free_instance(x);
    x = FN(InstantiateCoSimulation)("h", token, res, 0, 0, fmi3True, 0, NULL, 0, NULL, logger, NULL);
    out("Instantiate_eventModeUsed", x ? 0 : 3); free_instance(x);
    x = FN(InstantiateCoSimulation)("h", token, res, 0, 0, 0, 0, NULL, 3, NULL, logger, NULL);
    out("Instantiate_requiredIntermediateVariables_NULL", x ? 0 : 3); free_instance(x);

    for (int s = 0; s < 4; s++) {
        fmi3Instance c = in_state(s);
        bad_calls(c);
        if (s == 2) {                       /* nothing the bad calls did changed the instance */
            fmi3Boolean b1, b2, b3;
            fmi3Float64 lt, v;
            out("after_the_bad_calls_DoStep", FN(DoStep)(c, 0.0, 1e-3, fmi3True, &b1, &b2, &b3, &lt));
            out("after_the_bad_calls_GetFloat64", FN(GetFloat64)(c, &vr_f, 1, &v, 1) || !isfinite(v) ? 3 : 0);
        }
        free_instance(c);
        /* the freed instance: refused, never dereferenced (valgrind would see it) */
        fmi3Float64 v = 0.0;
        out("freed_instance_GetFloat64", FN(GetFloat64)(c, &vr_f, 1, &v, 1));
        out("freed_instance_EnterEventMode", FN(EnterEventMode)(c));
        out("freed_instance_SetDebugLogging", FN(SetDebugLogging)(c, fmi3True, 0, NULL));
        free_instance(c);                   /* a second free is ignored */
    }
    /* a garbage and a NULL instance */
    state_name = "none";
    static char junk[256];
    fmi3Float64 v = 0.0;
    fmi3Boolean b1, b2, b3;
    out("garbage_instance_GetFloat64", FN(GetFloat64)((fmi3Instance)junk, &vr_f, 1, &v, 1));
    out("garbage_instance_DoStep", FN(DoStep)((fmi3Instance)junk, 0.0, 1e-3, 1, &b1, &b2, &b3, &v));
    free_instance((fmi3Instance)junk);
    out("NULL_instance_GetFloat64", FN(GetFloat64)(NULL, &vr_f, 1, &v, 1));
    out("NULL_instance_Reset", FN(Reset)(NULL));
    out("NULL_instance_GetFMUState", FN(GetFMUState)(NULL, NULL));
    out("NULL_instance_EnterEventMode", FN(EnterEventMode)(NULL));
    free_instance(NULL);
    printf("END\n");
    return 0;
}
