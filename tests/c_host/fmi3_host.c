/*
 * A minimal FMI 3.0 co-simulation host in plain C, as a tool vendor would write
 * one with the standard's headers (fmi3FunctionTypes.h, shipped with FMPy in
 * fmpy/c-code): dlopen the FMU's binary, instantiate, set parameters, step with
 * inputs from a text file, terminate, free, dlclose, exit.  No FMI library, no
 * Python.  The tests compile it with `cc -I<fmpy>/c-code` (tests/test_fmi3.py).
 *
 *   fmi3_host --fmu DIR --id MODEL_IDENTIFIER --token TOKEN (or --guid) [--steps N] [--dt H]
 *             [--param VR=VALUE]... [--input VR]... [--inputs FILE]
 *             [--output VR]... [--out FILE] [--fmu2 DIR] [--no-free] [--no-dlclose]
 *             [--misuse]
 *
 * As tests/c_host/fmi_host.c (FMI 2.0), with fmi3EnterInitializationMode taking
 * the start time and fmi3DoStep's out-arguments checked (no event, no
 * termination, no early return, lastSuccessfulTime = t + h).  --misuse first
 * calls fmi3DoStep before initialization and, after it, sets the first --param
 * again: both must return fmi3Error (the exit status is 5 if one does not).
 * Exit status: 0 all calls OK, 3 an FMI call failed, 4 the instance was not
 * created, 5 a misuse was accepted, 2 usage or loading error.
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#include "host_common.h"

typedef struct {
    void *lib;
    fmi3Instance c;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_init;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3TerminateTYPE *terminate;
    fmi3SetFloat64TYPE *set_float64;
    fmi3GetFloat64TYPE *get_float64;
    fmi3DoStepTYPE *do_step;
} Fmu;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    fprintf(stderr, "[%s] status %d %s: %s\n", env ? (const char *)env : "?", status, category ? category : "",
            message ? message : "");
}

static int check(fmi3Status s, const char *what) {
    if (s >= fmi3Error) {
        fprintf(stderr, "fmi3_host: %s returned status %d\n", what, s);
        return 0;
    }
    return 1;
}

static void *sym(void *lib, const char *name) { return host_sym(lib, name, "fmi3_host"); }

static void load(Fmu *f, const char *dir, const char *id) {
    f->lib = host_dlopen(dir, "x86_64-linux", id, "fmi3_host");
    f->instantiate = (fmi3InstantiateCoSimulationTYPE *)sym(f->lib, "fmi3InstantiateCoSimulation");
    f->free_instance = (fmi3FreeInstanceTYPE *)sym(f->lib, "fmi3FreeInstance");
    f->enter_init = (fmi3EnterInitializationModeTYPE *)sym(f->lib, "fmi3EnterInitializationMode");
    f->exit_init = (fmi3ExitInitializationModeTYPE *)sym(f->lib, "fmi3ExitInitializationMode");
    f->terminate = (fmi3TerminateTYPE *)sym(f->lib, "fmi3Terminate");
    f->set_float64 = (fmi3SetFloat64TYPE *)sym(f->lib, "fmi3SetFloat64");
    f->get_float64 = (fmi3GetFloat64TYPE *)sym(f->lib, "fmi3GetFloat64");
    f->do_step = (fmi3DoStepTYPE *)sym(f->lib, "fmi3DoStep");
}

int main(int argc, char **argv) {
    int misuse = 0;
    static const char *const own_flags[] = {"--misuse", NULL};
    int *const own_values[] = {&misuse};
    HostOptions o;
    if (!parse_host_options(argc, argv, "fmi3_host", &o, own_flags, own_values)) return 2;
    FILE *fin = NULL, *fout = NULL;
    if (o.inputs && !(fin = fopen(o.inputs, "r"))) { perror(o.inputs); return 2; }
    if (o.out && !(fout = fopen(o.out, "w"))) { perror(o.out); return 2; }

    Fmu fmu[2];
    memset(fmu, 0, sizeof fmu);
    int n_fmu = o.dir2 ? 2 : 1;
    static char *names[2] = {"first", "second"};
    int ok = 1, refused = 1;
    fmi3Boolean event, stop, early;
    fmi3Float64 last;
    for (int k = 0; k < n_fmu; k++) {
        const char *d = k ? o.dir2 : o.dir;
        char res[4200];
        load(&fmu[k], d, o.id);
        snprintf(res, sizeof res, "%s/resources/", d);      /* FMI 3.0: a path, ending with a separator */
        Fmu *f = &fmu[k];
        f->c = f->instantiate(names[k], o.guid, res, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, names[k],
                              logger, NULL);
        if (!f->c) {
            fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation returned NULL\n");
            return 4;
        }
        if (misuse && f->do_step(f->c, 0.0, o.dt, fmi3True, &event, &stop, &early, &last) != fmi3Error) {
            fprintf(stderr, "fmi3_host: fmi3DoStep before initialization was accepted\n");
            refused = 0;
        }
        ok = ok && check(f->enter_init(f->c, fmi3False, 0.0, 0.0, fmi3False, 0.0), "fmi3EnterInitializationMode")
                && (o.n_par == 0 || check(f->set_float64(f->c, o.par_vr, (size_t)o.n_par, o.par_val, (size_t)o.n_par),
                                        "fmi3SetFloat64(parameters)"))
                && check(f->exit_init(f->c), "fmi3ExitInitializationMode");
        if (ok && misuse && o.n_par > 0 && f->set_float64(f->c, o.par_vr, 1, o.par_val, 1) != fmi3Error) {
            fprintf(stderr, "fmi3_host: setting value reference %u after initialization was accepted\n", o.par_vr[0]);
            refused = 0;
        }
    }
    double u[MAXV], y[MAXV];
    for (long s = 0; ok && s < o.steps; s++) {
        if (!host_read_row(fin, u, o.n_in, s, "fmi3_host")) return 2;
        double t = s * o.dt;
        if (fout) fprintf(fout, "%.17g", t + o.dt);
        for (int k = 0; ok && k < n_fmu; k++) {
            Fmu *f = &fmu[k];
            event = stop = early = fmi3True;
            last = -1.0;
            ok = (o.n_in == 0 || check(f->set_float64(f->c, o.in_vr, (size_t)o.n_in, u, (size_t)o.n_in), "fmi3SetFloat64(inputs)"))
                 && check(f->do_step(f->c, t, o.dt, fmi3True, &event, &stop, &early, &last), "fmi3DoStep")
                 && (o.n_out == 0 || check(f->get_float64(f->c, o.out_vr, (size_t)o.n_out, y, (size_t)o.n_out), "fmi3GetFloat64"));
            if (ok && (event || stop || early || last != t + o.dt)) {
                fprintf(stderr, "fmi3_host: fmi3DoStep's out-arguments: event %d, terminate %d, early %d, "
                        "lastSuccessfulTime %.17g (expected %.17g)\n", event, stop, early, last, t + o.dt);
                ok = 0;
            }
            for (int j = 0; ok && fout && j < o.n_out; j++) fprintf(fout, " %.17g", y[j]);
        }
        if (fout) fputc('\n', fout);
    }
    for (int k = 0; k < n_fmu; k++) {
        if (ok) ok = check(fmu[k].terminate(fmu[k].c), "fmi3Terminate");
        if (!o.no_free) fmu[k].free_instance(fmu[k].c);
        if (!o.no_dlclose && !o.no_free) dlclose(fmu[k].lib);
    }
    if (fin) fclose(fin);
    if (fout) fclose(fout);
    if (!refused) return 5;
    return ok ? 0 : 3;
}
