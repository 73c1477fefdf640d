/*
 * The TruckCab model core in plain C99 (libc + libm): what fmu_src/truckcab_stepping.py's
 * Stepper and the validation of truckcab_fmu.py do, without Python.  The FMI 2.0 / 3.0 fronts
 * sit on top of it; this header knows nothing of FMI.
 *
 * The equations come from truckcab_gen.c, generated from fmu_src/truckcab_model.py by
 * gen_native.py.  Written here by hand: the numerics (the matrix exponential by scaling and
 * squaring with Pade approximants as scipy.linalg.expm does it, LU solves, the eigenvalues for
 * the RK4 substep rule, Levenberg-Marquardt for a nonlinear static equilibrium), the stepping
 * (exact step, RK4 stage maps, road_front_only delay line), the caches and the FMU state.
 *
 * Value references (vr) are TruckCab.fmu's (truckcab_gen.h: TC_VR_*, tc_vars, tc_params).
 *
 * Messages: every function taking (char *err, size_t n) writes a one-line message into err
 * (always NUL-terminated, truncated to n) when it returns non-zero.  The texts are those of the
 * Python FMU's InputError (tm.check_ranges, tm.check_combination, validate_set, do_step), so a
 * front reports "<fmi function>: <message>"; the few naming an FMI 2.0 function (fmi2DoStep,
 * fmi2Reset) are renamed by an FMI 3.0 front as fmi_plumbing.fmi3_names does.
 *
 * Life cycle, as the Python FMU's: tc_new (defaults) -> set parameters, structure, inputs ->
 * tc_initialize(t0) (combination check, static equilibrium) -> [set inputs, tc_step]* ...
 * Outputs may be read at any time: before tc_initialize they are those of the static
 * equilibrium tc_initialize would start from (never NaN; issue 32).
 * One TcModel per FMU instance; no globals, so instances in separate threads are fine.
 */
#ifndef TC_MODEL_H
#define TC_MODEL_H

#include <stddef.h>
#include "truckcab_gen.h"

#define TC_STATE_MAGIC 0x54435331u     /* "TCS1" */
#define TC_STATE_VERSION 2u     /* 2: the Integer twins suspension_id, cab_fore_aft_id */

typedef struct TcModel TcModel;

/* A new instance with every variable at its start value (NULL: out of memory). */
TcModel *tc_new(void);
void tc_free(TcModel *m);
/* Back to the start values, not initialized (fmi2Reset). */
void tc_reset(TcModel *m);

/* Real variables by value reference: the 10 inputs, max_substep, the parameters (set/get) and
 * the outputs (get).  Setting validates first and changes nothing on error: inputs must be
 * finite, parameters within their range (tm.check_ranges) and, once initialized, leave a valid
 * combination (tm.check_combination); fixed variables refuse once initialized.
 * tc_check_real validates only. Returns 0 or -1. */
int tc_check_real(const TcModel *m, unsigned vr, double v, char *err, size_t n);
int tc_set_real(TcModel *m, unsigned vr, double v, char *err, size_t n);
int tc_get_real(TcModel *m, unsigned vr, double *v, char *err, size_t n);
/* suspension, cab_fore_aft (strings) and road_front_only (boolean), fixed once initialized. */
int tc_check_string(const TcModel *m, unsigned vr, const char *v, char *err, size_t n);
int tc_set_string(TcModel *m, unsigned vr, const char *v, char *err, size_t n);
const char *tc_get_string(const TcModel *m, unsigned vr);          /* NULL: not a string variable */
/* suspension_id, cab_fore_aft_id (Integer twins of the strings: 0 = the string's choice, k = name k - 1),
 * fixed once initialized; a value out of 0..count refused with its range. */
int tc_check_integer(const TcModel *m, unsigned vr, int v, char *err, size_t n);
int tc_set_integer(TcModel *m, unsigned vr, int v, char *err, size_t n);
int tc_get_integer(const TcModel *m, unsigned vr, int *v);                 /* -1: not an Integer variable */
int tc_set_boolean(TcModel *m, unsigned vr, int v, char *err, size_t n);
int tc_get_boolean(const TcModel *m, unsigned vr, int *v);

/* The input slots directly (u: road_z_1..4, v: road_v_1..4, f: cab_force_front/rear): the hot
 * path of a host setting all 10 inputs each step.  Values must be finite (not checked). */
double *tc_inputs(TcModel *m);
/* Tell the model tc_inputs() were written: the outputs are those just after the new inputs. */
void tc_inputs_changed(TcModel *m);

/* Start at t0 in the static equilibrium for the current inputs (Stepper.initialize).
 * Returns 0, 1 (a warning in err: the nonlinear equilibrium left a residual acceleration
 * above TC_EQUILIBRIUM_TOL, the run starts with a transient) or -1 (an invalid parameter
 * combination, nothing changed). */
int tc_initialize(TcModel *m, double t0, char *err, size_t n);
int tc_initialized(const TcModel *m);

/* One communication step from t to t + h with the inputs set (Stepper.fast_step / step):
 * the exact discretization for linear mounts (one matrix-vector product per step once h is
 * cached), RK4 substeps for nonlinear ones, the road pieces for road_front_only.  Returns 0,
 * or -1 (nothing changed): not initialized, h not > 0 and finite, t not the model's time, the
 * state would become non-finite. */
int tc_step(TcModel *m, double t, double h, char *err, size_t n);
double tc_time(const TcModel *m);

/* All TC_N_OUT outputs (tm.OUTPUTS order) at the current time.  Returns 0, or -1 with zeros in
 * y when they cannot be computed (before initialization with an invalid combination). */
int tc_outputs(TcModel *m, double *y, char *err, size_t n);
/* Output i (0 <= i < TC_N_OUT) alone: after a fast step only its own row is computed, to the
 * same bits as tc_outputs'. */
int tc_output(TcModel *m, int i, double *v, char *err, size_t n);
/* 1 when every output is certainly finite without computing them (after a fast step: the sum of
 * |coefficient| |input| bounds each output below 1e300); 0: compute them to know. */
int tc_outputs_bounded(const TcModel *m);

/* The state (n_states values, NULL before initialization) and the model's continuous matrices
 * for the current parameters (NULL when the combination is invalid). */
const double *tc_state(const TcModel *m, int *n_states);
const TcMats *tc_matrices(TcModel *m, char *err, size_t n);

/* The FMU state as a flat byte string: a TcStateHeader (magic, version, size, the
 * configuration, inputs, time, state) followed by the road history (3 doubles per segment).
 * front_mode/front_start_time are kept for the FMI front, not interpreted here.
 * tc_set_state validates all of it (as validate_state does) and changes nothing on error. */
typedef struct {
    unsigned int magic, version, size, n_hist;
    int suspension, fore_aft, road_front_only, initialized, n_states, front_mode;
    int suspension_name, fore_aft_name, suspension_id, fore_aft_id;   /* the strings' choices, the twins */
    double front_start_time, max_substep, t, s_out, hist_z_flat;
    double p[TC_N_PARAMS];
    double in[TC_N_IN];
    double x[TC_NX_MAX];
} TcStateHeader;
size_t tc_state_size(const TcModel *m);
/* Writes tc_state_size(m) bytes into buf (size bytes available); returns the bytes written or 0. */
size_t tc_get_state(const TcModel *m, void *buf, size_t size, int front_mode, double front_start_time);
int tc_set_state(TcModel *m, const void *buf, size_t size, int *front_mode, double *front_start_time,
                 char *err, size_t n);

/* Python's repr() of a float (shortest round-trip, 'inf', 'nan', '1e-06'), the form every
 * message uses; buf of at least 32 chars. */
const char *tc_repr(double v, char *buf);

/* Numerics, exposed for the tests: E = expm(A) for an n x n row-major A (n <= 64), as
 * scipy.linalg.expm computes it; returns 0, or -1 when a solve is singular. */
int tc_expm(const double *A, int n, double *E);
int tc_expm_dd(const double *A, int n, double *E);      /* exp(A) in double-double (stiff steps) */
/* Largest |eigenvalue| of an n x n row-major A (n <= TC_NX_MAX); -1 if it does not converge. */
double tc_spectral_radius(const double *A, int n);

#endif
