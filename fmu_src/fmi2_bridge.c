/*
 * FMI 2.0 co-simulation binary (linux64) for the project's pythonfmu slaves.
 *
 * The model is a pythonfmu Fmi2Slave subclass in the FMU's resources/ folder
 * (resources/slavemodule.txt names its module); this file is the whole FMI
 * binary over it.  pythonfmu's own export library (0.7.0) is not shipped: at
 * process exit its library destructor assigns a global shared_ptr that the
 * exit handlers have already destroyed and writes into freed memory (heap
 * corruption, aborts in every host), and a host without Python gets only the
 * message "(null)".
 *
 * What this binary guarantees:
 *  - Python is found at run time, never linked: if the process already runs an
 *    initialized interpreter (FMPy, libcosimpy, ecospy) that one is used.
 *    Otherwise the libpython recorded at build time (resources/
 *    python_environment.txt) is loaded with RTLD_GLOBAL and an isolated
 *    interpreter is started for the recorded environment; TRUCKCAB_PYTHON
 *    (a python executable) and TRUCKCAB_LIBPYTHON (its shared library)
 *    override the record.  The GIL is released after start-up, so any host
 *    thread can call in (PyGILState_Ensure/Release around every call).
 *  - The interpreter is never finalized and this library has no destructor:
 *    numpy does not support Py_Finalize followed by a new interpreter in the
 *    same process, and a finalizer run from a library destructor races with
 *    the host's own exit handlers.  Nothing of this file runs at exit.
 *  - One Python call per FMI call with whole arrays (set_real(vrs, values),
 *    get_real(vrs), do_step(t, h), ...), on method objects looked up once per
 *    instance; the same methods and constructor keywords pythonfmu uses.
 *  - Status: the slave reports problems by logging (status Warning/Error) and
 *    returning; the call returns the worst status logged during it.  A Python
 *    exception that escapes becomes fmi2Error with its text in the log (never
 *    fmi2Fatal).  Warning and Error messages always reach the host's logger,
 *    OK messages only with debug logging on (and the category enabled).
 *  - Strings from the host are decoded strictly as UTF-8: invalid bytes give
 *    fmi2Error naming the variable, and nothing is set.
 * No library does this, so it is written by hand.  Only the FMI 2.0 standard
 * headers (shipped with FMPy, fmpy/c-code) are used; the Python C API is
 * declared here as opaque pointers and functions resolved with dlsym, so the
 * same binary works with any CPython >= 3.8 the host or the record provides.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <glob.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <unistd.h>

#include "fmi2Functions.h"

#define EXPORT __attribute__((visibility("default")))

#ifndef MODEL_IDENTIFIER
#define MODEL_IDENTIFIER "TruckCab"
#endif
#define ENV_RECORD "python_environment.txt"
#define OVERRIDE_PYTHON "TRUCKCAB_PYTHON"
#define OVERRIDE_LIBPYTHON "TRUCKCAB_LIBPYTHON"

/* ---- the part of the Python C API this file uses, resolved at run time ---- */
typedef ssize_t Py_ssize_t;
typedef struct _object PyObject;          /* opaque: only Python's functions touch it */
typedef int PyGILState_STATE;
typedef struct { int type; const char *func; const char *err_msg; int exitcode; } PyStatus;
#define PY_FILE_INPUT 257

static struct {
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
    void (*Config_InitIsolatedConfig)(void *);
    PyStatus (*Config_SetBytesArgv)(void *, Py_ssize_t, char *const *);
    PyStatus (*InitializeFromConfig)(const void *);
    void (*Config_Clear)(void *);
} py;

/* ---- process-wide state: plain C data, nothing to destroy at exit ---- */
static pthread_mutex_t py_lock = PTHREAD_MUTEX_INITIALIZER;
static int py_state;                 /* 0 not tried, 1 ready, -1 failed for good */
static char py_failure[2048];        /* why, when py_state == -1 */
static PyObject *boot;               /* namespace of the bootstrap code (under the GIL) */

enum { M_SET_REAL, M_GET_REAL, M_SET_INTEGER, M_GET_INTEGER, M_SET_BOOLEAN, M_GET_BOOLEAN,
       M_SET_STRING, M_GET_STRING, M_DO_STEP, M_SETUP, M_ENTER_INIT, M_EXIT_INIT, M_TERMINATE,
       M_GET_STATE, M_SET_STATE, M_TO_BYTES, M_FROM_BYTES, M_LOG_QUEUE, N_METHODS };
static const char *const METHOD_NAMES[N_METHODS] = {
    "set_real", "get_real", "set_integer", "get_integer", "set_boolean", "get_boolean",
    "set_string", "get_string", "do_step", "setup_experiment", "enter_initialization_mode",
    "exit_initialization_mode", "terminate", "_get_fmu_state", "_set_fmu_state",
    "_fmu_state_to_bytes", "_fmu_state_from_bytes", "_get_log_queue"};

typedef struct {
    fmi2CallbackFunctions host;
    char *name;
    int logging_on;
    size_t n_categories;
    char **categories;
    fmi2Status worst;                /* worst status logged during the current call */
    int dead;                        /* set after fmi2Fatal */
    double last_time;                /* for fmi2GetRealStatus(fmi2LastSuccessfulTime) */
    PyObject *cls, *kwargs, *obj;    /* slave class, its constructor keywords, the instance */
    PyObject *m[N_METHODS];          /* bound methods of obj */
    PyObject *log_queue;             /* obj's log list (pythonfmu creates it once per instance) */
    char **strings;                  /* fmi2GetString results, valid until the next call */
    size_t n_strings;
    PyObject *ser_state, *ser_bytes; /* fmi2SerializedFMUstateSize result, for fmi2SerializeFMUstate */
} Bridge;

/* ------------------------------ logging ------------------------------ */
static void host_log(Bridge *b, fmi2Status status, const char *category, const char *msg) {
    if (b && b->host.logger)
        b->host.logger(b->host.componentEnvironment, b->name ? b->name : "", status,
                       category ? category : "logAll", "%s", msg ? msg : "");
}

static const char *status_category(fmi2Status s) {
    switch (s) {
    case fmi2OK: return "logAll";
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    default: return "logStatusFatal";
    }
}

static int category_enabled(Bridge *b, const char *category) {
    if (!b->logging_on) return 0;
    if (b->n_categories == 0) return 1;
    for (size_t i = 0; i < b->n_categories; i++)
        if (category && strcmp(category, b->categories[i]) == 0) return 1;
    return 0;
}

/* A message from the slave or from the bridge: counts towards the call's status. */
static void report(Bridge *b, fmi2Status status, const char *category, const char *msg) {
    if (status > b->worst) b->worst = status;
    if (!category) category = status_category(status);
    if (status >= fmi2Warning || category_enabled(b, category)) host_log(b, status, category, msg);
}

static void reportf(Bridge *b, fmi2Status status, const char *fmt, ...) {
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    report(b, status, NULL, msg);
}

/* ------------------------- finding Python ---------------------------- */
#define BIND_FROM(h, field, sym, required)                                           \
    do {                                                                             \
        *(void **)(&py.field) = dlsym(h, sym);                                       \
        if (!py.field && (required)) {                                               \
            snprintf(err, errlen, "the Python library has no symbol %s", sym);       \
            return 0;                                                                \
        }                                                                            \
    } while (0)

static int bind_python(void *h, char *err, size_t errlen) {
    BIND_FROM(h, IsInitialized, "Py_IsInitialized", 1);
    BIND_FROM(h, IsFinalizing, "Py_IsFinalizing", 0);
    if (!py.IsFinalizing) BIND_FROM(h, IsFinalizing, "_Py_IsFinalizing", 0);
    BIND_FROM(h, GILState_Ensure, "PyGILState_Ensure", 1);
    BIND_FROM(h, GILState_Release, "PyGILState_Release", 1);
    BIND_FROM(h, Eval_SaveThread, "PyEval_SaveThread", 1);
    BIND_FROM(h, IncRef, "Py_IncRef", 1);
    BIND_FROM(h, DecRef, "Py_DecRef", 1);
    BIND_FROM(h, Object_GetAttrString, "PyObject_GetAttrString", 1);
    BIND_FROM(h, Object_CallFunctionObjArgs, "PyObject_CallFunctionObjArgs", 1);
    BIND_FROM(h, Object_Vectorcall, "PyObject_Vectorcall", 0);
    BIND_FROM(h, Object_Call, "PyObject_Call", 1);
    BIND_FROM(h, Object_IsTrue, "PyObject_IsTrue", 1);
    BIND_FROM(h, List_New, "PyList_New", 1);
    BIND_FROM(h, List_SetItem, "PyList_SetItem", 1);
    BIND_FROM(h, List_GetItem, "PyList_GetItem", 1);
    BIND_FROM(h, List_Size, "PyList_Size", 1);
    BIND_FROM(h, List_SetSlice, "PyList_SetSlice", 1);
    BIND_FROM(h, Tuple_GetItem, "PyTuple_GetItem", 1);
    BIND_FROM(h, Tuple_New, "PyTuple_New", 1);
    BIND_FROM(h, Sequence_Size, "PySequence_Size", 1);
    BIND_FROM(h, Sequence_GetItem, "PySequence_GetItem", 1);
    BIND_FROM(h, Float_FromDouble, "PyFloat_FromDouble", 1);
    BIND_FROM(h, Float_AsDouble, "PyFloat_AsDouble", 1);
    BIND_FROM(h, Long_FromLong, "PyLong_FromLong", 1);
    BIND_FROM(h, Long_AsLong, "PyLong_AsLong", 1);
    BIND_FROM(h, Bool_FromLong, "PyBool_FromLong", 1);
    BIND_FROM(h, Unicode_DecodeUTF8, "PyUnicode_DecodeUTF8", 1);
    BIND_FROM(h, Unicode_FromString, "PyUnicode_FromString", 1);
    BIND_FROM(h, Unicode_AsUTF8String, "PyUnicode_AsUTF8String", 1);
    BIND_FROM(h, Bytes_AsString, "PyBytes_AsString", 1);
    BIND_FROM(h, Bytes_Size, "PyBytes_Size", 1);
    BIND_FROM(h, Bytes_FromStringAndSize, "PyBytes_FromStringAndSize", 1);
    BIND_FROM(h, Dict_New, "PyDict_New", 1);
    BIND_FROM(h, Dict_SetItemString, "PyDict_SetItemString", 1);
    BIND_FROM(h, Dict_GetItemString, "PyDict_GetItemString", 1);
    BIND_FROM(h, Eval_GetBuiltins, "PyEval_GetBuiltins", 1);
    BIND_FROM(h, Run_StringFlags, "PyRun_StringFlags", 1);
    BIND_FROM(h, Err_Occurred, "PyErr_Occurred", 1);
    BIND_FROM(h, Err_Fetch, "PyErr_Fetch", 1);
    BIND_FROM(h, Err_NormalizeException, "PyErr_NormalizeException", 1);
    BIND_FROM(h, Err_Clear, "PyErr_Clear", 1);
    BIND_FROM(h, None, "_Py_NoneStruct", 1);
    BIND_FROM(h, Config_InitIsolatedConfig, "PyConfig_InitIsolatedConfig", 0);
    BIND_FROM(h, Config_SetBytesArgv, "PyConfig_SetBytesArgv", 0);
    BIND_FROM(h, InitializeFromConfig, "Py_InitializeFromConfig", 0);
    BIND_FROM(h, Config_Clear, "PyConfig_Clear", 0);
    return 1;
}

typedef struct {
    char executable[PATH_MAX];
    char libpython[PATH_MAX];
    char prefix[PATH_MAX];
    char version[32];
    char sites[8][PATH_MAX];
    int n_sites;
} Record;

static void chomp(char *s) {
    size_t n = strlen(s);
    while (n && (s[n - 1] == '\n' || s[n - 1] == '\r' || s[n - 1] == ' ')) s[--n] = 0;
}

/* resources/python_environment.txt: key=value lines written by build_fmu.py */
static int read_record(const char *resources, Record *r) {
    char path[PATH_MAX + 64], line[PATH_MAX + 32];
    memset(r, 0, sizeof *r);
    snprintf(path, sizeof path, "%s/%s", resources, ENV_RECORD);
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    while (fgets(line, sizeof line, f)) {
        chomp(line);
        char *eq = strchr(line, '=');
        if (line[0] == '#' || !eq) continue;
        *eq = 0;
        const char *k = line, *v = eq + 1;
        if (!strcmp(k, "executable")) snprintf(r->executable, sizeof r->executable, "%s", v);
        else if (!strcmp(k, "libpython")) snprintf(r->libpython, sizeof r->libpython, "%s", v);
        else if (!strcmp(k, "prefix")) snprintf(r->prefix, sizeof r->prefix, "%s", v);
        else if (!strcmp(k, "version")) snprintf(r->version, sizeof r->version, "%s", v);
        else if (!strcmp(k, "site") && r->n_sites < 8) snprintf(r->sites[r->n_sites++], PATH_MAX, "%s", v);
    }
    fclose(f);
    return 1;
}

static void dirname_of(const char *path, char *out, size_t n) {
    snprintf(out, n, "%s", path);
    char *slash = strrchr(out, '/');
    if (slash && slash != out) *slash = 0;
    else if (slash) slash[1] = 0;
}

/* The shared libpython that belongs to a python executable chosen with
   TRUCKCAB_PYTHON: <base>/lib/libpython3.*.so*, base from a venv's
   pyvenv.cfg ("home = <base>/bin") or the executable's grandparent. */
static int libpython_for(const char *exe, char *out, size_t n) {
    char bin[PATH_MAX], base[PATH_MAX], cfg[PATH_MAX + 16], line[PATH_MAX + 16];
    dirname_of(exe, bin, sizeof bin);
    dirname_of(bin, base, sizeof base);
    const char *dirs[2] = {bin, base};
    for (int i = 0; i < 2; i++) {
        snprintf(cfg, sizeof cfg, "%s/pyvenv.cfg", dirs[i]);
        FILE *f = fopen(cfg, "r");
        if (!f) continue;
        while (fgets(line, sizeof line, f)) {
            chomp(line);
            if (strncmp(line, "home", 4)) continue;
            char *v = strchr(line, '=');
            if (!v) continue;
            for (v++; *v == ' '; v++) {}
            dirname_of(v, base, sizeof base);
        }
        fclose(f);
        break;
    }
    /* prefer the library of the executable's own version (python3.11 -> libpython3.11) */
    char real[PATH_MAX], want[32] = "libpython3.";
    const char *name = realpath(exe, real) ? strrchr(real, '/') : NULL;
    if (name && !strncmp(name + 1, "python3.", 8)) snprintf(want, sizeof want, "lib%s", name + 1);
    const char *subdirs[3] = {"lib", "lib/*-linux-gnu", "lib64"};   /* Debian puts it in lib/<triplet> */
    int found = 0;
    for (int pass = 0; pass < 2 && !found; pass++) {
        for (int d = 0; d < 3 && !found; d++) {
            char pattern[PATH_MAX + 64];
            snprintf(pattern, sizeof pattern, "%s/%s/libpython3.*.so*", base, subdirs[d]);
            glob_t g;
            if (glob(pattern, 0, NULL, &g) != 0) continue;
            for (size_t i = 0; i < g.gl_pathc && !found; i++) {
                const char *file = strrchr(g.gl_pathv[i], '/') + 1;
                if (pass == 0 && strncmp(file, want, strlen(want))) continue;
                snprintf(out, n, "%s", g.gl_pathv[i]);
                found = 1;
            }
            globfree(&g);
        }
    }
    return found;
}

static int start_interpreter(const char *exe, char *err, size_t errlen) {
    if (!py.Config_InitIsolatedConfig || !py.Config_SetBytesArgv || !py.InitializeFromConfig) {
        snprintf(err, errlen, "the Python library is older than 3.8 (no PyConfig API)");
        return 0;
    }
    /* PyConfig's size depends on the Python version: its functions fill it, and
       this buffer is larger than any version's struct (about 500 bytes). */
    static _Alignas(16) unsigned char config[16384];
    memset(config, 0, sizeof config);
    py.Config_InitIsolatedConfig(config);       /* no env vars, no signal handlers */
    char *argv[1] = {(char *)exe};             /* program name -> sys.prefix, site-packages */
    PyStatus st = py.Config_SetBytesArgv(config, 1, argv);
    if (st.type == 0) st = py.InitializeFromConfig(config);
    if (py.Config_Clear) py.Config_Clear(config);
    if (st.type != 0) {
        snprintf(err, errlen, "starting the Python interpreter %s failed: %s%s%s", exe,
                 st.func ? st.func : "", st.func ? ": " : "", st.err_msg ? st.err_msg : "unknown error");
        return 0;
    }
    return 1;
}

/* Run Python source in the bootstrap namespace; returns 0 and a message on failure. */
static int run_boot(const char *src, char *err, size_t errlen);

static const char BOOT_SRC[] =
    "import sys, os\n"
    "def load(resources):\n"
    "    with open(os.path.join(resources, 'slavemodule.txt')) as f:\n"
    "        module = f.read().strip()\n"
    "    if resources not in sys.path:\n"
    "        sys.path.insert(0, resources)\n"
    "    import importlib, inspect\n"
    "    mod = importlib.import_module(module)\n"
    "    found = [c for c in vars(mod).values() if inspect.isclass(c) and not inspect.isabstract(c)\n"
    "             and any(b.__name__ == 'Fmi2Slave' for b in c.__mro__[1:])]\n"
    "    own = [c for c in found if c.__module__ == mod.__name__] or found\n"
    "    if not own:\n"
    "        raise ImportError(f'module {module} in {resources} defines no Fmi2Slave subclass')\n"
    "    depth = max(len(c.__mro__) for c in own)\n"
    "    best = [c for c in own if len(c.__mro__) == depth]\n"
    "    if len(best) > 1:\n"
    "        raise ImportError(f'module {module} defines several Fmi2Slave classes: {best}')\n"
    "    return best[0]\n"
    "def describe(t, v, tb):\n"
    "    import traceback\n"
    "    s = traceback.format_exception_only(t, v)[-1].strip()\n"
    "    frames = traceback.extract_tb(tb) if tb is not None else []\n"
    "    if isinstance(v, SyntaxError) and v.filename:\n"
    "        s += f' (in {v.filename}:{v.lineno})'\n"
    "    elif frames:\n"
    "        fr = frames[-1]\n"
    "        s += f' (at {os.path.basename(fr.filename)}:{fr.lineno} in {fr.name})'\n"
    "    return ' '.join(s.split())\n"
    "def var_name(obj, vr):\n"
    "    try:\n"
    "        return obj.vars[vr].name\n"
    "    except Exception:\n"
    "        return f'value reference {vr}'\n";

/* After starting our own interpreter: unbuffered standard streams (the
   interpreter is never finalized, so buffered output would be lost at exit)
   and the site folders recorded at build time. */
static const char EMBED_SRC[] =
    "import io, site, sys\n"
    "for _n, _fd in (('stdout', 1), ('stderr', 2)):\n"
    "    try:\n"
    "        setattr(sys, _n, io.TextIOWrapper(io.FileIO(_fd, 'w', closefd=False), write_through=True,\n"
    "                                          line_buffering=True, errors='backslashreplace'))\n"
    "    except OSError:\n"
    "        pass\n";

static int python_alive(void) {
    return py.IsInitialized && py.IsInitialized() && !(py.IsFinalizing && py.IsFinalizing());
}

/* Make Python usable (once per process and copy of this library); on failure
   writes one message saying what was looked for and how to fix it. */
static int ensure_python(const char *resources, char *err, size_t errlen) {
    pthread_mutex_lock(&py_lock);
    if (py_state == 1) { pthread_mutex_unlock(&py_lock); return 1; }
    if (py_state == -1) {
        snprintf(err, errlen, "%s", py_failure);
        pthread_mutex_unlock(&py_lock);
        return 0;
    }
    int ok = 0, fatal = 0;
    char why[2048] = "";
    void *self = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    int (*is_init)(void) = (int (*)(void))self;
    if (is_init && is_init()) {
        /* a Python host (FMPy, libcosimpy, ecospy): use its interpreter */
        ok = bind_python(RTLD_DEFAULT, why, sizeof why) && python_alive();
        if (!ok && !why[0]) snprintf(why, sizeof why, "the host's Python interpreter is shutting down");
    } else {
        static Record rec;               /* large: not on a host thread's stack */
        int have_rec = read_record(resources, &rec);
        const char *over = getenv(OVERRIDE_PYTHON);
        const char *over_lib = getenv(OVERRIDE_LIBPYTHON);
        const char *exe = over && *over ? over : rec.executable;
        char lib[PATH_MAX] = "";
        if (over_lib && *over_lib) snprintf(lib, sizeof lib, "%s", over_lib);
        if (!*exe || access(exe, X_OK) != 0) {
            snprintf(why, sizeof why,
                     "no Python interpreter: looked for %s%s%s (the interpreter recorded when the FMU was built%s%s; "
                     "%s overrides it%s%s)",
                     *exe ? exe : "(none)", *exe ? ": " : "", *exe ? strerror(errno) : "",
                     have_rec ? " is " : ", but resources/" ENV_RECORD " is missing",
                     have_rec ? (*rec.executable ? rec.executable : "(none)") : "",
                     OVERRIDE_PYTHON, over && *over ? ", set to " : "", over && *over ? over : "");
        } else {
            if (!*lib) {
                if (!(over && *over) || (have_rec && strcmp(exe, rec.executable) == 0))
                    snprintf(lib, sizeof lib, "%s", rec.libpython);
                else if (!libpython_for(exe, lib, sizeof lib))
                    snprintf(why, sizeof why,
                             "no shared libpython3.*.so found beside the interpreter %s (%s); set %s to it "
                             "(a Python built without --enable-shared cannot be embedded)",
                             exe, OVERRIDE_PYTHON, OVERRIDE_LIBPYTHON);
            }
            void *h = NULL;
            int loaded = 0;
            if (!why[0] && is_init) {
                /* a libpython that is loaded but not started (e.g. an LD_PRELOAD) is used as is:
                   two Python runtimes in one process would not work */
                h = RTLD_DEFAULT;
                loaded = 1;
            } else if (!why[0]) {
                h = dlopen(lib, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
                loaded = h != NULL;
                if (!h) {
                    const char *e = dlerror();
                    snprintf(why, sizeof why, "cannot load the Python library %s: %s%s", lib,
                             e ? e : "unknown reason", over_lib && *over_lib ? " (set by " OVERRIDE_LIBPYTHON ")" : "");
                }
            }
            if (loaded && bind_python(h, why, sizeof why)) {
                if (py.IsInitialized()) {
                    ok = 1;                        /* another copy of this library started it */
                } else if (start_interpreter(exe, why, sizeof why)) {
                    PyGILState_STATE g = py.GILState_Ensure();
                    PyObject *nsd = py.Dict_New();
                    if (nsd) {
                        py.Dict_SetItemString(nsd, "__builtins__", py.Eval_GetBuiltins());
                        PyObject *r = py.Run_StringFlags(EMBED_SRC, PY_FILE_INPUT, nsd, nsd, NULL);
                        if (r) py.DecRef(r); else py.Err_Clear();
                        for (int i = 0; have_rec && !(over && *over && strcmp(exe, rec.executable)) && i < rec.n_sites; i++) {
                            char code[PATH_MAX + 160];
                            snprintf(code, sizeof code,
                                     "import os, site, sys\n_d = r'''%s'''\nif os.path.isdir(_d) and _d not in sys.path:\n"
                                     "    site.addsitedir(_d)\n", rec.sites[i]);
                            r = py.Run_StringFlags(code, PY_FILE_INPUT, nsd, nsd, NULL);
                            if (r) py.DecRef(r); else py.Err_Clear();
                        }
                        py.DecRef(nsd);
                    }
                    py.GILState_Release(g);
                    /* keep no thread holding the GIL: host threads call in */
                    py.Eval_SaveThread();
                    ok = 1;
                } else {
                    fatal = 1;   /* a failed start cannot be retried in this process */
                }
            }
        }
        if (!ok) {
            char fix[512];
            snprintf(fix, sizeof fix,
                     " Fix: set %s to a Python 3 executable with numpy and scipy (built with a shared libpython), "
                     "or rebuild the FMU (python build_fmu.py) with the Python that should run it.", OVERRIDE_PYTHON);
            size_t n = strlen(why);
            snprintf(why + n, sizeof why - n, ".%s", fix);
        }
    }
    if (ok) {
        PyGILState_STATE g = py.GILState_Ensure();
        if (!boot) {
            boot = py.Dict_New();
            if (boot) py.Dict_SetItemString(boot, "__builtins__", py.Eval_GetBuiltins());
            ok = boot && run_boot(BOOT_SRC, why, sizeof why);
            if (!ok && boot) { py.DecRef(boot); boot = NULL; }
        }
        py.GILState_Release(g);
    }
    if (ok) py_state = 1;
    else {
        snprintf(err, errlen, "%s", why);
        if (fatal) { py_state = -1; snprintf(py_failure, sizeof py_failure, "%s", why); }
    }
    pthread_mutex_unlock(&py_lock);
    return ok;
}

/* ------------------------- Python helpers ---------------------------- */
static void xdecref(PyObject **o) {
    if (*o) { py.DecRef(*o); *o = NULL; }
}

/* The current exception as one line ("TypeError: ... (at file:line in f)"); clears it. */
static void exception_text(char *out, size_t n) {
    PyObject *t = NULL, *v = NULL, *tb = NULL;
    py.Err_Fetch(&t, &v, &tb);
    if (!t) { snprintf(out, n, "unknown error (no Python exception set)"); return; }
    py.Err_NormalizeException(&t, &v, &tb);
    PyObject *fn = boot ? py.Dict_GetItemString(boot, "describe") : NULL;   /* borrowed */
    PyObject *s = fn ? py.Object_CallFunctionObjArgs(fn, t, v ? v : py.None, tb ? tb : py.None, NULL) : NULL;
    PyObject *u = s ? py.Unicode_AsUTF8String(s) : NULL;
    if (u) snprintf(out, n, "%s", py.Bytes_AsString(u));
    else { py.Err_Clear(); snprintf(out, n, "a Python exception (describing it failed)"); }
    if (u) py.DecRef(u);
    if (s) py.DecRef(s);
    py.DecRef(t);
    if (v) py.DecRef(v);
    if (tb) py.DecRef(tb);
}

static int run_boot(const char *src, char *err, size_t errlen) {
    PyObject *r = py.Run_StringFlags(src, PY_FILE_INPUT, boot, boot, NULL);
    if (r) { py.DecRef(r); return 1; }
    char text[1024];
    exception_text(text, sizeof text);
    snprintf(err, errlen, "the FMU's Python bootstrap failed: %s", text);
    return 0;
}

/* A Python exception escaped a call: fmi2Error with its text (never fmi2Fatal). */
static void python_failed(Bridge *b, const char *what) {
    char text[900];
    exception_text(text, sizeof text);
    reportf(b, fmi2Error, "%s: %s", what, text);
}

static PyObject *call(PyObject *f, PyObject *a, PyObject *b2, PyObject *c) {
    PyObject *args[3] = {a, b2, c};
    size_t n = c ? 3 : b2 ? 2 : a ? 1 : 0;
    if (py.Object_Vectorcall) return py.Object_Vectorcall(f, args, n, NULL);
    return py.Object_CallFunctionObjArgs(f, a, b2, c, NULL);
}

/* Forward the messages the slave queued (pythonfmu's log queue) and empty it. */
static void drain_log(Bridge *b) {
    PyObject *q = b->log_queue;        /* the list itself: no Python call per FMI call */
    if (!q) return;
    Py_ssize_t n = py.List_Size(q);
    if (n <= 0) { if (n < 0) py.Err_Clear(); return; }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *item = py.List_GetItem(q, i);               /* borrowed */
        PyObject *msg = item ? py.Object_GetAttrString(item, "msg") : NULL;
        PyObject *cat = item ? py.Object_GetAttrString(item, "category") : NULL;
        PyObject *st = item ? py.Object_GetAttrString(item, "status") : NULL;
        PyObject *mu = msg ? py.Unicode_AsUTF8String(msg) : NULL;
        PyObject *cu = cat ? py.Unicode_AsUTF8String(cat) : NULL;
        long status = st ? py.Long_AsLong(st) : fmi2Error;
        if (py.Err_Occurred()) py.Err_Clear();
        if (status < fmi2OK || status > fmi2Fatal) status = fmi2Error;
        report(b, (fmi2Status)status, cu ? py.Bytes_AsString(cu) : NULL,
               mu ? py.Bytes_AsString(mu) : "(a log message that is not a string)");
        if (mu) py.DecRef(mu);
        if (cu) py.DecRef(cu);
        if (msg) py.DecRef(msg);
        if (cat) py.DecRef(cat);
        if (st) py.DecRef(st);
    }
    if (py.List_SetSlice(q, 0, n, NULL) < 0) py.Err_Clear();
}

static int bind_methods(Bridge *b) {
    for (int i = 0; i < N_METHODS; i++) {
        b->m[i] = py.Object_GetAttrString(b->obj, METHOD_NAMES[i]);
        if (!b->m[i]) {
            python_failed(b, "the slave class lacks a pythonfmu method");
            return 0;
        }
    }
    /* pythonfmu's Fmi2Slave makes log_queue once and only appends to it; the bridge
       empties it in place, so the list fetched here stays the one to read */
    b->log_queue = call(b->m[M_LOG_QUEUE], NULL, NULL, NULL);
    if (!b->log_queue) { python_failed(b, "reading the slave's log queue"); return 0; }
    if (py.List_Size(b->log_queue) < 0) {
        py.Err_Clear();
        xdecref(&b->log_queue);
        report(b, fmi2Error, "logStatusError", "the slave's log queue is not a list");
        return 0;
    }
    return 1;
}

static void drop_instance(Bridge *b) {
    for (int i = 0; i < N_METHODS; i++) xdecref(&b->m[i]);
    xdecref(&b->log_queue);
    xdecref(&b->ser_state);
    xdecref(&b->ser_bytes);
    xdecref(&b->obj);
}

static void free_strings(Bridge *b) {
    for (size_t i = 0; i < b->n_strings; i++) free(b->strings[i]);
    free(b->strings);
    b->strings = NULL;
    b->n_strings = 0;
}

static void free_categories(Bridge *b) {
    for (size_t i = 0; i < b->n_categories; i++) free(b->categories[i]);
    free(b->categories);
    b->categories = NULL;
    b->n_categories = 0;
}

static void free_bridge(Bridge *b) {
    free_strings(b);
    free_categories(b);
    free(b->name);
    free(b);
}

/* file:///a%20b/resources -> /a b/resources */
static void uri_to_path(const char *uri, char *out, size_t n) {
    const char *p = uri;
    if (!strncmp(p, "file://localhost/", 17)) p += 16;
    else if (!strncmp(p, "file:///", 8)) p += 7;
    else if (!strncmp(p, "file:/", 6)) p += 5;
    size_t k = 0;
    for (; *p && k + 1 < n; p++) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            char *end;
            long c = strtol(hex, &end, 16);
            if (*end == 0) { out[k++] = (char)c; p += 2; continue; }
        }
        out[k++] = *p;
    }
    out[k] = 0;
    while (k > 1 && out[k - 1] == '/') out[--k] = 0;
}

/* ----------------------------- FMI API ------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
EXPORT const char *fmi2GetVersion(void) { return fmi2Version; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                                     fmi2String resources, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)guid;
    if (!functions) return NULL;
    Bridge *b = (Bridge *)calloc(1, sizeof(Bridge));
    if (!b) return NULL;
    b->host = *functions;
    b->name = strdup(instanceName ? instanceName : "");
    b->logging_on = loggingOn;
    if (fmuType != fmi2CoSimulation) {
        reportf(b, fmi2Error, "%s supports co-simulation only", MODEL_IDENTIFIER);
        free_bridge(b);
        return NULL;
    }
    if (!resources || !*resources) {
        reportf(b, fmi2Error, "%s: fmi2Instantiate needs the FMU's resources location (got none)", MODEL_IDENTIFIER);
        free_bridge(b);
        return NULL;
    }
    char res[PATH_MAX];
    uri_to_path(resources, res, sizeof res);
    char err[2048];
    if (!ensure_python(res, err, sizeof err)) {
        reportf(b, fmi2Error, "%s: %s", MODEL_IDENTIFIER, err);
        free_bridge(b);
        return NULL;
    }
    PyGILState_STATE g = py.GILState_Ensure();
    int ok = 0;
    PyObject *load = py.Dict_GetItemString(boot, "load");          /* borrowed */
    PyObject *rpath = py.Unicode_FromString(res);
    b->cls = rpath ? py.Object_CallFunctionObjArgs(load, rpath, NULL) : NULL;
    if (!b->cls) {
        python_failed(b, MODEL_IDENTIFIER ": loading the model from resources/ failed");
    } else {
        b->kwargs = py.Dict_New();
        PyObject *name = py.Unicode_DecodeUTF8(b->name, (Py_ssize_t)strlen(b->name), "replace");
        PyObject *vis = py.Bool_FromLong(visible ? 1 : 0);
        PyObject *lg = py.Long_FromLong(0);    /* pythonfmu passes its C++ logger's address; unused by Fmi2Slave */
        if (b->kwargs && name && vis && lg) {
            py.Dict_SetItemString(b->kwargs, "instance_name", name);
            py.Dict_SetItemString(b->kwargs, "resources", rpath);
            py.Dict_SetItemString(b->kwargs, "logger", lg);
            py.Dict_SetItemString(b->kwargs, "visible", vis);
        }
        if (name) py.DecRef(name);
        if (vis) py.DecRef(vis);
        if (lg) py.DecRef(lg);
        PyObject *noargs = py.Tuple_New(0);
        b->obj = noargs && b->kwargs ? py.Object_Call(b->cls, noargs, b->kwargs) : NULL;
        if (noargs) py.DecRef(noargs);
        if (!b->obj) python_failed(b, MODEL_IDENTIFIER ": creating the slave failed");
        else if (bind_methods(b)) {
            drain_log(b);
            ok = b->worst < fmi2Error;
        }
    }
    if (rpath) py.DecRef(rpath);
    if (py.Err_Occurred()) py.Err_Clear();
    if (!ok) {
        drop_instance(b);
        xdecref(&b->cls);
        xdecref(&b->kwargs);
    }
    py.GILState_Release(g);
    if (!ok) { free_bridge(b); return NULL; }
    return (fmi2Component)b;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    Bridge *b = (Bridge *)c;
    if (!b) return;
    /* after the host's own interpreter has shut down the Python objects are gone
       with it: only the C memory is released */
    if (py_state == 1 && python_alive()) {
        PyGILState_STATE g = py.GILState_Ensure();
        drop_instance(b);
        xdecref(&b->cls);
        xdecref(&b->kwargs);
        if (py.Err_Occurred()) py.Err_Clear();
        py.GILState_Release(g);
    }
    free_bridge(b);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                                      const fmi2String categories[]) {
    Bridge *b = (Bridge *)c;
    if (!b) return fmi2Error;
    free_categories(b);
    b->logging_on = loggingOn;
    if (n > 0 && categories) {
        b->categories = (char **)calloc(n, sizeof(char *));
        if (!b->categories) return fmi2Error;
        for (size_t i = 0; i < n; i++) b->categories[i] = strdup(categories[i] ? categories[i] : "");
        b->n_categories = n;
    }
    return fmi2OK;
}

/* Every call: refuse after fatal, refuse if the host's interpreter is gone,
   take the GIL, run, forward the log, return the worst status seen. */
#define BEGIN(c)                                                                         \
    Bridge *b = (Bridge *)(c);                                                           \
    if (!b) return fmi2Error;                                                            \
    if (b->dead) {                                                                       \
        host_log(b, fmi2Fatal, "logStatusFatal", "instance is unusable after a fatal error; free it"); \
        return fmi2Fatal;                                                                \
    }                                                                                    \
    b->worst = fmi2OK;                                                                   \
    if (!python_alive() || !b->obj) {                                                    \
        report(b, fmi2Error, NULL, "the Python interpreter running this FMU has shut down"); \
        return fmi2Error;                                                                \
    }                                                                                    \
    PyGILState_STATE gil_ = py.GILState_Ensure();                                        \
    fmi2Status st_ = fmi2OK

#define END()                                                                            \
    drain_log(b);                                                                        \
    py.GILState_Release(gil_);                                                           \
    if (st_ > b->worst) b->worst = st_;                                                  \
    if (b->worst == fmi2Fatal) b->dead = 1;                                              \
    return b->worst

/* Call a method with up to three arguments (new references, consumed; NULL
   for none) and discard the result. */
static int call_discard(Bridge *b, int m, const char *what, PyObject *a, PyObject *a2, PyObject *a3) {
    PyObject *r = call(b->m[m], a, a2, a3);
    if (a) py.DecRef(a);
    if (a2) py.DecRef(a2);
    if (a3) py.DecRef(a3);
    if (!r) { python_failed(b, what); return 0; }
    py.DecRef(r);
    return 1;
}

static PyObject *vr_list(const fmi2ValueReference vr[], size_t n) {
    PyObject *l = py.List_New((Py_ssize_t)n);
    for (size_t i = 0; l && i < n; i++) {
        PyObject *x = py.Long_FromLong((long)vr[i]);
        if (!x) { py.DecRef(l); return NULL; }
        py.List_SetItem(l, (Py_ssize_t)i, x);
    }
    return l;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                                      fmi2Real start, fmi2Boolean stopDef, fmi2Real stop) {
    BEGIN(c);
    PyObject *none = py.None;
    PyObject *a_stop = stopDef ? py.Float_FromDouble(stop) : (py.IncRef(none), none);
    PyObject *a_tol = tolDef ? py.Float_FromDouble(tol) : (py.IncRef(none), none);
    b->last_time = start;
    call_discard(b, M_SETUP, "fmi2SetupExperiment", py.Float_FromDouble(start), a_stop, a_tol);
    END();
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(c);
    call_discard(b, M_ENTER_INIT, "fmi2EnterInitializationMode", NULL, NULL, NULL);
    END();
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(c);
    call_discard(b, M_EXIT_INIT, "fmi2ExitInitializationMode", NULL, NULL, NULL);
    END();
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(c);
    call_discard(b, M_TERMINATE, "fmi2Terminate", NULL, NULL, NULL);
    END();
}

/* pythonfmu resets by creating the slave again with the same arguments; the old
   instance is kept if that fails. */
EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(c);
    PyObject *noargs = py.Tuple_New(0);
    PyObject *fresh = noargs ? py.Object_Call(b->cls, noargs, b->kwargs) : NULL;
    if (noargs) py.DecRef(noargs);
    if (!fresh) {
        python_failed(b, "fmi2Reset: creating the slave again failed; the instance is unchanged");
    } else {
        drain_log(b);                         /* the old instance's messages */
        drop_instance(b);
        b->obj = fresh;
        if (!bind_methods(b)) { st_ = fmi2Fatal; }
        b->last_time = 0.0;
    }
    if (!b->obj) { py.GILState_Release(gil_); b->dead = 1; return fmi2Fatal; }
    END();
}

/* Read n values of a sequence the slave returned; checks the length. */
static PyObject *seq_item(PyObject *seq, Py_ssize_t i, int *is_list) {
    if (*is_list) return py.List_GetItem(seq, i);       /* borrowed */
    return py.Sequence_GetItem(seq, i);                  /* new */
}

static PyObject *get_values(Bridge *b, int m, const char *what, const fmi2ValueReference vr[], size_t n,
                            int *is_list) {
    PyObject *vrs = vr_list(vr, n);
    if (!vrs) { python_failed(b, what); return NULL; }
    PyObject *r = call(b->m[m], vrs, NULL, NULL);
    py.DecRef(vrs);
    if (!r) { python_failed(b, what); return NULL; }
    Py_ssize_t len = py.List_Size(r);
    *is_list = len >= 0;
    if (len < 0) { py.Err_Clear(); len = py.Sequence_Size(r); }
    if (len < 0) { python_failed(b, what); py.DecRef(r); return NULL; }
    if ((size_t)len != n) {
        reportf(b, fmi2Error, "%s: the slave returned %zd values for %zu value references", what, len, n);
        py.DecRef(r);
        return NULL;
    }
    return r;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    BEGIN(c);
    int is_list;
    PyObject *r = get_values(b, M_GET_REAL, "fmi2GetReal", vr, n, &is_list);
    for (size_t i = 0; r && i < n; i++) {
        PyObject *x = seq_item(r, (Py_ssize_t)i, &is_list);
        v[i] = x ? py.Float_AsDouble(x) : -1.0;
        if (!is_list && x) py.DecRef(x);
        if (v[i] == -1.0 && py.Err_Occurred()) { python_failed(b, "fmi2GetReal"); break; }
    }
    if (r) py.DecRef(r);
    END();
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    BEGIN(c);
    int is_list;
    PyObject *r = get_values(b, M_GET_INTEGER, "fmi2GetInteger", vr, n, &is_list);
    for (size_t i = 0; r && i < n; i++) {
        PyObject *x = seq_item(r, (Py_ssize_t)i, &is_list);
        long val = x ? py.Long_AsLong(x) : -1;
        if (!is_list && x) py.DecRef(x);
        if (val == -1 && py.Err_Occurred()) { python_failed(b, "fmi2GetInteger"); break; }
        if (val < INT32_MIN || val > INT32_MAX) {
            reportf(b, fmi2Error, "fmi2GetInteger: value %ld does not fit in fmi2Integer", val);
            break;
        }
        v[i] = (fmi2Integer)val;
    }
    if (r) py.DecRef(r);
    END();
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    BEGIN(c);
    int is_list;
    PyObject *r = get_values(b, M_GET_BOOLEAN, "fmi2GetBoolean", vr, n, &is_list);
    for (size_t i = 0; r && i < n; i++) {
        PyObject *x = seq_item(r, (Py_ssize_t)i, &is_list);
        int t = x ? py.Object_IsTrue(x) : -1;
        if (!is_list && x) py.DecRef(x);
        if (t < 0) { python_failed(b, "fmi2GetBoolean"); break; }
        v[i] = t ? fmi2True : fmi2False;
    }
    if (r) py.DecRef(r);
    END();
}

EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    BEGIN(c);
    int is_list;
    PyObject *r = get_values(b, M_GET_STRING, "fmi2GetString", vr, n, &is_list);
    if (r) {
        free_strings(b);                      /* the previous call's strings */
        b->strings = (char **)calloc(n ? n : 1, sizeof(char *));
        b->n_strings = b->strings ? n : 0;
        for (size_t i = 0; b->strings && i < n; i++) {
            PyObject *x = seq_item(r, (Py_ssize_t)i, &is_list);
            PyObject *u = x ? py.Unicode_AsUTF8String(x) : NULL;
            if (!is_list && x) py.DecRef(x);
            if (!u) { python_failed(b, "fmi2GetString"); break; }
            b->strings[i] = strdup(py.Bytes_AsString(u));
            py.DecRef(u);
            v[i] = b->strings[i];
        }
        py.DecRef(r);
    }
    END();
}

/* Build the values list with make(i); NULL (and the error reported) on failure. */
#define SET_VALUES(METHOD, WHAT, MAKE)                                                   \
    do {                                                                                 \
        PyObject *vrs_ = vr_list(vr, n), *vals_ = py.List_New((Py_ssize_t)n);            \
        int okv_ = vrs_ && vals_;                                                        \
        for (size_t i = 0; okv_ && i < n; i++) {                                         \
            PyObject *x_ = (MAKE);                                                       \
            if (!x_) okv_ = 0; else py.List_SetItem(vals_, (Py_ssize_t)i, x_);           \
        }                                                                                \
        if (!okv_) {                                                                     \
            if (vrs_) py.DecRef(vrs_);                                                   \
            if (vals_) py.DecRef(vals_);                                                 \
            if (py.Err_Occurred()) python_failed(b, WHAT);                               \
        } else {                                                                         \
            call_discard(b, METHOD, WHAT, vrs_, vals_, NULL);                            \
        }                                                                                \
    } while (0)

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    BEGIN(c);
    SET_VALUES(M_SET_REAL, "fmi2SetReal", py.Float_FromDouble(v[i]));
    END();
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    BEGIN(c);
    SET_VALUES(M_SET_INTEGER, "fmi2SetInteger", py.Long_FromLong((long)v[i]));
    END();
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    BEGIN(c);
    SET_VALUES(M_SET_BOOLEAN, "fmi2SetBoolean", py.Bool_FromLong(v[i] ? 1 : 0));
    END();
}

/* Strict UTF-8: a value that is not valid UTF-8 (or NULL) names its variable
   and nothing of the batch is set. */
static PyObject *decode_string(Bridge *b, fmi2ValueReference vr, const char *s) {
    PyObject *u = s ? py.Unicode_DecodeUTF8(s, (Py_ssize_t)strlen(s), "strict") : NULL;
    if (u) return u;
    if (py.Err_Occurred()) py.Err_Clear();
    char name[256] = "";
    PyObject *fn = py.Dict_GetItemString(boot, "var_name");     /* borrowed */
    PyObject *r = py.Long_FromLong((long)vr);
    PyObject *nm = fn && r ? py.Object_CallFunctionObjArgs(fn, b->obj, r, NULL) : NULL;
    PyObject *nu = nm ? py.Unicode_AsUTF8String(nm) : NULL;
    if (nu) snprintf(name, sizeof name, "%s", py.Bytes_AsString(nu));
    else { py.Err_Clear(); snprintf(name, sizeof name, "value reference %u", vr); }
    if (nu) py.DecRef(nu);
    if (nm) py.DecRef(nm);
    if (r) py.DecRef(r);
    if (s)
        reportf(b, fmi2Error, "fmi2SetString: the value for %s is not valid UTF-8; nothing was set", name);
    else
        reportf(b, fmi2Error, "fmi2SetString: the value for %s is a NULL pointer; nothing was set", name);
    return NULL;
}

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    BEGIN(c);
    SET_VALUES(M_SET_STRING, "fmi2SetString", decode_string(b, vr[i], v[i]));
    END();
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    BEGIN(c);
    PyObject *pt = py.Float_FromDouble(t), *ph = py.Float_FromDouble(h);
    PyObject *r = pt && ph ? call(b->m[M_DO_STEP], pt, ph, NULL) : NULL;
    if (pt) py.DecRef(pt);
    if (ph) py.DecRef(ph);
    if (!r) python_failed(b, "fmi2DoStep");
    else {
        int done = py.Object_IsTrue(r);
        py.DecRef(r);
        if (done < 0) python_failed(b, "fmi2DoStep");
        else if (!done) {
            /* as pythonfmu: a slave that returns False discards the step */
            reportf(b, fmi2Discard, "fmi2DoStep: the slave did not complete the step from t = %g s", t);
            st_ = fmi2Discard;
        } else if (b->worst < fmi2Error) b->last_time = t + h;
    }
    END();
}

/* ------------------------------ FMU state ----------------------------- */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    BEGIN(c);
    if (!state) { report(b, fmi2Error, NULL, "fmi2GetFMUstate: NULL state pointer"); }
    else {
        PyObject *s = call(b->m[M_GET_STATE], NULL, NULL, NULL);
        if (!s) python_failed(b, "fmi2GetFMUstate");
        else {
            if (*state) py.DecRef((PyObject *)*state);    /* overwrite the given state */
            *state = (fmi2FMUstate)s;
        }
    }
    END();
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    BEGIN(c);
    if (!state) report(b, fmi2Error, NULL, "fmi2SetFMUstate: NULL state");
    else {
        py.IncRef((PyObject *)state);
        call_discard(b, M_SET_STATE, "fmi2SetFMUstate", (PyObject *)state, NULL, NULL);
    }
    END();
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    BEGIN(c);
    if (state && *state) {
        if (b->ser_state == (PyObject *)*state) { xdecref(&b->ser_state); xdecref(&b->ser_bytes); }
        py.DecRef((PyObject *)*state);
        *state = NULL;
    }
    END();
}

static PyObject *state_bytes(Bridge *b, fmi2FMUstate state, const char *what) {
    if (!state) { reportf(b, fmi2Error, "%s: NULL state", what); return NULL; }
    if (b->ser_state == (PyObject *)state && b->ser_bytes) return b->ser_bytes;
    xdecref(&b->ser_state);
    xdecref(&b->ser_bytes);
    PyObject *r = call(b->m[M_TO_BYTES], (PyObject *)state, NULL, NULL);
    if (!r) { python_failed(b, what); return NULL; }
    if (py.Bytes_Size(r) < 0) { python_failed(b, what); py.DecRef(r); return NULL; }
    py.IncRef((PyObject *)state);                        /* so its address cannot be reused */
    b->ser_state = (PyObject *)state;
    b->ser_bytes = r;
    return r;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    BEGIN(c);
    PyObject *r = state_bytes(b, state, "fmi2SerializedFMUstateSize");
    if (r && size) *size = (size_t)py.Bytes_Size(r);
    END();
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    BEGIN(c);
    PyObject *r = state_bytes(b, state, "fmi2SerializeFMUstate");
    if (r) {
        size_t len = (size_t)py.Bytes_Size(r);
        if (len > size) reportf(b, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes, %zu needed", size, len);
        else memcpy(bytes, py.Bytes_AsString(r), len);
        xdecref(&b->ser_state);
        xdecref(&b->ser_bytes);
    }
    END();
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate *state) {
    BEGIN(c);
    PyObject *data = py.Bytes_FromStringAndSize(bytes, (Py_ssize_t)size);
    PyObject *s = data ? call(b->m[M_FROM_BYTES], data, NULL, NULL) : NULL;
    if (data) py.DecRef(data);
    if (!s) python_failed(b, "fmi2DeSerializeFMUstate");
    else if (!state) { py.DecRef(s); report(b, fmi2Error, NULL, "fmi2DeSerializeFMUstate: NULL state pointer"); }
    else *state = (fmi2FMUstate)s;
    END();
}

/* ------------------------ not supported / status ----------------------- */
static fmi2Status unsupported(fmi2Component c, const char *what) {
    Bridge *b = (Bridge *)c;
    if (b) {
        char msg[200];
        snprintf(msg, sizeof msg, "%s is not supported by %s", what, MODEL_IDENTIFIER);
        host_log(b, fmi2Error, "logStatusError", msg);
    }
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives (pass road_v_* instead)");
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)k; (void)v;
    return unsupported(c, "fmi2GetStatus");
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    Bridge *b = (Bridge *)c;
    if (!b) return fmi2Error;
    if (k == fmi2LastSuccessfulTime && v) { *v = b->last_time; return fmi2OK; }
    return unsupported(c, "fmi2GetRealStatus for this status kind");
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)k; (void)v;
    return unsupported(c, "fmi2GetIntegerStatus");
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)k; (void)v;
    return unsupported(c, "fmi2GetBooleanStatus");
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)k; (void)v;
    return unsupported(c, "fmi2GetStringStatus");
}
