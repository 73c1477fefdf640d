"""Issue 32: outputs in Initialization Mode, FMI 2.0 and 3.0 (FMPy's FMU2Slave / FMU3Slave).

A host that solves the initial algebraic loop (OMSimulator, a Modelica tool importing the FMU)
reads the outputs between enterInitializationMode and exitInitializationMode.  They must be
the outputs the FMU will have at the start time once initialized: TruckCab in the static
equilibrium for the parameters and inputs set so far (the state its first step starts from),
CabController with its actuator at rest, RoadProfile the road at the start time; they follow
every later set, equal the outputs after exitInitializationMode, and are never NaN with status
OK.  The truths here are independent of the FMU: the frequency-domain model at 0 Hz
(tm.frequency_response, modal sum), the state-space statics solved with np.linalg.solve, the
statics of the cab (each mount carries its actuator's force, nothing moves), the controller laws
and the half-cosine bump written out.  The model description's InitialUnknowns are checked
against what changing each known actually changes.
"""
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmu_src import cab_control as cc
from fmu_src import truckcab_model as tm

ROAD_Z = [f"road_z_{i}" for i in range(1, 5)]
ROAD_V = [f"road_v_{i}" for i in range(1, 5)]
FORCES = ["cab_force_front", "cab_force_rear"]
# the size of each unit's values in these cases: the tolerance's floor (1e-8 of it)
FLOOR = {"m": 1e-3, "rad": 1e-3, "m/s": 1e-3, "rad/s": 1e-3, "m/s2": 1e-3, "rad/s2": 1e-3, "N": 1.0}
UNITS = np.array([FLOOR[u] for _, u, _ in tm.OUTPUTS])
RATES = [i for i, (_, u, _) in enumerate(tm.OUTPUTS) if u in ("m/s", "rad/s", "m/s2", "rad/s2")]
# a road under each axle, its rates and actuator forces: every input different
INPUTS = dict(zip(ROAD_Z + ROAD_V + FORCES, [0.012, -0.007, 0.021, 0.004, 0.3, -0.2, 0.15, 0.05, 400.0, -250.0]))


class Slave:
    """One FMU through FMPy's FMU2Slave or FMU3Slave, the log kept; set/get by name."""

    def __init__(self, path, tmp_path, name="init"):
        from fmpy import extract, read_model_description
        self.md = read_model_description(str(path))
        self.v3 = self.md.fmiVersion.startswith("3")
        self.var = {v.name: v for v in self.md.modelVariables}
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.dir = extract(str(path), unzipdir=str(tmp_path / f"{name}{'3' if self.v3 else '2'}{path.stem}"))
        self.messages = []
        kw = dict(guid=self.md.guid, unzipDirectory=self.dir,
                  modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if self.v3:
            from fmpy.fmi3 import FMU3Slave
            self.fmu = FMU3Slave(**kw)
            self.fmu.instantiate(logMessage=lambda env, st, cat, msg: self.messages.append((st, cat, msg.decode())))
        else:
            from fmpy.fmi2 import FMU2Slave
            from harness.simulate import fmi2_callbacks
            self._cb = fmi2_callbacks(self.messages)
            self.fmu = FMU2Slave(**kw)
            self.fmu.instantiate(callbacks=self._cb)

    def log(self, worst=2):
        """The messages logged with a status >= worst (2: warning)."""
        return [m for st, _, m in self.messages if st >= worst]

    def enter(self, t0=0.0):
        if self.v3:
            self.fmu.enterInitializationMode(startTime=t0)
        else:
            self.fmu.setupExperiment(startTime=t0)
            self.fmu.enterInitializationMode()

    def vr(self, names):
        return [self.var[n].valueReference for n in names]

    def set(self, **values):
        reals = {k: v for k, v in values.items() if not isinstance(v, (str, bool))}
        if reals:
            (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)(self.vr(reals), list(reals.values()))
        for k, v in values.items():
            if isinstance(v, bool):
                self.fmu.setBoolean(self.vr([k]), [v])
            elif isinstance(v, str):
                self.fmu.setString(self.vr([k]), [v])

    def set_int(self, name, value):
        (self.fmu.setInt32 if self.v3 else self.fmu.setInteger)(self.vr([name]), [value])

    def get(self, names=None):
        names = self.outputs if names is None else names
        return np.array((self.fmu.getFloat64 if self.v3 else self.fmu.getReal)(self.vr(names)))

    def close(self):
        if self.fmu is not None:
            self.fmu.freeInstance()
            self.fmu = None


@pytest.fixture(scope="module")
def fmus(fmu_path):
    """version -> folder of TruckCab.fmu, RoadProfile.fmu and CabController.fmu (the session's build)."""
    folder = Path(fmu_path).parent
    return {2: folder, 3: folder / "fmi3"}


@pytest.fixture
def open_fmu(fmus, tmp_path):
    made = []

    def make(version, name):
        s = Slave(fmus[version] / name, tmp_path, name=f"s{len(made)}")
        made.append(s)
        return s
    yield make
    for s in made:
        s.close()


def close(got, want, rel=1e-9):
    """Output by output: |got - want| <= rel |want| + 1e-8 of the unit's floor (FLOOR)."""
    err = np.abs(got - want)
    bad = err > rel * np.abs(want) + 1e-8 * UNITS
    assert not bad.any(), {tm.OUTPUT_NAMES[i]: (got[i], want[i]) for i in np.flatnonzero(bad)}
    return float((err / (np.abs(want) + UNITS)).max())


def statics(params, sus, fore_aft, inputs):
    """The state-space model at 0 Hz: x = -A^-1 (Bz u + Bf f), y = Cy x + Dz u + Dv v + Df f."""
    m = tm.build_model({**params, "cab_fore_aft": fore_aft}, sus)
    u = np.array([inputs[k] for k in ROAD_Z])
    v = np.array([inputs[k] for k in ROAD_V])
    f = np.array([inputs[k] for k in FORCES])
    x = np.linalg.solve(m.A, -(m.Bz @ u + m.Bf @ f))
    return m.Cy @ x + m.Dz @ u + m.Dv @ v + m.Df @ f


def uniform_road(params, sus, fore_aft, q):
    """The frequency-domain model's response at 0 Hz to a road q under every axle."""
    m = tm.build_model({**params, "cab_fore_aft": fore_aft}, sus)
    return q * np.real(tm.frequency_response(m, np.array([0.0]))[:, 0])


def check_at_rest(y, inputs):
    """The statics of the truck: nothing moves or accelerates; the cab is carried by its two mounts
    only, so each mount carries its actuator's force."""
    assert np.abs(y[RATES]).max() <= 1e-8 * 1e-3, {tm.OUTPUT_NAMES[i]: y[i] for i in RATES if abs(y[i]) > 1e-11}
    for j, mount in enumerate(tm.MOUNTS):
        k = tm.OUTPUT_NAMES.index(f"mount_force_{mount}")
        assert abs(y[k] - inputs[FORCES[j]]) <= 1e-9 * 1e3, (mount, y[k])


STRUCT = [(s, c) for s in tm.SUSPENSION_TYPES for c in tm.STRUCTURES["cab_fore_aft"]]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("sus, fore_aft", STRUCT)
def test_truckcab_outputs_in_initialization_mode(open_fmu, version, sus, fore_aft):
    s = open_fmu(version, "TruckCab.fmu")
    assert s.outputs == list(tm.OUTPUT_NAMES)
    s.enter()
    y = s.get()
    assert np.all(np.isfinite(y)) and np.abs(y).max() == 0.0       # no road, no force: the rest position
    s.set(suspension=sus, cab_fore_aft=fore_aft)
    params = dict(tm.DEFAULTS)
    figures = {}
    # a road under every axle: the frequency-domain model at 0 Hz
    s.set(**{k: 0.02 for k in ROAD_Z})
    figures["uniform road vs 0 Hz response"] = close(s.get(), uniform_road(params, sus, fore_aft, 0.02))
    # every input different: the statics, the cab at rest
    s.set(**INPUTS)
    y = s.get()
    figures["inputs vs statics"] = close(y, statics(params, sus, fore_aft, INPUTS))
    check_at_rest(y, INPUTS)
    # parameters change: the outputs follow
    change = {"k5": 1.4 * params["k5"], "kt3": 0.8 * params["kt3"], "b5": 1.1 * params["b5"], "k2": 2 * params["k2"]}
    s.set(**change)
    params.update(change)
    y = s.get()
    figures["parameters changed vs statics"] = close(y, statics(params, sus, fore_aft, INPUTS))
    check_at_rest(y, INPUTS)
    # an input again, then out of Initialization Mode: the same numbers at t = 0
    inputs = {**INPUTS, "road_z_2": 0.03, "cab_force_rear": 100.0}
    s.set(road_z_2=0.03, cab_force_rear=100.0)
    y_init = s.get()
    figures["last change vs statics"] = close(y_init, statics(params, sus, fore_aft, inputs))
    s.fmu.exitInitializationMode()
    y_t0 = s.get()
    figures["initialization mode vs t = 0"] = close(y_init, y_t0, rel=1e-12)
    assert not s.log(), s.messages
    print(f"init mode | TruckCab FMI {version}.0 {sus}/{fore_aft} | largest relative differences: "
          + ", ".join(f"{k} {v:.2g}" for k, v in figures.items()))


@pytest.mark.parametrize("version", [2, 3])
def test_truckcab_front_road_only_and_nonlinear_mounts(open_fmu, version):
    """road_front_only: the FMU starts on a road flat at the front elevation, so the 0 Hz response
    to it; nonlinear springs: the equilibrium is nonlinear, still at rest and followed."""
    s = open_fmu(version, "TruckCab.fmu")
    s.enter()
    s.set(road_front_only=True, road_z_1=0.015, road_z_3=0.3)          # road_z_3 is not read
    close(s.get(), uniform_road(tm.DEFAULTS, "conventional", "mount_plane", 0.015))
    s.set(road_front_only=False)
    close(s.get(), statics(tm.DEFAULTS, "conventional", "mount_plane",
                           {**dict.fromkeys(ROAD_Z + ROAD_V + FORCES, 0.0), "road_z_1": 0.015, "road_z_3": 0.3}))
    s.set(**INPUTS, kq5=3e7, kc6=5e9)
    y_init = s.get()
    check_at_rest(y_init, INPUTS)
    lin = statics(tm.DEFAULTS, "conventional", "mount_plane", INPUTS)
    i = tm.OUTPUT_NAMES.index("cab_defl_front")
    assert abs(y_init[i]) < abs(lin[i])          # the stiffening spring deflects less than the linear one
    s.fmu.exitInitializationMode()
    close(y_init, s.get(), rel=1e-12)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("law", ["passive", "skyhook", "groundhook", "semi-active", "lqr"])
def test_cab_controller_outputs_in_initialization_mode(open_fmu, version, law):
    """The actuator at rest (force 0); semi-active: the damper at c_min on the measured rate, -c_min y',
    saturated at f_max.  Before and after the law, a parameter and the inputs change."""
    s = open_fmu(version, "CabController.fmu")
    s.enter()
    assert list(s.get()) == [0.0, 0.0]
    s.set(law=law, cab_defl_rate_front=0.2, cab_defl_rate_rear=-0.05, cab_vz_front=0.3, seat_az=1.0)
    c_min = 500.0

    def want(rates, c, fmax=6000.0):
        return [float(np.clip(-c * r, -fmax, fmax)) if law == "semi-active" else 0.0 for r in rates]
    assert list(s.get()) == want([0.2, -0.05], c_min)
    s.set(c_min=20e3, f_max=3000.0, c_sky=1e4)
    assert list(s.get()) == want([0.2, -0.05], 20e3, 3000.0)
    s.set(cab_defl_rate_rear=0.4, law="passive")
    s.set_int("law_id", cc.LAWS.index(law) + 1)            # the law by number (hosts without strings) wins
    y_init = list(s.get())
    assert y_init == want([0.2, 0.4], 20e3, 3000.0)
    s.fmu.exitInitializationMode()
    assert list(s.get()) == y_init
    assert not s.log(), s.messages


def bump(x, height, length, at):
    s = (np.asarray(x) - at) / length
    inside = (s >= 0) & (s <= 1)
    z = np.where(inside, 0.5 * height * (1 - np.cos(2 * np.pi * s)), 0.0)
    dz = np.where(inside, 0.5 * height * 2 * np.pi / length * np.sin(2 * np.pi * s), 0.0)
    return z, dz


@pytest.mark.parametrize("version", [2, 3])
def test_road_profile_outputs_in_initialization_mode(open_fmu, version):
    """The road at the start time under each axle, following the road, speed and axle positions set."""
    s = open_fmu(version, "RoadProfile.fmu")
    t0 = 0.5
    s.enter(t0)
    s.set(road="bump:height=0.04,length=3,at=10")

    def want(speed, xs):
        z, dz = bump(speed * t0 - np.array(xs), 0.04, 3.0, 10.0)
        return np.r_[z, speed * dz]
    xs = [0.0, 3.65, 12.75, 13.9]
    assert np.allclose(s.get(), want(80 / 3.6, xs), rtol=1e-12, atol=1e-15)
    s.set(speed=22.0, x2=0.5)
    xs[1] = 0.5
    y_init = s.get()
    assert np.allclose(y_init, want(22.0, xs), rtol=1e-12, atol=1e-15)
    assert np.count_nonzero(y_init[:4]) == 2           # the front axles on the bump (at 11 and 10.5 m)
    s.fmu.exitInitializationMode()
    assert np.array_equal(s.get(), y_init)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name, bad, message", [
    ("TruckCab.fmu", {"k5": 0.0}, "k5 = 0 N/m leaves the front cab mount without a spring"),
    ("CabController.fmu", {"c_min": 40e3}, "c_min = 40000 N.s/m must not exceed c_max"),
    ("RoadProfile.fmu", {"f_min": 50.0}, "f_min = 50.0 must be below f_max = 40.0")])
def test_a_setting_that_cannot_initialize_is_an_error_not_nan(open_fmu, version, name, bad, message):
    """Outputs of a combination initialization would refuse: fmi2Error/fmi3Error naming it, never
    NaN with OK; a good value again and they are numbers."""
    from fmpy.fmi1 import FMICallException
    s = open_fmu(version, name)
    s.enter()
    s.set(**bad)
    with pytest.raises(FMICallException):
        s.get()
    assert message in " ".join(s.log(3))
    s.set(**{k: (tm.DEFAULTS.get(k) or {"c_min": 500.0, "f_min": 0.1}[k]) for k in bad})
    assert np.all(np.isfinite(s.get()))
    s.fmu.exitInitializationMode()


def _initial_unknowns(md_text, v3):
    """output name -> set of known names, from the model description's InitialUnknowns (None: all knowns)."""
    import xml.etree.ElementTree as ET
    root = ET.fromstring(md_text)
    if v3:
        by_ref = {int(v.get("valueReference")): v.get("name") for v in root.find("ModelVariables")}
        entries, key = root.find("ModelStructure").findall("InitialUnknown"), "valueReference"
    else:
        by_ref = {i + 1: v.get("name") for i, v in enumerate(root.find("ModelVariables"))}
        entries, key = root.find("ModelStructure").find("InitialUnknowns").findall("Unknown"), "index"
    out = {}
    for e in entries:
        deps = e.get("dependencies")
        refs = [int(r) for r in deps.split()] if deps is not None else None
        if refs is not None:
            assert refs == sorted(refs)
        out[by_ref[int(e.get(key))]] = None if refs is None else {by_ref[r] for r in refs}
    return out


def _changed(a, b):
    return set(np.array(tm.OUTPUT_NAMES)[np.abs(a - b) > 1e-9 * np.maximum(np.abs(a), np.abs(b)) + 1e-8 * UNITS])


@pytest.mark.parametrize("version", [2, 3])
def test_initial_unknowns_say_what_each_output_depends_on(open_fmu, fmus, version):
    """Change each known (input, parameter, suspension, cab_fore_aft, their Integer twins, road_front_only)
    by 10 % (a zero one to mid-range) in Initialization Mode, for every mount and structure: the outputs that change
    are those whose InitialUnknowns list it.  The nonlinear terms (kq, kc, cn) may change fewer
    outputs than declared (they are declared as the linear element they add to); only conventional
    mounts take them."""
    md_text = zipfile.ZipFile(fmus[version] / "TruckCab.fmu").read("modelDescription.xml").decode()
    declared = _initial_unknowns(md_text, version == 3)
    assert set(declared) == set(tm.OUTPUT_NAMES) and None not in declared.values()
    nonlinear = {"kq5", "kq6", "kc5", "kc6", "cn5", "cn6"}
    observed = {n: set() for n in tm.OUTPUT_NAMES}
    for sus, fore_aft in STRUCT:
        s = open_fmu(version, "TruckCab.fmu")
        s.enter()
        s.set(suspension=sus, cab_fore_aft=fore_aft, **INPUTS)
        base = s.get()
        knowns = {k: v + (0.01 if k in ROAD_Z else 0.1 if k in ROAD_V else 50.0) for k, v in INPUTS.items()}
        for p in tm.PARAMS:
            if p.name in nonlinear and sus != "conventional":
                continue
            knowns[p.name] = p.default * 1.1 if p.default else 0.5 * (p.lower or 0.0) + 0.5 * (p.upper or 1.0)
        knowns["road_front_only"] = True
        knowns["cab_fore_aft"] = "tractor_cg" if fore_aft == "mount_plane" else "mount_plane"
        knowns["suspension"] = "ecd" if sus != "ecd" else "eic"
        # the Integer twins (0: the String's choice): the other structure and mount type by number
        twins = {"cab_fore_aft_id": tm.STRUCTURES["cab_fore_aft"].index(knowns["cab_fore_aft"]) + 1,
                 "suspension_id": tm.SUSPENSION_TYPES.index(knowns["suspension"]) + 1}
        for k, value in {**knowns, **twins}.items():
            old = INPUTS.get(k, tm.DEFAULTS.get(k, {"road_front_only": False, "cab_fore_aft": fore_aft,
                                                     "suspension": sus}.get(k, 0)))
            s.set_int(k, value) if k in twins else s.set(**{k: value})
            for name in _changed(base, s.get()):
                observed[name].add(k)
                if k in nonlinear:
                    assert k in declared[name], (sus, fore_aft, k, name)
            s.set_int(k, old) if k in twins else s.set(**{k: old})
        assert np.array_equal(s.get(), base)
        s.close()
    n_declared = 0
    for name in tm.OUTPUT_NAMES:
        assert observed[name] - nonlinear == declared[name] - nonlinear, (
            name, "declared, not seen:", declared[name] - observed[name], "seen, not declared:",
            observed[name] - declared[name])
        n_declared += len(declared[name])
    assert declared["cab_defl_rate_front"] == set() and declared["seat_az"] == set()     # at rest: always 0
    assert "cab_force_front" in declared["cab_z"] and "road_v_1" in declared["tire_force_1"]
    print(f"init mode | TruckCab FMI {version}.0 InitialUnknowns: {n_declared} dependencies over "
          f"{len(declared)} outputs, each seen to matter")


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", ["CabController.fmu", "RoadProfile.fmu"])
def test_initial_unknowns_of_the_controller_and_the_road(open_fmu, fmus, version, name):
    """The same for the controller (semi-active, where the rate feeds through) and the road (a bump under
    every axle at the start time): every known that changes an output is declared for it."""
    md_text = zipfile.ZipFile(fmus[version] / name).read("modelDescription.xml").decode()
    declared = _initial_unknowns(md_text, version == 3)
    s = open_fmu(version, name)
    s.enter(1.0)
    if name == "CabController.fmu":
        start = {"law": "semi-active", "cab_defl_rate_front": 0.3, "cab_defl_rate_rear": -0.2, "c_min": 2e3,
                 "f_max": 6000.0}
        knowns = {**{v: 0.7 for v in s.var if s.var[v].causality == "input"}, "law": "passive", "c_min": 3e3,
                  "f_max": 400.0, "c_sky": 2e4, "actuator_bandwidth": 5.0, "law_id": 1}
    else:
        start = {"road": "bump:height=0.05,length=30,at=0", "speed": 10.0, "x2": 4.0, "x3": 6.0, "x4": 8.0}
        knowns = {"road": "bump:height=0.05,length=31,at=0", "speed": 11.0, "x2": 5.0, "x3": 7.0, "x4": 9.0,
                  "seed": 3, "f_min": 0.2, "road_id": 3}
    s.set(**start)
    base = s.get()
    for k, value in knowns.items():
        if k in ("seed", "law_id", "road_id"):
            s.set_int(k, value)
        else:
            s.set(**{k: value})
        got = s.get()
        for i in np.flatnonzero(np.abs(got - base) > 1e-12 * (1 + np.abs(base))):
            assert declared[s.outputs[i]] is not None and k in declared[s.outputs[i]], (k, s.outputs[i])
        if k in ("seed", "law_id", "road_id"):
            s.set_int(k, 0)
        else:
            s.set(**{k: start.get(k, 0.0 if s.var[k].causality == "input" else float(s.var[k].start)
                                  if not isinstance(value, str) else "semi-active")})
    assert np.array_equal(s.get(), base)
    assert all(math.isfinite(v) for v in base)
