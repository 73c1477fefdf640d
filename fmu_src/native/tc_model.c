/*
 * The TruckCab model core (tc_model.h): numerics, stepping, caches, validation, FMU state.
 * Mirrors fmu_src/truckcab_stepping.py (Stepper) and the checks of truckcab_model.py /
 * truckcab_fmu.py; the equations themselves are generated (truckcab_gen.c).
 */
#include "tc_model.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define NQ TC_N_Q
#define NIN TC_N_IN
#define NX TC_NX_MAX
#define NOUT TC_N_OUT
#define NA_MAX (NIN + NX)          /* [u, v, f, x] */
#define NY_MAX (NA_MAX + 8)        /* [X, F1, F2, F3, F4] of the RK4 stage maps */
#define NZ (NIN + NX + 2)          /* z = [u, v, f, x, F_nl] */
#define N_CACHE 16                 /* entries of each per-step-size cache (least recently used dropped) */
#define SROWS 64                   /* rows of a linear step map, padded: a constant trip count lets gcc -O2
                                    * vectorize the hot loop (x+ and y+ are 18..20 + 41 rows) */
#define XROWS 24                   /* the state rows of S computed by a step (n <= 20), padded likewise */
typedef char xrows_cover_the_state[XROWS >= TC_NX_MAX ? 1 : -1];
#define EXPM_NMAX 64

/* ------------------------------------------------------------------------------------------
 * Messages
 * ---------------------------------------------------------------------------------------- */

static int fail(char *err, size_t n, const char *fmt, ...) {
    if (err && n) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err, n, fmt, ap);
        va_end(ap);
    }
    return -1;
}

const char *tc_repr(double v, char *buf) {
    char tmp[40], digits[20];
    int prec, exp10, nd = 0, neg;
    if (isnan(v)) { strcpy(buf, "nan"); return buf; }
    if (isinf(v)) { strcpy(buf, v > 0 ? "inf" : "-inf"); return buf; }
    if (v == 0.0) { strcpy(buf, signbit(v) ? "-0.0" : "0.0"); return buf; }
    /* the shortest %e form that reads back to v */
    for (prec = 0; prec < 17; prec++) {
        snprintf(tmp, sizeof tmp, "%.*e", prec, v);
        if (strtod(tmp, NULL) == v) break;
    }
    neg = tmp[0] == '-';
    {
        const char *s = tmp + neg;
        for (; *s && *s != 'e'; s++)
            if (*s >= '0' && *s <= '9') digits[nd++] = *s;
        exp10 = atoi(s + 1);
    }
    while (nd > 1 && digits[nd - 1] == '0') nd--;
    digits[nd] = 0;
    {
        char *o = buf;
        if (neg) *o++ = '-';
        if (exp10 >= -4 && exp10 < 16) {            /* Python's repr: fixed notation */
            if (exp10 < 0) {
                *o++ = '0'; *o++ = '.';
                for (int k = 0; k < -exp10 - 1; k++) *o++ = '0';
                for (int k = 0; k < nd; k++) *o++ = digits[k];
            } else {
                for (int k = 0; k <= exp10; k++) *o++ = k < nd ? digits[k] : '0';
                *o++ = '.';
                if (nd > exp10 + 1) for (int k = exp10 + 1; k < nd; k++) *o++ = digits[k];
                else *o++ = '0';
            }
            *o = 0;
        } else {
            *o++ = digits[0];
            if (nd > 1) { *o++ = '.'; for (int k = 1; k < nd; k++) *o++ = digits[k]; }
            sprintf(o, "e%c%02d", exp10 < 0 ? '-' : '+', abs(exp10));
        }
    }
    return buf;
}

/* Python's repr() of a str (single quotes unless it holds ' and no "). */
static void repr_str(const char *s, char *buf, size_t n) {
    char q = strchr(s, '\'') && !strchr(s, '"') ? '"' : '\'';
    size_t k = 0;
    if (n < 8) { if (n) buf[0] = 0; return; }
    buf[k++] = q;
    for (; *s && k + 6 < n; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '\\' || c == (unsigned char)q) { buf[k++] = '\\'; buf[k++] = (char)c; }
        else if (c == '\n') { buf[k++] = '\\'; buf[k++] = 'n'; }
        else if (c == '\r') { buf[k++] = '\\'; buf[k++] = 'r'; }
        else if (c == '\t') { buf[k++] = '\\'; buf[k++] = 't'; }
        else if (c < 0x20 || c == 0x7f) k += (size_t)snprintf(buf + k, n - k, "\\x%02x", c);
        else buf[k++] = (char)c;
    }
    buf[k++] = q;
    buf[k] = 0;
}

/* ------------------------------------------------------------------------------------------
 * Dense linear algebra (row-major, small n)
 * ---------------------------------------------------------------------------------------- */

/* C = A B, A (r x k), B (k x c). */
static void matmul(const double *A, const double *B, double *C, int r, int k, int c) {
    for (int i = 0; i < r; i++) {
        double *ci = C + (size_t)i * c;
        for (int j = 0; j < c; j++) ci[j] = 0.0;
        for (int l = 0; l < k; l++) {
            const double a = A[(size_t)i * k + l];
            const double *bl = B + (size_t)l * c;
            if (a != 0.0) for (int j = 0; j < c; j++) ci[j] += a * bl[j];
        }
    }
}

/* LU with partial pivoting in place (n x n); 0, or -1 when singular. */
static int lu_factor(double *A, int n, int *piv) {
    for (int k = 0; k < n; k++) {
        int p = k;
        double best = fabs(A[k * n + k]);
        for (int i = k + 1; i < n; i++)
            if (fabs(A[i * n + k]) > best) { best = fabs(A[i * n + k]); p = i; }
        piv[k] = p;
        if (best == 0.0 || !isfinite(best)) return -1;
        if (p != k)
            for (int j = 0; j < n; j++) { double t = A[k * n + j]; A[k * n + j] = A[p * n + j]; A[p * n + j] = t; }
        for (int i = k + 1; i < n; i++) {
            double l = A[i * n + k] /= A[k * n + k];
            if (l != 0.0) for (int j = k + 1; j < n; j++) A[i * n + j] -= l * A[k * n + j];
        }
    }
    return 0;
}

/* Solve LU X = B for nrhs columns of B (n x nrhs, row-major) in place. */
static void lu_solve(const double *LU, int n, const int *piv, double *B, int nrhs) {
    for (int k = 0; k < n; k++)
        if (piv[k] != k)
            for (int j = 0; j < nrhs; j++) {
                double t = B[k * nrhs + j]; B[k * nrhs + j] = B[piv[k] * nrhs + j]; B[piv[k] * nrhs + j] = t;
            }
    for (int i = 0; i < n; i++)
        for (int k = 0; k < i; k++) {
            double l = LU[i * n + k];
            if (l != 0.0) for (int j = 0; j < nrhs; j++) B[i * nrhs + j] -= l * B[k * nrhs + j];
        }
    for (int i = n - 1; i >= 0; i--) {
        for (int k = i + 1; k < n; k++) {
            double u = LU[i * n + k];
            if (u != 0.0) for (int j = 0; j < nrhs; j++) B[i * nrhs + j] -= u * B[k * nrhs + j];
        }
        for (int j = 0; j < nrhs; j++) B[i * nrhs + j] /= LU[i * n + i];
    }
}

/* Solve T^T X = B where LU holds T = P L U (lu_factor of T): U^T y = B, L^T z = y, X = P z. */
static void lu_solve_transposed(const double *LU, int n, const int *piv, double *B, int nrhs) {
    for (int i = 0; i < n; i++) {                   /* U^T (lower) forward */
        for (int k = 0; k < i; k++) {
            double u = LU[k * n + i];
            if (u != 0.0) for (int j = 0; j < nrhs; j++) B[i * nrhs + j] -= u * B[k * nrhs + j];
        }
        for (int j = 0; j < nrhs; j++) B[i * nrhs + j] /= LU[i * n + i];
    }
    for (int i = n - 1; i >= 0; i--)                /* L^T (unit upper) backward */
        for (int k = i + 1; k < n; k++) {
            double l = LU[k * n + i];
            if (l != 0.0) for (int j = 0; j < nrhs; j++) B[i * nrhs + j] -= l * B[k * nrhs + j];
        }
    for (int k = n - 1; k >= 0; k--)                /* X = P z: the swaps in reverse */
        if (piv[k] != k)
            for (int j = 0; j < nrhs; j++) {
                double t = B[k * nrhs + j]; B[k * nrhs + j] = B[piv[k] * nrhs + j]; B[piv[k] * nrhs + j] = t;
            }
}

static double norm1(const double *A, int n) {            /* largest column sum of |A| */
    double best = 0.0;
    for (int j = 0; j < n; j++) {
        double s = 0.0;
        for (int i = 0; i < n; i++) s += fabs(A[i * n + j]);
        if (s > best) best = s;
    }
    return best;
}

/* w_out = |A|^T w_in: one "spin" of scipy's exact 1-norm of a power of |A|. */
static void spin(const double *absA, int n, const double *in, double *out) {
    for (int j = 0; j < n; j++) out[j] = 0.0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) out[j] += absA[i * n + j] * in[i];
}

/* max(0, ceil(log2(temp / normA / coeff) / div)): the Al-Mohy & Higham ell; 0 when not finite */
static int ell(double temp, double normA, double coeff, double div) {
    double v = ceil(log2(temp / normA / coeff) / div);
    return isfinite(v) && v > 0.0 ? (v > 1e6 ? 1000000 : (int)v) : 0;
}

static double vmax(const double *w, int n) {
    double t = 0.0;
    for (int i = 0; i < n; i++) if (w[i] > t) t = w[i];
    return t;
}

/* expm as scipy.linalg.expm (scipy >= 1.9, linalg/src/_matfuncs_expm.c): Higham 2005's Pade
 * degrees m in {3, 5, 7, 9, 13} picked from the exact 1-norms of A^4, A^6, A^8, A^10, the
 * Al-Mohy & Higham 2009 correction ell from |A|^(2m+1), scaling by 2^-s, U and V, the solve
 * (V - U) X = U, E = I + 2 X, s squarings. */
int tc_expm(const double *A0, int n, double *E) {
    static const double theta[5] = {1.495585217958292e-002, 2.539398330063230e-001, 9.504178996162932e-001,
                                    2.097847961257068e+000, 4.250000000000000e+000};
    static const double coeff[5] = {1.1191048088221578e-11, 1.1167770708198077e-06, 4.9826124310493469e-01,
                                    6.5662862500000000e+05, 1.2573361865339437e+19};
    const int n2 = n * n;
    double *buf, *Am[6], *absA, *w0, *w1, normA, temp, d4, d6, d8 = 0.0, d10, eta0, eta2 = 0.0;
    int m = 13, s = 0, lm, piv[EXPM_NMAX], rc = 0;
    if (n < 1 || n > EXPM_NMAX) return -1;
    buf = malloc(sizeof(double) * (size_t)(7 * n2 + 2 * n));
    if (!buf) return -1;
    for (int k = 0; k < 6; k++) Am[k] = buf + (size_t)k * n2;
    absA = buf + 6 * (size_t)n2;
    w0 = absA + n2;
    w1 = w0 + n;
    memcpy(Am[0], A0, sizeof(double) * (size_t)n2);
    for (int i = 0; i < n2; i++) absA[i] = fabs(A0[i]);
    for (int i = 0; i < n; i++) w0[i] = 1.0;
    spin(absA, n, w0, w1);
    normA = vmax(w1, n);
    matmul(Am[0], Am[0], Am[1], n, n, n);                  /* A2 */
    matmul(Am[1], Am[1], Am[2], n, n, n);                  /* A4 */
    matmul(Am[1], Am[2], Am[3], n, n, n);                  /* A6 */
    d4 = pow(norm1(Am[2], n), 0.25);
    d6 = pow(norm1(Am[3], n), 1.0 / 6.0);
    eta0 = fmax(d4, d6);
    if (normA == 0.0) { m = 3; goto pade; }                /* A = 0: any degree is exact */
    for (int i = 0; i < 3; i++) { spin(absA, n, w1, w0); spin(absA, n, w0, w1); }        /* |A|^7 */
    temp = vmax(w1, n);
    lm = ell(temp, normA, coeff[0], 6);
    if (eta0 < theta[0] && lm == 0) { m = 3; goto pade; }
    for (int i = 0; i < 2; i++) { spin(absA, n, w1, w0); spin(absA, n, w0, w1); }        /* |A|^11 */
    temp = vmax(w1, n);
    lm = ell(temp, normA, coeff[1], 10);
    if (eta0 < theta[1] && lm == 0) { m = 5; goto pade; }
    matmul(Am[2], Am[2], Am[4], n, n, n);                  /* A8 */
    d8 = pow(norm1(Am[4], n), 0.125);
    eta2 = fmax(d6, d8);
    for (int i = 0; i < 2; i++) { spin(absA, n, w1, w0); spin(absA, n, w0, w1); }        /* |A|^15 */
    temp = vmax(w1, n);
    lm = ell(temp, normA, coeff[2], 14);
    if (eta2 < theta[2] && lm == 0) { m = 7; goto pade; }
    for (int i = 0; i < 2; i++) { spin(absA, n, w1, w0); spin(absA, n, w0, w1); }        /* |A|^19 */
    temp = vmax(w1, n);
    lm = ell(temp, normA, coeff[3], 18);
    if (eta2 < theta[3] && lm == 0) { m = 9; goto pade; }
    matmul(Am[3], Am[2], Am[4], n, n, n);                  /* A10 */
    d10 = pow(norm1(Am[4], n), 0.1);
    {
        double eta3 = fmax(d8, d10), eta4 = fmin(eta2, eta3);
        s = (int)ceil(log2(eta4 / theta[4]));
        s = s < 0 ? 0 : s;
    }
    if (s != 0) {
        double f = pow(2.0, -s);
        for (int i = 0; i < n2; i++) absA[i] *= f;
        f = pow(2.0, -19.0 * s);
        for (int i = 0; i < n; i++) w1[i] *= f;
        normA *= pow(2.0, -s);
    }
    for (int i = 0; i < 4; i++) { spin(absA, n, w1, w0); spin(absA, n, w0, w1); }        /* |A|^27 */
    temp = vmax(w1, n);
    lm = ell(temp, normA, coeff[4], 26.0);
    s += lm;
    if (s != 0) {
        double s0 = pow(2.0, -s), s1 = pow(4.0, -s), s2 = pow(16.0, -s), s3 = pow(64.0, -s);
        for (int i = 0; i < n2; i++) { Am[0][i] *= s0; Am[1][i] *= s1; Am[2][i] *= s2; Am[3][i] *= s3; }
    }
pade: {
        /* U in Am[3], V in Am[1] (scipy's pade_UV_calc) */
        double *A = Am[0], *A2 = Am[1], *A4 = Am[2], *A6 = Am[3], *A8 = Am[4], *U = Am[5];
        double *V = Am[1], *T = Am[4];
        if (m == 3) {
            static const double b[] = {120.0, 60.0, 12.0};
            matmul(A, A2, U, n, n, n);
            for (int i = 0; i < n2; i++) U[i] += b[1] * A[i];
            for (int i = 0; i < n2; i++) V[i] = b[2] * A2[i];
            for (int i = 0; i < n; i++) V[i * n + i] += b[0];
        } else if (m == 5) {
            static const double b[] = {30240.0, 15120.0, 3360.0, 420.0, 30.0};
            for (int i = 0; i < n2; i++) T[i] = A4[i] + b[3] * A2[i];
            for (int i = 0; i < n; i++) T[i * n + i] += b[1];
            matmul(A, T, U, n, n, n);
            for (int i = 0; i < n2; i++) V[i] = b[4] * A4[i] + b[2] * A2[i];
            for (int i = 0; i < n; i++) V[i * n + i] += b[0];
        } else if (m == 7) {
            static const double b[] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0};
            for (int i = 0; i < n2; i++) T[i] = A6[i] + b[5] * A4[i] + b[3] * A2[i];
            for (int i = 0; i < n; i++) T[i * n + i] += b[1];
            for (int i = 0; i < n2; i++) V[i] = b[6] * A6[i] + b[4] * A4[i] + b[2] * A2[i];
            for (int i = 0; i < n; i++) V[i * n + i] += b[0];
            matmul(A, T, U, n, n, n);
        } else if (m == 9) {
            static const double b[] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0,
                                       2162160.0, 110880.0, 3960.0, 90.0};
            for (int i = 0; i < n2; i++) {
                double t1 = A8[i], t2 = A2[i];
                T[i] = t1 + b[7] * A6[i] + b[5] * A4[i] + b[3] * t2;
                V[i] = b[8] * t1 + b[6] * A6[i] + b[4] * A4[i] + b[2] * t2;
            }
            for (int i = 0; i < n; i++) { T[i * n + i] += b[1]; V[i * n + i] += b[0]; }
            matmul(A, T, U, n, n, n);
        } else {
            static const double b[] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                       1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
                                       33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0};
            double *W = malloc(sizeof(double) * (size_t)n2 * 2);
            double *N = Am[4], *Q;
            if (!W) { free(buf); return -1; }
            Q = W + n2;
            for (int i = 0; i < n2; i++) {
                double t1 = A2[i], t2 = A4[i], t3 = A6[i];
                N[i] = b[7] * t3 + b[5] * t2 + b[3] * t1;          /* N (scipy's Am[2]) */
                Q[i] = b[12] * t3 + b[10] * t2 + b[8] * t1;        /* Q (Am[4]) */
                V[i] = b[6] * t3 + b[4] * t2 + b[2] * t1;          /* R (Am[1]) */
                W[i] = t3 + b[11] * t2 + b[9] * t1;                /* M (work) */
            }
            for (int i = 0; i < n; i++) { N[i * n + i] += b[1]; V[i * n + i] += b[0]; }
            /* V = A6 Q + R; U = A (A6 M + N) */
            matmul(A6, Q, U, n, n, n);
            for (int i = 0; i < n2; i++) V[i] += U[i];
            matmul(A6, W, U, n, n, n);
            for (int i = 0; i < n2; i++) N[i] += U[i];
            matmul(A, N, U, n, n, n);
            free(W);
        }
        /* (V - U) X = U, E = I + 2 X; as scipy: LU of (V - U)^T with row pivoting (dgetrf on
         * the row-major array), then the transposed solve (dgetrs 'T') */
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) Am[0][j * n + i] = V[i * n + j] - U[i * n + j];
        if (lu_factor(Am[0], n, piv)) { rc = -1; goto done; }
        lu_solve_transposed(Am[0], n, piv, U, n);
        for (int i = 0; i < n2; i++) U[i] *= 2.0;
        for (int i = 0; i < n; i++) U[i * n + i] += 1.0;
        for (int k = 0; k < s; k++) {
            matmul(U, U, Am[0], n, n, n);
            memcpy(U, Am[0], sizeof(double) * (size_t)n2);
        }
        memcpy(E, U, sizeof(double) * (size_t)n2);
    }
done:
    free(buf);
    return rc;
}

/* exp(A) in double-double, rounded to double: tm.expm_double_double in the same operation order
 * (its section comment: why, and the method).  Written by hand: there is no extended-precision
 * exponential to use.  The products whose rounding the error-free transformations rely on are
 * kept apart with volatile, so a compiler that contracts a * b + c into an fma (-ffp-contract=fast
 * where the target has one) gives the same bits as numpy. */
static void two_prod(double a, double b, double *p, double *e) {
    volatile double pv = a * b, ta = 134217729.0 * a, tb = 134217729.0 * b;
    const double ah = ta - (ta - a), al = a - ah, bh = tb - (tb - b), bl = b - bh;
    volatile double hh = ah * bh, hl = ah * bl, lh = al * bh, ll = al * bl;
    *p = pv;
    *e = ((hh - pv) + hl + lh) + ll;
}

static void two_sum(double a, double b, double *s, double *e) {
    const double t = a + b, bb = t - a;
    *e = (a - (t - bb)) + (b - bb);
    *s = t;
}

static void fast_two_sum(double a, double b, double *s, double *e) {
    const double t = a + b;
    *e = b - (t - a);
    *s = t;
}

static void dd_add(double ah, double al, double bh, double bl, double *sh, double *sl) {
    double s, e, t, f;
    two_sum(ah, bh, &s, &e);
    two_sum(al, bl, &t, &f);
    fast_two_sum(s, e + t, &s, &e);
    fast_two_sum(s, e + f, sh, sl);
}

/* C = A B in double-double, (n x n) each, C apart from A and B.  The n products of each entry
 * are summed pairwise as tm._dd_matmul sums them ([0 + 1, 2 + 3, ...], the odd last carried). */
static void dd_matmul(const double *Ah, const double *Al, const double *Bh, const double *Bl, double *Ch,
                      double *Cl, int n) {
    double sh[EXPM_NMAX], sl[EXPM_NMAX];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            int len = n;
            for (int k = 0; k < n; k++) {
                const double ah = Ah[i * n + k], al = Al[i * n + k], bh = Bh[k * n + j], bl = Bl[k * n + j];
                volatile double x = ah * bl, y = al * bh;
                double p, e;
                two_prod(ah, bh, &p, &e);
                fast_two_sum(p, e + (x + y), &sh[k], &sl[k]);
            }
            while (len > 1) {
                const int m = len / 2;
                for (int k = 0; k < m; k++) dd_add(sh[2 * k], sl[2 * k], sh[2 * k + 1], sl[2 * k + 1], &sh[k], &sl[k]);
                if (len % 2) { sh[m] = sh[len - 1]; sl[m] = sl[len - 1]; }
                len = m + len % 2;
            }
            Ch[i * n + j] = sh[0];
            Cl[i * n + j] = sl[0];
        }
}

int tc_expm_dd(const double *A, int n, double *E) {
    const int n2 = n * n;
    double norm = 0.0, *buf;
    double *As, *zero, *Xh, *Xl, *Ph, *Pl;
    int s = 0;
    if (n < 1 || n > EXPM_NMAX) return -1;
    buf = malloc(sizeof(double) * (size_t)n2 * 6);
    if (!buf) return -1;
    As = buf; zero = As + n2; Xh = zero + n2; Xl = Xh + n2; Ph = Xl + n2; Pl = Ph + n2;
    for (int j = 0; j < n; j++) {                          /* ||A||_1, the column sums in row order */
        double c = 0.0;
        for (int i = 0; i < n; i++) c += fabs(A[i * n + j]);
        if (c > norm) norm = c;
    }
    if (norm > 0.0) { frexp(norm, &s); s = s < 0 ? 0 : s; }   /* ||A||_1 < 2^s */
    for (int i = 0; i < n2; i++) { As[i] = ldexp(A[i], -s); zero[i] = 0.0; Xh[i] = 0.0; Xl[i] = 0.0; }
    for (int i = 0; i < n; i++) Xh[i * n + i] = 1.0;
    for (int k = TC_DD_TAYLOR_DEGREE; k >= 1; k--) {        /* Horner: X = I + As X / k */
        const double dk = (double)k;
        dd_matmul(As, zero, Xh, Xl, Ph, Pl, n);
        for (int i = 0; i < n2; i++) {
            double q1 = Ph[i] / dk, q2, p1, p2, r, e;
            two_prod(q1, dk, &p1, &p2);
            two_sum(Ph[i], -p1, &r, &e);
            q2 = (r + ((e - p2) + Pl[i])) / dk;
            fast_two_sum(q1, q2, &q1, &q2);
            dd_add(i % (n + 1) == 0 ? 1.0 : 0.0, 0.0, q1, q2, &Xh[i], &Xl[i]);
        }
    }
    for (int k = 0; k < s; k++) {
        dd_matmul(Xh, Xl, Xh, Xl, Ph, Pl, n);
        memcpy(Xh, Ph, sizeof(double) * (size_t)n2);
        memcpy(Xl, Pl, sizeof(double) * (size_t)n2);
    }
    for (int i = 0; i < n2; i++) E[i] = Xh[i] + Xl[i];
    free(buf);
    return 0;
}

/* Eigenvalues by balancing, reduction to Hessenberg form by elimination and the shifted QR
 * algorithm (the classic balanc / elmhes / hqr sequence); returns max |lambda| or -1. */
double tc_spectral_radius(const double *A0, int n) {
    double a[NX + 1][NX + 1], wr[NX + 1], wi[NX + 1];
    if (n < 1 || n > NX) return -1.0;
    for (int i = 1; i <= n; i++)
        for (int j = 1; j <= n; j++) a[i][j] = A0[(i - 1) * n + (j - 1)];
    /* balance */
    for (int last = 0; !last;) {
        last = 1;
        for (int i = 1; i <= n; i++) {
            double r = 0.0, c = 0.0;
            for (int j = 1; j <= n; j++)
                if (j != i) { c += fabs(a[j][i]); r += fabs(a[i][j]); }
            if (c != 0.0 && r != 0.0) {
                double g = r / 2.0, f = 1.0, s = c + r;
                while (c < g) { f *= 2.0; c *= 4.0; }
                g = r * 2.0;
                while (c > g) { f /= 2.0; c /= 4.0; }
                if ((c + r) / f < 0.95 * s) {
                    last = 0;
                    g = 1.0 / f;
                    for (int j = 1; j <= n; j++) a[i][j] *= g;
                    for (int j = 1; j <= n; j++) a[j][i] *= f;
                }
            }
        }
    }
    /* Hessenberg by Gaussian elimination with pivoting */
    for (int m = 2; m < n; m++) {
        double x = 0.0;
        int i = m;
        for (int j = m; j <= n; j++)
            if (fabs(a[j][m - 1]) > fabs(x)) { x = a[j][m - 1]; i = j; }
        if (i != m) {
            for (int j = m - 1; j <= n; j++) { double t = a[i][j]; a[i][j] = a[m][j]; a[m][j] = t; }
            for (int j = 1; j <= n; j++) { double t = a[j][i]; a[j][i] = a[j][m]; a[j][m] = t; }
        }
        if (x != 0.0)
            for (i = m + 1; i <= n; i++) {
                double y = a[i][m - 1];
                if (y != 0.0) {
                    y /= x;
                    a[i][m - 1] = y;
                    for (int j = m; j <= n; j++) a[i][j] -= y * a[m][j];
                    for (int j = 1; j <= n; j++) a[j][m] += y * a[j][i];
                }
            }
    }
    for (int i = 3; i <= n; i++)
        for (int j = 1; j < i - 1; j++) a[i][j] = 0.0;
    /* QR iterations with Francis double shifts */
    {
        int nn = n, m, l, its;
        double anorm = 0.0, t = 0.0, p = 0.0, q = 0.0, r = 0.0, s, w, x, y, z, u, v;
        for (int i = 1; i <= n; i++)
            for (int j = i > 1 ? i - 1 : 1; j <= n; j++) anorm += fabs(a[i][j]);
        while (nn >= 1) {
            its = 0;
            do {
                for (l = nn; l >= 2; l--) {
                    s = fabs(a[l - 1][l - 1]) + fabs(a[l][l]);
                    if (s == 0.0) s = anorm;
                    if (fabs(a[l][l - 1]) <= DBL_EPSILON * s) { a[l][l - 1] = 0.0; break; }
                }
                x = a[nn][nn];
                if (l == nn) {
                    wr[nn] = x + t; wi[nn--] = 0.0;
                } else {
                    y = a[nn - 1][nn - 1];
                    w = a[nn][nn - 1] * a[nn - 1][nn];
                    if (l == nn - 1) {
                        p = 0.5 * (y - x);
                        q = p * p + w;
                        z = sqrt(fabs(q));
                        x += t;
                        if (q >= 0.0) {
                            z = p + (p >= 0.0 ? fabs(z) : -fabs(z));
                            wr[nn - 1] = wr[nn] = x + z;
                            if (z != 0.0) wr[nn] = x - w / z;
                            wi[nn - 1] = wi[nn] = 0.0;
                        } else {
                            wr[nn - 1] = wr[nn] = x + p;
                            wi[nn - 1] = -(wi[nn] = z);
                        }
                        nn -= 2;
                    } else {
                        if (its == 60) return -1.0;
                        if (its == 10 || its == 20 || its == 40) {      /* exceptional shift */
                            t += x;
                            for (int i = 1; i <= nn; i++) a[i][i] -= x;
                            s = fabs(a[nn][nn - 1]) + fabs(a[nn - 1][nn - 2]);
                            y = x = 0.75 * s;
                            w = -0.4375 * s * s;
                        }
                        ++its;
                        for (m = nn - 2; m >= l; m--) {
                            z = a[m][m];
                            r = x - z;
                            s = y - z;
                            p = (r * s - w) / a[m + 1][m] + a[m][m + 1];
                            q = a[m + 1][m + 1] - z - r - s;
                            r = a[m + 2][m + 1];
                            s = fabs(p) + fabs(q) + fabs(r);
                            p /= s; q /= s; r /= s;
                            if (m == l) break;
                            u = fabs(a[m][m - 1]) * (fabs(q) + fabs(r));
                            v = fabs(p) * (fabs(a[m - 1][m - 1]) + fabs(z) + fabs(a[m + 1][m + 1]));
                            if (u <= DBL_EPSILON * v) break;
                        }
                        for (int i = m + 2; i <= nn; i++) {
                            a[i][i - 2] = 0.0;
                            if (i != m + 2) a[i][i - 3] = 0.0;
                        }
                        for (int k = m; k <= nn - 1; k++) {
                            if (k != m) {
                                p = a[k][k - 1];
                                q = a[k + 1][k - 1];
                                r = 0.0;
                                if (k != nn - 1) r = a[k + 2][k - 1];
                                if ((x = fabs(p) + fabs(q) + fabs(r)) != 0.0) { p /= x; q /= x; r /= x; }
                            }
                            s = sqrt(p * p + q * q + r * r);
                            if (p < 0.0) s = -s;
                            if (s != 0.0) {
                                if (k == m) {
                                    if (l != m) a[k][k - 1] = -a[k][k - 1];
                                } else {
                                    a[k][k - 1] = -s * x;
                                }
                                p += s;
                                x = p / s; y = q / s; z = r / s;
                                q /= p; r /= p;
                                for (int j = k; j <= nn; j++) {
                                    p = a[k][j] + q * a[k + 1][j];
                                    if (k != nn - 1) { p += r * a[k + 2][j]; a[k + 2][j] -= p * z; }
                                    a[k + 1][j] -= p * y;
                                    a[k][j] -= p * x;
                                }
                                {
                                    int mmin = nn < k + 3 ? nn : k + 3;
                                    for (int i = l; i <= mmin; i++) {
                                        p = x * a[i][k] + y * a[i][k + 1];
                                        if (k != nn - 1) { p += z * a[i][k + 2]; a[i][k + 2] -= p * r; }
                                        a[i][k + 1] -= p * q;
                                        a[i][k] -= p;
                                    }
                                }
                            }
                        }
                    }
                }
            } while (l < nn - 1);
        }
    }
    {
        double best = 0.0;
        for (int i = 1; i <= n; i++) {
            double mag = hypot(wr[i], wi[i]);
            if (!isfinite(mag)) return -1.0;
            if (mag > best) best = mag;
        }
        return best;
    }
}

/* ------------------------------------------------------------------------------------------
 * The model
 * ---------------------------------------------------------------------------------------- */

typedef struct {                 /* Phi, Gamma of tm.step_matrices for one h (Stepper.disc) */
    double key, h;
    unsigned long used;          /* 0: free */
    double phi[NX * NX], gamma[NX * NIN];
} Disc;

typedef struct {                 /* the LinearStep or RK4Step for one h (Stepper.cache) */
    double key, h;
    unsigned long used;
    int n_sub;
    double S[NA_MAX * SROWS];            /* linear: column j of [Gamma|Phi ; C_h] at S + j SROWS */
    double Xn[NA_MAX * NY_MAX];          /* RK4: Y -> X after a substep, row-major (na x ny) */
    double E[4][4 * NY_MAX];             /* RK4: E1 (4 x na), E2..E4 (4 x na + 2 (k - 1)) */
    double C[NOUT * (NA_MAX + 2)];       /* RK4: outputs after the step over [u, v, f, x, F] */
    double ymax[NA_MAX + 2];             /* per column of the outputs' map: max |coefficient| (NaN kept) */
} StepMap;

struct TcModel {
    /* configuration */
    double p[TC_N_PARAMS];
    int suspension, fore_aft, road_front_only;   /* suspension, fore_aft: the choices in force (choose()) */
    int suspension_name, fore_aft_name;          /* the String variables' choices */
    int suspension_id, fore_aft_id;              /* their Integer twins: 0 = the string's, k = name k - 1 */
    double max_substep;
    /* inputs, state, F_nl: z = [u, v, f, x, F] (the Stepper's packed vector) */
    double z[NZ];
    double t, s_out;
    int initialized;
    double y[NOUT];
    /* 0: to be computed (the generic path), 1: in y, 2 / 3: pending after a fast step, computed
     * only when read (a host reads a few of the 41): 2 = rows n.. of y_map->S over y_w (the
     * linear step's [u, v, f, x] before it), 3 = y_map->C over y_w (= z after an RK4 step) */
    int y_valid;
    const StepMap *y_map;
    double y_w[NA_MAX + 2];
    double f_at_x[2];
    int f_at_x_valid;
    /* road_front_only: the front road's history, segments off .. off + n_hist - 1 */
    double hist_z_flat;
    size_t hist_off, hist_n, hist_cap;
    double *hist;                        /* (t, z, v) triples */
    double *cuts;                        /* scratch for the piece cuts */
    size_t cuts_cap;
    /* derived from the configuration (model_update) */
    int mats_state;                      /* 0: stale, 1: valid, -1: invalid combination */
    char mats_err[256];
    TcMats mats;
    int n, na, nonlinear;
    double fastest, delays[4], max_delay;
    unsigned long clock;
    Disc *disc;                          /* N_CACHE each */
    StepMap *maps;
    StepMap *last;
};

static int param_index(const char *name) {
    for (int i = 0; i < TC_N_PARAMS; i++)
        if (!strcmp(tc_params[i].name, name)) return i;
    return -1;
}

static const char *var_name(unsigned vr) {
    return vr < TC_N_VARS ? tc_vars[vr].name : "?";
}

static void materialize_outputs(TcModel *m);

static void clear_maps(TcModel *m) {
    materialize_outputs(m);             /* pending outputs read a map: computed before it is dropped */
    for (int i = 0; i < N_CACHE; i++) m->maps[i].used = 0;
    m->last = NULL;
}

static void forget_model(TcModel *m) {
    m->mats_state = 0;
    m->f_at_x_valid = 0;
    for (int i = 0; i < N_CACHE; i++) m->disc[i].used = 0;
    clear_maps(m);
    m->y_valid = 0;
}

/* The suspension and fore-aft structure in force: an Integer twin's if it is not 0, else the string's. */
static void choose(TcModel *m) {
    m->suspension = m->suspension_id ? m->suspension_id - 1 : m->suspension_name;
    m->fore_aft = m->fore_aft_id ? m->fore_aft_id - 1 : m->fore_aft_name;
}

void tc_reset(TcModel *m) {
    for (int i = 0; i < TC_N_PARAMS; i++) m->p[i] = tc_params[i].start;
    m->suspension_name = TC_SUS_CONVENTIONAL;
    m->fore_aft_name = TC_FA_MOUNT_PLANE;
    m->suspension_id = m->fore_aft_id = 0;
    choose(m);
    m->road_front_only = 0;
    m->max_substep = TC_MAX_SUBSTEP_DEFAULT;
    memset(m->z, 0, sizeof m->z);
    m->t = m->s_out = 0.0;
    m->initialized = 0;
    m->hist_z_flat = 0.0;
    m->hist_off = m->hist_n = 0;
    forget_model(m);
}

TcModel *tc_new(void) {
    TcModel *m = calloc(1, sizeof *m);
    if (!m) return NULL;
    m->disc = calloc(N_CACHE, sizeof *m->disc);
    m->maps = calloc(N_CACHE, sizeof *m->maps);
    if (!m->disc || !m->maps) { tc_free(m); return NULL; }
    tc_reset(m);
    return m;
}

void tc_free(TcModel *m) {
    if (!m) return;
    free(m->disc);
    free(m->maps);
    free(m->hist);
    free(m->cuts);
    free(m);
}

/* -- checks (tm.check_ranges, tm.check_combination) ------------------------------------- */

static int check_range(int i, double v, char *err, size_t n) {
    const TcParamInfo *s = &tc_params[i];
    int bad = !isfinite(v);
    char r[40];
    if (s->has_lower) bad |= s->lower_open ? v <= s->lower : v < s->lower;
    if (s->has_upper) bad |= v > s->upper;
    if (bad)
        return fail(err, n, "%s = %s %s is out of range: must be %s", s->name, tc_repr(v, r), s->unit, s->range_text);
    return 0;
}

static int check_combination(const double *p, int suspension, char *err, size_t n) {
    static const char *const keys[2][5] = {{"k5", "c5", "kq5", "kc5", "cn5"}, {"k6", "c6", "kq6", "kc6", "cn6"}};
    static const char *const mounts[2] = {"front", "rear"};
    const char *sus = tc_suspension_names[suspension];
    for (int j = 0; j < 2; j++) {
        double k = p[param_index(keys[j][0])], c = p[param_index(keys[j][1])];
        double kq = p[param_index(keys[j][2])], kc = p[param_index(keys[j][3])], cn = p[param_index(keys[j][4])];
        if (k == 0.0 && kq == 0.0 && kc == 0.0)
            return fail(err, n, "%s = 0 N/m leaves the %s cab mount without a spring: %s must be > 0 unless %s or %s "
                        "is > 0", keys[j][0], mounts[j], keys[j][0], keys[j][2], keys[j][3]);
        if (suspension != TC_SUS_CONVENTIONAL) {
            char r[40], up[16];
            size_t l;
            for (l = 0; sus[l] && l + 1 < sizeof up; l++) up[l] = (char)(sus[l] >= 'a' && sus[l] <= 'z' ? sus[l] - 32 : sus[l]);
            up[l] = 0;
            if (c <= 0.0)
                return fail(err, n, "%s = %s N.s/m: an %s mount needs a damper, %s must be > 0", keys[j][1],
                            tc_repr(c, r), up, keys[j][1]);
            if (kq != 0.0 || kc != 0.0 || cn != 0.0)
                return fail(err, n, "%s/%s/%s must be 0 for suspension = '%s': nonlinear laws apply to the "
                            "conventional mount only", keys[j][2], keys[j][3], keys[j][4], sus);
        }
    }
    return 0;
}

/* -- the continuous model ------------------------------------------------------------------ */

static int invert(const double *M, int n, double *Minv) {           /* Gauss-Jordan, partial pivoting */
    double a[NQ * NQ];
    int piv[NQ];
    memcpy(a, M, sizeof(double) * (size_t)(n * n));
    if (lu_factor(a, n, piv)) return -1;
    for (int i = 0; i < n * n; i++) Minv[i] = 0.0;
    for (int i = 0; i < n; i++) Minv[i * n + i] = 1.0;
    lu_solve(a, n, piv, Minv, n);
    return 0;
}

static int model_update(TcModel *m) {
    double M[NQ * NQ], Minv[NQ * NQ];
    if (m->mats_state) return m->mats_state;
    if (check_combination(m->p, m->suspension, m->mats_err, sizeof m->mats_err)) return m->mats_state = -1;
    tc_gen_mass(m->fore_aft, m->p, M);
    if (invert(M, NQ, Minv)) {
        snprintf(m->mats_err, sizeof m->mats_err, "the mass matrix is singular");
        return m->mats_state = -1;
    }
    tc_gen_matrices(m->suspension, m->fore_aft, m->p, Minv, &m->mats);
    m->n = m->mats.n;
    m->na = NIN + m->n;
    m->nonlinear = tc_gen_nonlinear(m->p);
    m->fastest = -1.0;                   /* computed when an RK4 map needs it */
    tc_gen_delays(m->p, m->delays);
    m->max_delay = 0.0;
    for (int j = 0; j < 4; j++) if (m->delays[j] > m->max_delay) m->max_delay = m->delays[j];
    return m->mats_state = 1;
}

const TcMats *tc_matrices(TcModel *m, char *err, size_t n) {
    if (model_update(m) < 0) { fail(err, n, "%s", m->mats_err); return NULL; }
    return &m->mats;
}

static double fastest_pole(TcModel *m) {
    if (m->fastest < 0.0) {
        double A[NX * NX];
        for (int i = 0; i < m->n; i++)
            for (int j = 0; j < m->n; j++) A[i * m->n + j] = m->mats.A[i * NX + j];
        m->fastest = tc_spectral_radius(A, m->n);
    }
    return m->fastest;
}

/* tm.rk4_substeps */
static int rk4_substeps(TcModel *m, double h) {
    double fp = fastest_pole(m), hs, k;
    if (fp < 0.0) return -1;
    hs = fmin(m->max_substep, 0.2 / fp);
    k = ceil(h / hs);
    return k < 1.0 ? 1 : k > 1e7 ? -1 : (int)k;
}

static void mount_force(const TcModel *m, const double *x, double F[2]) {   /* F_nl at state x */
    const double *D = m->mats.mount_rows;
    double y[2] = {0.0, 0.0}, yd[2] = {0.0, 0.0};
    for (int j = 0; j < 2; j++)
        for (int k = 0; k < NQ; k++) { y[j] += D[j * NQ + k] * x[k]; yd[j] += D[j * NQ + k] * x[NQ + k]; }
    tc_gen_mount_force(m->p, y, yd, F);
}

/* tm.TruckModel.derivative: x' = A x + Bz u + Bv ud + Bf f (+ G F_nl(x)) */
static void derivative(const TcModel *m, const double *x, const double *u, const double *ud, const double *f,
                       double *dx) {
    const TcMats *s = &m->mats;
    double F[2] = {0.0, 0.0};
    if (m->nonlinear) mount_force(m, x, F);
    for (int i = 0; i < m->n; i++) {
        double a = 0.0, b = 0.0, c = 0.0, d = 0.0;
        for (int j = 0; j < m->n; j++) a += s->A[i * NX + j] * x[j];
        for (int j = 0; j < 4; j++) { b += s->Bz[i * 4 + j] * u[j]; c += s->Bv[i * 4 + j] * ud[j]; }
        for (int j = 0; j < 2; j++) d += s->Bf[i * 2 + j] * f[j];
        dx[i] = a + b + c + d;
        if (m->nonlinear) dx[i] += s->G[i * 2] * F[0] + s->G[i * 2 + 1] * F[1];
    }
}

/* tm.TruckModel.outputs for state x, road u, ud and actuator f */
static void model_outputs(const TcModel *m, const double *x, const double *u, const double *ud, const double *f,
                          double *y) {
    const TcMats *s = &m->mats;
    double F[2] = {0.0, 0.0};
    if (m->nonlinear) mount_force(m, x, F);
    for (int i = 0; i < NOUT; i++) {
        double a = 0.0, b = 0.0, c = 0.0, d = 0.0;
        for (int j = 0; j < m->n; j++) a += s->Cy[i * NX + j] * x[j];
        for (int j = 0; j < 4; j++) { b += s->Dz[i * 4 + j] * u[j]; c += s->Dv[i * 4 + j] * ud[j]; }
        for (int j = 0; j < 2; j++) d += s->Df[i * 2 + j] * f[j];
        y[i] = a + b + c + d;
        if (m->nonlinear) y[i] += s->Hy[i * 2] * F[0] + s->Hy[i * 2 + 1] * F[1];
    }
}

/* -- per-step-size caches ------------------------------------------------------------------ */

static double cache_key(double h) { return nearbyint(h * TC_CACHE_KEY_SCALE); }   /* round(h * 1e12) */

/* tm.step_matrices for h, cached (Stepper.step_matrices). */
static const Disc *step_matrices(TcModel *m, double h, char *err, size_t en) {
    double key = cache_key(h), Aa[NY_MAX * NY_MAX], E[NY_MAX * NY_MAX], norm;
    Disc *d = NULL, *lru = &m->disc[0];
    const int n = m->n, na = n + NIN;
    for (int i = 0; i < N_CACHE; i++) {
        Disc *c = &m->disc[i];
        if (c->used && c->key == key) { c->used = ++m->clock; return c; }
        if (c->used < lru->used) lru = c;
    }
    /* the augmented autonomous system [x, u, v, f]: one expm */
    memset(Aa, 0, sizeof Aa);
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) Aa[i * na + j] = m->mats.A[i * NX + j] * h;
        for (int j = 0; j < 4; j++) {
            Aa[i * na + n + j] = m->mats.Bz[i * 4 + j] * h;
            Aa[i * na + n + 4 + j] = m->mats.Bv[i * 4 + j] * h;
        }
        for (int j = 0; j < 2; j++) Aa[i * na + n + 8 + j] = m->mats.Bf[i * 2 + j] * h;
    }
    for (int j = 0; j < 4; j++) Aa[(n + j) * na + n + 4 + j] = h;
    norm = norm1(Aa, na);
    if (norm > TC_MAX_EXPM_NORM) {
        char r[40];
        fail(err, en, "the step h = %s s is too long for these parameters: |Aa h|_1 = %.3g > %g, where its "
             "exponential cannot be computed to double precision; use steps <= %.3g s", tc_repr(h, r), norm,
             TC_MAX_EXPM_NORM, h * TC_MAX_EXPM_NORM / norm);
        return NULL;
    }
    if (norm > TC_DD_EXPM_NORM ? tc_expm_dd(Aa, na, E) : tc_expm(Aa, na, E)) {
        fail(err, en, "the matrix exponential for the step h = %g s failed", h);
        return NULL;
    }
    d = lru;
    d->key = key;
    d->h = h;
    d->used = ++m->clock;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) d->phi[i * NX + j] = E[i * na + j];
        for (int j = 0; j < NIN; j++) d->gamma[i * NIN + j] = E[i * na + n + j];
    }
    return d;
}

/* The output matrix over [u, v, f, x] s_out after the inputs were set (output_matrix): */
static double out_coef(const TcModel *m, int i, int j, double s_out) {
    const TcMats *s = &m->mats;
    if (j < 4) return s->Dz[i * 4 + j];
    if (j < 8) return s->Dz[i * 4 + j - 4] * s_out + s->Dv[i * 4 + j - 4];
    if (j < NIN) return s->Df[i * 2 + j - 8];
    return s->Cy[i * NX + j - NIN];
}

/* max |v[k stride]| over k < n; NaN if any is NaN (the bound of outputs_bounded must then fail) */
static double abs_max(const double *v, int n, int stride) {
    double a = 0.0;
    for (int k = 0; k < n; k++) {
        const double x = fabs(v[(size_t)k * (size_t)stride]);
        if (x > a || x != x) a = x;
        if (a != a) break;
    }
    return a;
}

static int build_map(TcModel *m, StepMap *d, double h, char *err, size_t en) {
    const int n = m->n, na = m->na;
    if (!m->nonlinear) {
        const Disc *dm = step_matrices(m, h, err, en);
        double Mx[NX * NA_MAX];
        if (!dm) return -1;
        /* M = [Gamma | Phi]; S = [M ; Cw + C[:, N_IN:] M] stored by columns */
        for (int i = 0; i < n; i++) {
            for (int j = 0; j < NIN; j++) Mx[i * na + j] = dm->gamma[i * NIN + j];
            for (int j = 0; j < n; j++) Mx[i * na + NIN + j] = dm->phi[i * NX + j];
        }
        memset(d->S, 0, sizeof d->S);
        for (int j = 0; j < na; j++) {
            double *col = d->S + (size_t)j * SROWS;
            for (int i = 0; i < n; i++) col[i] = Mx[i * na + j];
            for (int i = 0; i < NOUT; i++) {
                double acc = 0.0;
                for (int k = 0; k < n; k++) acc += out_coef(m, i, NIN + k, h) * Mx[k * na + j];
                col[n + i] = (j < NIN ? out_coef(m, i, j, h) : 0.0) + acc;
            }
            d->ymax[j] = abs_max(col + n, NOUT, 1);
        }
        d->n_sub = 0;
        return 0;
    }
    {
        /* RK4 on X = [u, v, f, x], X' = Aa X + Ga F(P X); the stages as maps of Y (module doc of
         * truckcab_stepping.py) */
        const int ny = na + 8;
        int nsub = rk4_substeps(m, h);
        double hs, Aa[NA_MAX * NA_MAX], P[4 * NA_MAX], X[NA_MAX * NY_MAX], K[NA_MAX * NY_MAX];
        double X2[NA_MAX * NY_MAX], Kacc[NA_MAX * NY_MAX], T[4 * NY_MAX];
        if (nsub < 1) return fail(err, en, "the RK4 substep count for h = %g s cannot be found", h);
        hs = h / nsub;
        memset(Aa, 0, sizeof Aa);
        for (int j = 0; j < 4; j++) Aa[j * na + 4 + j] = 1.0;
        for (int i = 0; i < n; i++) {
            double *r = Aa + (NIN + i) * na;
            for (int j = 0; j < 4; j++) { r[j] = m->mats.Bz[i * 4 + j]; r[4 + j] = m->mats.Bv[i * 4 + j]; }
            for (int j = 0; j < 2; j++) r[8 + j] = m->mats.Bf[i * 2 + j];
            for (int j = 0; j < n; j++) r[NIN + j] = m->mats.A[i * NX + j];
        }
        memset(P, 0, sizeof P);
        for (int j = 0; j < 2; j++)
            for (int k = 0; k < NQ; k++) {
                P[j * na + NIN + k] = m->mats.mount_rows[j * NQ + k];
                P[(2 + j) * na + NIN + NQ + k] = m->mats.mount_rows[j * NQ + k];
            }
        memset(X, 0, sizeof X);
        for (int i = 0; i < na; i++) X[i * ny + i] = 1.0;
        /* K_i = Aa X_i + Ga F(i);  X2 = X + hs/2 K1, X3 = X + hs/2 K2, X4 = X + hs K3 */
        memset(Kacc, 0, sizeof Kacc);
        memcpy(X2, X, sizeof X);
        for (int st = 0; st < 4; st++) {
            matmul(Aa, X2, K, na, na, ny);
            for (int i = 0; i < n; i++) {                    /* + Ga F(st): G at rows N_IN.. */
                K[(NIN + i) * ny + na + 2 * st] += m->mats.G[i * 2];
                K[(NIN + i) * ny + na + 2 * st + 1] += m->mats.G[i * 2 + 1];
            }
            for (int i = 0; i < na * ny; i++) Kacc[i] += (st == 0 || st == 3 ? 1.0 : 2.0) * K[i];
            if (st < 3) {
                double c = st < 2 ? 0.5 * hs : hs;
                for (int i = 0; i < na * ny; i++) X2[i] = X[i] + c * K[i];
                /* stage st + 2's deflections: E = (P X_{st+2})[:, :na + 2 (st + 1)] */
                matmul(P, X2, T, 4, na, ny);
                for (int r = 0; r < 4; r++)
                    for (int c2 = 0; c2 < na + 2 * (st + 1); c2++)
                        d->E[st + 1][r * (na + 2 * (st + 1)) + c2] = T[r * ny + c2];
            }
        }
        for (int i = 0; i < na * ny; i++) d->Xn[i] = X[i] + hs / 6.0 * Kacc[i];
        for (int i = 0; i < 4 * na; i++) d->E[0][i] = P[i];
        for (int i = 0; i < NOUT; i++) {
            for (int j = 0; j < na; j++) d->C[i * (na + 2) + j] = out_coef(m, i, j, h);
            d->C[i * (na + 2) + na] = m->mats.Hy[i * 2];
            d->C[i * (na + 2) + na + 1] = m->mats.Hy[i * 2 + 1];
        }
        for (int j = 0; j < na + 2; j++) d->ymax[j] = abs_max(d->C + j, NOUT, na + 2);
        d->n_sub = nsub;
        return 0;
    }
}

static StepMap *step_map(TcModel *m, double h, char *err, size_t en) {
    double key = cache_key(h);
    StepMap *lru = &m->maps[0];
    if (m->last && m->last->h == h) return m->last;
    for (int i = 0; i < N_CACHE; i++) {
        StepMap *c = &m->maps[i];
        if (c->used && c->key == key) { c->used = ++m->clock; return m->last = c; }
        if (c->used < lru->used) lru = c;
    }
    lru->used = 0;
    if (build_map(m, lru, h, err, en)) return NULL;
    lru->key = key;
    lru->h = h;
    lru->used = ++m->clock;
    return m->last = lru;
}

/* -- the road history (road_input.FrontHistory) -------------------------------------------- */

#define HT(m, k) ((m)->hist[3 * ((m)->hist_off + (k))])
#define HZ(m, k) ((m)->hist[3 * ((m)->hist_off + (k)) + 1])
#define HV(m, k) ((m)->hist[3 * ((m)->hist_off + (k)) + 2])

static int hist_record(TcModel *m, double t, double z, double v) {
    while (m->hist_n && HT(m, m->hist_n - 1) >= t) m->hist_n--;   /* a repeated step replaces later segments */
    if (m->hist_off + m->hist_n + 1 > m->hist_cap) {
        if (m->hist_off > m->hist_n) {                               /* compact */
            memmove(m->hist, m->hist + 3 * m->hist_off, sizeof(double) * 3 * m->hist_n);
            m->hist_off = 0;
        } else {
            size_t cap = m->hist_cap ? 2 * m->hist_cap : 256;
            double *nh = realloc(m->hist, sizeof(double) * 3 * cap);
            if (!nh) return -1;
            m->hist = nh;
            m->hist_cap = cap;
        }
    }
    HT(m, m->hist_n) = t;
    HZ(m, m->hist_n) = z;
    HV(m, m->hist_n) = v;
    m->hist_n++;
    return 0;
}

/* segments with t_k <= time */
static size_t hist_count_le(const TcModel *m, double time) {
    size_t lo = 0, hi = m->hist_n;
    while (lo < hi) {
        size_t mid = (lo + hi) / 2;
        if (HT(m, mid) <= time) lo = mid + 1; else hi = mid;
    }
    return lo;
}

static void hist_prune(TcModel *m, double t_keep) {
    size_t c = hist_count_le(m, t_keep);
    size_t k = c ? c - 1 : 0;
    m->hist_off += k;
    m->hist_n -= k;
}

static void hist_at(const TcModel *m, double time, double *z, double *v) {
    size_t c;
    if (!m->hist_n || time < HT(m, 0)) { *z = m->hist_z_flat; *v = 0.0; return; }
    c = hist_count_le(m, time) - 1;
    *z = HZ(m, c) + HV(m, c) * (time - HT(m, c));
    *v = HV(m, c);
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* road_input.pieces: the cuts of [t, t + h] (sorted, distinct) into m->cuts; returns their count. */
static int pieces(TcModel *m, double t, double h, size_t *ncuts) {
    const double tol = 1e-9 * fmax(1.0, h);
    size_t nc = 0;
    for (int pass = 0; pass < 2; pass++) {
        size_t need = 2;
        nc = 0;
        if (pass == 1) { m->cuts[nc++] = 0.0; m->cuts[nc++] = h; }
        for (int j = 1; j < 4; j++) {
            double d = m->delays[j], t0 = t - d, t1 = t + h - d;
            for (size_t k = hist_count_le(m, t0); k < m->hist_n && HT(m, k) < t1; k++) {
                double s;
                if (!(t0 < HT(m, k))) continue;
                s = HT(m, k) + d - t;
                if (tol < s && s < h - tol) {
                    if (pass == 1) m->cuts[nc++] = s;
                    need++;
                }
            }
        }
        if (pass == 0 && need > m->cuts_cap) {
            double *c = realloc(m->cuts, sizeof(double) * need);
            if (!c) return -1;
            m->cuts = c;
            m->cuts_cap = need;
        }
    }
    qsort(m->cuts, nc, sizeof(double), cmp_double);
    {
        size_t o = 0;
        for (size_t i = 0; i < nc; i++)
            if (!o || m->cuts[i] != m->cuts[o - 1]) m->cuts[o++] = m->cuts[i];
        *ncuts = o;
    }
    return 0;
}

/* Stepper.road_now: road elevation and rate at every axle at the current time. */
static void road_now(const TcModel *m, double *z, double *v) {
    const double *u = m->z, *ud = m->z + 4;
    if (!m->road_front_only) {
        for (int j = 0; j < 4; j++) { z[j] = u[j] + ud[j] * m->s_out; v[j] = ud[j]; }
        return;
    }
    z[0] = u[0] + ud[0] * m->s_out;
    v[0] = ud[0];
    for (int j = 1; j < 4; j++) {
        if (m->delays[j] > 0.0) hist_at(m, m->t - m->delays[j], &z[j], &v[j]);
        else { z[j] = z[0]; v[j] = v[0]; }
    }
}

/* -- equilibrium (Stepper.equilibrium) ---------------------------------------------------- */

static void static_residual(const TcModel *m, const double *q, const double *xw, const double *z0, double *r) {
    double x[NX], dx[NX], zero[4] = {0.0, 0.0, 0.0, 0.0};
    for (int k = 0; k < NQ; k++) { x[k] = q[k]; x[NQ + k] = 0.0; }
    for (int k = 2 * NQ; k < m->n; k++) x[k] = xw[k];
    derivative(m, x, z0, zero, m->z + 8, dx);
    for (int k = 0; k < NQ; k++) r[k] = dx[NQ + k];
}

static double max_abs(const double *v, int n) {
    double b = 0.0;
    for (int i = 0; i < n; i++) if (fabs(v[i]) > b || isnan(v[i])) b = isnan(v[i]) ? INFINITY : fabs(v[i]);
    return b;
}

/* x (n) for road z0 and the actuator forces; returns the residual acceleration left. */
static double equilibrium(const TcModel *m, const double *z0, double *x) {
    const int n = m->n;
    const TcMats *s = &m->mats;
    const double *f = m->z + 8;
    double A[NX * NX], rhs[NX];
    int piv[NX], any = 0, singular;
    for (int i = 0; i < n; i++) {
        double a = 0.0, b = 0.0;
        for (int j = 0; j < 4; j++) a += s->Bz[i * 4 + j] * z0[j];
        for (int j = 0; j < 2; j++) b += s->Bf[i * 2 + j] * f[j];
        rhs[i] = -(a + b);
        any |= rhs[i] != 0.0;
    }
    for (int i = 0; i < n; i++) x[i] = 0.0;
    if (!any) return 0.0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) A[i * n + j] = s->A[i * NX + j];
    singular = lu_factor(A, n, piv);
    if (!singular) {
        lu_solve(A, n, piv, rhs, 1);
        memcpy(x, rhs, sizeof(double) * (size_t)n);
    }
    if (!m->nonlinear) return 0.0;
    {
        /* ts.static_equilibrium's nonlinear part (its docstring): the two mount deflections y are
         * the unknowns; [P Gv; D 0] [q; F] = [-c; y] gives F = F0 + S y; per-mount bisection for a
         * start, then Newton on kq y|y| + kc y^3 - F0 - S y = 0 */
        enum { NK = NQ + 2 };
        double K[NK * NK], R[NK * 3], F0[2], S[4], y[2], r[2], kq[2], kc[2], cmax = 0.0, gmax = 0.0, res[NQ];
        int pv[NK];
        const double *D = s->mount_rows;
        kq[0] = m->p[param_index("kq5")]; kq[1] = m->p[param_index("kq6")];
        kc[0] = m->p[param_index("kc5")]; kc[1] = m->p[param_index("kc6")];
        memset(K, 0, sizeof K);
        memset(R, 0, sizeof R);
        for (int i = 0; i < NQ; i++) {
            const int row = NQ + i;
            double a = 0.0, b = 0.0, c = 0.0;
            for (int j = 0; j < NQ; j++) K[i * NK + j] = s->A[row * NX + j];
            for (int j = 0; j < 2; j++) { K[i * NK + NQ + j] = s->G[row * 2 + j]; gmax = fmax(gmax, fabs(s->G[row * 2 + j])); }
            for (int j = 0; j < 4; j++) a += s->Bz[row * 4 + j] * z0[j];
            for (int j = 0; j < 2; j++) b += s->Bf[row * 2 + j] * f[j];
            for (int k = 2 * NQ; k < n; k++) c += s->A[row * NX + k] * x[k];
            R[i * 3] = -(c + (a + b));
            cmax = fmax(cmax, fabs(R[i * 3]));
        }
        for (int j = 0; j < 2; j++)
            for (int k = 0; k < NQ; k++) K[(NQ + j) * NK + k] = D[j * NQ + k];
        R[NQ * 3 + 1] = R[(NQ + 1) * 3 + 2] = 1.0;
        if (lu_factor(K, NK, pv)) return INFINITY;               /* the owner warns: a transient */
        lu_solve(K, NK, pv, R, 3);
        for (int j = 0; j < 2; j++) {
            F0[j] = R[(NQ + j) * 3];
            S[j * 2] = R[(NQ + j) * 3 + 1];
            S[j * 2 + 1] = R[(NQ + j) * 3 + 2];
            if (fabs(F0[j]) <= TC_EQUILIBRIUM_ROUNDING * (cmax / gmax)) F0[j] = 0.0;   /* rounding: no load */
        }
        for (int j = 0; j < 2; j++) {                             /* the start: mount j alone */
            double hi = 1e-9, lo, mid = 0.0;
#define TC_G(t) (kq[j] * (t) * fabs(t) + kc[j] * ((t) * (t) * (t)) - S[j * 2 + j] * (t) - F0[j])
            while (TC_G(hi) < 0.0 || TC_G(-hi) > 0.0) {
                hi *= 2.0;
                if (hi > 1e3) break;
            }
            lo = -hi;
            for (int it = 0; it < 200; it++) {
                double gm;
                mid = 0.5 * (lo + hi);
                gm = TC_G(mid);
                if (gm == 0.0 || mid == lo || mid == hi) break;
                if (gm < 0.0) lo = mid; else hi = mid;
            }
#undef TC_G
            y[j] = mid;
        }
#define TC_H(i, v) (kq[i] * v[i] * fabs(v[i]) + kc[i] * (v[i] * v[i] * v[i]) - F0[i] - (S[i * 2] * v[0] + S[i * 2 + 1] * v[1]))
        r[0] = TC_H(0, y); r[1] = TC_H(1, y);
        for (int it = 0; it < 50; it++) {                       /* Newton with both mounts coupled */
            double J[4], det, yn[2], rn[2];
            J[0] = 2.0 * kq[0] * fabs(y[0]) + 3.0 * kc[0] * y[0] * y[0] - S[0];
            J[1] = -S[1];
            J[2] = -S[2];
            J[3] = 2.0 * kq[1] * fabs(y[1]) + 3.0 * kc[1] * y[1] * y[1] - S[3];
            det = J[0] * J[3] - J[1] * J[2];
            if ((r[0] == 0.0 && r[1] == 0.0) || det == 0.0) break;
            yn[0] = y[0] + (-r[0] * J[3] + r[1] * J[1]) / det;
            yn[1] = y[1] + (-r[1] * J[0] + r[0] * J[2]) / det;
            rn[0] = TC_H(0, yn); rn[1] = TC_H(1, yn);
            if (!(fmax(fabs(rn[0]), fabs(rn[1])) < fmax(fabs(r[0]), fabs(r[1])))) break;
            y[0] = yn[0]; y[1] = yn[1]; r[0] = rn[0]; r[1] = rn[1];
        }
#undef TC_H
        for (int k = 0; k < NQ; k++) {
            x[k] = R[k * 3] + (R[k * 3 + 1] * y[0] + R[k * 3 + 2] * y[1]);
            x[NQ + k] = 0.0;
        }
        static_residual(m, x, x, z0, res);
        return max_abs(res, NQ);
    }
}

static int is_param(unsigned vr) { return vr >= TC_VR_FIRST_PARAM && vr < TC_VR_FIRST_PARAM + TC_N_PARAMS; }
static int is_input(unsigned vr) { return vr - TC_VR_FIRST_INPUT < (unsigned)NIN; }   /* unsigned wrap: vr >= first */
static int is_output(unsigned vr) { return vr >= TC_VR_FIRST_OUTPUT && vr < TC_VR_FIRST_OUTPUT + NOUT; }

static int fixed_refused(const TcModel *m, unsigned vr, char *err, size_t n) {
    if (m->initialized && !strcmp(tc_vars[vr].variability, "fixed"))
        return fail(err, n, "%s is a fixed parameter: set it before initialization or after fmi2Reset", var_name(vr));
    return 0;
}

int tc_check_real(const TcModel *m, unsigned vr, double v, char *err, size_t n) {
    char r[40];
    if (vr >= TC_N_VARS || strcmp(tc_vars[vr].type, "Real"))
        return fail(err, n, "value reference %u is not a Real variable", vr);
    if (is_output(vr)) return fail(err, n, "%s is an output and cannot be set", var_name(vr));
    if (fixed_refused(m, vr, err, n)) return -1;
    if (is_input(vr)) {
        if (!isfinite(v)) return fail(err, n, "%s = %s is not finite", var_name(vr), tc_repr(v, r));
        return 0;
    }
    if (vr == TC_VR_MAX_SUBSTEP) {
        const TcVarInfo *s = &tc_vars[vr];
        if (!(s->min <= v && v <= s->max)) {
            char lo[40], hi[40];
            /* Python formats the bounds with repr too: 1e-06, 0.01 */
            return fail(err, n, "max_substep = %s s is out of range: must be >= %s and <= %s", tc_repr(v, r),
                        tc_repr(s->min, lo), tc_repr(s->max, hi));
        }
        return 0;
    }
    if (is_param(vr)) {
        int i = (int)(vr - TC_VR_FIRST_PARAM);
        if (check_range(i, v, err, n)) return -1;
        if (m->initialized) {           /* later a change must leave a valid model */
            double p[TC_N_PARAMS];
            memcpy(p, m->p, sizeof p);
            p[i] = v;
            if (check_combination(p, m->suspension, err, n)) return -1;
        }
        return 0;
    }
    return fail(err, n, "%s cannot be set", var_name(vr));
}

int tc_set_real(TcModel *m, unsigned vr, double v, char *err, size_t n) {
    if (tc_check_real(m, vr, v, err, n)) return -1;
    if (is_input(vr)) {
        m->z[vr - TC_VR_FIRST_INPUT] = v;
        tc_inputs_changed(m);
    } else if (vr == TC_VR_MAX_SUBSTEP) {
        m->max_substep = v;
        clear_maps(m);                  /* the RK4 maps hold the substep count */
    } else {
        m->p[vr - TC_VR_FIRST_PARAM] = v;
        forget_model(m);
    }
    return 0;
}

int tc_get_real(TcModel *m, unsigned vr, double *v, char *err, size_t n) {
    if (is_input(vr)) { *v = m->z[vr - TC_VR_FIRST_INPUT]; return 0; }
    if (vr == TC_VR_MAX_SUBSTEP) { *v = m->max_substep; return 0; }
    if (is_param(vr)) { *v = m->p[vr - TC_VR_FIRST_PARAM]; return 0; }
    if (is_output(vr)) return tc_output(m, (int)(vr - TC_VR_FIRST_OUTPUT), v, err, n);
    *v = 0.0;
    return fail(err, n, "value reference %u is not a Real variable", vr);
}

static int name_index(const char *const *names, int count, const char *v) {
    for (int i = 0; i < count; i++) if (!strcmp(names[i], v)) return i;
    return -1;
}

int tc_check_string(const TcModel *m, unsigned vr, const char *v, char *err, size_t n) {
    char r[200];
    const char *const *names;
    int count;
    if (vr == TC_VR_SUSPENSION) { names = tc_suspension_names; count = TC_N_SUSPENSIONS; }
    else if (vr == TC_VR_CAB_FORE_AFT) { names = tc_fore_aft_names; count = TC_N_FORE_AFT; }
    else return fail(err, n, "value reference %u is not a String variable", vr);
    if (fixed_refused(m, vr, err, n)) return -1;
    if (!v) v = "";
    if (name_index(names, count, v) < 0) {
        char list[200] = "";
        for (int i = 0; i < count; i++) {
            if (i) strcat(list, ", ");
            strncat(list, names[i], sizeof list - strlen(list) - 3);
        }
        repr_str(v, r, sizeof r);
        return fail(err, n, "%s = %s is not allowed: use one of %s", var_name(vr), r, list);
    }
    return 0;
}

int tc_set_string(TcModel *m, unsigned vr, const char *v, char *err, size_t n) {
    if (tc_check_string(m, vr, v, err, n)) return -1;
    if (vr == TC_VR_SUSPENSION) m->suspension_name = name_index(tc_suspension_names, TC_N_SUSPENSIONS, v);
    else m->fore_aft_name = name_index(tc_fore_aft_names, TC_N_FORE_AFT, v);
    choose(m);
    forget_model(m);
    return 0;
}

const char *tc_get_string(const TcModel *m, unsigned vr) {
    if (vr == TC_VR_SUSPENSION) return tc_suspension_names[m->suspension_name];
    if (vr == TC_VR_CAB_FORE_AFT) return tc_fore_aft_names[m->fore_aft_name];
    return NULL;
}

/* The names an Integer twin chooses from (NULL: vr is no twin), their count and the String's name. */
static const char *const *twin_names(unsigned vr, int *count, const char **string) {
    if (vr == TC_VR_SUSPENSION_ID) { *count = TC_N_SUSPENSIONS; *string = "suspension"; return tc_suspension_names; }
    if (vr == TC_VR_CAB_FORE_AFT_ID) { *count = TC_N_FORE_AFT; *string = "cab_fore_aft"; return tc_fore_aft_names; }
    return NULL;
}

int tc_check_integer(const TcModel *m, unsigned vr, int v, char *err, size_t n) {
    int count;
    const char *string;
    const char *const *names = twin_names(vr, &count, &string);
    if (!names) return fail(err, n, "value reference %u is not an Integer variable", vr);
    if (fixed_refused(m, vr, err, n)) return -1;
    if (v < 0 || v > count) {      /* fmi_plumbing.check_number's message */
        char list[200] = "";
        for (int i = 0; i < count; i++) {
            char item[64];
            snprintf(item, sizeof item, "%s%d: %s", i ? ", " : "", i + 1, names[i]);
            strncat(list, item, sizeof list - strlen(list) - 1);
        }
        return fail(err, n, "%s = %d is out of range: must be >= 0 and <= %d (0: as %s says; %s)", var_name(vr), v,
                    count, string, list);
    }
    return 0;
}

int tc_set_integer(TcModel *m, unsigned vr, int v, char *err, size_t n) {
    if (tc_check_integer(m, vr, v, err, n)) return -1;
    if (vr == TC_VR_SUSPENSION_ID) m->suspension_id = v;
    else m->fore_aft_id = v;
    choose(m);
    forget_model(m);
    return 0;
}

int tc_get_integer(const TcModel *m, unsigned vr, int *v) {
    if (vr == TC_VR_SUSPENSION_ID) *v = m->suspension_id;
    else if (vr == TC_VR_CAB_FORE_AFT_ID) *v = m->fore_aft_id;
    else return -1;
    return 0;
}

int tc_set_boolean(TcModel *m, unsigned vr, int v, char *err, size_t n) {
    if (vr != TC_VR_ROAD_FRONT_ONLY) return fail(err, n, "value reference %u is not a Boolean variable", vr);
    if (fixed_refused(m, vr, err, n)) return -1;
    m->road_front_only = v != 0;
    clear_maps(m);
    m->y_valid = 0;
    return 0;
}

int tc_get_boolean(const TcModel *m, unsigned vr, int *v) {
    if (vr != TC_VR_ROAD_FRONT_ONLY) return -1;
    *v = m->road_front_only;
    return 0;
}

double *tc_inputs(TcModel *m) { return m->z; }

void tc_inputs_changed(TcModel *m) {
    m->s_out = 0.0;
    m->y_valid = 0;
}

int tc_initialized(const TcModel *m) { return m->initialized; }
double tc_time(const TcModel *m) { return m->t; }

const double *tc_state(const TcModel *m, int *n_states) {
    if (n_states) *n_states = m->initialized ? m->n : 0;
    return m->initialized ? m->z + NIN : NULL;
}

/* -- initialize, step, outputs ---------------------------------------------------------------- */

static void initial_road(const TcModel *m, double *z0) {
    for (int j = 0; j < 4; j++) z0[j] = m->road_front_only ? m->z[0] : m->z[j];
}

int tc_initialize(TcModel *m, double t0, char *err, size_t n) {
    double z0[4], x[NX], left;
    if (model_update(m) < 0) return fail(err, n, "%s", m->mats_err);
    initial_road(m, z0);
    left = equilibrium(m, z0, x);
    m->t = t0;
    m->s_out = 0.0;
    if (m->road_front_only) { m->hist_z_flat = m->z[0]; m->hist_off = m->hist_n = 0; }
    memcpy(m->z + NIN, x, sizeof(double) * (size_t)m->n);
    m->initialized = 1;
    m->f_at_x_valid = 0;
    m->y_valid = 0;
    if (left > TC_EQUILIBRIUM_TOL) {
        fail(err, n, "the static equilibrium for the initial road was not found (residual acceleration %.3g); "
             "the run starts with a transient", left);
        return 1;
    }
    return 0;
}

/* d.n_sub RK4 substeps from z; x+ into xnew, the mount forces there into f_end (Stepper._rk4) */
static void rk4_maps(TcModel *m, const StepMap *d, double *xnew, double f_end[2]) {
    const int na = m->na, ny = na + 8;
    double w[NY_MAX], tmp[NA_MAX], e[4];
    int have_f1 = m->f_at_x_valid;
    double f1[2] = {m->f_at_x[0], m->f_at_x[1]};
    memcpy(w, m->z, sizeof(double) * (size_t)na);
    for (int sub = 0; sub < d->n_sub; sub++) {
        if (!have_f1) {
            for (int r = 0; r < 4; r++) {
                double a = 0.0;
                for (int j = 0; j < na; j++) a += d->E[0][r * na + j] * w[j];
                e[r] = a;
            }
            tc_gen_mount_force(m->p, e, e + 2, f1);
        }
        w[na] = f1[0];
        w[na + 1] = f1[1];
        have_f1 = 0;
        for (int k = 1; k < 4; k++) {                        /* stage deflections/rates -> stage forces */
            const int len = na + 2 * k;
            for (int r = 0; r < 4; r++) {
                double a = 0.0;
                for (int j = 0; j < len; j++) a += d->E[k][r * len + j] * w[j];
                e[r] = a;
            }
            tc_gen_mount_force(m->p, e, e + 2, w + na + 2 * k);
        }
        for (int i = 0; i < na; i++) {
            const double *row = d->Xn + (size_t)i * ny;
            double a = 0.0;
            for (int j = 0; j < ny; j++) a += row[j] * w[j];
            tmp[i] = a;
        }
        memcpy(w, tmp, sizeof(double) * (size_t)na);
    }
    memcpy(xnew, w + NIN, sizeof(double) * (size_t)m->n);
    for (int r = 0; r < 4; r++) {
        double a = 0.0;
        for (int j = 0; j < na; j++) a += d->E[0][r * na + j] * w[j];
        e[r] = a;
    }
    tc_gen_mount_force(m->p, e, e + 2, f_end);
}

static int all_finite(const double *v, int n) {
    double s = 0.0;
    for (int i = 0; i < n; i++) s += v[i] * 0.0;
    return s == 0.0;
}

static int fast_step(TcModel *m, double t, double h, char *err, size_t en) {
    const int n = m->n, na = m->na;
    double xnew[NX], buf[XROWS], f_end[2];
    StepMap *d = step_map(m, h, err, en);
    if (!d) return -1;
    if (!m->nonlinear) {
        /* [x+; y+] = S [u, v, f, x]: the step now (rows 0..n-1), the outputs at its end when
         * read (rows n.., the same sums in the same order: pending_row) */
        for (int i = 0; i < XROWS; i++) buf[i] = 0.0;
        for (int j = 0; j < na; j++) {
            const double wj = m->z[j], *col = d->S + (size_t)j * SROWS;
            for (int i = 0; i < XROWS; i++) buf[i] += col[i] * wj;
        }
        if (!all_finite(buf, n)) goto nonfinite;
        memcpy(m->y_w, m->z, sizeof(double) * (size_t)na);
        memcpy(m->z + NIN, buf, sizeof(double) * (size_t)n);
        m->y_valid = 2;
    } else {
        rk4_maps(m, d, xnew, f_end);
        if (!all_finite(xnew, n)) goto nonfinite;
        memcpy(m->z + NIN, xnew, sizeof(double) * (size_t)n);
        m->z[na] = m->f_at_x[0] = f_end[0];
        m->z[na + 1] = m->f_at_x[1] = f_end[1];
        m->f_at_x_valid = 1;
        memcpy(m->y_w, m->z, sizeof(double) * (size_t)(na + 2));
        m->y_valid = 3;
    }
    m->y_map = d;
    m->t = t + h;
    m->s_out = h;
    return 0;
nonfinite: {
        char r[40];
        return fail(err, en, "the state became non-finite in the step from t = %s s; reduce max_substep or check "
                    "the parameters", tc_repr(t, r));
    }
}

/* tm.rk4_step: classical RK4 in nsub substeps with the road u0 + v0 s (the derivative form) */
static void rk4_generic(const TcModel *m, double *x, const double *u0, const double *v0, double h, int nsub) {
    const int n = m->n;
    const double hs = h / nsub, *f = m->z + 8;
    double k1[NX], k2[NX], k3[NX], k4[NX], xt[NX], u[4];
    for (int i = 0; i < nsub; i++) {
        double s = i * hs;
        for (int j = 0; j < 4; j++) u[j] = u0[j] + v0[j] * s;
        derivative(m, x, u, v0, f, k1);
        for (int k = 0; k < n; k++) xt[k] = x[k] + 0.5 * hs * k1[k];
        for (int j = 0; j < 4; j++) u[j] = u0[j] + v0[j] * (s + 0.5 * hs);
        derivative(m, xt, u, v0, f, k2);
        for (int k = 0; k < n; k++) xt[k] = x[k] + 0.5 * hs * k2[k];
        derivative(m, xt, u, v0, f, k3);
        for (int k = 0; k < n; k++) xt[k] = x[k] + hs * k3[k];
        for (int j = 0; j < 4; j++) u[j] = u0[j] + v0[j] * (s + hs);
        derivative(m, xt, u, v0, f, k4);
        for (int k = 0; k < n; k++) x[k] = x[k] + hs / 6.0 * (k1[k] + 2 * k2[k] + 2 * k3[k] + k4[k]);
    }
}

/* Stepper.grid_length: a piece's length on the step caches' grid of 1e-12 s (between 1 ns and 1e9 s),
 * so its matrices do not depend on which length of that key came first into the cache. */
static double grid_length(double len) {
    return len >= 1e-9 && len <= 1e9 ? cache_key(len) / TC_CACHE_KEY_SCALE : len;
}

/* Stepper.step for road_front_only: the step in pieces with straight-line inputs. */
static int piece_step(TcModel *m, double t, double h, char *err, size_t en) {
    const int n = m->n;
    double x[NX];
    size_t nc = 0;
    /* recorded before the pieces, as Stepper.step does (a failed step leaves it: a repeated
     * step at this time replaces it) */
    if (hist_record(m, m->t, m->z[0], m->z[4]) || pieces(m, m->t, h, &nc))
        return fail(err, en, "out of memory for the road history");
    memcpy(x, m->z + NIN, sizeof(double) * (size_t)n);
    for (size_t c = 0; c + 1 < nc; c++) {
        const double a = m->cuts[c], b = m->cuts[c + 1], mid = 0.5 * (a + b), len = b - a;
        double u0[4], v0[4], w[NIN], xn[NX];
        for (int j = 0; j < 4; j++) {
            double zm;
            hist_at(m, m->t + mid - m->delays[j], &zm, &v0[j]);
            u0[j] = zm - v0[j] * (mid - a);
        }
        if (m->nonlinear) {
            int nsub = rk4_substeps(m, len);
            if (nsub < 1) return fail(err, en, "the RK4 substep count for h = %g s cannot be found", len);
            rk4_generic(m, x, u0, v0, len, nsub);
        } else {
            const Disc *dm = step_matrices(m, grid_length(len), err, en);
            if (!dm) return -1;
            for (int j = 0; j < 4; j++) { w[j] = u0[j]; w[4 + j] = v0[j]; }
            w[8] = m->z[8];
            w[9] = m->z[9];
            for (int i = 0; i < n; i++) {
                double a1 = 0.0, a2 = 0.0;
                for (int j = 0; j < n; j++) a1 += dm->phi[i * NX + j] * x[j];
                for (int j = 0; j < NIN; j++) a2 += dm->gamma[i * NIN + j] * w[j];
                xn[i] = a1 + a2;
            }
            memcpy(x, xn, sizeof(double) * (size_t)n);
        }
    }
    if (!all_finite(x, n)) {
        char r[40];
        return fail(err, en, "the state became non-finite in the step from t = %s s; reduce max_substep or check "
                    "the parameters", tc_repr(t, r));
    }
    memcpy(m->z + NIN, x, sizeof(double) * (size_t)n);
    m->f_at_x_valid = 0;
    m->t = t + h;
    m->s_out = h;
    m->y_valid = 0;
    hist_prune(m, m->t - m->max_delay - h);
    return 0;
}

int tc_step(TcModel *m, double t, double h, char *err, size_t en) {
    char r1[40], r2[40];
    if (!m->initialized) return fail(err, en, "fmi2DoStep before fmi2ExitInitializationMode succeeded");
    if (!(h > 0.0 && isfinite(h)))
        return fail(err, en, "communication step size = %s s: must be > 0 and finite", tc_repr(h, r1));
    if (!(fabs(t - m->t) <= 1e-9 * fmax(1.0, fabs(m->t))))
        return fail(err, en, "fmi2DoStep at t = %s s but the FMU is at t = %s s", tc_repr(t, r1), tc_repr(m->t, r2));
    if (model_update(m) < 0) return fail(err, en, "%s", m->mats_err);
    if (!all_finite(m->z, NIN)) {
        static const char *const names[NIN] = {"road_z_1", "road_z_2", "road_z_3", "road_z_4", "road_v_1",
                                               "road_v_2", "road_v_3", "road_v_4", "cab_force_front",
                                               "cab_force_rear"};
        for (int i = 0; i < NIN; i++)
            if (!isfinite(m->z[i])) return fail(err, en, "input %s is not finite", names[i]);
    }
    return m->road_front_only ? piece_step(m, t, h, err, en) : fast_step(m, t, h, err, en);
}

/* Output i of a pending fast step (y_valid 2 or 3): the fast step's own sum, in its order. */
static double pending_row(const TcModel *m, int i) {
    const StepMap *d = m->y_map;
    double a = 0.0;
    if (m->y_valid == 2) {
        const double *col = d->S + m->n + i;
        for (int j = 0; j < m->na; j++) a += col[(size_t)j * SROWS] * m->y_w[j];
    } else {
        const double *row = d->C + (size_t)i * (m->na + 2);
        for (int j = 0; j < m->na + 2; j++) a += row[j] * m->y_w[j];
    }
    return a;
}

static void materialize_outputs(TcModel *m) {
    if (m->y_valid < 2) return;
    for (int i = 0; i < NOUT; i++) m->y[i] = pending_row(m, i);
    m->y_valid = 1;
}

int tc_outputs_bounded(const TcModel *m) {
    if (m->y_valid < 2) return 0;
    const int nw = m->y_valid == 2 ? m->na : m->na + 2;
    double b = 0.0;
    for (int j = 0; j < nw; j++) b += m->y_map->ymax[j] * fabs(m->y_w[j]);
    return b <= 1e300;
}

int tc_output(TcModel *m, int i, double *v, char *err, size_t en) {
    if (m->y_valid >= 2) { *v = pending_row(m, i); return 0; }
    double y[NOUT];
    int rc = tc_outputs(m, y, err, en);
    *v = y[i];
    return rc;
}

int tc_outputs(TcModel *m, double *y, char *err, size_t en) {
    materialize_outputs(m);
    if (m->y_valid) { memcpy(y, m->y, sizeof m->y); return 0; }
    if (model_update(m) < 0) {
        memset(y, 0, sizeof(double) * NOUT);
        return fail(err, en, "%s", m->mats_err);
    }
    if (!m->initialized) {
        /* Initialization Mode: the outputs of the equilibrium tc_initialize would start from,
         * with the road it would see (flat at road_z_1 for road_front_only) */
        double z0[4], v0[4], x[NX];
        initial_road(m, z0);
        equilibrium(m, z0, x);
        for (int j = 0; j < 4; j++) v0[j] = m->road_front_only && j > 0 && m->delays[j] > 0.0 ? 0.0 : m->z[4 + (m->road_front_only ? 0 : j)];
        model_outputs(m, x, z0, v0, m->z + 8, m->y);
    } else if (m->road_front_only) {
        double z[4], v[4];
        road_now(m, z, v);
        model_outputs(m, m->z + NIN, z, v, m->z + 8, m->y);
    } else {
        /* y = [Dz, Dz s + Dv, Df, Cy (, Hy)] z (Stepper.outputs' OutputMap) */
        const int na = m->na;
        if (m->nonlinear) mount_force(m, m->z + NIN, m->z + na);
        for (int i = 0; i < NOUT; i++) {
            double a = 0.0;
            for (int j = 0; j < na; j++) a += out_coef(m, i, j, m->s_out) * m->z[j];
            if (m->nonlinear) a += m->mats.Hy[i * 2] * m->z[na] + m->mats.Hy[i * 2 + 1] * m->z[na + 1];
            m->y[i] = a;
        }
    }
    m->y_valid = 1;
    memcpy(y, m->y, sizeof m->y);
    return 0;
}

/* -- FMU state ---------------------------------------------------------------------------------- */

size_t tc_state_size(const TcModel *m) {
    return sizeof(TcStateHeader) + sizeof(double) * 3 * m->hist_n;
}

size_t tc_get_state(const TcModel *m, void *buf, size_t size, int front_mode, double front_start_time) {
    TcStateHeader h;
    size_t need = tc_state_size(m);
    if (size < need) return 0;
    memset(&h, 0, sizeof h);
    h.magic = TC_STATE_MAGIC;
    h.version = TC_STATE_VERSION;
    h.size = (unsigned)need;
    h.n_hist = (unsigned)m->hist_n;
    h.suspension = m->suspension;
    h.fore_aft = m->fore_aft;
    h.suspension_name = m->suspension_name;
    h.fore_aft_name = m->fore_aft_name;
    h.suspension_id = m->suspension_id;
    h.fore_aft_id = m->fore_aft_id;
    h.road_front_only = m->road_front_only;
    h.initialized = m->initialized;
    h.n_states = m->initialized ? m->n : 0;
    h.front_mode = front_mode;
    h.front_start_time = front_start_time;
    h.max_substep = m->max_substep;
    h.t = m->t;
    h.s_out = m->s_out;
    h.hist_z_flat = m->hist_z_flat;
    memcpy(h.p, m->p, sizeof h.p);
    memcpy(h.in, m->z, sizeof h.in);
    if (m->initialized) memcpy(h.x, m->z + NIN, sizeof(double) * (size_t)m->n);
    memcpy(buf, &h, sizeof h);
    if (m->hist_n) memcpy((char *)buf + sizeof h, m->hist + 3 * m->hist_off, sizeof(double) * 3 * m->hist_n);
    return need;
}

int tc_set_state(TcModel *m, const void *buf, size_t size, int *front_mode, double *front_start_time,
                 char *err, size_t n) {
    TcStateHeader h;
    const double *hist;
    char msg[300];
    if (!buf || size < sizeof h) return fail(err, n, "FMU state: not a TruckCab state");
    memcpy(&h, buf, sizeof h);
    if (h.magic != TC_STATE_MAGIC) return fail(err, n, "FMU state: not a TruckCab state");
    if (h.version != TC_STATE_VERSION)
        return fail(err, n, "FMU state: version %u, this FMU reads version %u", h.version, TC_STATE_VERSION);
    if (h.size != size || size != sizeof h + sizeof(double) * 3 * (size_t)h.n_hist)
        return fail(err, n, "FMU state: %zu bytes, its header says %u", size, h.size);
    if (h.suspension < 0 || h.suspension >= TC_N_SUSPENSIONS || h.fore_aft < 0 || h.fore_aft >= TC_N_FORE_AFT)
        return fail(err, n, "FMU state: suspension or cab_fore_aft is not one of the allowed values");
    if (h.suspension_name < 0 || h.suspension_name >= TC_N_SUSPENSIONS || h.fore_aft_name < 0 ||
        h.fore_aft_name >= TC_N_FORE_AFT || h.suspension_id < 0 || h.suspension_id > TC_N_SUSPENSIONS ||
        h.fore_aft_id < 0 || h.fore_aft_id > TC_N_FORE_AFT ||
        h.suspension != (h.suspension_id ? h.suspension_id - 1 : h.suspension_name) ||
        h.fore_aft != (h.fore_aft_id ? h.fore_aft_id - 1 : h.fore_aft_name))
        return fail(err, n, "FMU state: suspension_id or cab_fore_aft_id is out of range, or the choice in force "
                    "is not theirs");
    for (int i = 0; i < TC_N_PARAMS; i++)
        if (check_range(i, h.p[i], msg, sizeof msg)) return fail(err, n, "FMU state: %s", msg);
    if (check_combination(h.p, h.suspension, msg, sizeof msg)) return fail(err, n, "FMU state: %s", msg);
    if (h.road_front_only != 0 && h.road_front_only != 1)
        return fail(err, n, "FMU state: road_front_only must be true or false");
    if (!(h.max_substep >= 1e-6 && h.max_substep <= 0.01)) {
        char r[40];
        return fail(err, n, "FMU state: max_substep = %s s is out of range: must be >= 1e-06 and <= 0.01",
                    tc_repr(h.max_substep, r));
    }
    if (!all_finite(h.in, NIN)) return fail(err, n, "FMU state: the inputs have non-finite values");
    if (!isfinite(h.t) || !isfinite(h.front_start_time)) return fail(err, n, "FMU state: t must be a finite number");
    if (!(isfinite(h.s_out) && h.s_out >= 0.0)) return fail(err, n, "FMU state: s_out must be a finite number >= 0");
    if (h.initialized) {
        int want = TC_SUS_CONVENTIONAL == h.suspension ? 2 * NQ : 2 * NQ + 2;
        if (h.n_states != want) return fail(err, n, "FMU state: x has %d values, must have %d", h.n_states, want);
        if (!all_finite(h.x, want)) return fail(err, n, "FMU state: x has non-finite values");
    }
    hist = (const double *)((const char *)buf + sizeof h);
    {
        double zf = h.hist_z_flat;
        if (!isfinite(zf)) return fail(err, n, "FMU state: history must be finite with increasing times");
        for (size_t k = 0; k < h.n_hist; k++) {
            double tk, zk, vk;
            memcpy(&tk, hist + 3 * k, sizeof tk);
            memcpy(&zk, hist + 3 * k + 1, sizeof zk);
            memcpy(&vk, hist + 3 * k + 2, sizeof vk);
            if (!isfinite(tk) || !isfinite(zk) || !isfinite(vk))
                return fail(err, n, "FMU state: history must be finite with increasing times");
            if (k) {
                double tp;
                memcpy(&tp, hist + 3 * (k - 1), sizeof tp);
                if (!(tk > tp)) return fail(err, n, "FMU state: history must be finite with increasing times");
            }
        }
    }
    if ((size_t)h.n_hist > m->hist_cap) {
        double *nh = realloc(m->hist, sizeof(double) * 3 * h.n_hist);
        if (!nh) return fail(err, n, "FMU state: out of memory");
        m->hist = nh;
        m->hist_cap = h.n_hist;
    }
    /* valid: apply */
    {
        int rebuild = memcmp(h.p, m->p, sizeof h.p) || h.suspension != m->suspension || h.fore_aft != m->fore_aft;
        if (h.max_substep != m->max_substep) clear_maps(m);
        memcpy(m->p, h.p, sizeof m->p);
        m->suspension_name = h.suspension_name;
        m->fore_aft_name = h.fore_aft_name;
        m->suspension_id = h.suspension_id;
        m->fore_aft_id = h.fore_aft_id;
        choose(m);
        m->road_front_only = h.road_front_only;
        m->max_substep = h.max_substep;
        memcpy(m->z, h.in, sizeof h.in);
        m->t = h.t;
        m->initialized = h.initialized;
        memset(m->z + NIN, 0, sizeof(double) * (NX + 2));
        if (h.initialized) memcpy(m->z + NIN, h.x, sizeof(double) * (size_t)h.n_states);
        m->s_out = h.s_out;
        m->hist_z_flat = h.hist_z_flat;
        m->hist_off = 0;
        m->hist_n = h.n_hist;
        if (h.n_hist) memcpy(m->hist, hist, sizeof(double) * 3 * h.n_hist);
        if (rebuild) forget_model(m);
        m->f_at_x_valid = 0;
        m->last = NULL;
        m->y_valid = 0;
        if (front_mode) *front_mode = h.front_mode;
        if (front_start_time) *front_start_time = h.front_start_time;
    }
    return 0;
}
