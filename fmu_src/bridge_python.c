/*
 * The FMI-version-independent half of the project's FMU binary: finding and
 * starting Python, binding its C API with dlsym, the bootstrap code that
 * loads the slave class from resources/, the helpers every FMI call uses
 * (calls, exception text, draining pythonfmu's log queue, URI to path) and
 * the serialized FMU state's cache both fronts keep between the size query
 * and the serialization.
 * No FMI type appears here: the FMI 2 front (fmi2_bridge.c) and an FMI 3
 * front include bridge_python.h and report through a bp_report_fn callback
 * with the status numbers both standards share (OK 0 ... Fatal 4).
 * See fmi2_bridge.c's header for what the binary guarantees.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bridge_python.h"

/* glibc baseline 2.17 (manylinux2014): bind the dl functions to their first
   versions.  glibc 2.34 moved them from libdl.so.2 into libc.so.6 under new
   versions; the old ones stay in libc for binaries like this one, and on an
   older glibc they are found in libdl.so.2, which build_fmu.py links (every
   glibc ships it: from 2.34 on as an empty stub). */
#if defined(__GLIBC__) && defined(__x86_64__)
__asm__(".symver dlopen,dlopen@GLIBC_2.2.5");
__asm__(".symver dlsym,dlsym@GLIBC_2.2.5");
__asm__(".symver dlerror,dlerror@GLIBC_2.2.5");
#elif defined(__GLIBC__) && defined(__aarch64__)
__asm__(".symver dlopen,dlopen@GLIBC_2.17");
__asm__(".symver dlsym,dlsym@GLIBC_2.17");
__asm__(".symver dlerror,dlerror@GLIBC_2.17");
#endif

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
    BIND_FROM(h, List_Append, "PyList_Append", 1);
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
    BIND_FROM(h, Unicode_DecodeFSDefault, "PyUnicode_DecodeFSDefault", 1);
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
    BIND_FROM(h, PreConfig_InitIsolatedConfig, "PyPreConfig_InitIsolatedConfig", 0);
    BIND_FROM(h, PreInitialize, "Py_PreInitialize", 0);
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
    char requires[512];              /* "numpy,scipy": what the slave imports beyond the standard library */
} Record;

static void chomp(char *s) {
    size_t n = strlen(s);
    while (n && (s[n - 1] == '\n' || s[n - 1] == '\r' || s[n - 1] == ' ')) s[--n] = 0;
}

/* resources/python_environment.txt: key=value lines written by build_fmu.py */
static int read_record(const char *resources, Record *r) {
    char path[PATH_MAX + 64], line[PATH_MAX + 32];
    memset(r, 0, sizeof *r);
    snprintf(r->requires, sizeof r->requires, "numpy,scipy");       /* a record without the line */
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
        else if (!strcmp(k, "requires")) snprintf(r->requires, sizeof r->requires, "%s", v);
        else if (!strcmp(k, "site") && r->n_sites < 8) snprintf(r->sites[r->n_sites++], PATH_MAX, "%s", v);
    }
    fclose(f);
    return 1;
}

static void append(char *buf, size_t n, const char *fmt, ...);

/* ---- candidates: TRUCKCAB_PYTHON, the recorded interpreter, python3 on PATH ---- */
typedef struct {
    const char *label;               /* how the message names where it came from */
    const char *sep;                 /* between label and exe: "=" or ", " */
    char exe[PATH_MAX];
    char lib[PATH_MAX];              /* its shared libpython, from the probe (or TRUCKCAB_LIBPYTHON) */
    char version[32];
    int recorded;                    /* the build's interpreter: add the recorded site folders */
} Candidate;

/* Run in the candidate itself (python -E -s -c PROBE requires site...): its version,
   its shared libpython and which of the required modules it cannot find.  Runs
   under Python 2 far enough to print the version.  Paths are written as the
   file system's bytes. */
static const char PROBE_SRC[] =
    "import sys\n"
    "sys.stdout.write('truckcab-probe version=%d.%d.%d\\n' % tuple(sys.version_info[:3]))\n"
    "if sys.version_info >= (3, 8):\n"
    "    import importlib.util, os, site, sysconfig\n"
    "    sys.path[:] = [p for p in sys.path if p]\n"
    "    for d in sys.argv[2:]:\n"
    "        if os.path.isdir(d) and d not in sys.path:\n"
    "            site.addsitedir(d)\n"
    "    g = sysconfig.get_config_var\n"
    "    v = '%d.%d' % sys.version_info[:2]\n"
    "    names = [g('INSTSONAME'), g('LDLIBRARY'), 'libpython' + v + '.so.1.0', 'libpython' + v + '.so']\n"
    "    libdir = g('LIBDIR') or ''\n"
    "    dirs = [libdir, os.path.join(libdir, g('MULTIARCH') or ''), os.path.join(sys.base_prefix, 'lib')]\n"
    "    found = [os.path.join(d, n) for d in dirs for n in names if d and n and not n.endswith('.a')\n"
    "             and os.path.isfile(os.path.join(d, n))]\n"
    "    missing = []\n"
    "    for m in sys.argv[1].split(','):\n"
    "        try:\n"
    "            ok = not m or importlib.util.find_spec(m) is not None\n"
    "        except Exception:\n"
    "            ok = False\n"
    "        if not ok:\n"
    "            missing.append(m)\n"
    "    out = sys.stdout.buffer\n"
    "    out.write(b'truckcab-probe libpython=' + os.fsencode(found[0] if found else '') + b'\\n')\n"
    "    out.write(b'truckcab-probe missing=' + ','.join(missing).encode() + b'\\n')\n"
    "    out.flush()\n";

/* Run argv (argv[0] an absolute path) with the host's environment, stdin from
   /dev/null, stdout and stderr into out (NUL-terminated, truncated to n).
   Returns the exit status, or -1 with out set to the reason. */
static int run_capture(char *const argv[], char *out, size_t n) {
    int fd[2];
    if (pipe(fd) != 0) { snprintf(out, n, "pipe: %s", strerror(errno)); return -1; }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 1);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 2);
    posix_spawn_file_actions_addclose(&fa, fd[0]);
    posix_spawn_file_actions_addclose(&fa, fd[1]);
    pid_t pid;
    int rc = posix_spawn(&pid, argv[0], &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    close(fd[1]);
    if (rc != 0) {
        close(fd[0]);
        snprintf(out, n, "%s", strerror(rc));
        return -1;
    }
    size_t k = 0;
    int timed_out = 0;
    for (;;) {
        struct pollfd p = {fd[0], POLLIN, 0};
        int r = poll(&p, 1, 60000);                  /* a hung interpreter is given up after 60 s */
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) { timed_out = 1; kill(pid, SIGKILL); break; }
        char buf[4096];
        ssize_t got = read(fd[0], buf, sizeof buf);
        if (got < 0 && errno == EINTR) continue;
        if (got <= 0) break;
        for (ssize_t i = 0; i < got && k + 1 < n; i++) out[k++] = buf[i];
    }
    out[k] = 0;
    close(fd[0]);
    int status = 0;
    pid_t w;
    do { w = waitpid(pid, &status, 0); } while (w < 0 && errno == EINTR);
    if (timed_out) { snprintf(out, n, "it did not answer within 60 s"); return -1; }
    if (w < 0) return 0;                              /* SIGCHLD ignored by the host: judge by the output */
    if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

static const char *probe_value(const char *text, const char *key, char *out, size_t n) {
    char tag[64];
    snprintf(tag, sizeof tag, "truckcab-probe %s=", key);
    const char *p = strstr(text, tag);
    out[0] = 0;
    if (!p) return NULL;
    p += strlen(tag);
    size_t k = 0;
    while (*p && *p != '\n' && k + 1 < n) out[k++] = *p++;
    out[k] = 0;
    return out;
}

/* The last non-empty line of text (what a failing interpreter printed last). */
static void last_line(const char *text, char *out, size_t n) {
    const char *end = text + strlen(text);
    while (end > text && (end[-1] == '\n' || end[-1] == '\r' || end[-1] == ' ')) end--;
    const char *start = end;
    while (start > text && start[-1] != '\n') start--;
    snprintf(out, n, "%.*s", (int)(end - start), start);
}

/* The recorded interpreter as it was at build time: executable, library and every
   required module (a package folder or module file) in a recorded site folder.
   Then it needs no subprocess (a Python start: most of the check's cost). */
static int record_still_holds(const Candidate *c, const Record *rec) {
    int major = 0, minor = 0;
    if (!c->recorded || !rec->libpython[0] || sscanf(rec->version, "%d.%d", &major, &minor) != 2 || major != 3 ||
        minor < 8 || access(c->exe, X_OK) != 0 || access(rec->libpython, R_OK) != 0)
        return 0;
    char req[sizeof rec->requires], *save = NULL;
    snprintf(req, sizeof req, "%s", rec->requires);
    for (char *m = strtok_r(req, ",", &save); m; m = strtok_r(NULL, ",", &save)) {
        int found = 0;
        for (int i = 0; i < rec->n_sites && !found; i++) {
            char path[PATH_MAX + 300];
            snprintf(path, sizeof path, "%s/%s/__init__.py", rec->sites[i], m);
            found = access(path, R_OK) == 0;
            snprintf(path, sizeof path, "%s/%s.py", rec->sites[i], m);
            found = found || access(path, R_OK) == 0;
        }
        if (!found) return 0;                          /* elsewhere, or gone: ask the interpreter */
    }
    return 1;
}

/* Can this candidate run the model?  1, or 0 with why. */
static int probe(Candidate *c, const Record *rec, int lib_given, char *why, size_t n) {
    if (access(c->exe, X_OK) != 0) { snprintf(why, n, "%s", strerror(errno)); return 0; }
    if (!lib_given && record_still_holds(c, rec)) {
        snprintf(c->lib, sizeof c->lib, "%s", rec->libpython);
        snprintf(c->version, sizeof c->version, "%s", rec->version);
        return 1;
    }
    char *argv[4 + 8 + 2] = {c->exe, "-E", "-s", "-c", (char *)PROBE_SRC, (char *)rec->requires};
    int argc = 6;
    for (int i = 0; c->recorded && i < rec->n_sites; i++) argv[argc++] = (char *)rec->sites[i];
    argv[argc] = NULL;
    static char text[16384];                          /* under py_lock */
    int rc = run_capture(argv, text, sizeof text);
    char line[512], missing[512], lib[PATH_MAX];
    if (rc < 0) { snprintf(why, n, "running it failed: %s", text); return 0; }
    if (!probe_value(text, "version", c->version, sizeof c->version)) {
        last_line(text, line, sizeof line);
        snprintf(why, n, "running it failed (exit status %d)%s%s", rc, line[0] ? ": " : "", line);
        return 0;
    }
    int major = 0, minor = 0;
    sscanf(c->version, "%d.%d", &major, &minor);
    if (major != 3 || minor < 8) {
        snprintf(why, n, "Python %s; the FMU needs Python 3.8 or newer", c->version);
        return 0;
    }
    if (!probe_value(text, "missing", missing, sizeof missing)) {
        last_line(text, line, sizeof line);
        snprintf(why, n, "Python %s; running it failed (exit status %d)%s%s", c->version, rc, line[0] ? ": " : "",
                 line);
        return 0;
    }
    if (missing[0]) {
        char names[512] = "", pkgs[512] = "", distro[768] = "";
        char *save = NULL;
        for (char *m = strtok_r(missing, ",", &save); m; m = strtok_r(NULL, ",", &save)) {
            append(names, sizeof names, "%s%s", names[0] ? ", " : "", m);
            append(pkgs, sizeof pkgs, "%s%s", pkgs[0] ? " " : "", m);
            append(distro, sizeof distro, "%spython3-%s", distro[0] ? " " : "", m);
        }
        /* a distribution's own python3 takes its packages (pip refuses: PEP 668) */
        int system = !strncmp(c->exe, "/usr/bin/", 9);
        snprintf(why, n, "Python %s without %s (install: %s -m pip install %s%s%s)", c->version, names, c->exe,
                 pkgs, system ? ", or the distribution's packages, e.g. apt-get install " : "", system ? distro : "");
        return 0;
    }
    probe_value(text, "libpython", lib, sizeof lib);
    if (!lib_given) {
        if (lib[0]) snprintf(c->lib, sizeof c->lib, "%s", lib);
        else if (c->recorded && rec->libpython[0] && access(rec->libpython, R_OK) == 0)
            snprintf(c->lib, sizeof c->lib, "%s", rec->libpython);
        else {
            int mm = 0, mn = 0;
            sscanf(c->version, "%d.%d", &mm, &mn);
            snprintf(why, n, "Python %s without a shared libpython%d.%d.so (built without --enable-shared it cannot "
                     "be embedded; a distribution's python3 has it in its libpython%d.%d package; "
                     OVERRIDE_LIBPYTHON " names the library if it is elsewhere)", c->version, mm, mn, mm, mn);
            return 0;
        }
    }
    return 1;
}

/* The first executable python3 in PATH; 0 if none (why says so). */
static int python3_on_path(char *out, size_t n, char *why, size_t wn) {
    const char *path = getenv("PATH");
    if (!path || !*path) { snprintf(why, wn, "PATH is not set"); return 0; }
    const char *p = path;
    while (*p) {
        const char *end = strchr(p, ':');
        size_t len = end ? (size_t)(end - p) : strlen(p);
        if (len > 0 && p[0] == '/') {                 /* relative PATH entries are not used */
            snprintf(out, n, "%.*s/python3", (int)len, p);
            if (access(out, X_OK) == 0) return 1;
        }
        p += len;
        if (*p == ':') p++;
    }
    out[0] = 0;
    snprintf(why, wn, "none in PATH=%s", path);
    return 0;
}

static int start_interpreter(const char *exe, char *err, size_t errlen) {
    if (!py.Config_InitIsolatedConfig || !py.Config_SetBytesArgv || !py.InitializeFromConfig ||
        !py.PreConfig_InitIsolatedConfig || !py.PreInitialize) {
        snprintf(err, errlen, "the Python library is older than 3.8 (no PyConfig API)");
        return 0;
    }
    /* UTF-8 mode: C hosts never call setlocale, and in the "C" locale an isolated
       interpreter would decode file names as ASCII.  PyPreConfig is ten ints on
       Linux in every version since 3.8 (utf8_mode the eighth); the buffer is larger. */
    static _Alignas(16) int pre[64];
    memset(pre, 0, sizeof pre);
    py.PreConfig_InitIsolatedConfig(pre);
    pre[7] = 1;                                  /* PyPreConfig.utf8_mode */
    PyStatus st = py.PreInitialize(pre);
    /* PyConfig's size depends on the Python version: its functions fill it, and
       this buffer is larger than any version's struct (about 500 bytes). */
    static _Alignas(16) unsigned char config[16384];
    if (st.type == 0) {
        memset(config, 0, sizeof config);
        py.Config_InitIsolatedConfig(config);       /* no env vars, no signal handlers */
        char *argv[1] = {(char *)exe};             /* program name -> sys.prefix, site-packages */
        st = py.Config_SetBytesArgv(config, 1, argv);
        if (st.type == 0) st = py.InitializeFromConfig(config);
        if (py.Config_Clear) py.Config_Clear(config);
    }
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
    "    try:\n"
    "        mod = importlib.import_module(module)\n"
    "    except ModuleNotFoundError as e:\n"
    "        top = (e.name or '').split('.')[0]\n"
    "        if not top or os.path.exists(os.path.join(resources, top)) \\\n"
    "                or os.path.exists(os.path.join(resources, top + '.py')):\n"
    "            raise\n"
    "        exe, ver = sys.executable or '(unknown)', sys.version.split()[0]\n"
    "        raise ModuleNotFoundError(f'the Python interpreter {exe} (Python {ver}) running this FMU has no '\n"
    "                                  f'module {top}: install it with {exe} -m pip install {top}',\n"
    "                                  name=e.name) from None\n"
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
   interpreter is never finalized, so buffered output would be lost at exit). */
static const char EMBED_SRC[] =
    "import io, sys\n"
    "for _n, _fd in (('stdout', 1), ('stderr', 2)):\n"
    "    try:\n"
    "        setattr(sys, _n, io.TextIOWrapper(io.FileIO(_fd, 'w', closefd=False), write_through=True,\n"
    "                                          line_buffering=True, errors='backslashreplace'))\n"
    "    except OSError:\n"
    "        pass\n";

int bp_python_alive(void) {
    return py.IsInitialized && py.IsInitialized() && !(py.IsFinalizing && py.IsFinalizing());
}

/* After starting our own interpreter: the site folders recorded at build time
   (the recorded interpreter only), as str from the file system's bytes. */
static void add_sites(const Record *rec) {
    PyObject *nsd = py.Dict_New();
    if (!nsd) { py.Err_Clear(); return; }
    py.Dict_SetItemString(nsd, "__builtins__", py.Eval_GetBuiltins());
    PyObject *r = py.Run_StringFlags(
        "def add(dirs):\n"
        "    import os, site, sys\n"
        "    for d in dirs:\n"
        "        if os.path.isdir(d) and d not in sys.path:\n"
        "            site.addsitedir(d)\n", PY_FILE_INPUT, nsd, nsd, NULL);
    if (r) py.DecRef(r);
    PyObject *fn = py.Dict_GetItemString(nsd, "add");            /* borrowed */
    PyObject *dirs = py.List_New(0);
    for (int i = 0; fn && dirs && i < rec->n_sites; i++) {
        PyObject *d = bp_path_object(rec->sites[i]);
        if (d) { py.List_Append(dirs, d); py.DecRef(d); }
    }
    r = fn && dirs ? py.Object_CallFunctionObjArgs(fn, dirs, NULL) : NULL;
    if (r) py.DecRef(r);
    if (dirs) py.DecRef(dirs);
    if (py.Err_Occurred()) py.Err_Clear();
    py.DecRef(nsd);
}

static void append(char *buf, size_t n, const char *fmt, ...) {
    size_t k = strlen(buf);
    if (k + 1 >= n) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf + k, n - k, fmt, ap);
    va_end(ap);
}

/* Find a Python for a host that has none and start it: the candidates in order,
   each probed before it is used; on failure why lists every one and the fix.
   Returns 1 started (note: which one, and what was not used), 0 not (fatal set
   when the process cannot try again). */
static int start_own_python(const char *resources, int preloaded, char *note, size_t note_n, int *note_status,
                            char *why, size_t wn, int *fatal) {
    static Record rec;                   /* large: not on a host thread's stack */
    static Candidate cand[3];
    static char reasons[3][1024];
    int have_rec = read_record(resources, &rec);
    const char *over = getenv(OVERRIDE_PYTHON);
    const char *over_lib = getenv(OVERRIDE_LIBPYTHON);
    int has_over = over && *over, has_lib = over_lib && *over_lib;
    if (has_lib && !has_over) {
        snprintf(why, wn,
                 OVERRIDE_LIBPYTHON " is set (%s) but " OVERRIDE_PYTHON " is not: " OVERRIDE_LIBPYTHON
                 " only names the shared library of the interpreter " OVERRIDE_PYTHON " names, for one whose "
                 "library is not found beside it. Fix: set " OVERRIDE_PYTHON " to that python executable too, "
                 "or unset " OVERRIDE_LIBPYTHON ".", over_lib);
        return 0;
    }
    int nc = 0;
    memset(cand, 0, sizeof cand);
    if (has_over) {
        cand[nc].label = OVERRIDE_PYTHON;
        cand[nc].sep = "=";
        snprintf(cand[nc].exe, PATH_MAX, "%s", over);
        if (has_lib) snprintf(cand[nc].lib, PATH_MAX, "%s", over_lib);
        nc++;
    }
    cand[nc].label = "the interpreter recorded when the FMU was built";
    cand[nc].sep = ", ";
    cand[nc].recorded = 1;
    snprintf(cand[nc].exe, PATH_MAX, "%s", have_rec ? rec.executable : "");
    nc++;
    cand[nc].label = "python3 on PATH";
    cand[nc].sep = ", ";
    nc++;
    int chosen = -1;
    for (int i = 0; i < nc && chosen < 0; i++) {
        Candidate *c = &cand[i];
        char *r = reasons[i];
        r[0] = 0;
        if (c->recorded && !have_rec) { snprintf(r, sizeof reasons[i], "resources/" ENV_RECORD " is missing"); continue; }
        if (c->recorded && !c->exe[0]) { snprintf(r, sizeof reasons[i], "the record names none"); continue; }
        if (i == nc - 1 && !python3_on_path(c->exe, PATH_MAX, r, sizeof reasons[i])) continue;
        if (!probe(c, &rec, i == 0 && has_over && has_lib, r, sizeof reasons[i])) continue;
        if (!preloaded) {
            /* RTLD_GLOBAL: numpy's and scipy's extension modules need libpython's symbols */
            void *h = dlopen(c->lib, RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE);
            if (!h) {
                const char *e = dlerror();
                snprintf(r, sizeof reasons[i], "Python %s; cannot load its library %s: %s%s", c->version, c->lib,
                         e ? e : "unknown reason", i == 0 && has_lib ? " (set by " OVERRIDE_LIBPYTHON ")" : "");
                continue;
            }
            if (!bind_python(h, r, sizeof reasons[i])) { *fatal = 1; chosen = i; break; }
        } else if (!bind_python(RTLD_DEFAULT, r, sizeof reasons[i])) {
            *fatal = 1; chosen = i; break;
        }
        chosen = i;
    }
    /* what was tried, for the failure message or the log */
    char tried[3072] = "";
    for (int i = 0; i < nc && i <= (chosen < 0 ? nc - 1 : chosen); i++) {
        if (i == chosen && !*fatal) continue;
        append(tried, sizeof tried, "%s(%d) %s%s%s: %s", tried[0] ? "; " : "", i + 1, cand[i].label,
               cand[i].exe[0] ? cand[i].sep : "", cand[i].exe, reasons[i]);
    }
    if (chosen < 0 || *fatal) {
        char mods[600] = "", req[sizeof rec.requires], *save = NULL;     /* "numpy and scipy" */
        snprintf(req, sizeof req, "%s", rec.requires);
        for (char *m = strtok_r(req, ",", &save); m; m = strtok_r(NULL, ",", &save))
            append(mods, sizeof mods, "%s%s", mods[0] ? " and " : "", m);
        snprintf(why, wn,
                 "no usable Python interpreter; tried, in this order: %s. Fix: set " OVERRIDE_PYTHON " to a Python 3.8 "
                 "or newer with %s and a shared libpython (python.org, a distribution's python3 with libpython3.X, "
                 "pyenv with --enable-shared, or a venv of one)%s, or rebuild the FMU (python build_fmu.py) with the "
                 "Python that should run it.", tried, mods[0] ? mods : "the model's packages",
                 strstr(tried, " -m pip install ") ? ", or install the missing packages into one of the above" : "");
        return 0;
    }
    Candidate *c = &cand[chosen];
    if (py.IsInitialized()) return 1;        /* another copy of this library started it */
    if (!start_interpreter(c->exe, why, wn)) { *fatal = 1; return 0; }
    PyGILState_STATE g = py.GILState_Ensure();
    PyObject *nsd = py.Dict_New();
    if (nsd) {
        py.Dict_SetItemString(nsd, "__builtins__", py.Eval_GetBuiltins());
        PyObject *r = py.Run_StringFlags(EMBED_SRC, PY_FILE_INPUT, nsd, nsd, NULL);
        if (r) py.DecRef(r); else py.Err_Clear();
        py.DecRef(nsd);
    }
    if (c->recorded) add_sites(&rec);
    py.GILState_Release(g);
    /* keep no thread holding the GIL: host threads call in */
    py.Eval_SaveThread();
    snprintf(note, note_n, "Python %s started for this process: %s%s%s%s%s", c->version, c->label, c->sep,
             c->exe, tried[0] ? "; not used: " : "", tried);
    /* TRUCKCAB_PYTHON set but not usable is worth a warning; the other fallbacks are normal */
    *note_status = has_over && chosen > 0 ? BP_WARNING : BP_OK;
    return 1;
}

int bp_ensure_python(const char *resources, bp_report_fn report, void *ctx, char *err, size_t errlen) {
    pthread_mutex_lock(&py_lock);
    if (py_state == 1) { pthread_mutex_unlock(&py_lock); return 1; }
    if (py_state == -1) {
        snprintf(err, errlen, "%s", py_failure);
        pthread_mutex_unlock(&py_lock);
        return 0;
    }
    int ok = 0, fatal = 0;
    static char why[4096];               /* under py_lock */
    char note[4096] = "";                /* reported after the lock is released */
    int note_status = BP_OK;
    why[0] = 0;
    void *self = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    int (*is_init)(void) = (int (*)(void))self;
    if (is_init && is_init()) {
        /* a Python host (FMPy, libcosimpy, ecospy), or another copy of this library
           started it: use that interpreter */
        ok = bind_python(RTLD_DEFAULT, why, sizeof why) && bp_python_alive();
        if (!ok && !why[0]) snprintf(why, sizeof why, "the host's Python interpreter is shutting down");
    } else {
        /* a libpython that is loaded but not started (e.g. an LD_PRELOAD) is used as is:
           two Python runtimes in one process would not work */
        ok = start_own_python(resources, is_init != NULL, note, sizeof note, &note_status, why, sizeof why,
                              &fatal);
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
    if (ok && note[0] && report) report(ctx, note_status, NULL, note);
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
static int hexval(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* A resource location that is not percent-encoded (some hosts pass "file://" + the
   path as it is) decodes wrongly when the path holds "%XX": then the path as given
   is used if it exists and the decoded one does not. */
void bp_uri_to_path(const char *uri, char *out, size_t n) {
    const char *p = uri;
    if (!strncmp(p, "file://localhost/", 17)) p += 16;
    else if (!strncmp(p, "file:///", 8)) p += 7;
    else if (!strncmp(p, "file:/", 6)) p += 5;
    const char *raw = p;
    size_t k = 0;
    int decoded = 0;
    for (; *p && k + 1 < n; p++) {
        int hi = p[0] == '%' ? hexval(p[1]) : -1, lo = hi >= 0 ? hexval(p[2]) : -1;
        if (lo >= 0) { out[k++] = (char)(hi * 16 + lo); p += 2; decoded = 1; continue; }
        out[k++] = *p;
    }
    out[k] = 0;
    if (decoded && access(out, F_OK) != 0 && access(raw, F_OK) == 0) {
        snprintf(out, n, "%s", raw);
        k = strlen(out);
    }
    while (k > 1 && out[k - 1] == '/') out[--k] = 0;
}

/* ---- small accessors for the fronts ---- */
int bp_python_ready(void) { return py_state == 1 && bp_python_alive(); }

PyObject *bp_boot(const char *name) { return boot ? py.Dict_GetItemString(boot, name) : NULL; }

/* The file system's bytes (UTF-8 in our own interpreter's UTF-8 mode; the host
   interpreter's encoding in a Python host), undecodable bytes kept as surrogates. */
PyObject *bp_path_object(const char *path) { return py.Unicode_DecodeFSDefault(path); }

/* ------------------- the serialized FMU state's cache ------------------- */
void bp_serial_clear(BpSerialCache *cache) {
    bp_xdecref(&cache->state);
    bp_xdecref(&cache->bytes);
}

void bp_free_state(BpSerialCache *cache, void **state) {
    if (!state || !*state) return;
    if (cache->state == (PyObject *)*state) bp_serial_clear(cache);
    bp_untrack(BP_STATE, *state);
    py.DecRef((PyObject *)*state);
    *state = NULL;
}

/* ------------------- the pointers handed to the host ------------------- */
/* A plain array searched linearly: a process holds a few instances and states
   (a host that keeps thousands of FMU states pays a scan per state call). */
typedef struct { int kind; const void *p; } Tracked;
static pthread_mutex_t track_lock = PTHREAD_MUTEX_INITIALIZER;
static Tracked *tracked;
static size_t n_tracked, cap_tracked;

int bp_track(int kind, const void *p) {
    int ok = 1;
    pthread_mutex_lock(&track_lock);
    if (n_tracked == cap_tracked) {
        size_t cap = cap_tracked ? 2 * cap_tracked : 64;
        Tracked *t = (Tracked *)realloc(tracked, cap * sizeof *t);
        if (t) { tracked = t; cap_tracked = cap; }
        else ok = 0;
    }
    if (ok) tracked[n_tracked++] = (Tracked){kind, p};
    pthread_mutex_unlock(&track_lock);
    return ok;
}

int bp_tracked(int kind, const void *p) {
    int found = 0;
    if (!p) return 0;
    pthread_mutex_lock(&track_lock);
    for (size_t i = n_tracked; i-- > 0 && !found;)      /* newest first: the state just taken */
        found = tracked[i].p == p && tracked[i].kind == kind;
    pthread_mutex_unlock(&track_lock);
    return found;
}

void bp_untrack(int kind, const void *p) {
    pthread_mutex_lock(&track_lock);
    for (size_t i = n_tracked; i-- > 0;)
        if (tracked[i].p == p && tracked[i].kind == kind) { tracked[i] = tracked[--n_tracked]; break; }
    pthread_mutex_unlock(&track_lock);
}

/* The current Python exception reported as BP_ERROR "<what>: <exception>" (as the
   fronts report one); clears it. */
static void report_exception(bp_report_fn report, void *ctx, const char *what) {
    char text[900], msg[1200];
    bp_exception_text(text, sizeof text);
    snprintf(msg, sizeof msg, "%s: %s", what, text);
    report(ctx, BP_ERROR, NULL, msg);
}

PyObject *bp_serial_bytes(BpSerialCache *cache, PyObject *to_bytes, PyObject *state, bp_report_fn report,
                          void *ctx, const char *what) {
    if (!state) {
        char msg[300];
        snprintf(msg, sizeof msg, "%s: NULL state", what);
        report(ctx, BP_ERROR, NULL, msg);
        return NULL;
    }
    if (cache->state == state && cache->bytes) return cache->bytes;
    bp_serial_clear(cache);
    PyObject *r = bp_call(to_bytes, state, NULL, NULL);
    if (!r) { report_exception(report, ctx, what); return NULL; }
    if (py.Bytes_Size(r) < 0) { report_exception(report, ctx, what); py.DecRef(r); return NULL; }
    py.IncRef(state);                                  /* so its address cannot be reused */
    cache->state = state;
    cache->bytes = r;
    return r;
}
