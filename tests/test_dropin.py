"""TruckCab.fmu as a drop-in component: clean exits in every host, no environment
setup for a C host, failures in words (issue 8).

The exit of a process that used the FMU is the thing under test, so every case
runs in fresh processes, at least RUNS times each, two at a time.  pythonfmu
0.7.0's own binary wrote into freed memory at exit and the process aborted in
some runs only (the heap layout decides), so a loop is backed by valgrind: the C
host and one FMPy case run once under memcheck with --error-exitcode.
"""
import math
import os
import shutil
import subprocess
import sys
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from fmu_src import truckcab_model as tm
from harness.road import Bump

RUNS = 20                     # fresh processes per case
PARALLEL = 2                  # the machine has 2 cores
DT = 0.002
SPEED = 80 / 3.6
HERE = Path(__file__).parent
BARE = {"PATH": "/usr/bin:/bin"}          # env -i PATH=/usr/bin:/bin
OUTS = ["seat_az", "cab_defl_front"]
ROAD = [f"road_z_{i}" for i in range(1, 5)] + [f"road_v_{i}" for i in range(1, 5)]

def run_processes(cmd, n=RUNS, **kw):
    """Run cmd in n fresh processes, PARALLEL at a time; returns the CompletedProcess list."""
    kw.setdefault("timeout", 300)
    with ThreadPoolExecutor(PARALLEL) as pool:
        return list(pool.map(lambda _: subprocess.run(cmd, capture_output=True, text=True, **kw), range(n)))


def assert_all_exit_zero(runs, label):
    bad = [r for r in runs if r.returncode != 0]
    print(f"exit-matrix | {label} | {len(runs)} | {len(bad)}")
    assert not bad, (f"{label}: {len(bad)} of {len(runs)} processes exited non-zero "
                     f"({sorted({r.returncode for r in bad})}); first stderr:\n{bad[0].stderr[-3000:]}")


# ----------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def unzipped(fmu_path, tmp_path_factory):
    """Two unzip folders of the same FMU (a host may load it twice)."""
    dirs = []
    for name in ("a", "b"):
        d = tmp_path_factory.mktemp(f"unzip_{name}")
        with zipfile.ZipFile(fmu_path) as z:
            z.extractall(d)
        dirs.append(d)
    return dirs


@pytest.fixture(scope="module")
def model(fmu_path):
    from fmpy import read_model_description
    md = read_model_description(str(fmu_path))
    return md.guid, {v.name: v.valueReference for v in md.modelVariables}


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        pytest.skip("no C compiler (cc) to build the plain C host")
    exe = tmp_path_factory.mktemp("c_host") / "fmi_host"
    subprocess.run([cc, "-O1", "-g", "-Wall", "-o", str(exe), str(HERE / "c_host" / "fmi_host.c"), "-ldl"],
                   check=True)
    return exe


def _bump(n_steps):
    t = DT * np.arange(n_steps + 1)
    z, v = Bump(height=0.05, length=1.0, at=8.0).axle_inputs(SPEED, t, tm.axle_positions(tm.DEFAULTS))
    return z, v


def c_host_cmd(c_host, unzipped, model, tmp_path, steps=200, params=None, extra=()):
    """The C host over the bump road; writes inputs to tmp_path/in.txt, outputs to out.txt."""
    guid, vr = model
    z, v = _bump(steps)
    np.savetxt(tmp_path / "in.txt", np.hstack([z, v])[:steps], fmt="%.17g")
    cmd = [str(c_host), "--fmu", str(unzipped[0]), "--id", "TruckCab", "--guid", guid, "--steps", str(steps),
           "--dt", repr(DT), "--inputs", str(tmp_path / "in.txt"), "--out", str(tmp_path / "out.txt")]
    for name in ROAD:
        cmd += ["--input", str(vr[name])]
    for name in OUTS:
        cmd += ["--output", str(vr[name])]
    for k, val in (params or {}).items():
        cmd += ["--param", f"{vr[k]}={val!r}"]
    return cmd + list(extra)


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


# ----------------------------------------------------- the plain C host
def test_c_host_without_environment_equals_fmpy(c_host, unzipped, model, session, tmp_path):
    """No LD_PRELOAD, no venv on PATH, no PYTHONPATH: the FMU starts the Python it
    was built with and gives FMPy's result to 1e-9 relative."""
    steps = 1500
    cmd = c_host_cmd(c_host, unzipped, model, tmp_path, steps=steps, params={"k5": 130e3})
    run = subprocess.run(cmd, env=BARE, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    got = np.loadtxt(tmp_path / "out.txt")
    z, v = _bump(steps)
    ref = session.run(z, v, DT, params={"k5": 130e3}, outputs=OUTS)
    assert np.allclose(got[:, 0], ref["time"][1:], rtol=0, atol=1e-12)
    for i, o in enumerate(OUTS):
        assert _rel(got[:, 1 + i], ref[o][1:]) < 1e-9, o
    assert np.abs(ref["seat_az"]).max() > 0.1           # the bump did excite the cab


@pytest.mark.slow
@pytest.mark.parametrize("variant, extra", [
    ("free + dlclose", []),
    ("never calls fmi2FreeInstance", ["--no-free"]),
    ("free, no dlclose", ["--no-dlclose"]),
    ("two unzip folders loaded", ["--fmu2", None]),
])
def test_c_host_exits_cleanly(c_host, unzipped, model, tmp_path, variant, extra):
    extra = [str(unzipped[1]) if x is None else x for x in extra]
    cmd = c_host_cmd(c_host, unzipped, model, tmp_path, steps=100, extra=extra)
    runs = run_processes(cmd, env=BARE)
    assert_all_exit_zero(runs, f"C host (env -i) | {variant}")
    if "--fmu2" in extra:                                # both copies computed the same thing
        out = np.loadtxt(tmp_path / "out.txt")
        assert np.array_equal(out[:, 1:3], out[:, 3:5])


@pytest.mark.parametrize("how", ["override", "record"])
def test_moved_fmu_says_what_was_looked_for(c_host, unzipped, model, tmp_path, how):
    """The recorded interpreter is gone: the override points at a missing path, or the
    record itself names one (an FMU moved to a machine without that Python).
    fmi2Instantiate returns NULL with one message that names what was looked for, the
    variable that overrides it, and the fix."""
    missing = str(tmp_path / "no-such-python" / "bin" / "python3")
    env = dict(BARE)
    folders = list(unzipped)
    if how == "override":
        env["TRUCKCAB_PYTHON"] = missing
    else:
        moved = tmp_path / "moved"
        shutil.copytree(unzipped[0], moved)
        rec = moved / "resources" / "python_environment.txt"
        rec.write_text("\n".join(f"executable={missing}" if line.startswith("executable=") else line
                                  for line in rec.read_text().splitlines()) + "\n")
        folders[0] = moved
    cmd = c_host_cmd(c_host, folders, model, tmp_path, steps=10)
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 4                        # the C host's code for "fmi2Instantiate returned NULL"
    msgs = [line for line in run.stderr.splitlines() if line.startswith("[first]")]
    assert len(msgs) == 1, run.stderr
    msg = msgs[0]
    assert "status 3" in msg and "(null)" not in msg
    assert f"looked for {missing}" in msg and "TRUCKCAB_PYTHON" in msg and "Fix:" in msg
    if how == "override":
        assert f"recorded when the FMU was built is {sys.executable}" in msg


@pytest.mark.parametrize("how", ["interpreter", "venv"])
def test_override_names_a_working_interpreter(c_host, unzipped, model, tmp_path, how):
    """TRUCKCAB_PYTHON naming another interpreter is used: its libpython is found beside
    it (the executable python3.X -> <prefix>/lib/libpython3.X.so; a venv -> the base
    named in its pyvenv.cfg).  Here both lead to this machine's Python."""
    real = os.path.realpath(sys.executable)
    if how == "venv":
        venv = tmp_path / "venv"
        subprocess.run([real, "-m", "venv", "--without-pip", "--system-site-packages", str(venv)], check=True,
                       timeout=120)
        exe = str(venv / "bin" / "python")
    else:
        exe = real
    cmd = c_host_cmd(c_host, unzipped, model, tmp_path, steps=20)
    run = subprocess.run(cmd, env={**BARE, "TRUCKCAB_PYTHON": exe}, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr


# ----------------------------------------------------------- Python hosts
PY_CASES = {
    "FMPy | simulate_fmu": '''
import sys
from fmpy import simulate_fmu
r = simulate_fmu(sys.argv[1], stop_time=0.1, output_interval=0.01)
assert len(r) == 11
''',
    "FMPy | FMU2Slave, two instances": '''
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
vr = {v.name: v.valueReference for v in md.modelVariables}
d = extract(sys.argv[1])
out = []
for name, k5 in (("a", 1.0e5), ("b", 1.5e5)):
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="TruckCab", instanceName=name)
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setReal([vr["k5"]], [k5])
    f.exitInitializationMode()
    out.append(f)
for k in range(50):
    for f in out:
        f.setReal([vr["road_z_1"], vr["road_v_1"]], [0.01, 0.0])
        f.doStep(k * 0.002, 0.002)
a, b = (f.getReal([vr["seat_az"]])[0] for f in out)
assert a != b
for f in out:
    f.terminate()
    f.freeInstance()
''',
    "FMPy | load and free, no simulation": '''
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier="TruckCab")
f.instantiate()
f.freeInstance()
''',
    "FMPy | error path (k5 = -1 rejected)": '''
import sys
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
try:
    simulate_fmu(sys.argv[1], stop_time=0.1, output_interval=0.01, start_values={"k5": -1.0})
except FMICallException as e:
    assert e.status == 3
else:
    raise SystemExit("k5 = -1 was accepted")
''',
    "libcosimpy | 50 steps": '''
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimSlave import CosimLocalSlave
log_output_level(CosimLogLevel.WARNING)
ex = CosimExecution.from_step_size(2_000_000)
ex.add_local_slave(CosimLocalSlave(fmu_path=sys.argv[1], instance_name="truck"))
assert ex.simulate_until(100_000_000)
''',
    "ecospy in process | 50 steps": '''
import sys
from ecospy.EcosSimulation import EcosSimulation
from ecospy.EcosSimulationStructure import EcosSimulationStructure
ss = EcosSimulationStructure()
ss.add_model("truck", sys.argv[1])
with EcosSimulation(structure=ss, step_size=0.002) as sim:
    sim.init()
    for _ in range(50):
        sim.step()
    sim.terminate()
''',
    "proxyfmu (from ecospy) | 50 steps": '''
import sys
from ecospy.EcosSimulation import EcosSimulation
from ecospy.EcosSimulationStructure import EcosSimulationStructure
ss = EcosSimulationStructure()
ss.add_model("truck", "proxyfmu://localhost?file=" + sys.argv[1])
with EcosSimulation(structure=ss, step_size=0.002) as sim:
    sim.init()
    for _ in range(50):
        sim.step()
    k5 = sim.get_real("truck::k5")
    sim.terminate()
assert k5 == 116e3, k5          # the child process did load the FMU
''',
}


def _host_available(case):
    if "libcosimpy" in case:
        from test_hosts import _libcosimpy
        _libcosimpy()
    if "ecospy" in case:
        from test_hosts import _ecospy
        _ecospy()


@pytest.mark.slow
@pytest.mark.parametrize("case", list(PY_CASES))
def test_python_hosts_exit_cleanly(case, fmu_path, tmp_path):
    _host_available(case)
    script = tmp_path / "host.py"
    script.write_text(PY_CASES[case])
    if "error path" in case:
        # as measured in issue 8: the script read from stdin
        runs = run_processes([sys.executable, "-", str(fmu_path)], input=PY_CASES[case], cwd=tmp_path)
    else:
        runs = run_processes([sys.executable, str(script), str(fmu_path)], cwd=tmp_path)
    assert_all_exit_zero(runs, case)


@pytest.mark.slow
def test_ecos_command_line_exits_cleanly(fmu_path, tmp_path):
    """`ecos simulate` (C++, no Python) on the SSP, under env -i, RUNS times."""
    from test_hosts import _ecospy, _ssp
    binaries = _ecospy()
    ssp = _ssp(tmp_path, fmu_path, "bump:height=0.05,length=1,at=8")
    cmd = [str(binaries / "ecos"), "simulate", "--path", str(ssp), "--stopTime", "0.1", "--stepSize", str(DT),
           "--parameterSet", "case", "-l", "warn", "--noCsv"]
    runs = run_processes(cmd, env=BARE, cwd=tmp_path)
    assert_all_exit_zero(runs, "ecos CLI (env -i) | RoadProfile + TruckCab SSP")


# -------------------------------------------------------------- valgrind
VALGRIND = shutil.which("valgrind")
needs_valgrind = pytest.mark.skipif(VALGRIND is None, reason="valgrind is not installed")


def _memcheck(cmd, log, **kw):
    vg = [VALGRIND, "--error-exitcode=99", f"--suppressions={HERE / 'c_host' / 'valgrind.supp'}",
          f"--log-file={log}", "--num-callers=30"]
    return subprocess.run(vg + cmd, capture_output=True, text=True, timeout=900, **kw)


def _reports(log):
    """The memcheck log as one string per error report (the ==pid== prefixes removed)."""
    text = Path(log).read_text()
    lines = [line.split("== ", 1)[1] if line.startswith("==") and "== " in line else line
             for line in text.splitlines()]
    blocks, cur = [], []
    for line in lines + [""]:
        if line.strip():
            cur.append(line)
        elif cur:
            blocks.append("\n".join(cur))
            cur = []
    errors = [b for b in blocks if b.startswith(("Invalid", "Conditional jump", "Use of uninitialised",
                                                  "Mismatched free", "Syscall param", "Source and destination"))]
    return errors, text


def _summary(text):
    lines = [line for line in text.splitlines() if "ERROR SUMMARY" in line]
    return lines[-1].split("== ", 1)[-1] if lines else "no summary"


FMU_LIB = "TruckCab.so"


@pytest.mark.slow
@needs_valgrind
def test_c_host_under_valgrind(c_host, unzipped, model, tmp_path):
    """The C host, no environment: memcheck finds nothing at all (glibc's loader and
    CPython's allocator suppressed), exit at status 0."""
    cmd = c_host_cmd(c_host, unzipped, model, tmp_path, steps=200)
    log = tmp_path / "memcheck.txt"
    run = _memcheck(cmd, log, env=BARE)
    errors, text = _reports(log)
    print(f"valgrind | C host (env -i), 200 steps, free + dlclose | {_summary(text)}")
    assert not errors, errors[0]
    assert run.returncode == 0, text[-4000:]


@pytest.mark.slow
@needs_valgrind
def test_fmpy_under_valgrind(fmu_path, tmp_path):
    """FMPy, the error path (k5 = -1), PYTHONMALLOC=malloc so that memcheck sees every
    Python object: no invalid read, write or free anywhere in the process, no report
    of any kind with a frame in the FMU's library, and the process exits normally.
    CPython 3.11 itself makes uninitialised-value reports (int objects built by
    _PyLong_New, the same without the FMU): those are the only ones allowed."""
    script = tmp_path / "host.py"
    script.write_text(PY_CASES["FMPy | error path (k5 = -1 rejected)"] + "print('script done')\n")
    log = tmp_path / "memcheck.txt"
    run = _memcheck([sys.executable, str(script), str(fmu_path)], log, cwd=tmp_path,
                    env={**os.environ, "PYTHONMALLOC": "malloc"})
    errors, text = _reports(log)
    ours = [e for e in errors if FMU_LIB in e]
    invalid = [e for e in errors if not e.startswith(("Conditional jump", "Use of uninitialised"))]
    print(f"valgrind | FMPy error path, PYTHONMALLOC=malloc | {_summary(text)}; "
          f"{len(ours)} with a frame in {FMU_LIB}, {len(invalid)} invalid read/write/free")
    assert not ours, ours[0]
    assert not invalid, invalid[0]
    assert "script done" in run.stdout, run.stdout + run.stderr
    assert run.returncode in (0, 99), text[-4000:]      # 99: --error-exitcode, CPython's own reports


# -------------------------------------------- failures in words, UTF-8
@pytest.mark.parametrize("bad", [b"ecd\xff", b"ec\xc3", b"\xed\xa0\x80", b"\xc0\xaf", b"\x80eic"])
def test_set_string_rejects_invalid_utf8(raw_fmu, bad):
    """fmi2SetString with bytes that are not UTF-8 (a stray byte, a truncated sequence,
    an encoded surrogate, an overlong form, a lone continuation byte): fmi2Error naming
    the variable, nothing of the batch changed, the instance usable (issue 11 item 7)."""
    import ctypes
    from fmpy.fmi1 import FMICallException
    r = raw_fmu()
    f = r.fmu
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    vr = (ctypes.c_uint * 2)(r.vr["suspension"], r.vr["suspension"])
    batch = (ctypes.c_char_p * 2)(b"eic", bad)          # a good value first: not applied either
    n0 = len(r.messages)
    with pytest.raises(FMICallException) as exc:
        f.fmi2SetString(f.component, vr, 2, batch)
    assert exc.value.status == 3
    msg = " ".join(m for _, _, m in r.messages[n0:])
    assert "suspension" in msg and "not valid UTF-8" in msg
    assert f.getString([r.vr["suspension"]]) == [b"conventional"]
    f.setString([r.vr["suspension"]], ["eic"])           # valid UTF-8 still works
    assert f.getString([r.vr["suspension"]]) == [b"eic"]
    f.exitInitializationMode()


BUGGY_HOST = '''
import ctypes, math, sys
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
f = FMU2Slave(guid=md.guid, unzipDirectory=sys.argv[2], modelIdentifier="TruckCab", instanceName="buggy")
f.instantiate()
f.setupExperiment(startTime=0.0)
f.enterInitializationMode()
f.exitInitializationMode()
try:
    f.getReal([10])
    raise SystemExit("no error")
except FMICallException as e:
    print("status", e.status)
f.doStep(0.0, 0.001)
print("after", math.isfinite(f.getReal([10])[0]))
f.terminate()
f.freeInstance()
'''


def test_python_exception_becomes_fmi2error_with_its_text(fmu_path, tmp_path):
    """A slave method that raises (a bug, not a rejected value) gives fmi2Error with
    the exception's text in the log, and the instance stays usable."""
    d = tmp_path / "u"
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(d)
    src = d / "resources" / "truckcab_fmu.py"
    src.write_text(src.read_text() + '''

class BuggyTruckCab(TruckCab):
    armed = True

    def get_real(self, vrs):
        if BuggyTruckCab.armed:
            BuggyTruckCab.armed = False
            raise ZeroDivisionError("planted bug")
        return super().get_real(vrs)
''')
    script = tmp_path / "host.py"
    script.write_text(BUGGY_HOST)
    run = subprocess.run([sys.executable, str(script), str(fmu_path), str(d)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "status 3" in run.stdout and "after True" in run.stdout
    assert "ZeroDivisionError: planted bug" in run.stdout + run.stderr


@pytest.mark.parametrize("identifier", ["TruckCab", "RoadProfile"])
def test_linux_binary_is_the_bridge_only(fmu_path, identifier, tmp_path):
    """Every FMU the project builds ships the bridge as its whole linux64 binary and the
    recorded environment, not pythonfmu's export library; the binary is not linked
    against libpython."""
    path = Path(fmu_path).parent / f"{identifier}.fmu"
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        env = z.read("resources/python_environment.txt").decode()
        (tmp_path / "lib.so").write_bytes(z.read(f"binaries/linux64/{identifier}.so"))
    assert [n for n in names if n.startswith("binaries/linux64/")] == [f"binaries/linux64/{identifier}.so"]
    assert f"executable={sys.executable}" in env
    assert f"binaries/win64/{identifier}.dll" in names          # pythonfmu's own, unchanged
    readelf = shutil.which("readelf")
    if readelf:
        dyn = subprocess.run([readelf, "-d", str(tmp_path / "lib.so")], capture_output=True, text=True).stdout
        needed = [line for line in dyn.splitlines() if "(NEEDED)" in line]
        assert needed and not any("python" in line for line in needed), needed
