/*
 * What the two native fronts (fmi2_native.c, fmi3_native.c) share: the value checks of a set
 * call over the core's variable table, the FMU-state image, the UTF-8 check, the output
 * finiteness check.  FMI-version independent (plain C types; the fronts map statuses).
 * Static functions in a header: each front is one translation unit with the core, and the
 * FMU exports nothing but the fmi2* / fmi3* functions.
 *
 * The core's API is tc_model.h (PART A of issue 27); every call into it goes through this
 * file and the fronts' calls named tc_*, so an API change touches few lines.
 */
#ifndef FMI_NATIVE_COMMON_H
#define FMI_NATIVE_COMMON_H

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_front_log.h"        /* shared with the Python FMU's fronts: log categories, state lists */
#include "tc_model.h"

#ifndef MODEL_IDENTIFIER
#define MODEL_IDENTIFIER "TruckCab"
#endif

/* The phases of the model the core must know: parameters may be set in any order before
   initialization (their combination is checked when it ends), later each set must leave a
   valid model; a fixed parameter cannot change after initialization. */
enum { NF_BEFORE_INIT = 0, NF_AFTER_INIT = 1 };

/* One failed check: the message (without the function's name) in err. */
typedef struct {
    char text[1024];
} NfErr;

/* printf-style checking of the message formats (MinGW's C99 printf under __USE_MINGW_ANSI_STDIO) */
#if defined(__MINGW32__)
#define NF_PRINTF(f, a) __attribute__((format(__MINGW_PRINTF_FORMAT, f, a)))
#elif defined(__GNUC__)
#define NF_PRINTF(f, a) __attribute__((format(printf, f, a)))
#else
#define NF_PRINTF(f, a)
#endif

static int nf_fail(NfErr *e, const char *fmt, ...) NF_PRINTF(2, 3);

static int nf_fail(NfErr *e, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(e->text, sizeof e->text, fmt, ap);
    va_end(ap);
    return 0;
}

/* The core's variable table (truckcab_gen.h: tc_vars, by value reference); NULL if vr is unknown. */
static const TcVarInfo *nf_var(unsigned vr) { return vr < TC_N_VARS ? &tc_vars[vr] : NULL; }

/* vr is a variable of the core's `type` ("Real", "Boolean", "String") that may be set now (not an
   output, not a fixed parameter after initialization); 0 with the message otherwise.
   type_label: the front's name of the type (FMI 3.0: Float64). */
static int nf_settable(unsigned vr, const char *type, const char *type_label, int phase, NfErr *e) {
    const TcVarInfo *v = nf_var(vr);
    if (!v) return nf_fail(e, "value reference %u is not a variable of %s", vr, MODEL_IDENTIFIER);
    if (strcmp(v->type, type) != 0)
        return nf_fail(e, "value reference %u (%s) is not a %s variable", vr, v->name, type_label);
    if (!strcmp(v->causality, "output")) return nf_fail(e, "%s is an output and cannot be set", v->name);
    if (!strcmp(v->variability, "fixed") && phase == NF_AFTER_INIT)
        return nf_fail(e, "%s is a fixed parameter: set it before initialization or after a reset", v->name);
    return 1;
}

/* vr is a variable of `type` (any causality) that may be read */
static int nf_readable(unsigned vr, const char *type, const char *type_label, NfErr *e) {
    const TcVarInfo *v = nf_var(vr);
    if (!v) return nf_fail(e, "value reference %u is not a variable of %s", vr, MODEL_IDENTIFIER);
    if (strcmp(v->type, type) != 0)
        return nf_fail(e, "value reference %u (%s) is not a %s variable", vr, v->name, type_label);
    return 1;
}

/* every vr[0 .. n-1] is readable as nf_readable says (the getters check all before reading any) */
static int nf_all_readable(const unsigned vr[], size_t n, const char *type, const char *type_label, NfErr *e) {
    for (size_t i = 0; i < n; i++)
        if (!nf_readable(vr[i], type, type_label, e)) return 0;
    return 1;
}

/* Strict UTF-8 (no overlong forms, no surrogates, <= U+10FFFF). */
static int nf_utf8_ok(const char *s) {
    const unsigned char *p = (const unsigned char *)s;
    while (*p) {
        unsigned c = *p, n, cp;
        if (c < 0x80) { p++; continue; }
        if ((c & 0xE0) == 0xC0) { n = 1; cp = c & 0x1F; }
        else if ((c & 0xF0) == 0xE0) { n = 2; cp = c & 0x0F; }
        else if ((c & 0xF8) == 0xF0) { n = 3; cp = c & 0x07; }
        else return 0;
        for (unsigned k = 1; k <= n; k++) {
            if ((p[k] & 0xC0) != 0x80) return 0;
            cp = (cp << 6) | (p[k] & 0x3F);
        }
        if ((n == 1 && cp < 0x80) || (n == 2 && cp < 0x800) || (n == 3 && cp < 0x10000) || cp > 0x10FFFF ||
            (cp >= 0xD800 && cp <= 0xDFFF))
            return 0;
        p += n + 1;
    }
    return 1;
}

/* ---- set calls: every value checked, then all applied (a bad batch changes nothing) ----
   Each value is checked against the model as it is (as the Python FMU's validate_set does); a
   batch that also sets parameters is applied over a snapshot of the model's state, restored if a
   later value of the batch is refused against the earlier ones (a combination check). */
static int nf_snapshot(const TcModel *m, unsigned char **buf, size_t *n) {
    *n = tc_state_size(m);
    *buf = (unsigned char *)malloc(*n);
    return *buf && tc_get_state(m, *buf, *n, 0, 0.0) == *n;
}

/* vr is one of the 10 inputs (road_z_1..4, road_v_1..4, cab_force_front/rear) */
static int nf_is_input(unsigned vr) { return vr - TC_VR_FIRST_INPUT < TC_N_IN; }     /* unsigned: below wraps */

static int nf_set_reals(TcModel *m, int phase, const unsigned vr[], size_t n, const double v[],
                        const char *type_label, NfErr *e) {
    /* the hot path (a host setting inputs every step): finite values into the input slots */
    size_t k = 0;
    while (k < n && nf_is_input(vr[k]) && isfinite(v[k])) k++;
    if (k == n) {
        double *slot = tc_inputs(m);
        for (size_t i = 0; i < n; i++) slot[vr[i] - TC_VR_FIRST_INPUT] = v[i];
        if (n) tc_inputs_changed(m);
        return 1;
    }
    int inputs_only = 1;
    for (size_t i = 0; i < n; i++) {
        if (!nf_settable(vr[i], "Real", type_label, phase, e)) return 0;
        if (tc_check_real(m, vr[i], v[i], e->text, sizeof e->text) != 0) return 0;
        inputs_only = inputs_only && !strcmp(tc_vars[vr[i]].causality, "input");
    }
    if (inputs_only || n == 1) {             /* checked: these cannot fail */
        for (size_t i = 0; i < n; i++) tc_set_real(m, vr[i], v[i], e->text, sizeof e->text);
        return 1;
    }
    unsigned char *snap = NULL;
    size_t ns = 0;
    if (!nf_snapshot(m, &snap, &ns)) { free(snap); return nf_fail(e, "out of memory"); }
    for (size_t i = 0; i < n; i++)
        if (tc_set_real(m, vr[i], v[i], e->text, sizeof e->text) != 0) {
            int mode;
            double t0;
            char ignore[256];
            tc_set_state(m, snap, ns, &mode, &t0, ignore, sizeof ignore);
            free(snap);
            return 0;
        }
    free(snap);
    return 1;
}

static int nf_set_booleans(TcModel *m, int phase, const unsigned vr[], size_t n, const int v[],
                           const char *type_label, NfErr *e) {
    for (size_t i = 0; i < n; i++)
        if (!nf_settable(vr[i], "Boolean", type_label, phase, e)) return 0;
    for (size_t i = 0; i < n; i++)        /* road_front_only, the one Boolean: checked above */
        if (tc_set_boolean(m, vr[i], v[i] != 0, e->text, sizeof e->text) != 0) return 0;
    return 1;
}

static int nf_set_integers(TcModel *m, int phase, const unsigned vr[], size_t n, const int v[],
                           const char *type_label, NfErr *e) {
    for (size_t i = 0; i < n; i++) {
        if (!nf_settable(vr[i], "Integer", type_label, phase, e)) return 0;
        if (tc_check_integer(m, vr[i], v[i], e->text, sizeof e->text) != 0) return 0;
    }
    for (size_t i = 0; i < n; i++)        /* checked above: these cannot fail */
        tc_set_integer(m, vr[i], v[i], e->text, sizeof e->text);
    return 1;
}

static int nf_get_integer(TcModel *m, unsigned vr) {
    int v = 0;
    tc_get_integer(m, vr, &v);
    return v;
}

static int nf_set_strings(TcModel *m, int phase, const unsigned vr[], size_t n, const char *const v[],
                          const char *type_label, NfErr *e) {
    for (size_t i = 0; i < n; i++) {
        if (!nf_settable(vr[i], "String", type_label, phase, e)) return 0;
        if (!v[i]) return nf_fail(e, "the value for %s is a NULL pointer; nothing was set", tc_vars[vr[i]].name);
        if (!nf_utf8_ok(v[i]))
            return nf_fail(e, "the value for %s is not valid UTF-8; nothing was set", tc_vars[vr[i]].name);
        if (tc_check_string(m, vr[i], v[i], e->text, sizeof e->text) != 0) return 0;
    }
    for (size_t i = 0; i < n; i++)        /* names checked above: these cannot fail */
        tc_set_string(m, vr[i], v[i], e->text, sizeof e->text);
    return 1;
}

/* ---- get calls: every value reference checked first, then the values; an output that is not
   finite is an error (it names the output), never a NaN with status OK ---- */
static int nf_is_output(unsigned vr) { return vr - TC_VR_FIRST_OUTPUT < TC_N_OUT; }

static int nf_get_reals(TcModel *m, const unsigned vr[], size_t n, double out[], const char *type_label, NfErr *e) {
    /* the hot path (outputs after each step): only the outputs asked for (tc_output) */
    size_t k = 0;
    while (k < n && nf_is_output(vr[k])) k++;
    if (k == n && n > 1) {
        for (size_t i = 0; i < n; i++) {
            if (tc_output(m, (int)(vr[i] - TC_VR_FIRST_OUTPUT), &out[i], e->text, sizeof e->text) != 0) return 0;
            if (!isfinite(out[i]))
                return nf_fail(e, "%s = %g is not finite (the model's state is not valid)", tc_vars[vr[i]].name,
                               out[i]);
        }
        return 1;
    }
    if (!nf_all_readable(vr, n, "Real", type_label, e)) return 0;
    for (size_t i = 0; i < n; i++) {
        if (tc_get_real(m, vr[i], &out[i], e->text, sizeof e->text) != 0) return 0;
        if (!isfinite(out[i]))
            return nf_fail(e, "%s = %g is not finite (the model's state is not valid)", tc_vars[vr[i]].name, out[i]);
    }
    return 1;
}

static int nf_get_boolean(TcModel *m, unsigned vr) {
    int v = 0;
    tc_get_boolean(m, vr, &v);
    return v;
}

/* After initialization or a step: every output finite, else the message naming the first that is not. */
static int nf_outputs_finite(TcModel *m, NfErr *e) {
    double y[TC_N_OUT];
    if (tc_outputs_bounded(m)) return 1;      /* a fast step's outputs, bounded: not computed here */
    if (tc_outputs(m, y, e->text, sizeof e->text) != 0) return 0;
    for (unsigned k = 0; k < TC_N_OUT; k++)
        if (!isfinite(y[k]))
            return nf_fail(e, "output %s = %g is not finite", tc_vars[TC_VR_FIRST_OUTPUT + k].name, y[k]);
    return 1;
}

/* ---- the FMU state: the front's header, then the core's image ----
   The image is plain bytes (fixed-width fields, little-endian on every platform the FMU is built
   for), so a state serialized by one instance (or one binary: linux64, win64) restores in another. */
#define NF_STATE_MAGIC 0x54434E46u          /* "TCNF" */
#define NF_STATE_VERSION 1u

typedef struct {
    uint32_t magic, version;
    int32_t fmi_state;                       /* the front's state-machine state */
    int32_t fmi_version;                     /* 2 or 3: a state belongs to the front that made it */
    double start_time, time;                 /* fmi*SetupExperiment's / EnterInitializationMode's start, now */
    uint64_t core_size;                      /* bytes of the core's image after the header */
} NfStateHeader;

typedef struct {
    NfStateHeader h;
    unsigned char core[];                    /* h.core_size bytes */
} NfState;

/* A new state of the model (malloc'ed; NULL with the message on failure). */
static NfState *nf_state_get(const TcModel *m, int fmi_version, int fmi_state, double start_time, double time,
                             NfErr *e) {
    size_t n = tc_state_size(m);
    NfState *s = (NfState *)malloc(sizeof(NfStateHeader) + n);
    if (!s) { nf_fail(e, "out of memory for an FMU state of %zu bytes", n); return NULL; }
    memset(&s->h, 0, sizeof s->h);
    s->h.magic = NF_STATE_MAGIC;
    s->h.version = NF_STATE_VERSION;
    s->h.fmi_state = fmi_state;
    s->h.fmi_version = fmi_version;
    s->h.start_time = start_time;
    s->h.time = time;
    s->h.core_size = n;
    if (tc_get_state(m, s->core, n, fmi_state, start_time) != n) {
        free(s);
        nf_fail(e, "the model could not write its state");
        return NULL;
    }
    return s;
}

static size_t nf_state_bytes(const NfState *s) { return sizeof(NfStateHeader) + (size_t)s->h.core_size; }

/* The header of a state (or serialized bytes) is one of this front's; 0 with the message. */
static int nf_header_ok(const NfStateHeader *h, size_t size, int fmi_version, int (*valid_fmi_state)(int),
                        NfErr *e) {
    if (size < sizeof *h) return nf_fail(e, "%zu bytes are not a %s FMU state (at least %zu)", size,
                                         MODEL_IDENTIFIER, sizeof *h);
    if (h->magic != NF_STATE_MAGIC) return nf_fail(e, "not a %s FMU state (wrong magic number)", MODEL_IDENTIFIER);
    if (h->version != NF_STATE_VERSION)
        return nf_fail(e, "FMU state of version %u; this FMU reads version %u", h->version, NF_STATE_VERSION);
    if (h->fmi_version != fmi_version)
        return nf_fail(e, "an FMU state of the FMI %d.0 FMU; this is the FMI %d.0 one", (int)h->fmi_version,
                       fmi_version);
    if (h->core_size != size - sizeof *h)
        return nf_fail(e, "FMU state of %zu bytes says its model part has %llu bytes, it has %zu", size,
                       (unsigned long long)h->core_size, size - sizeof *h);
    if (!valid_fmi_state(h->fmi_state)) return nf_fail(e, "FMU state: state-machine state %d is not one of this FMU",
                                                       (int)h->fmi_state);
    if (!isfinite(h->start_time) || !isfinite(h->time))
        return nf_fail(e, "FMU state: its start time or time is not finite");
    return 1;
}

/* Load a state into the model: the core validates its image whole and changes nothing if it is bad. */
static int nf_state_set(TcModel *m, const NfState *s, NfErr *e) {
    int mode;
    double t0;
    return tc_set_state(m, s->core, (size_t)s->h.core_size, &mode, &t0, e->text, sizeof e->text) == 0;
}

/* Copy serialized bytes into a new state, checked whole on a scratch model (so that a bad image is
   refused by fmi*DeSerializeFMUstate, not later); NULL with the message. */
static NfState *nf_state_from_bytes(const unsigned char *bytes, size_t size, int fmi_version,
                                    int (*valid_fmi_state)(int), NfErr *e) {
    NfStateHeader h;
    if (size >= sizeof h) memcpy(&h, bytes, sizeof h);
    if (!nf_header_ok(&h, size, fmi_version, valid_fmi_state, e)) return NULL;
    NfState *s = (NfState *)malloc(size);
    if (!s) { nf_fail(e, "out of memory for an FMU state of %zu bytes", size); return NULL; }
    memcpy(s, bytes, size);
    TcModel *scratch = tc_new();
    if (!scratch) { free(s); nf_fail(e, "out of memory"); return NULL; }
    int ok = nf_state_set(scratch, s, e);
    tc_free(scratch);
    if (!ok) { free(s); return NULL; }
    return s;
}

#endif
