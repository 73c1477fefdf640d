"""The native TruckCab.fmu (dist/native/, FMI 2.0 and 3.0; issue 27 part B): the packaging, FMPy,
equality with the Python TruckCab.fmu, FMI 3.0 = FMI 2.0, FMU state, the plain C host (Linux, and
win64 under wine), valgrind, fresh processes under env -i, the sources compiled alone, the harness.

The native FMUs come from the session's build (conftest's fmu_path: harness.build.build builds
them beside TruckCab.fmu, in native/).  Equality with the Python FMU here: a modest number of
parameter sets through FMPy (all three mounts, both cab_fore_aft structures, nonlinear springs and
dampers, road_front_only, a variable-step run); the issue's 200+ random sets over the declared
ranges are PART A's core test (tests/test_native_core.py, the C core against the Python Stepper).
"""
import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    BARE,
    RUNS,
    assert_all_exit_zero,
    memcheck,
    memcheck_reports,
    memcheck_summary,
    needs_valgrind,
    run_processes,
)

from fmu_src import truckcab_model as tm
from harness import native
from harness.road import Bump, road_from_spec

HERE = Path(__file__).resolve().parent
C_HOSTS = HERE / "c_host"
OUTPUTS = list(tm.OUTPUT_NAMES)
ROAD_Z = [f"road_z_{i}" for i in range(1, 5)]
ROAD_V = [f"road_v_{i}" for i in range(1, 5)]
INPUTS = ROAD_Z + ROAD_V + ["cab_force_front", "cab_force_rear"]
SPEED = 80 / 3.6


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="session")
def native2(fmu_path):
    return fmu_path.parent / "native" / "TruckCab.fmu"


@pytest.fixture(scope="session")
def native3(fmu_path):
    return fmu_path.parent / "native" / "fmi3" / "TruckCab.fmu"


@pytest.fixture(scope="session")
def fmu3_path(fmu_path):
    return fmu_path.parent / "fmi3" / "TruckCab.fmu"


def _unzip(fmu, dest):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


@pytest.fixture(scope="session")
def unzipped_native(native2, native3, tmp_path_factory):
    return {2: _unzip(native2, tmp_path_factory.mktemp("native2")),
            3: _unzip(native3, tmp_path_factory.mktemp("native3"))}


def _md(path):
    from fmpy import read_model_description
    return read_model_description(str(path))


# ------------------------------------------------------------------ a driver on FMPy
class Driver:
    """One FMU (FMI 2.0 or 3.0) through FMPy's FMU2Slave / FMU3Slave, messages captured."""

    def __init__(self, path, name="drv"):
        from fmpy import extract
        self.md = _md(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(str(path))
        self.messages = []
        self.v3 = self.md.fmiVersion.startswith("3")
        ident = self.md.coSimulation.modelIdentifier
        if self.v3:
            from fmpy.fmi3 import FMU3Slave
            self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=ident, instanceName=name)
            self.fmu.instantiate(logMessage=self._log3)
        else:
            from fmpy.fmi2 import FMU2Slave

            from harness.simulate import fmi2_callbacks
            self._cb = fmi2_callbacks(self.messages)
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=ident, instanceName=name)
            self.fmu.instantiate(callbacks=self._cb)

    def _log3(self, env, status, category, message):
        self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

    def errors(self):
        return [m[-1] for m in self.messages if m[0] >= 3]

    def set_real(self, names, values):
        vrs = [self.vr[n] for n in names]
        (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)(vrs, list(map(float, values)))

    def get_real(self, names):
        vrs = [self.vr[n] for n in names]
        return np.array((self.fmu.getFloat64 if self.v3 else self.fmu.getReal)(vrs))

    def enter(self):
        if self.v3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()

    def start(self, params=None, strings=None, booleans=None, inputs=None):
        self.enter()
        for k, val in (strings or {}).items():
            self.fmu.setString([self.vr[k]], [val])
        for k, val in (booleans or {}).items():
            self.fmu.setBoolean([self.vr[k]], [val])
        if params:
            self.set_real(list(params), list(params.values()))
        if inputs:
            self.set_real(list(inputs), list(inputs.values()))
        self.fmu.exitInitializationMode()

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def run(self, u, dts, names=INPUTS, t0=0.0):
        """u: (n, len(names)) inputs per step, dts: (n,) step sizes; the outputs after each step."""
        y = np.empty((len(dts), len(OUTPUTS)))
        t = t0
        for k, h in enumerate(dts):
            self.set_real(names, u[k])
            self.step(t, h)
            t += h
            y[k] = self.get_real(OUTPUTS)
        return y

    def close(self):
        from fmpy.fmi1 import FMICallException
        try:
            self.fmu.terminate()        # refused in the states the standard does not allow it in
        except FMICallException:
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def _road(kind, params, dts, seed=0):
    """(n, 10) inputs: road z, v under the four axles (+ zero actuator forces) at the step starts."""
    t = np.concatenate([[0.0], np.cumsum(dts)[:-1]])
    speed = params.get("speed", tm.DEFAULTS["speed"])
    road = Bump(height=0.05, length=1.0, at=8.0) if kind == "bump" else road_from_spec("iso8608:C", speed, seed=seed)
    z, v = road.axle_inputs(speed, t, tm.axle_positions({**tm.DEFAULTS, **params}))
    return np.hstack([z, v, np.zeros((len(t), 2))])


def _peak_error(got, want, floor=1e-12):
    """Worst |got - want| over each output's peak of |want| (the peak floored: an output that is
    zero throughout compares in absolute terms); returns (worst relative error, its output)."""
    peak = np.maximum(np.abs(want).max(axis=0), floor)
    rel = np.abs(got - want).max(axis=0) / peak
    k = int(np.argmax(rel))
    return float(rel[k]), OUTPUTS[k]


def _random_case(rng, suspension, fore_aft, nonlinear, front_only):
    """A parameter set around the defaults (each factor log-uniform in [1/2, 2], within the declared
    range), valid for the mount type: strings, booleans and reals."""
    p = {}
    for par in tm.PARAMS:
        if par.name.startswith(("kq", "kc", "cn")):
            continue
        if par.default == 0.0:
            continue
        val = par.default * float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
        p[par.name] = float(np.clip(val, par.lower, par.upper))
    if nonlinear:
        p.update(kq5=float(rng.uniform(1e5, 1e6)), kc6=float(rng.uniform(1e6, 1e7)), cn5=float(rng.uniform(1e3, 1e4)))
    return p, {"suspension": suspension, "cab_fore_aft": fore_aft}, {"road_front_only": front_only}


CASES = [  # suspension, cab_fore_aft, nonlinear, road_front_only, road, steps
    ("conventional", "mount_plane", False, False, "random", "fixed"),
    ("eic", "tractor_cg", False, False, "bump", "fixed"),
    ("ecd", "mount_plane", False, True, "random", "fixed"),
    ("conventional", "tractor_cg", True, False, "bump", "fixed"),
    ("conventional", "mount_plane", True, True, "random", "variable"),
    ("ecd", "tractor_cg", False, False, "random", "variable"),
]


def _dts(kind, rng, duration=1.5):
    """Step sizes over ``duration`` s (the bump at 8 m then passes every axle at 80 km/h): one size
    from 1e-4 to 1e-2 s, or every step its own size (log-uniform over that range)."""
    if kind == "fixed":
        h = float(rng.choice([1e-4, 1e-3, 2e-3, 1e-2]))
        return np.full(round(duration / h), h)
    dts = np.exp(rng.uniform(np.log(1e-4), np.log(1e-2), int(duration / 1e-4)))
    return dts[:int(np.searchsorted(np.cumsum(dts), duration)) + 1]


# ------------------------------------------------------------------ packaging
@pytest.mark.parametrize("fmi", [2, 3])
def test_model_description_is_the_python_fmus_with_what_differs(fmu_path, fmu3_path, native2, native3, fmi):
    from fmpy.validation import validate_fmu
    nat, py = (native2, fmu_path) if fmi == 2 else (native3, fmu3_path)
    assert validate_fmu(str(nat)) == []
    a, b = _md(nat), _md(py)

    def table(md):
        return [(v.name, v.valueReference, v.causality, v.variability, v.type, v.unit, v.min, v.max, v.start,
                 v.description) for v in md.modelVariables]
    assert table(a) == table(b)
    assert len([v for v in a.modelVariables if v.causality == "output"]) == len(OUTPUTS)
    assert [(u.variable.name, [d.name for d in (u.dependencies or [])]) for u in a.outputs] == \
           [(u.variable.name, [d.name for d in (u.dependencies or [])]) for u in b.outputs]
    assert [u.variable.name for u in a.initialUnknowns] == [u.variable.name for u in b.initialUnknowns]
    cs = a.coSimulation
    assert not cs.needsExecutionTool and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canHandleVariableCommunicationStepSize and cs.modelIdentifier == "TruckCab"
    assert a.guid != b.guid and a.defaultExperiment.stepSize == b.defaultExperiment.stepSize
    with zipfile.ZipFile(nat) as z:
        xml = z.read("modelDescription.xml").decode()
        names = z.namelist()
    c_files = sorted(n.split("/", 1)[1] for n in names if n.startswith("sources/") and n.endswith(".c"))
    if fmi == 2:
        listed = re.findall(r'<File name="([^"]+)"', xml)
    else:
        with zipfile.ZipFile(nat) as z:
            listed = re.findall(r'<SourceFile name="([^"]+)"', z.read("sources/buildDescription.xml").decode())
    assert sorted(listed) == c_files and ("fmi2_native.c" if fmi == 2 else "fmi3_native.c") in listed


@pytest.mark.parametrize("fmi", [2, 3])
def test_layout_documentation_and_cross_check_files(native2, native3, fmi):
    nat = native2 if fmi == 2 else native3
    linux, win = native.PLATFORMS[fmi]
    with zipfile.ZipFile(nat) as z:
        names = set(z.namelist())
        doc = z.read("documentation/index.html").decode()
    assert f"binaries/{linux}/TruckCab.so" in names
    if native.mingw():
        assert f"binaries/{win}/TruckCab.dll" in names
    assert {"sources/fmu_guid.h", "sources/fmi_native_common.h", "sources/tc_model.h"} <= names
    assert not any(n.startswith("resources/") and n.endswith(".py") for n in names)     # no Python model
    assert "Nothing but the C runtime" in doc and "seat_az" in doc
    assert {"extra/TruckCab_in.csv", "extra/TruckCab_ref.csv", "extra/TruckCab_ref.opt"} <= names
    for f in ("TruckCab_in.csv", "TruckCab_ref.csv", "TruckCab_ref.opt"):
        assert (nat.parent / f).is_file()


@pytest.mark.parametrize("fmi", [2, 3])
def test_binaries_need_only_the_c_runtime(unzipped_native, fmi):
    linux, win = native.PLATFORMS[fmi]
    so = unzipped_native[fmi] / "binaries" / linux / "TruckCab.so"
    versions = sorted(set(native.build.elf_glibc_versions(so).values()))
    print(f"native FMI {fmi}.0 linux: NEEDED {native.build.elf_needed(so)}, glibc versions {versions}")
    assert native.linux_problems(so) == []
    assert set(native.build.elf_needed(so)) <= {"libc.so.6", "libm.so.6"}
    assert versions and max(versions) <= (2, 17)
    dll = unzipped_native[fmi] / "binaries" / win / "TruckCab.dll"
    if not dll.exists():
        pytest.skip(f"{native.MINGW} is not installed: no Windows binary was built")
    imports = native.dll_imports(dll)
    print(f"native FMI {fmi}.0 win: imports {imports}")
    assert imports and {i.lower() for i in imports} <= {"kernel32.dll", "msvcrt.dll"}


# ------------------------------------------------------------------ equality
@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(map(str, c)))
def test_equals_the_python_fmu_through_fmpy(fmu_path, native2, case):
    suspension, fore_aft, nonlinear, front_only, road, steps = case
    rng = np.random.default_rng(CASES.index(case))
    params, strings, booleans = _random_case(rng, suspension, fore_aft, nonlinear, front_only)
    dts = _dts(steps, rng)
    u = _road(road, params, dts, seed=int(rng.integers(1000)))
    u[:, 8:] = rng.normal(0.0, 300.0, (len(dts), 2))                  # actuator forces too
    ys = []
    for path in (fmu_path, native2):
        d = Driver(path)
        try:
            d.start(params, strings, booleans, inputs=dict(zip(INPUTS, u[0])))
            ys.append(d.run(u, dts))
        finally:
            d.close()
    err, worst = _peak_error(ys[1], ys[0])
    print(f"native-vs-python | {case} | worst {worst} {err:.2e} of its peak")
    assert err <= 1e-9, (worst, err)


@pytest.mark.parametrize("road", ["bump", "random"])
def test_fmi3_native_equals_fmi2_native(native2, native3, road):
    rng = np.random.default_rng(7)
    params, strings, booleans = _random_case(rng, "eic", "tractor_cg", False, road == "bump")
    dts = _dts("variable", rng, 1.0)
    u = _road(road, params, dts)
    ys = []
    for path in (native2, native3):
        d = Driver(path)
        try:
            d.start(params, strings, booleans)
            ys.append(d.run(u, dts))
        finally:
            d.close()
    err, worst = _peak_error(ys[1], ys[0])
    assert err <= 1e-12, (worst, err)


# ------------------------------------------------------------------ initialization mode (issue 32)
@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("suspension", tm.SUSPENSION_TYPES)
@pytest.mark.parametrize("fore_aft", tm.STRUCTURES["cab_fore_aft"])
def test_outputs_in_initialization_mode_are_the_first_steps_start(native2, native3, fmi, suspension, fore_aft):
    d = Driver(native2 if fmi == 2 else native3)
    try:
        d.enter()
        d.fmu.setString([d.vr["suspension"], d.vr["cab_fore_aft"]], [suspension, fore_aft])
        before = d.get_real(OUTPUTS)
        assert np.all(np.isfinite(before))
        inputs = {"road_z_1": 0.01, "road_z_2": -0.005, "cab_force_front": 200.0}
        d.set_real(list(inputs), list(inputs.values()))
        d.set_real(["k5"], [1.3e5])
        during = d.get_real(OUTPUTS)
        assert np.all(np.isfinite(during)) and not np.array_equal(during, before)   # they follow the sets
        d.fmu.exitInitializationMode()
        after = d.get_real(OUTPUTS)
        assert np.allclose(during, after, rtol=1e-12, atol=1e-12 * np.abs(after).max())
        assert not d.errors()
    finally:
        d.close()


# ------------------------------------------------------------------ state
@pytest.mark.parametrize("fmi", [2, 3])
def test_state_round_trips_mid_run(native2, native3, fmi):
    d = Driver(native2 if fmi == 2 else native3)
    try:
        params, strings, booleans = _random_case(np.random.default_rng(3), "conventional", "mount_plane", True, True)
        d.start(params, strings, booleans)
        dts = _dts("variable", np.random.default_rng(4), 1.0)[:300]
        u = _road("random", params, dts)
        d.run(u[:100], dts[:100])
        t_mid = float(dts[:100].sum())
        state = d.fmu.getFMUState() if d.v3 else d.fmu.getFMUstate()
        ser = d.fmu.serializeFMUState(state) if d.v3 else d.fmu.serializeFMUstate(state)
        assert len(ser) > 100
        first = d.run(u[100:], dts[100:], t0=t_mid)
        (d.fmu.setFMUState if d.v3 else d.fmu.setFMUstate)(state)
        again = d.run(u[100:], dts[100:], t0=t_mid)
        assert np.array_equal(first, again)
        back = d.fmu.deserializeFMUState(ser) if d.v3 else d.fmu.deSerializeFMUstate(ser)
        (d.fmu.setFMUState if d.v3 else d.fmu.setFMUstate)(back)
        assert np.array_equal(d.run(u[100:], dts[100:], t0=t_mid), first)
        (d.fmu.freeFMUState if d.v3 else d.fmu.freeFMUstate)(state)
        (d.fmu.freeFMUState if d.v3 else d.fmu.freeFMUstate)(back)
    finally:
        d.close()
    other = Driver(native2 if fmi == 2 else native3, name="other")      # a state of one instance in another
    try:
        back = other.fmu.deserializeFMUState(ser) if other.v3 else other.fmu.deSerializeFMUstate(ser)
        (other.fmu.setFMUState if other.v3 else other.fmu.setFMUstate)(back)
        assert np.array_equal(other.run(u[100:], dts[100:], t0=t_mid), first)
    finally:
        other.close()


# ------------------------------------------------------------------ bad input (issue 29 section 1)
@pytest.mark.parametrize("fmi", [2, 3])
def test_bad_values_are_refused_naming_the_variable_and_nothing_changes(native2, native3, fmi):
    from fmpy.fmi1 import FMICallException
    d = Driver(native2 if fmi == 2 else native3)
    try:
        d.start()
        y0 = d.get_real(OUTPUTS)
        for names, values, words in [(["k5", "m_s"], [1.2e5, 1e20], ["m_s", "100000"]),
                                     (["road_z_1"], [float("nan")], ["road_z_1", "not finite"]),
                                     (["seat_az"], [1.0], ["seat_az", "output"]),
                                     (["max_substep"], [1e-3], ["max_substep", "fixed"])]:
            n0 = len(d.messages)
            with pytest.raises(FMICallException):
                d.set_real(names, values)
            msgs = [m[-1] for m in d.messages[n0:] if m[0] >= 3]
            assert len(msgs) == 1 and all(w in msgs[0] for w in words), msgs
        assert d.get_real(["k5"])[0] == tm.DEFAULTS["k5"]                        # the batch changed nothing
        with pytest.raises(FMICallException):
            d.fmu.setString([d.vr["suspension"]], ["eic"])                      # fixed after initialization
        assert np.array_equal(d.get_real(OUTPUTS), y0)
        with pytest.raises(FMICallException):
            d.step(0.5, 0.01)                                                   # not the FMU's time
        assert any("t = 0.5" in m for m in d.errors())
    finally:
        d.close()


def _raw_lib(unzipped, fmi):
    import ctypes
    linux = native.PLATFORMS[fmi][0]
    return ctypes.CDLL(str(unzipped[fmi] / "binaries" / linux / "TruckCab.so"))


def test_fmi3_null_pointers_lengths_token_and_states(unzipped_native):
    """Every pointer, length, value reference and the token checked (no crash), FMI 3.0."""
    import ctypes as C
    lib = _raw_lib(unzipped_native, 3)
    msgs = []
    LOG = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p, C.c_char_p)
    log = LOG(lambda env, st, cat, m: msgs.append((st, m.decode())))
    lib.fmi3InstantiateCoSimulation.restype = C.c_void_p
    lib.fmi3InstantiateCoSimulation.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, C.c_bool, C.c_bool, C.c_bool,
                                                C.c_bool, C.c_void_p, C.c_size_t, C.c_void_p, LOG, C.c_void_p]
    token = _guid(unzipped_native, 3)
    for bad in (b"{wrong}", None):
        assert not lib.fmi3InstantiateCoSimulation(b"x", bad, b"/r/", 0, 0, 0, 0, None, 0, None, log, None)
    assert token in msgs[0][1] and "{wrong}" in msgs[0][1], msgs[0]
    inst = lib.fmi3InstantiateCoSimulation(b"x", token.encode(), b"/r/", 0, 0, 0, 0, None, 0, None, log, None)
    assert inst
    inst = C.c_void_p(inst)
    get = lib.fmi3GetFloat64
    get.argtypes = [C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p, C.c_size_t]
    vr = (C.c_uint * 2)(10, 11)
    val = (C.c_double * 2)()
    n0 = len(msgs)
    assert get(inst, None, 2, val, 2) == 3 and get(inst, vr, 2, None, 2) == 3    # NULL arrays: fmi3Error
    assert get(inst, vr, 2, val, 1) == 3                                         # nValues != nValueReferences
    vr_bad = (C.c_uint * 1)(99999)
    assert get(inst, vr_bad, 1, val, 1) == 3
    assert get(inst, vr, 2, val, 2) == 0 and all(np.isfinite(val))               # Instantiated: outputs readable
    assert len(msgs) - n0 == 4 and "99999" in msgs[-1][1]
    ds = lib.fmi3DoStep
    ds.argtypes = [C.c_void_p, C.c_double, C.c_double, C.c_bool, C.c_void_p, C.c_void_p, C.c_void_p, C.c_void_p]
    assert ds(inst, 0.0, 0.01, 1, None, None, None, None) == 3
    assert "not allowed in state Instantiated" in msgs[-1][1]
    lib.fmi3EnterInitializationMode.argtypes = [C.c_void_p, C.c_bool, C.c_double, C.c_double, C.c_bool, C.c_double]
    assert lib.fmi3EnterInitializationMode(inst, 0, 0.0, float("nan"), 0, 0.0) == 3
    assert lib.fmi3EnterInitializationMode(inst, 0, 0.0, 0.0, 0, 0.0) == 0
    lib.fmi3ExitInitializationMode.argtypes = [C.c_void_p]
    assert lib.fmi3ExitInitializationMode(inst) == 0
    b = C.c_bool()
    t = C.c_double()
    assert ds(inst, 0.0, 0.01, 1, None, C.byref(b), C.byref(b), C.byref(t)) == 3       # NULL out-argument
    for h in (0.0, -1e-3, float("inf"), float("nan")):
        assert ds(inst, 0.0, h, 1, C.byref(b), C.byref(b), C.byref(b), C.byref(t)) == 3
    assert ds(inst, 0.0, 0.01, 1, C.byref(b), C.byref(b), C.byref(b), C.byref(t)) == 0 and t.value == 0.01
    lib.fmi3GetFMUState.argtypes = [C.c_void_p, C.c_void_p]
    assert lib.fmi3GetFMUState(inst, None) == 3
    lib.fmi3DeserializeFMUState.argtypes = [C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p]
    junk = (C.c_ubyte * 64)()
    st = C.c_void_p()
    assert lib.fmi3DeserializeFMUState(inst, junk, 64, C.byref(st)) == 3 and not st.value
    lib.fmi3FreeInstance.argtypes = [C.c_void_p]
    lib.fmi3FreeInstance(inst)


def test_fmi2_guid_mismatch_names_both(unzipped_native):
    import ctypes as C

    from harness.simulate import fmi2_callbacks
    lib = _raw_lib(unzipped_native, 2)
    msgs = []
    cb = fmi2_callbacks(msgs)
    lib.fmi2Instantiate.restype = C.c_void_p
    lib.fmi2Instantiate.argtypes = [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.c_void_p, C.c_int, C.c_int]
    assert not lib.fmi2Instantiate(b"x", 1, b"{not-it}", b"file:///r", C.byref(cb), 0, 0)
    assert not lib.fmi2Instantiate(b"x", 1, None, b"file:///r", C.byref(cb), 0, 0)
    guid = _guid(unzipped_native, 2)
    texts = [m[2] for m in msgs]
    assert len(texts) == 2 and all(guid in m for m in texts) and "{not-it}" in texts[0], texts
    assert all(m[0] == 3 for m in msgs)


# ------------------------------------------------------------------ the plain C host
@pytest.fixture(scope="session")
def native_host(build_c_host):
    return build_c_host("native_host.c")


def _host_cmd(host, lib, fmi, guid, tmp_path, road="bump", steps=400, dt=0.002, extra=(), prefix=""):
    """native_host over a road (inputs written into tmp_path), all outputs to out.txt."""
    dts = np.full(steps, dt)
    u = _road(road, {}, dts)[:, :8]
    np.savetxt(tmp_path / f"{prefix}in.txt", u, fmt="%.17g")
    vr = {n: i for i, n in enumerate(INPUTS)}
    out_vr = [10 + k for k in range(len(OUTPUTS))]
    cmd = [str(host), "--fmi", str(fmi), "--lib", str(lib), "--guid", guid, "--steps", str(steps), "--dt", repr(dt),
           "--inputs", str(tmp_path / f"{prefix}in.txt"), "--out", str(tmp_path / f"{prefix}out.txt")]
    for n in INPUTS[:8]:
        cmd += ["--input", str(vr[n])]
    for o in out_vr:
        cmd += ["--output", str(o)]
    return cmd + list(extra)


def _guid(unzipped, fmi):
    key = "guid" if fmi == 2 else "instantiationToken"
    return re.search(rf'{key}="([^"]+)"', (unzipped[fmi] / "modelDescription.xml").read_text()).group(1)


def _so(unzipped, fmi):
    return unzipped[fmi] / "binaries" / native.PLATFORMS[fmi][0] / "TruckCab.so"


@pytest.mark.parametrize("fmi", [2, 3])
def test_c_host_equals_fmpy_and_restores_a_serialized_state_in_another_instance(native_host, unzipped_native,
                                                                               native2, native3, tmp_path, fmi):
    cmd = _host_cmd(native_host, _so(unzipped_native, fmi), fmi, _guid(unzipped_native, fmi), tmp_path,
                    extra=["--state-at", "199", "--string", "51=ecd"])
    run = subprocess.run(cmd, capture_output=True, text=True, check=False, env=BARE)
    assert run.returncode == 0, run.stderr
    out = np.loadtxt(tmp_path / "out.txt")
    assert out.shape == (600, 1 + len(OUTPUTS))
    assert np.array_equal(out[400:], out[200:400])          # the second instance continues bit for bit
    d = Driver(native2 if fmi == 2 else native3)
    try:
        d.start(strings={"suspension": "ecd"})
        dts = np.full(400, 0.002)
        want = d.run(np.hstack([_road("bump", {}, dts)[:, :8], np.zeros((400, 2))]), dts)
    finally:
        d.close()
    assert np.array_equal(out[:400, 1:], want)


@pytest.mark.parametrize("mounts", ["linear", "nonlinear"])
def test_a_few_outputs_read_are_the_bits_of_all_outputs_read(native_host, unzipped_native, tmp_path, mounts):
    """After a fast step the native FMU computes only the outputs a host reads (each its own row of
    the step's map, summed in the same order): a few read in another order, or one alone, must be
    the same bits as all 41 read."""
    so, guid = _so(unzipped_native, 2), _guid(unzipped_native, 2)
    kq5 = 10 + len(OUTPUTS) + 4 + [p.name for p in tm.PARAMS].index("kq5")   # inputs, outputs, 4 choices, params
    extra = [] if mounts == "linear" else ["--param", f"{kq5}=2e6"]
    full = _host_cmd(native_host, so, 2, guid, tmp_path, road="random", extra=extra)
    run = subprocess.run(full, capture_output=True, text=True, env=BARE)
    assert run.returncode == 0, run.stderr
    all_out = np.loadtxt(tmp_path / "out.txt")
    base = full[:full.index("--output")]
    for name, picked in (("few", ["cab_defl_rear", "seat_az", "tractor_pitch", "seat_ax"]), ("one", ["cab_z"])):
        cmd = base + sum((["--output", str(10 + OUTPUTS.index(n))] for n in picked), []) + extra
        cmd[cmd.index("--out") + 1] = str(tmp_path / f"{name}.txt")
        run = subprocess.run(cmd, capture_output=True, text=True, env=BARE)
        assert run.returncode == 0, run.stderr
        got = np.loadtxt(tmp_path / f"{name}.txt", ndmin=2)
        assert np.array_equal(got[:, 1:], all_out[:, [1 + OUTPUTS.index(n) for n in picked]]), name


@pytest.mark.slow
@pytest.mark.parametrize("fmi", [2, 3])
def test_c_host_fresh_processes_without_environment_exit_zero(native_host, unzipped_native, tmp_path, fmi):
    cmd = _host_cmd(native_host, _so(unzipped_native, fmi), fmi, _guid(unzipped_native, fmi), tmp_path, steps=100)
    assert_all_exit_zero(run_processes(cmd, n=RUNS, env=BARE), f"native FMI {fmi}.0 C host, env -i")


@pytest.mark.slow
@needs_valgrind
@pytest.mark.parametrize("fmi", [2, 3])
def test_c_host_under_valgrind(native_host, unzipped_native, tmp_path, fmi):
    cmd = _host_cmd(native_host, _so(unzipped_native, fmi), fmi, _guid(unzipped_native, fmi), tmp_path, steps=200,
                    extra=["--state-at", "99", "--string", "51=conventional", "--param", "103=2e5",
                           "--bool", "53=1"])
    log = tmp_path / "memcheck.txt"
    run = memcheck(cmd, log, env=BARE)
    errors, text = memcheck_reports(log)
    print(f"valgrind | native FMI {fmi}.0 | {memcheck_summary(text)}")
    assert not errors, errors[0]
    assert "definitely lost: 0" in text or "no leaks are possible" in text, text[-2000:]
    assert run.returncode == 0, text[-4000:]


@pytest.mark.slow
@pytest.mark.parametrize("fmi", [2, 3])
def test_sources_from_the_unzipped_fmu_compile_alone(native_host, unzipped_native, tmp_path, fmi):
    """What a host on another platform does: the C files the model description lists, the FMI headers, cc."""
    import fmpy
    src = unzipped_native[fmi] / "sources"
    xml = (unzipped_native[fmi] / "modelDescription.xml").read_text() if fmi == 2 else \
        (src / "buildDescription.xml").read_text()
    files = re.findall(r'<(?:File|SourceFile) name="([^"]+)"', xml)
    if fmi == 3:       # no fused multiply-add (equality with the Python FMU), said where a host reads it
        assert 'compilerOptions="-ffp-contract=off"' in xml
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    lib = tmp_path / "TruckCab.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O2", "-ffp-contract=off", "-std=c99",
                    f"-I{Path(fmpy.__file__).parent / 'c-code'}",
                    f"-I{src}", *(str(src / f) for f in files), "-o", str(lib), "-lm"], check=True)
    guid = _guid(unzipped_native, fmi)
    for where, so in (("built", lib), ("shipped", _so(unzipped_native, fmi))):
        cmd = _host_cmd(native_host, so, fmi, guid, tmp_path, road="random", prefix=where)
        run = subprocess.run(cmd, capture_output=True, text=True, check=False, env=BARE)
        assert run.returncode == 0, run.stderr
    a, b = np.loadtxt(tmp_path / "builtout.txt"), np.loadtxt(tmp_path / "shippedout.txt")
    err, worst = _peak_error(a[:, 1:], b[:, 1:])
    assert err <= 1e-12, (worst, err)


# ------------------------------------------------------------------ win64 under wine
@pytest.fixture(scope="session")
def wine_host(tmp_path_factory):
    mingw, wine = native.mingw(), shutil.which("wine")
    if not mingw:
        pytest.skip(f"{native.MINGW} is not installed (apt-get install gcc-mingw-w64-x86-64)")
    if not wine:
        pytest.skip("wine is not installed (apt-get install wine)")
    d = tmp_path_factory.mktemp("wine")
    exe = d / "native_host.exe"
    subprocess.run([mingw, "-O1", "-Wall", "-Wextra", "-o", str(exe), str(C_HOSTS / "native_host.c")], check=True)
    env = {**BARE, "WINEPREFIX": str(d / "prefix"), "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml=",
           "HOME": str(d)}
    probe = subprocess.run([wine, str(exe), "--fmi", "2"], capture_output=True, text=True, check=False, env=env,
                           timeout=300)
    if "--lib" not in probe.stderr:
        pytest.skip(f"wine cannot run a 64-bit Windows program here: {probe.stderr.strip()[-300:]}")
    return wine, exe, env


@pytest.mark.slow
@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("road", ["bump", "random"])
def test_win64_under_wine_equals_linux64(native_host, wine_host, unzipped_native, tmp_path, fmi, road):
    wine, exe, env = wine_host
    guid = _guid(unzipped_native, fmi)
    dll = unzipped_native[fmi] / "binaries" / native.PLATFORMS[fmi][1] / "TruckCab.dll"
    assert dll.exists()
    extra = ["--state-at", "150", "--string", "51=eic"]
    lin = _host_cmd(native_host, _so(unzipped_native, fmi), fmi, guid, tmp_path, road=road, prefix="l", extra=extra)
    win = _host_cmd(exe, dll, fmi, guid, tmp_path, road=road, prefix="w", extra=extra)
    r = subprocess.run(lin, capture_output=True, text=True, check=False, env=BARE)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([wine, *win], capture_output=True, text=True, check=False, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    a, b = np.loadtxt(tmp_path / "lout.txt"), np.loadtxt(tmp_path / "wout.txt")
    assert a.shape == b.shape == (400 + 249, 1 + len(OUTPUTS))
    err, worst = _peak_error(b[:, 1:], a[:, 1:])
    identical = np.array_equal(a, b)
    print(f"wine | FMI {fmi}.0 {road} | worst {worst} {err:.2e} of its peak | bitwise identical: {identical}")
    assert err <= 1e-12, (worst, err)


@pytest.mark.slow
@needs_valgrind
@pytest.mark.parametrize("fmi", [2, 3])
def test_c_host_step_many_equals_separate_calls_valgrind_clean_and_exported_on_win64(native_host, wine_host,
                                                                                      unzipped_native, tmp_path, fmi):
    """truckcab_step_many from a plain C host: the outputs of separate calls (bit for bit; the step
    times are t0 + k h there and a running sum in the separate loop: both within the core's 1e-9
    check), clean under valgrind, and exported by the win64 DLL too (dllexport) with the same rows."""
    wine, exe, env = wine_host
    guid, extra = _guid(unzipped_native, fmi), ["--string", "51=conventional", "--param", "103=2e5"]
    so, dll = _so(unzipped_native, fmi), unzipped_native[fmi] / "binaries" / native.PLATFORMS[fmi][1] / "TruckCab.dll"
    sep = _host_cmd(native_host, so, fmi, guid, tmp_path, road="random", prefix="s", extra=extra)
    many = _host_cmd(native_host, so, fmi, guid, tmp_path, road="random", prefix="m", extra=extra + ["--many", "1"])
    assert subprocess.run(sep, capture_output=True, text=True, check=False, env=BARE).returncode == 0
    log = tmp_path / "memcheck.txt"
    run = memcheck(many, log, env=BARE)
    errors, text = memcheck_reports(log)
    assert not errors, errors[0]
    assert run.returncode == 0, text[-4000:]
    win = _host_cmd(exe, dll, fmi, guid, tmp_path, road="random", prefix="w", extra=extra + ["--many", "1"])
    r = subprocess.run([wine, *win], capture_output=True, text=True, check=False, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    a, b, w = (np.loadtxt(tmp_path / f"{k}out.txt") for k in "smw")
    assert a.shape == b.shape == w.shape == (400, 1 + len(OUTPUTS))
    assert np.array_equal(a[:, 1:], b[:, 1:])
    assert _peak_error(w[:, 1:], b[:, 1:])[0] <= 1e-12


# ------------------------------------------------------------------ the harness
@pytest.mark.slow
def test_ride_takes_the_native_fmus_with_the_same_metrics(fmu_path, native2, native3, tmp_path, capsys):
    import json

    from harness.cli import main
    got = {}
    for name, path in (("python", fmu_path), ("native", native2), ("native3", native3)):
        assert main(["ride", "--fmu", str(path), "--duration", "12", "--settle", "2", "--json", "-q",
                     "--out", str(tmp_path / name)]) == 0
        got[name] = json.loads(capsys.readouterr().out)["metrics"]
    for k, want in got["python"].items():
        for name in ("native", "native3"):
            assert got[name][k] == pytest.approx(want, rel=1e-9, abs=1e-12), (name, k)


@pytest.mark.slow
def test_ride_with_the_controller_takes_the_native_fmu(fmu_path, native2, tmp_path, capsys):
    import json

    from harness.cli import main
    got = {}
    for name, path in (("python", fmu_path), ("native", native2)):
        assert main(["ride", "--fmu", str(path), "--duration", "8", "--settle", "1", "--controller", "skyhook",
                     "--json", "-q", "--out", str(tmp_path / name)]) == 0
        got[name] = json.loads(capsys.readouterr().out)["metrics"]
    for k, want in got["python"].items():
        assert got["native"][k] == pytest.approx(want, rel=1e-9, abs=1e-12), k


def test_default_native_fmu_is_rebuilt_when_stale(monkeypatch, tmp_path):
    """ensure_fmu treats dist/native/TruckCab.fmu as a default FMU: its own source hash decides."""
    from harness import build, fmu_file
    monkeypatch.setenv("TRUCKCAB_FMU", str(tmp_path / "dist" / "TruckCab.fmu"))
    assert native.default_native_path(2) == tmp_path / "dist" / "native" / "TruckCab.fmu"
    assert native.is_native_default(native.default_native_path(3))
    assert native.is_native_stale(native.default_native_path(2))          # missing
    calls = []
    monkeypatch.setattr(build, "build", lambda target, quiet=True: calls.append(Path(target)))
    with pytest.raises(FileNotFoundError):
        fmu_file.ensure_fmu(native.default_native_path(2))                  # the fake build wrote nothing
    assert calls == [build.default_fmu_path()]


@pytest.mark.parametrize("compiler", ["cc", native.MINGW])
def test_native_sources_compile_without_a_warning(tmp_path, compiler):
    """The fronts and the core under -Wall -Wextra -Werror -std=c99 (gcc, and MinGW-w64 where installed)."""
    import fmpy
    cc = shutil.which(compiler) if compiler != "cc" else (os.environ.get("CC") or shutil.which("cc"))
    if not cc:
        pytest.skip(f"{compiler} is not installed")
    (tmp_path / native.GUID_HEADER).write_text('#define TC_GUID "{test}"\n')
    core = [str(p) for p in native.core_sources() if p.suffix == ".c"]
    for front in (native.FRONT2, native.FRONT3):
        run = subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-fsyntax-only", f"-I{tmp_path}",
                              f"-I{Path(fmpy.__file__).parent / 'c-code'}", f"-I{native.NATIVE_SRC}",
                              str(native.NATIVE_SRC / front), *core],
                             capture_output=True, text=True, check=False, cwd=tmp_path)
        assert run.returncode == 0, run.stderr


def test_every_fmi2_function_in_every_state(build_c_host, native2, tmp_path):
    """tests/c_host/fmi2_states.c (every fmi2 function in every state, every forbidden argument) on the
    native FMU, with tests/test_hostile_states.py's expectations (its tables, read from that module).
    After a failed initialization (k5 = 0 without a nonlinear spring) the
    outputs cannot be computed, and fmi2GetReal says why with fmi2Error, as the Python FMU does
    (issue 32: never a value with status OK that is not one)."""
    import test_hostile_states as hs
    host = build_c_host("fmi2_states.c", "-Wextra", "-Werror", libs=("-ldl", "-lm"))
    calls, args, outputs = hs._run(host, native2, tmp_path, "seat_az", "k5", 0.0)
    assert len(calls) == len(hs.ALLOWED) * 5
    # every output in every state: numbers where the standard allows reading them, never NaN with OK
    assert set(outputs) == hs.LIVE
    assert outputs[hs.I][0] == hs.ERROR
    for state in (hs.N, hs.S, hs.T):
        assert outputs[state][:2] == (hs.OK, 0), (state, outputs[state])
    assert outputs[hs.E][0] == hs.ERROR and "k5 = 0 N/m" in outputs[hs.E][2], outputs[hs.E]
    for (fn, state), (status, msg) in calls.items():
        if (fn, state) == ("fmi2GetReal", hs.E):
            assert status == hs.ERROR and "k5 = 0 N/m leaves the front cab mount without a spring" in msg, msg
        elif state in hs.ALLOWED[fn]:
            if fn in hs.UNSUPPORTED:
                assert status == hs.ERROR and "is not supported" in msg, (fn, state, status, msg)
            else:
                assert status == hs.OK, (fn, state, status, msg)
        else:
            assert status == hs.ERROR, (fn, state, status, msg)
            assert msg.startswith(f"{fn} is not allowed in state {hs.STATE_WORDS[state]}"), (fn, state, msg)
    forbidden = {k: v for k, v in args.items() if k != "after_the_bad_arguments_DoStep"}
    assert len(forbidden) >= 30
    for case, (status, msg) in forbidden.items():
        assert status == hs.ERROR, (case, status, msg)
        if not case.startswith(("NULL_component", "Instantiate_callbacks")):
            assert msg.startswith("fmi2" + case.split("_")[0]) or "co-simulation only" in msg, (case, msg)
    assert args["after_the_bad_arguments_DoStep"][0] == hs.OK
    assert "communication step size = -0.001 s" in args["DoStep_h_negative"][1]
    assert "vr[] is NULL with n = 1" in args["GetReal_vr_NULL"][1]


# ------------------------------------------------------------------ many steps in one call
@pytest.mark.parametrize("fmi", [2, 3])
def test_step_many_equals_the_separate_calls_bit_for_bit(native2, native3, monkeypatch, fmi):
    """harness.simulate.step_loop hands the native FMU whole runs of steps (truckcab_step_many,
    fmi_step_many.h); the outputs must be those of one fmi*SetReal/DoStep/GetReal call each, to
    the bit, across the runs' joins (MANY_STEPS made odd here) and from a start time that is
    not 0; with nonlinear mounts and the road delay line too."""
    from harness import simulate as sim
    path = native2 if fmi == 2 else native3
    rng = np.random.default_rng(fmi)
    n, dt, t0 = 2000, 7e-4, 3.25
    z = np.cumsum(rng.normal(0.0, 1e-4, (n, 4)), axis=0)
    v = np.gradient(z, dt, axis=0)
    act = rng.normal(0.0, 200.0, (n, 2))
    outputs = ("seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear", "cab_force_front", "axle_z_3")
    cases = [dict(params={}), dict(params={"kq5": 2e6, "cn6": 1e4}),
             dict(params={}, road_front_only=True)]
    monkeypatch.setattr(sim, "MANY_STEPS", 333)
    for case in cases:
        front = case.get("road_front_only", False)
        zz, vv = (z[:, :1], v[:, :1]) if front else (z, v)
        runs = []
        for many in (True, False):
            if not many:
                monkeypatch.setattr(sim, "_step_many", lambda fmu: None)
            with sim.FMUSession(path) as s:
                assert (sim._step_many(s.fmu) is not None) == many
                runs.append(s.run(zz, vv, dt=dt, params=case["params"], outputs=outputs, road_front_only=front,
                                  start_time=t0, actuator=act))
            monkeypatch.undo()
            monkeypatch.setattr(sim, "MANY_STEPS", 333)
        for o in outputs:
            assert np.array_equal(runs[0][o], runs[1][o]), (case, o)
        assert np.ptp(runs[0]["seat_az"]) > 0


@pytest.mark.parametrize("fmi", [2, 3])
def test_step_many_stops_at_the_failing_step_as_the_separate_calls_do(native2, native3, monkeypatch, fmi):
    """A non-finite input in row 500: both loops raise FMUError naming the FMU's message, which
    names the input, and the failing step's time is the same."""
    from harness import simulate as sim
    path = native2 if fmi == 2 else native3
    n, dt = 900, 1e-3
    z, v = np.zeros((n, 4)), np.zeros((n, 4))
    v[500, 2] = np.nan
    monkeypatch.setattr(sim, "MANY_STEPS", 128)
    messages = []
    for many in (True, False):
        if not many:
            monkeypatch.setattr(sim, "_step_many", lambda fmu: None)
        with sim.FMUSession(path) as s:
            with pytest.raises(sim.FMUError) as exc:
                s.run(z, v, dt=dt)
            messages.append(str(exc.value))
    assert messages[0] == messages[1]
    assert "road_v_3" in messages[0] and "not finite" in messages[0], messages[0]


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_step_too_long_for_the_exponential_is_refused_alike(fmu_path, fmu3_path, native2, native3, fmi):
    """A step with |Aa h|_1 > 1e15 (here 1e20 s): beyond it even the double-double exponential loses
    double precision (1e300 s gave velocities of 1e271 m/s).  Both FMUs refuse it with the same text,
    naming the longest step that can be taken."""
    from harness import simulate as sim
    texts = []
    for path in ((fmu_path, native2) if fmi == 2 else (fmu3_path, native3)):
        with sim.FMUSession(path) as s:
            with pytest.raises(sim.FMUError) as exc:
                s.run(np.zeros((3, 4)), np.zeros((3, 4)), dt=1e20)
        text = str(exc.value)
        texts.append(text[text.index("the step h = "):])
    assert texts[0] == texts[1], texts
    assert "is too long for these parameters" in texts[0] and "use steps <= " in texts[0], texts[0]
