/*
 * A minimal FMI 2.0 co-simulation host in plain C, as a tool vendor would write
 * one: dlopen the FMU's binary, instantiate, set parameters, step with inputs
 * from a text file, terminate, free, dlclose, exit.  No FMI library, no Python.
 * The tests compile it with `cc` (tests/test_dropin.py).
 *
 *   fmi_host --fmu DIR --id MODEL_IDENTIFIER --guid GUID [--steps N] [--dt H]
 *            [--param VR=VALUE]... [--input VR]... [--inputs FILE]
 *            [--output VR]... [--out FILE] [--fmu2 DIR] [--no-free] [--no-dlclose]
 *            [--raw-uri] [--timing]
 *
 * DIR is an unzipped FMU.  --inputs: one row of values (one per --input, in
 * order) per step.  --out: per step "time out1 out2 ..." with 17 digits.
 * --fmu2: a second unzip folder of the same FMU, loaded as a second library
 * and stepped alongside the first (its outputs follow the first's).
 * --no-free: never call fmi2FreeInstance; --no-dlclose: never dlclose.
 * The resource location is a file URI with the path percent-encoded (RFC 3986:
 * all but unreserved characters and '/'), as FMI asks; --raw-uri passes
 * "file://" + the path unencoded, as some hosts do.  --timing prints
 * "fmi_host: timing instantiate_s=... first_step_s=..." (first instance only)
 * to stderr.
 * Exit status: 0 all calls OK, 3 an FMI call failed, 4 fmi2Instantiate
 * returned NULL, 2 usage or loading error.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "host_common.h"

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;                  /* 0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal */
typedef struct {
    void (*logger)(void *env, const char *name, fmi2Status status, const char *category, const char *message, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} Callbacks;

typedef fmi2Component (*InstantiateF)(const char *, int, const char *, const char *, const Callbacks *, int, int);
typedef void (*FreeF)(fmi2Component);
typedef fmi2Status (*SetupF)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*ModeF)(fmi2Component);
typedef fmi2Status (*SetRealF)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
typedef fmi2Status (*GetRealF)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*DoStepF)(fmi2Component, double, double, int);

typedef struct {
    void *lib;
    fmi2Component c;
    InstantiateF instantiate;
    FreeF free_instance;
    SetupF setup;
    ModeF enter_init, exit_init, terminate;
    SetRealF set_real;
    GetRealF get_real;
    DoStepF do_step;
} Fmu;

static void logger(void *env, const char *name, fmi2Status status, const char *category, const char *message, ...) {
    (void)env;
    char text[4096];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    fprintf(stderr, "[%s] status %d %s: %s\n", name, status, category ? category : "", text);
}

static int check(fmi2Status s, const char *what) {
    if (s >= 3) {
        fprintf(stderr, "fmi_host: %s returned status %d\n", what, s);
        return 0;
    }
    return 1;
}

static void *sym(void *lib, const char *name) { return host_sym(lib, name, "fmi_host"); }

static void load(Fmu *f, const char *dir, const char *id) {
    f->lib = host_dlopen(dir, "linux64", id, "fmi_host");
    f->instantiate = (InstantiateF)sym(f->lib, "fmi2Instantiate");
    f->free_instance = (FreeF)sym(f->lib, "fmi2FreeInstance");
    f->setup = (SetupF)sym(f->lib, "fmi2SetupExperiment");
    f->enter_init = (ModeF)sym(f->lib, "fmi2EnterInitializationMode");
    f->exit_init = (ModeF)sym(f->lib, "fmi2ExitInitializationMode");
    f->terminate = (ModeF)sym(f->lib, "fmi2Terminate");
    f->set_real = (SetRealF)sym(f->lib, "fmi2SetReal");
    f->get_real = (GetRealF)sym(f->lib, "fmi2GetReal");
    f->do_step = (DoStepF)sym(f->lib, "fmi2DoStep");
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* file:// + the absolute path, percent-encoded except unreserved characters and '/' */
static void file_uri(const char *path, int raw, char *out, size_t n) {
    static const char hex[] = "0123456789ABCDEF";
    size_t k = (size_t)snprintf(out, n, "file://");
    for (const unsigned char *p = (const unsigned char *)path; *p && k + 4 < n; p++) {
        int keep = raw || (*p >= 'A' && *p <= 'Z') || (*p >= 'a' && *p <= 'z') || (*p >= '0' && *p <= '9') ||
                   *p == '-' || *p == '.' || *p == '_' || *p == '~' || *p == '/';
        if (keep) out[k++] = (char)*p;
        else { out[k++] = '%'; out[k++] = hex[*p >> 4]; out[k++] = hex[*p & 15]; }
    }
    out[k] = 0;
}

int main(int argc, char **argv) {
    int raw_uri = 0, timing = 0;
    double t_inst = 0.0, t_step = 0.0;
    static const char *const own_flags[] = {"--raw-uri", "--timing", NULL};
    int *const own_values[] = {&raw_uri, &timing};
    HostOptions o;
    if (!parse_host_options(argc, argv, "fmi_host", &o, own_flags, own_values)) return 2;
    FILE *fin = NULL, *fout = NULL;
    if (o.inputs && !(fin = fopen(o.inputs, "r"))) { perror(o.inputs); return 2; }
    if (o.out && !(fout = fopen(o.out, "w"))) { perror(o.out); return 2; }

    Fmu fmu[2];
    memset(fmu, 0, sizeof fmu);
    int n_fmu = o.dir2 ? 2 : 1;
    Callbacks cb = {logger, calloc, free, NULL, NULL};
    int ok = 1;
    for (int k = 0; k < n_fmu; k++) {
        const char *d = k ? o.dir2 : o.dir;
        char res[4200], uri[3 * 4200 + 16];
        load(&fmu[k], d, o.id);
        snprintf(res, sizeof res, "%s/resources", d);
        file_uri(res, raw_uri, uri, sizeof uri);
        double t0 = now();
        fmu[k].c = fmu[k].instantiate(k ? "second" : "first", 1 /* fmi2CoSimulation */, o.guid, uri, &cb, 0, 0);
        if (!k) t_inst = now() - t0;
        if (!fmu[k].c) {
            fprintf(stderr, "fmi_host: fmi2Instantiate returned NULL\n");
            return 4;
        }
        Fmu *f = &fmu[k];
        ok = ok && check(f->setup(f->c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment")
                && check(f->enter_init(f->c), "fmi2EnterInitializationMode")
                && (o.n_par == 0 || check(f->set_real(f->c, o.par_vr, (size_t)o.n_par, o.par_val), "fmi2SetReal(parameters)"))
                && check(f->exit_init(f->c), "fmi2ExitInitializationMode");
    }
    double u[MAXV], y[MAXV];
    for (long s = 0; ok && s < o.steps; s++) {
        if (!host_read_row(fin, u, o.n_in, s, "fmi_host")) return 2;
        double t = s * o.dt;
        if (fout) fprintf(fout, "%.17g", t + o.dt);
        for (int k = 0; ok && k < n_fmu; k++) {
            Fmu *f = &fmu[k];
            double t0 = now();
            ok = (o.n_in == 0 || check(f->set_real(f->c, o.in_vr, (size_t)o.n_in, u), "fmi2SetReal(inputs)"))
                 && check(f->do_step(f->c, t, o.dt, 1), "fmi2DoStep")
                 && (o.n_out == 0 || check(f->get_real(f->c, o.out_vr, (size_t)o.n_out, y), "fmi2GetReal"));
            if (s == 0 && k == 0) t_step = now() - t0;
            for (int j = 0; ok && fout && j < o.n_out; j++) fprintf(fout, " %.17g", y[j]);
        }
        if (fout) fputc('\n', fout);
    }
    for (int k = 0; k < n_fmu; k++) {
        if (ok) ok = check(fmu[k].terminate(fmu[k].c), "fmi2Terminate");
        if (!o.no_free) fmu[k].free_instance(fmu[k].c);
        if (!o.no_dlclose && !o.no_free) dlclose(fmu[k].lib);
    }
    if (fin) fclose(fin);
    if (fout) fclose(fout);
    if (timing) fprintf(stderr, "fmi_host: timing instantiate_s=%.6f first_step_s=%.6f\n", t_inst, t_step);
    return ok ? 0 : 3;
}
