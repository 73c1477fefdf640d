/*
 * What tests/c_host/fmi_host.c (FMI 2.0) and fmi3_host.c (FMI 3.0) share: the command line
 *
 *   --fmu DIR --id MODEL_IDENTIFIER [--guid G | --token T] [--steps N] [--dt H]
 *   [--param VR=VALUE]... [--input VR]... [--inputs FILE] [--output VR]... [--out FILE]
 *   [--fmu2 DIR] [--no-free] [--no-dlclose]  and each host's own flags
 *
 * and the loading of an FMU's binary.  Value references are unsigned int in both standards
 * (fmi2ValueReference, fmi3ValueReference).
 */
#ifndef HOST_COMMON_H
#define HOST_COMMON_H

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAXV 64

typedef struct {
    const char *dir, *dir2, *id, *guid, *inputs, *out;
    long steps;
    double dt;
    int no_free, no_dlclose, n_par, n_in, n_out;
    unsigned int par_vr[MAXV], in_vr[MAXV], out_vr[MAXV];
    double par_val[MAXV];
} HostOptions;

/* Parse argv into *o.  flags: the host's own value-less options (NULL-terminated), each setting
 * *flag_values[i] to 1.  Returns 0 (after a message on stderr, prefixed with prog) on a usage error. */
static int parse_host_options(int argc, char **argv, const char *prog, HostOptions *o,
                              const char *const *flags, int *const *flag_values) {
    memset(o, 0, sizeof *o);
    o->guid = "";
    o->steps = 100;
    o->dt = 0.002;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        int flag = -1;
        for (int k = 0; flags && flags[k]; k++)
            if (!strcmp(a, flags[k])) flag = k;
        if (flag >= 0) { *flag_values[flag] = 1; continue; }
        if (!strcmp(a, "--no-free")) { o->no_free = 1; continue; }
        if (!strcmp(a, "--no-dlclose")) { o->no_dlclose = 1; continue; }
        if (!v) { fprintf(stderr, "%s: %s needs a value\n", prog, a); return 0; }
        i++;
        if (!strcmp(a, "--fmu")) o->dir = v;
        else if (!strcmp(a, "--fmu2")) o->dir2 = v;
        else if (!strcmp(a, "--id")) o->id = v;
        else if (!strcmp(a, "--guid") || !strcmp(a, "--token")) o->guid = v;   /* FMI 3.0 calls it the token */
        else if (!strcmp(a, "--steps")) o->steps = strtol(v, NULL, 10);
        else if (!strcmp(a, "--dt")) o->dt = strtod(v, NULL);
        else if (!strcmp(a, "--inputs")) o->inputs = v;
        else if (!strcmp(a, "--out")) o->out = v;
        else if (!strcmp(a, "--input") && o->n_in < MAXV) o->in_vr[o->n_in++] = (unsigned int)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--output") && o->n_out < MAXV) o->out_vr[o->n_out++] = (unsigned int)strtoul(v, NULL, 10);
        else if (!strcmp(a, "--param") && o->n_par < MAXV) {
            const char *eq = strchr(v, '=');
            if (!eq) { fprintf(stderr, "%s: --param VR=VALUE\n", prog); return 0; }
            o->par_vr[o->n_par] = (unsigned int)strtoul(v, NULL, 10);
            o->par_val[o->n_par++] = strtod(eq + 1, NULL);
        } else { fprintf(stderr, "%s: unknown option %s\n", prog, a); return 0; }
    }
    if (!o->dir || !o->id) { fprintf(stderr, "%s: --fmu DIR and --id ID are required\n", prog); return 0; }
    return 1;
}

/* dlopen DIR/binaries/PLATFORM/ID.so; exit 2 with a message if it cannot be loaded */
static void *host_dlopen(const char *dir, const char *platform, const char *id, const char *prog) {
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/%s/%s.so", dir, platform, id);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        const char *e = dlerror();
        fprintf(stderr, "%s: cannot load %s: %s\n", prog, path, e ? e : "?");
        exit(2);
    }
    return lib;
}

/* the FMI function NAME of the binary; exit 2 with a message if it is missing */
static void *host_sym(void *lib, const char *name, const char *prog) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "%s: %s missing from the FMU binary\n", prog, name);
        exit(2);
    }
    return f;
}

/* the inputs of step s (n numbers) from the input file; 0 (after a message) if it ends early */
static int host_read_row(FILE *fin, double *u, int n, long s, const char *prog) {
    for (int j = 0; j < n; j++) {
        if (!fin || fscanf(fin, "%lf", &u[j]) != 1) {
            fprintf(stderr, "%s: input file ends at step %ld\n", prog, s);
            return 0;
        }
    }
    return 1;
}

#endif
