/*
 * The FMI-version-independent half of the project's FMU binary: finding and
 * starting Python, binding its C API with dlsym, the bootstrap code that
 * loads the slave class from resources/, and the helpers every FMI call uses
 * (calls, exception text, draining pythonfmu's log queue, URI to path).
 * No FMI type appears here: the FMI 2 front (fmi2_bridge.c) and an FMI 3
 * front include bridge_python.h and report through a bp_report_fn callback
 * with the status numbers both standards share (OK 0 ... Fatal 4).
 * See fmi2_bridge.c's header for what the binary guarantees.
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

#include "bridge_python.h"

#define ENV_RECORD "python_environment.txt"
#define OVERRIDE_PYTHON "TRUCKCAB_PYTHON"
#define OVERRIDE_LIBPYTHON "TRUCKCAB_LIBPYTHON"

BpPythonApi py;

/* ---- process-wide state: plain C data, nothing to destroy at exit ---- */
static pthread_mutex_t py_lock = PTHREAD_MUTEX_INITIALIZER;
static int py_state;                 /* 0 not tried, 1 ready, -1 failed for good */
static char py_failure[2048];        /* why, when py_state == -1 */
static PyObject *boot;               /* namespace of the bootstrap code (under the GIL) */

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
    "def load(resources, base='Fmi2Slave'):\n"
    "    with open(os.path.join(resources, 'slavemodule.txt')) as f:\n"
    "        module = f.read().strip()\n"
    "    if resources not in sys.path:\n"
    "        sys.path.insert(0, resources)\n"
    "    import importlib, inspect\n"
    "    mod = importlib.import_module(module)\n"
    "    found = [c for c in vars(mod).values() if inspect.isclass(c) and not inspect.isabstract(c)\n"
    "             and any(b.__name__ == base for b in c.__mro__[1:])]\n"
    "    own = [c for c in found if c.__module__ == mod.__name__] or found\n"
    "    if not own:\n"
    "        raise ImportError(f'module {module} in {resources} defines no {base} subclass')\n"
    "    depth = max(len(c.__mro__) for c in own)\n"
    "    best = [c for c in own if len(c.__mro__) == depth]\n"
    "    if len(best) > 1:\n"
    "        raise ImportError(f'module {module} defines several {base} classes: {best}')\n"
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

int bp_python_alive(void) {
    return py.IsInitialized && py.IsInitialized() && !(py.IsFinalizing && py.IsFinalizing());
}

/* Make Python usable (once per process and copy of this library); on failure
   writes one message saying what was looked for and how to fix it. */
int bp_ensure_python(const char *resources, bp_report_fn report, void *ctx, char *err, size_t errlen) {
    (void)report; (void)ctx;          /* for warnings about rejected candidates */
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
        ok = bind_python(RTLD_DEFAULT, why, sizeof why) && bp_python_alive();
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
void bp_xdecref(PyObject **o) {
    if (*o) { py.DecRef(*o); *o = NULL; }
}

/* The current exception as one line ("TypeError: ... (at file:line in f)"); clears it. */
void bp_exception_text(char *out, size_t n) {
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
    bp_exception_text(text, sizeof text);
    snprintf(err, errlen, "the FMU's Python bootstrap failed: %s", text);
    return 0;
}

PyObject *bp_call(PyObject *f, PyObject *a, PyObject *b2, PyObject *c) {
    PyObject *args[3] = {a, b2, c};
    size_t n = c ? 3 : b2 ? 2 : a ? 1 : 0;
    if (py.Object_Vectorcall) return py.Object_Vectorcall(f, args, n, NULL);
    return py.Object_CallFunctionObjArgs(f, a, b2, c, NULL);
}

/* Forward the messages the slave queued (pythonfmu's log queue, the list
   itself: no Python call per FMI call) to report, and empty it. */
void bp_drain_log(PyObject *q, bp_report_fn report, void *ctx) {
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
        long status = st ? py.Long_AsLong(st) : BP_ERROR;
        if (py.Err_Occurred()) py.Err_Clear();
        if (status < BP_OK || status > BP_FATAL) status = BP_ERROR;
        report(ctx, (int)status, cu ? py.Bytes_AsString(cu) : NULL,
               mu ? py.Bytes_AsString(mu) : "(a log message that is not a string)");
        if (mu) py.DecRef(mu);
        if (cu) py.DecRef(cu);
        if (msg) py.DecRef(msg);
        if (cat) py.DecRef(cat);
        if (st) py.DecRef(st);
    }
    if (py.List_SetSlice(q, 0, n, NULL) < 0) py.Err_Clear();
}

/* file:///a%20b/resources -> /a b/resources */
void bp_uri_to_path(const char *uri, char *out, size_t n) {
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

/* ---- small accessors for the fronts ---- */
int bp_python_ready(void) { return py_state == 1 && bp_python_alive(); }

PyObject *bp_boot(const char *name) { return boot ? py.Dict_GetItemString(boot, name) : NULL; }

PyObject *bp_path_object(const char *path) { return py.Unicode_FromString(path); }
