/*
 * bridge_python.h: the FMI-version-independent part of the project's FMU
 * binary (bridge_python.c), shared by the FMI 2 front (fmi2_bridge.c) and an
 * FMI 3 front.  Python's C API is declared as opaque pointers and functions
 * resolved with dlsym (the table `py`), so the binary links no libpython and
 * works with any CPython >= 3.8 the host or the machine provides.
 *
 * Statuses passed to a bp_report_fn are the numbers fmi2Status and fmi3Status
 * share: BP_OK 0, BP_WARNING 1, BP_DISCARD 2, BP_ERROR 3, BP_FATAL 4.
 * Every function here except bp_ensure_python, bp_python_alive,
 * bp_python_ready and bp_uri_to_path must be called with the GIL held.
 */
#ifndef TRUCKCAB_BRIDGE_PYTHON_H
#define TRUCKCAB_BRIDGE_PYTHON_H

#include <stddef.h>
#include <sys/types.h>

/* ---- the part of the Python C API the bridge uses, resolved at run time ---- */
typedef ssize_t Py_ssize_t;
typedef struct _object PyObject;          /* opaque: only Python's functions touch it */
typedef int PyGILState_STATE;
typedef struct { int type; const char *func; const char *err_msg; int exitcode; } PyStatus;
#define PY_FILE_INPUT 257

typedef struct {
    int (*IsInitialized)(void);
    int (*IsFinalizing)(void);                                   /* optional */
    PyGILState_STATE (*GILState_Ensure)(void);
    void (*GILState_Release)(PyGILState_STATE);
    void *(*Eval_SaveThread)(void);
    void (*IncRef)(PyObject *);
    void (*DecRef)(PyObject *);
    PyObject *(*Object_GetAttrString)(PyObject *, const char *);
    PyObject *(*Object_CallFunctionObjArgs)(PyObject *, ...);
    PyObject *(*Object_Vectorcall)(PyObject *, PyObject *const *, size_t, PyObject *);   /* optional */
    PyObject *(*Object_Call)(PyObject *, PyObject *, PyObject *);
    int (*Object_IsTrue)(PyObject *);
    PyObject *(*List_New)(Py_ssize_t);
    int (*List_SetItem)(PyObject *, Py_ssize_t, PyObject *);
    PyObject *(*List_GetItem)(PyObject *, Py_ssize_t);
    Py_ssize_t (*List_Size)(PyObject *);
    int (*List_SetSlice)(PyObject *, Py_ssize_t, Py_ssize_t, PyObject *);
    int (*List_Append)(PyObject *, PyObject *);
    PyObject *(*Tuple_GetItem)(PyObject *, Py_ssize_t);
    PyObject *(*Tuple_New)(Py_ssize_t);
    Py_ssize_t (*Sequence_Size)(PyObject *);
    PyObject *(*Sequence_GetItem)(PyObject *, Py_ssize_t);
    PyObject *(*Float_FromDouble)(double);
    double (*Float_AsDouble)(PyObject *);
    PyObject *(*Long_FromLong)(long);
    long (*Long_AsLong)(PyObject *);
    PyObject *(*Bool_FromLong)(long);
    PyObject *(*Unicode_DecodeUTF8)(const char *, Py_ssize_t, const char *);
    PyObject *(*Unicode_FromString)(const char *);
    PyObject *(*Unicode_DecodeFSDefault)(const char *);
    PyObject *(*Unicode_AsUTF8String)(PyObject *);
    char *(*Bytes_AsString)(PyObject *);
    Py_ssize_t (*Bytes_Size)(PyObject *);
    PyObject *(*Bytes_FromStringAndSize)(const char *, Py_ssize_t);
    PyObject *(*Dict_New)(void);
    int (*Dict_SetItemString)(PyObject *, const char *, PyObject *);
    PyObject *(*Dict_GetItemString)(PyObject *, const char *);
    PyObject *(*Eval_GetBuiltins)(void);
    PyObject *(*Run_StringFlags)(const char *, int, PyObject *, PyObject *, void *);
    PyObject *(*Err_Occurred)(void);
    void (*Err_Fetch)(PyObject **, PyObject **, PyObject **);
    void (*Err_NormalizeException)(PyObject **, PyObject **, PyObject **);
    void (*Err_Clear)(void);
    PyObject *None;
    /* embedding only */
    void (*PreConfig_InitIsolatedConfig)(void *);
    PyStatus (*PreInitialize)(const void *);
    void (*Config_InitIsolatedConfig)(void *);
    PyStatus (*Config_SetBytesArgv)(void *, Py_ssize_t, char *const *);
    PyStatus (*InitializeFromConfig)(const void *);
    void (*Config_Clear)(void *);
} BpPythonApi;

/* The Python functions, bound by bp_ensure_python (hidden: one table per copy
   of the library). */
extern BpPythonApi py;

enum { BP_OK = 0, BP_WARNING = 1, BP_DISCARD = 2, BP_ERROR = 3, BP_FATAL = 4 };

/* A message for the host: status as above; category NULL means the front's
   default category for the status. */
typedef void (*bp_report_fn)(void *ctx, int status, const char *category, const char *msg);

/* Make Python usable (once per process and copy of the library): the host's
   running interpreter, or one found and started here.  resources is the
   FMU's resources folder (a path).  Returns 1, or 0 with one message in err
   saying what was looked for and how to fix it.  report (may be NULL) gets
   warnings about what was tried. */
int bp_ensure_python(const char *resources, bp_report_fn report, void *ctx, char *err, size_t errlen);

/* The interpreter is initialized and not shutting down. */
int bp_python_alive(void);
/* bp_ensure_python succeeded in this process and the interpreter is alive. */
int bp_python_ready(void);

/* A function of the bootstrap namespace (borrowed reference), NULL if absent:
     load(resources, base='Fmi2Slave') -> the slave class of the FMU
       (resources/slavemodule.txt names its module; base is the pythonfmu
       base class name, 'Fmi3Slave' for an FMI 3 front);
     describe(type, value, tb) -> the exception as one line;
     var_name(slave, vr) -> the variable's name. */
PyObject *bp_boot(const char *name);

/* The current Python exception as one line ("TypeError: ... (at file:line in
   f)"); clears it. */
void bp_exception_text(char *out, size_t n);

/* f(a, b, c) with the non-NULL leading arguments (borrowed); new reference or NULL. */
PyObject *bp_call(PyObject *f, PyObject *a, PyObject *b, PyObject *c);

/* DecRef and clear *o if set. */
void bp_xdecref(PyObject **o);

/* Forward each record of pythonfmu's log queue (a list of objects with msg,
   category, status) to report, then empty the list in place. */
void bp_drain_log(PyObject *queue, bp_report_fn report, void *ctx);

/* file:///a%20b/resources -> /a b/resources (no trailing slash). */
void bp_uri_to_path(const char *uri, char *out, size_t n);

/* A file-system path as a Python str, NULL on failure. */
PyObject *bp_path_object(const char *path);

/* ---- the serialized FMU state, kept between FMI's two serialization calls ----
   The host asks for the size (fmi2SerializedFMUstateSize, fmi3SerializedFMUStateSize)
   and then for the bytes (fmi2SerializeFMUstate, fmi3SerializeFMUState) of the same
   state: the bytes computed for the first call are kept for the second.  One cache
   per instance, zero-initialized; the state is held (IncRef) while cached so that
   its address cannot be reused by another object meanwhile. */
typedef struct {
    PyObject *state;                 /* the state whose bytes these are (a reference held) */
    PyObject *bytes;                 /* to_bytes(state): a bytes object */
} BpSerialCache;

/* The bytes of state: the cached ones if they are state's, else to_bytes(state)
   (which replaces what was cached).  A borrowed reference, valid until the cache
   changes; NULL on failure, reported as BP_ERROR "<what>: ..." (a NULL state,
   or the Python exception when the call failed or did not return bytes). */
PyObject *bp_serial_bytes(BpSerialCache *cache, PyObject *to_bytes, PyObject *state, bp_report_fn report,
                          void *ctx, const char *what);

/* Drop what is cached. */
void bp_serial_clear(BpSerialCache *cache);

/* fmi2FreeFMUstate/fmi3FreeFMUState: release *state (a state object of the slave,
   or NULL) and set it to NULL, dropping what is cached if it is that state's and
   forgetting it (bp_untrack).  The caller has checked that *state is tracked. */
void bp_free_state(BpSerialCache *cache, void **state);

/* ---- the pointers this library handed to the host ----
   Instances and FMU states are recorded when they are made and dropped when they
   are freed, so that a pointer the host passes back is checked before it is used:
   a freed, foreign or garbage instance or state is refused (fmi*Error), never
   dereferenced (a second fmi3FreeInstance, a state freed twice).  Per process and
   copy of the library, under a lock of its own (any host thread may call). */
enum { BP_INSTANCE = 1, BP_STATE = 2 };
/* Record p as a live pointer of this kind; 0 when out of memory. */
int bp_track(int kind, const void *p);
/* p is a live pointer of this kind (NULL never is). */
int bp_tracked(int kind, const void *p);
/* Forget p (nothing if it was not recorded). */
void bp_untrack(int kind, const void *p);

/* Marks a parameter a function takes (its signature is the standard's) and does
   not use, for -Wextra's -Wunused-parameter: UNUSED const fmi3Float64 x[]. */
#ifndef UNUSED
#define UNUSED __attribute__((unused))
#endif

#endif
