/*
 * truckcab_step_many: many communication steps in one call, for a host that steps a whole
 * input table (the harness's ride and sweeps: harness.simulate.step_loop).  Not an FMI
 * function and not needed by any host.  It calls the front's own set-inputs, doStep and
 * get-outputs functions in turn, so every check, log line and state change is theirs and
 * the outputs equal those of the separate calls bit for bit; what it saves is the host's
 * per-call overhead (three foreign calls a step from Python's ctypes, about 4 us).
 *
 * Included once at the end of each native front, which defines the three adapters below
 * over its fmi2* or fmi3* functions (statuses: 0 OK, 1 Warning, > 1 stop).
 */
#ifndef FMI_STEP_MANY_H
#define FMI_STEP_MANY_H

#include <stddef.h>

typedef int (*TcSetInputs)(void *c, const unsigned *vr, size_t n, const double *v);
typedef int (*TcDoStep)(void *c, double t, double h);
typedef int (*TcGetOutputs)(void *c, const unsigned *vr, size_t n, double *v);

/* Steps k = first .. first + n - 1, each from t0 + k h (so a table stepped in several calls
 * gets the times of one loop, to the bit): set row k - first of inputs (rows in_stride
 * doubles apart), step, get the outputs into row k - first of outputs.  *done: steps
 * completed.  Returns the worst status (it stops at the first call above Warning). */
static int tc_step_many_loop(void *c, TcSetInputs set, TcDoStep step, TcGetOutputs get,
                             const unsigned *in_vr, size_t nin, const double *inputs, size_t in_stride,
                             const unsigned *out_vr, size_t nout, double *outputs, size_t out_stride,
                             size_t first, size_t n, double t0, double h, size_t *done) {
    int worst = 0;
    size_t k;
    for (k = 0; k < n; k++) {
        int s = set(c, in_vr, nin, inputs + k * in_stride);
        if (s <= 1) {
            worst = s > worst ? s : worst;
            s = step(c, t0 + (double)(first + k) * h, h);
        }
        if (s <= 1) {
            worst = s > worst ? s : worst;
            s = get(c, out_vr, nout, outputs + k * out_stride);
        }
        if (s > 1) {
            worst = s;
            break;
        }
        worst = s > worst ? s : worst;
    }
    if (done) *done = k;
    return worst;
}

#endif
