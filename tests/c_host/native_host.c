/*
 * A plain C host for the native TruckCab.fmu, FMI 2.0 or 3.0, that builds both for Linux (dlopen)
 * and for Windows (LoadLibrary; cross-compiled with x86_64-w64-mingw32-gcc and run under wine), so
 * that the linux64 and win64 binaries are driven by the same code (tests/test_native_fmu.py).
 *
 *   native_host --fmi 2|3 --lib PATH --guid G [--steps N] [--dt H] [--dts FILE]
 *               [--param VR=VALUE]... [--string VR=TEXT]... [--bool VR=0|1]...
 *               [--input VR]... [--inputs FILE] [--output VR]... [--out FILE]
 *               [--state-at K] [--timing 1] [--many 1]
 *
 * PATH is the binary itself (binaries/<platform>/TruckCab.so or .dll).  --inputs: one row per step
 * (one value per --input).  --dts: one step size per step (a variable-step run; overrides --dt).
 * --out: per step "time out1 out2 ..." with 17 digits.  --state-at K: after step K the FMU state
 * is taken and serialized, the run goes on to the end, the serialized state is restored into a
 * second instance that repeats steps K+1.. with the same inputs; its rows are written after the
 * first instance's (the test compares the two continuations).  --timing 1: print
 * "native_host: loop_s=S steps=N" to stderr, the wall time of the first instance's step loop.
 * --many 1: the fixed-step run by one call of the binary's truckcab_step_many (not FMI:
 * fmu_src/native/fmi_step_many.h) instead of a SetReal/DoStep/GetReal per step.
 * Exit status: 0 all calls OK, 3 an FMI call failed, 4 the instance was not created, 2 usage or
 * loading error.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Lib;
static double now(void) {
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
}
static Lib lib_open(const char *p) { return LoadLibraryA(p); }
static void *lib_sym(Lib l, const char *n) { return (void *)GetProcAddress(l, n); }
static void lib_close(Lib l) { FreeLibrary(l); }
#else
#include <dlfcn.h>
#include <time.h>
typedef void *Lib;
static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
static Lib lib_open(const char *p) { return dlopen(p, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(Lib l, const char *n) { return dlsym(l, n); }
static void lib_close(Lib l) { dlclose(l); }
#endif

#define MAXV 128
typedef unsigned int VR;
typedef int Status;

/* ---- the FMI 2.0 functions used (types as in fmi2FunctionTypes.h) ---- */
typedef struct {
    void (*logger)(void *, const char *, Status, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, Status);
    void *componentEnvironment;
} Cb2;

static void logger2(void *env, const char *name, Status s, const char *cat, const char *msg, ...) {
    (void)env;
    char text[4096];
    va_list ap;
    va_start(ap, msg);
    vsnprintf(text, sizeof text, msg, ap);
    va_end(ap);
    fprintf(stderr, "[%s] status %d %s: %s\n", name, s, cat ? cat : "", text);
}

static void logger3(void *env, Status s, const char *cat, const char *msg) {
    (void)env;
    fprintf(stderr, "[fmi3] status %d %s: %s\n", s, cat ? cat : "", msg);
}

typedef struct {
    int fmi;
    Lib lib;
    /* FMI 2 */
    void *(*inst2)(const char *, int, const char *, const char *, const Cb2 *, int, int);
    Status (*setup2)(void *, int, double, double, int, double);
    Status (*do_step2)(void *, double, double, int);
    void *enter_init2;
    /* FMI 3 */
    void *(*inst3)(const char *, const char *, const char *, int, int, int, int, const VR *, size_t, void *,
                   void (*)(void *, Status, const char *, const char *), void *);
    Status (*enter3)(void *, int, double, double, int, double);
    Status (*do_step3)(void *, double, double, int, int *, int *, int *, double *);
    /* both (the FMI 3 signatures take an extra nValues) */
    void *exit_init, *terminate, *free_inst, *set_real, *get_real, *set_string, *set_bool;
    void *get_state, *state_size, *serialize, *deserialize, *set_state, *free_state;
} Fmu;

static void *need(Fmu *f, const char *n2, const char *n3) {
    const char *n = f->fmi == 2 ? n2 : n3;
    void *p = lib_sym(f->lib, n);
    if (!p) { fprintf(stderr, "native_host: %s missing from the binary\n", n); exit(2); }
    return p;
}

static void load(Fmu *f, const char *path) {
    f->lib = lib_open(path);
    if (!f->lib) { fprintf(stderr, "native_host: cannot load %s\n", path); exit(2); }
    if (f->fmi == 2) {
        f->inst2 = need(f, "fmi2Instantiate", "");
        f->setup2 = need(f, "fmi2SetupExperiment", "");
        f->do_step2 = need(f, "fmi2DoStep", "");
        f->enter_init2 = need(f, "fmi2EnterInitializationMode", "");
    } else {
        f->inst3 = need(f, "", "fmi3InstantiateCoSimulation");
        f->enter3 = need(f, "", "fmi3EnterInitializationMode");
        f->do_step3 = need(f, "", "fmi3DoStep");
    }
    f->exit_init = need(f, "fmi2ExitInitializationMode", "fmi3ExitInitializationMode");
    f->terminate = need(f, "fmi2Terminate", "fmi3Terminate");
    f->free_inst = need(f, "fmi2FreeInstance", "fmi3FreeInstance");
    f->set_real = need(f, "fmi2SetReal", "fmi3SetFloat64");
    f->get_real = need(f, "fmi2GetReal", "fmi3GetFloat64");
    f->set_string = need(f, "fmi2SetString", "fmi3SetString");
    f->set_bool = need(f, "fmi2SetBoolean", "fmi3SetBoolean");
    f->get_state = need(f, "fmi2GetFMUstate", "fmi3GetFMUState");
    f->state_size = need(f, "fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize");
    f->serialize = need(f, "fmi2SerializeFMUstate", "fmi3SerializeFMUState");
    f->deserialize = need(f, "fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState");
    f->set_state = need(f, "fmi2SetFMUstate", "fmi3SetFMUState");
    f->free_state = need(f, "fmi2FreeFMUstate", "fmi3FreeFMUState");
}

typedef Status (*Mode)(void *);
typedef Status (*Set2)(void *, const VR *, size_t, const void *);
typedef Status (*Set3)(void *, const VR *, size_t, const void *, size_t);
typedef Status (*Get2)(void *, const VR *, size_t, void *);
typedef Status (*Get3)(void *, const VR *, size_t, void *, size_t);
typedef Status (*StateGet)(void *, void **);
typedef Status (*StateSize)(void *, void *, size_t *);
typedef Status (*Serialize)(void *, void *, unsigned char *, size_t);
typedef Status (*Deserialize)(void *, const unsigned char *, size_t, void **);
typedef Status (*StateSet)(void *, void *);

static Status set_values(Fmu *f, void *c, void *fn, const VR *vr, size_t n, const void *v) {
    return f->fmi == 2 ? ((Set2)fn)(c, vr, n, v) : ((Set3)fn)(c, vr, n, v, n);
}
static Status get_values(Fmu *f, void *c, void *fn, const VR *vr, size_t n, void *v) {
    return f->fmi == 2 ? ((Get2)fn)(c, vr, n, v) : ((Get3)fn)(c, vr, n, v, n);
}

static int ok(Status s, const char *what) {
    if (s >= 3) fprintf(stderr, "native_host: %s returned status %d\n", what, s);
    return s < 3;
}

typedef struct {
    int fmi, n_par, n_str, n_bool, n_in, n_out;
    const char *lib, *guid, *inputs, *out, *dts;
    long steps, state_at;
    int timing, many;
    double dt;
    VR par_vr[MAXV], str_vr[MAXV], bool_vr[MAXV], in_vr[MAXV], out_vr[MAXV];
    double par[MAXV];
    const char *str[MAXV];
    int boolv[MAXV];
} Opt;

static Cb2 CB2 = {logger2, calloc, free, NULL, NULL};

static void *instantiate(Fmu *f, const Opt *o, const char *name) {
    void *c = f->fmi == 2 ? f->inst2(name, 1, o->guid, "file:///unused", &CB2, 0, 0)
                          : f->inst3(name, o->guid, "/unused/", 0, 0, 0, 0, NULL, 0, NULL, logger3, NULL);
    if (!c) { fprintf(stderr, "native_host: instantiation failed\n"); exit(4); }
    return c;
}

/* Parameters, strings, booleans set before initialization; then initialization. */
static int start(Fmu *f, void *c, const Opt *o) {
    int b3[MAXV];
    for (int i = 0; i < o->n_bool; i++) b3[i] = o->boolv[i];
    unsigned char b1[MAXV];
    for (int i = 0; i < o->n_bool; i++) b1[i] = (unsigned char)o->boolv[i];
    int r = (o->n_str == 0 || ok(set_values(f, c, f->set_string, o->str_vr, (size_t)o->n_str, o->str), "SetString")) &&
            (o->n_bool == 0 || ok(set_values(f, c, f->set_bool, o->bool_vr, (size_t)o->n_bool,
                                             f->fmi == 2 ? (const void *)b3 : (const void *)b1), "SetBoolean")) &&
            (o->n_par == 0 || ok(set_values(f, c, f->set_real, o->par_vr, (size_t)o->n_par, o->par), "SetReal"));
    if (!r) return 0;
    if (f->fmi == 2)
        return ok(f->setup2(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment") &&
               ok(((Mode)f->enter_init2)(c), "fmi2EnterInitializationMode") && ok(((Mode)f->exit_init)(c), "ExitInit");
    return ok(f->enter3(c, 0, 0.0, 0.0, 0, 0.0), "fmi3EnterInitializationMode") &&
           ok(((Mode)f->exit_init)(c), "ExitInit");
}

static int step(Fmu *f, void *c, double t, double h) {
    if (f->fmi == 2) return ok(f->do_step2(c, t, h, 1), "fmi2DoStep");
    int ev = 0, term = 0, early = 0;
    double last = 0.0;
    return ok(f->do_step3(c, t, h, 1, &ev, &term, &early, &last), "fmi3DoStep");
}

static int parse(int argc, char **argv, Opt *o) {
    memset(o, 0, sizeof *o);
    o->fmi = 2;
    o->guid = "";
    o->steps = 100;
    o->dt = 0.002;
    o->state_at = -1;
    for (int i = 1; i + 1 < argc; i += 2) {
        const char *a = argv[i], *v = argv[i + 1];
        const char *eq = strchr(v, '=');
        if (!strcmp(a, "--fmi")) o->fmi = atoi(v);
        else if (!strcmp(a, "--lib")) o->lib = v;
        else if (!strcmp(a, "--guid")) o->guid = v;
        else if (!strcmp(a, "--steps")) o->steps = strtol(v, NULL, 10);
        else if (!strcmp(a, "--dt")) o->dt = strtod(v, NULL);
        else if (!strcmp(a, "--dts")) o->dts = v;
        else if (!strcmp(a, "--inputs")) o->inputs = v;
        else if (!strcmp(a, "--out")) o->out = v;
        else if (!strcmp(a, "--state-at")) o->state_at = strtol(v, NULL, 10);
        else if (!strcmp(a, "--timing")) o->timing = atoi(v);
        else if (!strcmp(a, "--many")) o->many = atoi(v);
        else if (!strcmp(a, "--input") && o->n_in < MAXV) o->in_vr[o->n_in++] = (VR)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--output") && o->n_out < MAXV) o->out_vr[o->n_out++] = (VR)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--param") && eq && o->n_par < MAXV) {
            o->par_vr[o->n_par] = (VR)strtoul(v, NULL, 10);
            o->par[o->n_par++] = strtod(eq + 1, NULL);
        } else if (!strcmp(a, "--string") && eq && o->n_str < MAXV) {
            o->str_vr[o->n_str] = (VR)strtoul(v, NULL, 10);
            o->str[o->n_str++] = eq + 1;
        } else if (!strcmp(a, "--bool") && eq && o->n_bool < MAXV) {
            o->bool_vr[o->n_bool] = (VR)strtoul(v, NULL, 10);
            o->boolv[o->n_bool++] = atoi(eq + 1);
        } else { fprintf(stderr, "native_host: bad option %s %s\n", a, v); return 0; }
    }
    if (!o->lib || (o->fmi != 2 && o->fmi != 3)) { fprintf(stderr, "native_host: --lib and --fmi 2|3\n"); return 0; }
    if (o->many && (o->dts || o->state_at >= 0 || o->n_in == 0)) {
        fprintf(stderr, "native_host: --many 1 needs --input, and neither --dts nor --state-at\n");
        return 0;
    }
    return 1;
}

int main(int argc, char **argv) {
    Opt o;
    if (!parse(argc, argv, &o)) return 2;
    double *u = calloc((size_t)(o.steps * (o.n_in ? o.n_in : 1)), sizeof(double));
    double *h = calloc((size_t)o.steps, sizeof(double));
    FILE *fin = o.inputs ? fopen(o.inputs, "r") : NULL, *fd = o.dts ? fopen(o.dts, "r") : NULL;
    if ((o.inputs && !fin) || (o.dts && !fd) || !u || !h) {
        fprintf(stderr, "native_host: cannot read inputs\n");
        return 2;
    }
    for (long s = 0; s < o.steps; s++) {
        for (int j = 0; j < o.n_in; j++)
            if (fscanf(fin, "%lf", &u[s * o.n_in + j]) != 1) { fprintf(stderr, "native_host: inputs end\n"); return 2; }
        h[s] = o.dt;
        if (fd && fscanf(fd, "%lf", &h[s]) != 1) { fprintf(stderr, "native_host: dts end\n"); return 2; }
    }
    if (fin) fclose(fin);
    if (fd) fclose(fd);
    FILE *fout = o.out ? fopen(o.out, "wb") : NULL;   /* "wb": the same bytes on Windows */
    Fmu f;
    memset(&f, 0, sizeof f);
    f.fmi = o.fmi;
    load(&f, o.lib);
    void *c = instantiate(&f, &o, "first");
    int good = start(&f, c, &o);
    double y[MAXV], t = 0.0, t_state = 0.0, t_loop = now();
    unsigned char *bytes = NULL;
    size_t nbytes = 0;
    for (int pass = 0; pass < 2 && good; pass++) {
        long s0 = 0;
        if (pass == 1) {                         /* the saved state in a second instance */
            if (o.state_at < 0) break;
            void *c2 = instantiate(&f, &o, "second"), *st = NULL;
            good = ok(((Deserialize)f.deserialize)(c2, bytes, nbytes, &st), "DeSerialize") &&
                   ok(((StateSet)f.set_state)(c2, st), "SetFMUstate") &&
                   ok(((StateGet)f.free_state)(c2, &st), "FreeFMUstate");
            ((void (*)(void *))f.free_inst)(c);
            c = c2;
            s0 = o.state_at + 1;
            t = t_state;
        }
        if (o.many) {                            /* all steps in one call; rows written after it */
            typedef int (*Many)(void *, const VR *, size_t, const double *, size_t, const VR *, size_t, double *,
                                size_t, size_t, size_t, double, double, size_t *);
            Many many = (Many)need(&f, "truckcab_step_many", "truckcab_step_many");
            double *ys = calloc((size_t)o.steps * (size_t)(o.n_out ? o.n_out : 1), sizeof(double));
            size_t done = 0;
            good = ys && ok((Status)many(c, o.in_vr, (size_t)o.n_in, u, (size_t)o.n_in, o.out_vr, (size_t)o.n_out, ys,
                                         (size_t)o.n_out, 0, (size_t)o.steps, 0.0, o.dt, &done), "truckcab_step_many");
            for (size_t s = 0; fout && s < done; s++) {
                fprintf(fout, "%.17g", 0.0 + (double)(s + 1) * o.dt);
                for (int j = 0; j < o.n_out; j++) fprintf(fout, " %.17g", ys[s * (size_t)o.n_out + (size_t)j]);
                fputc('\n', fout);
            }
            free(ys);
            if (o.timing) fprintf(stderr, "native_host: loop_s=%.9f steps=%ld\n", now() - t_loop, o.steps);
            break;
        }
        for (long s = s0; good && s < o.steps; s++) {
            good = (o.n_in == 0 ||
                    ok(set_values(&f, c, f.set_real, o.in_vr, (size_t)o.n_in, &u[s * o.n_in]), "inputs")) &&
                   step(&f, c, t, h[s]) &&
                   (o.n_out == 0 || ok(get_values(&f, c, f.get_real, o.out_vr, (size_t)o.n_out, y), "GetReal"));
            t += h[s];
            if (fout && good) {
                fprintf(fout, "%.17g", t);
                for (int j = 0; j < o.n_out; j++) fprintf(fout, " %.17g", y[j]);
                fputc('\n', fout);
            }
            if (pass == 0 && s == o.state_at && good) {
                void *st = NULL;
                good = ok(((StateGet)f.get_state)(c, &st), "GetFMUstate") &&
                       ok(((StateSize)f.state_size)(c, st, &nbytes), "SerializedSize");
                bytes = good ? malloc(nbytes) : NULL;
                good = good && bytes && ok(((Serialize)f.serialize)(c, st, bytes, nbytes), "Serialize") &&
                       ok(((StateGet)f.free_state)(c, &st), "FreeFMUstate");
                t_state = t;
            }
        }
        if (pass == 0 && o.timing)
            fprintf(stderr, "native_host: loop_s=%.9f steps=%ld\n", now() - t_loop, o.steps);
    }
    if (good) good = ok(((Mode)f.terminate)(c), "Terminate");
    ((void (*)(void *))f.free_inst)(c);
    lib_close(f.lib);
    if (fout) fclose(fout);
    free(bytes);
    free(u);
    free(h);
    return good ? 0 : 3;
}
