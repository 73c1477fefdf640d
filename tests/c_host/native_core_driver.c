/*
 * A plain C driver of the native model core (fmu_src/native/tc_model.h) for
 * tests/test_native_core.py and benchmarks/bench_native_core.py.  Reads commands from stdin,
 * one a line, and answers on stdout:
 *
 *   real VR VALUE | string VR TEXT | bool VR 0|1   set a variable        -> "ok" | "err MESSAGE"
 *   init T0                                         tc_initialize         -> "ok" | "warn MESSAGE" | "err MESSAGE"
 *   out                                             all outputs           -> "y v1 ... v41" | "err MESSAGE"
 *   run N                                           N lines follow: "H u1..u4 v1..v4 f1 f2"; each sets the
 *                                                   10 inputs, steps by H and prints "y ..." (or "err ...")
 *   save K | load K | load_into_new K               the FMU state in slot K (0..7), bytes; load_into_new
 *                                                   restores it into a fresh instance that replaces this one
 *   mats                                            "A ..." the continuous matrices of tc_matrices
 *   expm N a11 ... aNN                              "E ..." tc_expm
 *   expmdd N a11 ... aNN                            "E ..." tc_expm_dd (double-double)
 *   radius N a11 ... aNN                            "r VALUE" tc_spectral_radius
 *   repr VALUE                                      "s TEXT" tc_repr
 *   bench N H LINEAR                                time N steps of H: "t SECONDS_PER_STEP"
 *   reset                                           tc_reset
 */
#define _POSIX_C_SOURCE 199309L  /* clock_gettime */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../../fmu_src/native/tc_model.h"   /* compiles from anywhere (tests/test_c_warnings.py) */

static char line[1 << 16];

static void print_vec(const char *tag, const double *v, int n) {
    printf("%s", tag);
    for (int i = 0; i < n; i++) printf(" %.17g", v[i]);
    printf("\n");
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(void) {
    TcModel *m = tc_new();
    char err[512];
    void *slot[8] = {0};
    size_t slot_size[8] = {0};
    double y[TC_N_OUT];
    if (!m) return 1;
    for (;;) {
        fflush(stdout);                       /* every answer out before the next command is read */
        if (!fgets(line, sizeof line, stdin)) break;
        char cmd[32];
        int used = 0;
        line[strcspn(line, "\n")] = 0;
        if (sscanf(line, "%31s %n", cmd, &used) != 1) continue;
        const char *arg = line + used;
        err[0] = 0;
        if (!strcmp(cmd, "real") || !strcmp(cmd, "string") || !strcmp(cmd, "bool")) {
            unsigned vr;
            int k = 0, rc;
            if (sscanf(arg, "%u %n", &vr, &k) < 1) { printf("err bad command\n"); continue; }
            if (cmd[0] == 'r') rc = tc_set_real(m, vr, strtod(arg + k, NULL), err, sizeof err);
            else if (cmd[0] == 's') rc = tc_set_string(m, vr, arg + k, err, sizeof err);
            else rc = tc_set_boolean(m, vr, atoi(arg + k), err, sizeof err);
            if (rc) printf("err %s\n", err); else printf("ok\n");
        } else if (!strcmp(cmd, "init")) {
            int rc = tc_initialize(m, strtod(arg, NULL), err, sizeof err);
            if (rc < 0) printf("err %s\n", err); else if (rc > 0) printf("warn %s\n", err); else printf("ok\n");
        } else if (!strcmp(cmd, "out")) {
            if (tc_outputs(m, y, err, sizeof err)) printf("err %s\n", err); else print_vec("y", y, TC_N_OUT);
        } else if (!strcmp(cmd, "run")) {
            long n = strtol(arg, NULL, 10);
            for (long i = 0; i < n && fgets(line, sizeof line, stdin); i++) {
                char *s = line, *e;
                double h = strtod(s, &e), *in = tc_inputs(m);
                s = e;
                for (int j = 0; j < TC_N_IN; j++) { in[j] = strtod(s, &e); s = e; }
                tc_inputs_changed(m);
                if (tc_step(m, tc_time(m), h, err, sizeof err)) { printf("err %s\n", err); continue; }
                if (tc_outputs(m, y, err, sizeof err)) printf("err %s\n", err); else print_vec("y", y, TC_N_OUT);
            }
        } else if (!strcmp(cmd, "save") || !strcmp(cmd, "load") || !strcmp(cmd, "load_into_new")) {
            int k = atoi(arg) & 7;
            if (cmd[0] == 's') {
                free(slot[k]);
                slot_size[k] = tc_state_size(m);
                slot[k] = malloc(slot_size[k]);
                if (!slot[k] || !tc_get_state(m, slot[k], slot_size[k], 0, 0.0)) { printf("err save\n"); continue; }
                printf("ok %zu\n", slot_size[k]);
            } else {
                TcModel *target = cmd[4] == '_' ? tc_new() : m;
                if (!target) return 1;
                if (tc_set_state(target, slot[k], slot_size[k], NULL, NULL, err, sizeof err)) {
                    if (target != m) tc_free(target);
                    printf("err %s\n", err);
                    continue;
                }
                if (target != m) { tc_free(m); m = target; }
                printf("ok\n");
            }
        } else if (!strcmp(cmd, "mats")) {
            const TcMats *s = tc_matrices(m, err, sizeof err);
            if (!s) { printf("err %s\n", err); continue; }
            printf("n %d\n", s->n);
            print_vec("A", s->A, TC_NX_MAX * TC_NX_MAX);
            print_vec("Bz", s->Bz, TC_NX_MAX * TC_N_ROAD);
            print_vec("Bv", s->Bv, TC_NX_MAX * TC_N_ROAD);
            print_vec("Bf", s->Bf, TC_NX_MAX * TC_N_ACT);
            print_vec("G", s->G, TC_NX_MAX * TC_N_ACT);
            print_vec("Cy", s->Cy, TC_N_OUT * TC_NX_MAX);
            print_vec("Dz", s->Dz, TC_N_OUT * TC_N_ROAD);
            print_vec("Dv", s->Dv, TC_N_OUT * TC_N_ROAD);
            print_vec("Df", s->Df, TC_N_OUT * TC_N_ACT);
            print_vec("Hy", s->Hy, TC_N_OUT * 2);
            print_vec("mount_rows", s->mount_rows, 2 * TC_N_Q);
        } else if (!strcmp(cmd, "expm") || !strcmp(cmd, "expmdd") || !strcmp(cmd, "radius")) {
            char *s = (char *)arg, *e;
            int n = (int)strtol(s, &e, 10);
            double *a = malloc(sizeof(double) * (size_t)(n * n)), *E = malloc(sizeof(double) * (size_t)(n * n));
            s = e;
            for (int i = 0; i < n * n; i++) { a[i] = strtod(s, &e); s = e; }
            if (cmd[0] == 'e') {
                if ((cmd[4] ? tc_expm_dd(a, n, E) : tc_expm(a, n, E))) printf("err expm\n");
                else print_vec("E", E, n * n);
            } else {
                printf("r %.17g\n", tc_spectral_radius(a, n));
            }
            free(a);
            free(E);
        } else if (!strcmp(cmd, "repr")) {
            char b[40];
            printf("s %s\n", tc_repr(strtod(arg, NULL), b));
        } else if (!strcmp(cmd, "bench")) {
            /* N steps of H with a changing road: set the 10 inputs, step, read the outputs */
            char *e;
            long n = strtol(arg, &e, 10);
            double h = strtod(e, NULL), t0, sink = 0.0, *in = tc_inputs(m);
            t0 = now();
            for (long i = 0; i < n; i++) {
                double s = 1e-3 * (double)(i % 97) / 97.0;
                for (int j = 0; j < 4; j++) { in[j] = s * (1.0 + 0.1 * j); in[4 + j] = 0.01 * (j - 1.5); }
                tc_inputs_changed(m);
                if (tc_step(m, tc_time(m), h, err, sizeof err)) { printf("err %s\n", err); break; }
                tc_outputs(m, y, err, sizeof err);
                sink += y[0];
            }
            printf("t %.6g %g\n", (now() - t0) / (double)n, sink * 0.0);
        } else if (!strcmp(cmd, "reset")) {
            tc_reset(m);
            printf("ok\n");
        } else {
            printf("err unknown command %s\n", cmd);
        }
    }
    for (int k = 0; k < 8; k++) free(slot[k]);
    tc_free(m);
    return 0;
}
