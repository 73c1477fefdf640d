/*
 * A hostile FMI 2.0 co-simulation host in plain C: what tests/c_host/fmi2_states.c does not
 * try (it covers the state machine, NULL arrays and bad step sizes): a wrong, empty or NULL
 * fmuGUID, unknown and mistyped value references, counts beyond any array, unknown log
 * categories, FMU states that are garbage, freed or freed twice, a freed or garbage instance.
 * No FMI library, no Python.  Compiled by tests/test_hostile_fmu_api.py.
 *
 *   fmi2_hostile LIB RESOURCES_URI GUID VR_REAL VR_STRING
 *
 * Output as fmi3_hostile.c: CASE <state> <name> <status> <last message>, then END.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

static char last[4096];
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category;
    va_list ap;
    va_start(ap, message);
    vsnprintf(last, sizeof last, message, ap);
    va_end(ap);
    for (char *p = last; *p; p++)
        if (*p == '\n' || *p == '\t') *p = ' ';
}
static const fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};

static void *lib;
static void *f(const char *name) {
    void *p = dlsym(lib, name);
    if (!p) { fprintf(stderr, "fmi2_hostile: %s missing\n", name); exit(2); }
    return p;
}
#define FN(T) ((fmi2##T##TYPE *)f("fmi2" #T))

static const char *uri, *guid, *state_name = "none";
static fmi2ValueReference vr_r, vr_s;

static void out(const char *name, int status) {
    printf("CASE %s %s %d %s\n", state_name, name, status, last);
    fflush(stdout);
    last[0] = 0;
}

static fmi2Component make(const char *g) { return FN(Instantiate)("hostile", fmi2CoSimulation, g, uri, &cb, 0, 0); }

static fmi2Component in_step_mode(void) {
    fmi2Component c = make(guid);
    if (!c) { fprintf(stderr, "fmi2_hostile: instantiation failed: %s\n", last); exit(2); }
    FN(SetupExperiment)(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    FN(EnterInitializationMode)(c);
    FN(ExitInitializationMode)(c);
    state_name = "step";
    last[0] = 0;
    return c;
}

int main(int argc, char **argv) {
    if (argc != 6) { fprintf(stderr, "usage: fmi2_hostile LIB RESOURCES_URI GUID VR_REAL VR_STRING\n"); return 2; }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "fmi2_hostile: %s\n", dlerror()); return 2; }
    uri = argv[2];
    guid = argv[3];
    vr_r = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    vr_s = (fmi2ValueReference)strtoul(argv[5], NULL, 10);
    fmi2FreeInstanceTYPE *free_instance = FN(FreeInstance);
    char wrong[512];
    snprintf(wrong, sizeof wrong, "%s-not", guid);
    fmi2Component x;
    x = make(NULL); out("Instantiate_guid_NULL", x ? 0 : 3); free_instance(x);
    x = make(""); out("Instantiate_guid_empty", x ? 0 : 3); free_instance(x);
    x = make(wrong); out("Instantiate_guid_wrong", x ? 0 : 3); free_instance(x);

    fmi2Component c = in_step_mode();
    fmi2Real v[2] = {0.0, 0.0};
    fmi2Integer iv[1] = {0};
    fmi2ValueReference unknown = 999999;
    out("GetReal_vr_unknown", FN(GetReal)(c, &unknown, 1, v));
    out("GetReal_vr_string", FN(GetReal)(c, &vr_s, 1, v));
    out("GetInteger_vr_real", FN(GetInteger)(c, &vr_r, 1, iv));
    out("SetReal_vr_unknown", FN(SetReal)(c, &unknown, 1, v));
    out("SetReal_vr_string", FN(SetReal)(c, &vr_s, 1, v));
    const char *cats_bad[1] = {"logNoSuchCategory"};
    out("SetDebugLogging_category_unknown", FN(SetDebugLogging)(c, fmi2True, 1, cats_bad));
    static int not_a_state;
    fmi2FMUstate st = NULL, garbage = (fmi2FMUstate)&not_a_state, g2 = garbage;
    out("GetFMUstate_overwrite_garbage", FN(GetFMUstate)(c, &g2));
    out("SetFMUstate_garbage", FN(SetFMUstate)(c, garbage));
    out("FreeFMUstate_garbage", FN(FreeFMUstate)(c, &g2));
    size_t n = 0;
    out("SerializedFMUstateSize_garbage", FN(SerializedFMUstateSize)(c, garbage, &n));
    FN(GetFMUstate)(c, &st);
    fmi2FMUstate freed = st;
    fmi2FMUstate d = NULL;
    out("DeSerializeFMUstate_size_huge", FN(DeSerializeFMUstate)(c, (const fmi2Byte *)"{}", SIZE_MAX, &d));
    FN(FreeFMUstate)(c, &st);
    out("SetFMUstate_freed", FN(SetFMUstate)(c, freed));
    fmi2FMUstate again = freed;
    out("FreeFMUstate_twice", FN(FreeFMUstate)(c, &again));
    char buf[8];
    out("SerializeFMUstate_freed", FN(SerializeFMUstate)(c, freed, buf, sizeof buf));
    out("after_the_bad_calls_DoStep", FN(DoStep)(c, 0.0, 1e-3, fmi2True));
    out("after_the_bad_calls_GetReal", FN(GetReal)(c, &vr_r, 1, v) || !isfinite(v[0]) ? 3 : 0);
    free_instance(c);
    out("freed_instance_GetReal", FN(GetReal)(c, &vr_r, 1, v));
    out("freed_instance_DoStep", FN(DoStep)(c, 0.0, 1e-3, fmi2True));
    out("freed_instance_CancelStep", FN(CancelStep)(c));
    out("freed_instance_SetDebugLogging", FN(SetDebugLogging)(c, fmi2True, 0, NULL));
    free_instance(c);                                   /* a second free is ignored */
    state_name = "none";
    static char junk[256];
    out("garbage_instance_GetReal", FN(GetReal)((fmi2Component)junk, &vr_r, 1, v));
    out("garbage_instance_GetRealStatus", FN(GetRealStatus)((fmi2Component)junk, fmi2LastSuccessfulTime, v));
    free_instance((fmi2Component)junk);
    printf("END\n");
    return 0;
}
