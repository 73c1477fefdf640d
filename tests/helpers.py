"""Helpers shared by several test files (no tests here).

A test file calls these, never another file's test functions: the FMI 2.0 and FMI 3.0
drop-in checks (tests/test_dropin.py, tests/test_fmi3.py) run the same cases through
``check_*``; the host tests (tests/test_hosts.py, tests/test_active.py) share the
"is this host usable here" probes and the ecos CSV reader.  tests/ is on sys.path (pytest
puts a rootdir-less test folder there), so a test file imports this as ``helpers``.
"""
import csv
import json
import os
import shutil
import stat
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from fmu_src import truckcab_model as tm
from harness.road import Bump

HERE = Path(__file__).resolve().parent
RUNS = 20                     # fresh processes per drop-in case
PARALLEL = 2                  # the machine has 2 cores
DT = 0.002
SPEED = 80 / 3.6
BARE = {"PATH": "/usr/bin:/bin"}          # env -i PATH=/usr/bin:/bin
OUTS = ["seat_az", "cab_defl_front"]
ROAD = [f"road_z_{i}" for i in range(1, 5)] + [f"road_v_{i}" for i in range(1, 5)]


# ------------------------------------------------------------ fresh processes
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


OUTPUTS_MARK = "OUTPUTS "


def printed_outputs(run):
    """The {name: array} a host script printed on its ``OUTPUTS {json}`` line (None if none)."""
    lines = [line for line in run.stdout.splitlines() if line.startswith(OUTPUTS_MARK)]
    assert len(lines) <= 1, run.stdout
    if not lines:
        return None
    return {k: np.asarray(v, dtype=float) for k, v in json.loads(lines[0][len(OUTPUTS_MARK):]).items()}


def assert_outputs_agree(got, want, rel, label=""):
    """The same names, the same lengths, and every value within rel of that output's peak in want."""
    assert got is not None and want is not None, label
    assert sorted(got) == sorted(want), (label, sorted(got), sorted(want))
    for k, w in want.items():
        g = got[k]
        assert g.shape == w.shape, (label, k, g.shape, w.shape)
        peak = np.max(np.abs(w))
        assert np.max(np.abs(g - w)) <= rel * peak, (label, k, float(np.max(np.abs(g - w))), float(peak))


# ----------------------------------------------------------- the plain C host
def bump(n_steps):
    """Axle inputs (z, v) of the 5 cm bump at 8 m, 80 km/h, n_steps + 1 samples DT apart."""
    t = DT * np.arange(n_steps + 1)
    return Bump(height=0.05, length=1.0, at=8.0).axle_inputs(SPEED, t, tm.axle_positions(tm.DEFAULTS))


def c_host_cmd(c_host, unzipped, model, tmp_path, steps=200, params=None, extra=()):
    """The C host over the bump road; writes inputs to tmp_path/in.txt, outputs to out.txt.
    The same options serve the FMI 2.0 and the FMI 3.0 host (--guid is the instantiation token)."""
    guid, vr = model
    z, v = bump(steps)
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


def check_c_host_exits_cleanly(c_host, unzipped, model, tmp_path, label, extra):
    """The C host (100 steps, env -i) in RUNS fresh processes: every one exits 0; with
    ``--fmu2 None`` (the second unzip folder) both copies computed the same thing."""
    extra = [str(unzipped[1]) if x is None else x for x in extra]
    cmd = c_host_cmd(c_host, unzipped, model, tmp_path, steps=100, extra=extra)
    runs = run_processes(cmd, env=BARE)
    assert_all_exit_zero(runs, label)
    if "--fmu2" in extra:
        out = np.loadtxt(tmp_path / "out.txt")
        assert np.array_equal(out[:, 1:3], out[:, 3:5])


# ------------------------------------------------------------------ valgrind
VALGRIND = shutil.which("valgrind")
needs_valgrind = pytest.mark.skipif(VALGRIND is None, reason="valgrind is not installed")


def memcheck(cmd, log, **kw):
    vg = [VALGRIND, "--error-exitcode=99", f"--suppressions={HERE / 'c_host' / 'valgrind.supp'}",
          f"--log-file={log}", "--num-callers=30"]
    return subprocess.run(vg + cmd, capture_output=True, text=True, timeout=900, **kw)


def memcheck_reports(log):
    """The memcheck log as one string per error report (the ==pid== prefixes removed), and the whole text."""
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


def memcheck_summary(text):
    lines = [line for line in text.splitlines() if "ERROR SUMMARY" in line]
    return lines[-1].split("== ", 1)[-1] if lines else "no summary"


def check_c_host_under_valgrind(c_host, unzipped, model, tmp_path, label):
    """The C host, no environment, 200 steps: memcheck finds nothing at all and the exit is 0."""
    cmd = c_host_cmd(c_host, unzipped, model, tmp_path, steps=200)
    log = tmp_path / "memcheck.txt"
    run = memcheck(cmd, log, env=BARE)
    errors, text = memcheck_reports(log)
    print(f"valgrind | {label} | {memcheck_summary(text)}")
    assert not errors, errors[0]
    assert run.returncode == 0, text[-4000:]


# ------------------------------------------------------ other FMI hosts here
def libcosimpy_or_skip():
    """Skip the test (with the reason) where libcosimpy cannot be imported or loaded."""
    try:
        from libcosimpy.CosimExecution import CosimExecution  # noqa: F401
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        log_output_level(CosimLogLevel.WARNING)
    except Exception as exc:  # ImportError, or the wheel's library failing to load
        pytest.skip(f"libcosimpy is not usable here: {exc}")


def ecospy_or_skip():
    """ecospy's binaries folder (ecos, proxyfmu made executable); skips the test where ecospy is unusable."""
    try:
        import ecospy
        from ecospy import lib  # noqa: F401  (loads libecosc.so: needs libtbb12)
    except Exception as exc:
        pytest.skip(f"ecospy is not usable here (it needs the Debian package libtbb12): {exc}")
    binaries = Path(ecospy.__file__).parent / "binaries"
    for name in ("ecos", "proxyfmu"):
        f = binaries / name
        if f.exists() and not os.access(f, os.X_OK):
            # the wheel installs its executables without the execute bit
            f.chmod(f.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return binaries


def host_available_or_skip(case):
    """Skip a host-script case whose host (named in the case) is not usable here."""
    if "libcosimpy" in case:
        libcosimpy_or_skip()
    if "ecospy" in case:
        ecospy_or_skip()


def road_truck_ssp(tmp_path, fmu_path, road_spec):
    """An SSP with RoadProfile.fmu (beside fmu_path) feeding TruckCab.fmu's eight road inputs."""
    conns = "".join(f'<ssd:Connection startElement="road" startConnector="{n}_{i}" endElement="truck" '
                    f'endConnector="{n}_{i}"/>' for n in ("road_z", "road_v") for i in range(1, 5))
    con = lambda kind: "".join(f'<ssd:Connector name="{n}_{i}" kind="{kind}"><ssc:Real/></ssd:Connector>'  # noqa
                               for n in ("road_z", "road_v") for i in range(1, 5))
    ssd = f'''<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" name="truckcab" version="1.0">
 <ssd:System name="truckcab">
  <ssd:Elements>
   <ssd:Component name="road" source="resources/RoadProfile.fmu"><ssd:Connectors>{con("output")}</ssd:Connectors>
    <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
     <ssv:ParameterSet version="1.0" name="case"><ssv:Parameters>
      <ssv:Parameter name="road"><ssv:String value="{road_spec}"/></ssv:Parameter>
     </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
   </ssd:Component>
   <ssd:Component name="truck" source="resources/TruckCab.fmu"><ssd:Connectors>{con("input")}</ssd:Connectors>
   </ssd:Component>
  </ssd:Elements>
  <ssd:Connections>{conns}</ssd:Connections>
 </ssd:System>
</ssd:SystemStructureDescription>'''
    path = tmp_path / "truckcab.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(fmu_path, "resources/TruckCab.fmu")
        z.write(Path(fmu_path).parent / "RoadProfile.fmu", "resources/RoadProfile.fmu")
    return path


def read_ecos_csv(path):
    """ecos's CSV as {column: array} for time and the REAL columns."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    head = [h.strip() for h in rows[0]]
    cols = {}
    for i, h in enumerate(head):
        if h == "time" or h.endswith("[REAL]"):
            cols[h] = np.array([float(r[i]) for r in rows[1:] if r])
    return cols


def check_ecos_command_line_exits_cleanly(fmu_path, tmp_path, label):
    """`ecos simulate` (C++, no Python) on the RoadProfile + TruckCab SSP, 0.1 s, under env -i,
    RUNS times: every process exits 0."""
    binaries = ecospy_or_skip()
    ssp = road_truck_ssp(tmp_path, fmu_path, "bump:height=0.05,length=1,at=8")
    cmd = [str(binaries / "ecos"), "simulate", "--path", str(ssp), "--stopTime", "0.1", "--stepSize", str(DT),
           "--parameterSet", "case", "-l", "warn", "--noCsv"]
    # TMPDIR: ecos unpacks the SSP into $TMPDIR/ecos_ssp_<uuid> and never removes it
    runs = run_processes(cmd, env=dict(BARE, TMPDIR=str(tmp_path)), cwd=tmp_path)
    assert_all_exit_zero(runs, label)


# ------------------------------------------- the active SSP in the ecos executable
HOST_STEP, HOST_N = 0.002, 400
HOST_OUTS = ["seat_az", "cab_defl_front", "cab_defl_rate_rear"]


def active_host_case(fmu_path, tmp_path, law, cparams):
    """The active SSP (paper road, seed 2) written beside tmp_path/active.ssp: (path, its case, truck parameters)."""
    from harness.active import ssp
    cases = {"case": ssp.case(law, cparams, road="paper", seed=2)}
    path = ssp.write_ssp(tmp_path / "active.ssp", cases, fmu=fmu_path)
    c = cases["case"]
    truck = ssp.master_arguments(c)["params"]
    return path, c, truck


def fmpy_master(fmu_path, c, truck, law, cparams, sample):
    """The project's own master (harness.active over FMPy) on the case: {component: {output: array}}."""
    from fmu_src import cab_control as cc
    from harness import active
    with active.system(law, cparams, truck, road_params=c["road"], fmu=fmu_path) as s:
        return s.run(HOST_STEP, HOST_N, record={"truck": HOST_OUTS, "controller": list(cc.FORCES)}, sample=sample)


def check_active_ssp_in_the_ecos_command_line(fmu_path, tmp_path):
    """The C++ ecos executable loads the active SSP (LQR; host environment from harness.hosts);
    its CSV has six decimals, so the match with the FMPy master is to that precision."""
    from harness import hosts
    binaries = ecospy_or_skip()
    law, cparams = "lqr", {}
    path, c, truck = active_host_case(fmu_path, tmp_path, law, cparams)
    ref = fmpy_master(fmu_path, c, truck, law, cparams, "transfer")
    cmd = [str(binaries / "ecos"), "simulate", "--path", str(path), "--stopTime", str(HOST_N * HOST_STEP),
           "--stepSize", str(HOST_STEP), "--parameterSet", "case", "-l", "warn"]
    run = subprocess.run(cmd, cwd=tmp_path, env=dict(hosts.host_environment(), TMPDIR=str(tmp_path)),
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    res = read_ecos_csv(tmp_path / "active.csv")
    k = np.rint(res["time"] / HOST_STEP).astype(int)
    for comp, o in [("truck", "seat_az"), ("truck", "cab_defl_front"), ("controller", "cab_force_front")]:
        got, want = res[f"{comp}::{o}[REAL]"], ref[comp][o][k]
        assert np.max(np.abs(got - want)) <= 1e-6 * np.abs(want).max() + 6e-7, o


# ----------------------------------------------------------- FMPy, log captured
class RawFMU:
    """fmpy's FMU2Slave with the log captured, for tests of FMI behaviour."""

    def __init__(self, fmu_path, name="raw"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from harness.simulate import fmi2_callbacks
        self.md = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(str(fmu_path))
        self.messages = []
        self._cb = fmi2_callbacks(self.messages)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self._cb)

    def setup(self, params=None, strings=None, booleans=None, inputs=None):
        f = self.fmu
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        for k, val in (strings or {}).items():
            f.setString([self.vr[k]], [val])
        for k, val in (booleans or {}).items():
            f.setBoolean([self.vr[k]], [val])
        if params:
            f.setReal([self.vr[k] for k in params], list(params.values()))
        if inputs:
            f.setReal([self.vr[k] for k in inputs], list(inputs.values()))
        f.exitInitializationMode()

    def set(self, **values):
        self.fmu.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, *names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def close(self):
        from fmpy.fmi1 import FMICallException
        try:
            self.fmu.terminate()        # refused (fmi2Error) in the states the standard does not allow it in
        except FMICallException:
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


# ------------------------------------------------- Python host scripts (FMI 2.0)
# Each is run as `python host.py FMU`; the ones that compute something print it on one
# line, `OUTPUTS {json}` (printed_outputs reads it), so that runs can be compared.
PY_CASES = {
    "FMPy | simulate_fmu": '''
import json, sys
import numpy as np
from fmpy import read_model_description, simulate_fmu
inputs = [v.name for v in read_model_description(sys.argv[1]).modelVariables if v.causality == "input"]
signal = np.zeros(2, dtype=[("time", float)] + [(n, float) for n in inputs])
signal["time"] = [0.0, 0.1]
signal["road_z_1"] = [0.0, 0.01]            # the front axle's road rises 1 cm in 0.1 s
signal["road_v_1"] = 0.1
r = simulate_fmu(sys.argv[1], stop_time=0.1, output_interval=0.01, input=signal)
assert len(r) == 11
print("OUTPUTS", json.dumps({n: r[n].tolist() for n in ("seat_az", "cab_defl_front")}))
''',
    "FMPy | FMU2Slave, two instances": '''
import json, sys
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
seat = {"a": [], "b": []}
for k in range(50):
    for key, f in zip(seat, out):
        f.setReal([vr["road_z_1"], vr["road_v_1"]], [0.01, 0.0])
        f.doStep(k * 0.002, 0.002)
        seat[key].append(f.getReal([vr["seat_az"]])[0])
a, b = (f.getReal([vr["seat_az"]])[0] for f in out)
assert a != b
for f in out:
    f.terminate()
    f.freeInstance()
print("OUTPUTS", json.dumps(seat))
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
import json, sys
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
try:
    simulate_fmu(sys.argv[1], stop_time=0.1, output_interval=0.01, start_values={"k5": -1.0})
except FMICallException as e:
    assert e.status == 3
    print("OUTPUTS", json.dumps({"status": [e.status]}))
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
import json, sys
from ecospy.EcosSimulation import EcosSimulation
from ecospy.EcosSimulationStructure import EcosSimulationStructure
ss = EcosSimulationStructure()
ss.add_model("truck", sys.argv[1])
seat = []
with EcosSimulation(structure=ss, step_size=0.002) as sim:
    sim.init()
    for _ in range(50):
        sim.set_real("truck::road_z_1", 0.01)
        sim.step()
        seat.append(sim.get_real("truck::seat_az"))
    sim.terminate()
print("OUTPUTS", json.dumps({"seat_az": seat}))
''',
    "proxyfmu (from ecospy) | 50 steps": '''
import json, sys
from ecospy.EcosSimulation import EcosSimulation
from ecospy.EcosSimulationStructure import EcosSimulationStructure
ss = EcosSimulationStructure()
ss.add_model("truck", "proxyfmu://localhost?file=" + sys.argv[1])
seat = []
with EcosSimulation(structure=ss, step_size=0.002) as sim:
    sim.init()
    for _ in range(50):
        sim.set_real("truck::road_z_1", 0.01)
        sim.step()
        seat.append(sim.get_real("truck::seat_az"))
    k5 = sim.get_real("truck::k5")
    sim.terminate()
assert k5 == 116e3, k5          # the child process did load the FMU
print("OUTPUTS", json.dumps({"seat_az": seat, "k5": [k5]}))
''',
}
