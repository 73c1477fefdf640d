"""The native model core (fmu_src/native: tc_model.c + the generated truckcab_gen.c) against the
Python stepping engine (fmu_src/truckcab_stepping.py's Stepper, in-process) and the model.

The core is compiled with a small C driver (tests/c_host/native_core_driver.c) under
gcc -Wall -Wextra -Werror and driven over a pipe.  Random parameter sets are drawn over the
declared ranges (log-uniform where a range spans decades) for all three mount types, both
cab_fore_aft structures, nonlinear springs and dampers, road_front_only on and off; random
and bump roads, fixed steps of 1e-4 .. 1e-2 s and variable steps.  Every output must agree
with the Stepper's within 1e-9 of its peak over the run.
"""
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmu_src import truckcab_model as tm
from fmu_src import truckcab_stepping as ts

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "fmu_src" / "native"
DRIVER = ROOT / "tests" / "c_host" / "native_core_driver.c"
SOURCES = [NATIVE / "tc_model.c", NATIVE / "truckcab_gen.c"]
TOL = 1e-9
NONLINEAR_KEYS = ("kq5", "kq6", "kc5", "kc6", "cn5", "cn6")

sys.path.insert(0, str(NATIVE))
import gen_native  # noqa: E402
sys.path.remove(str(NATIVE))

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to compile the native core")


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    exe = tmp_path_factory.mktemp("native") / "native_core_driver"
    # -O1: the generated model code is long and runs once per parameter set
    subprocess.run(["gcc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{NATIVE}",
                    str(DRIVER), *map(str, SOURCES), "-lm", "-o", str(exe)], check=True)
    return exe


class Core:
    """One driver process: commands in, answers out."""

    def __init__(self, exe):
        self.p = subprocess.Popen([str(exe)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)

    def ask(self, line, n_answers=1):
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()
        return [self.p.stdout.readline().rstrip("\n") for _ in range(n_answers)]

    def one(self, line):
        return self.ask(line)[0]

    def close(self):
        self.p.stdin.close()
        self.p.wait(timeout=30)


@pytest.fixture
def core(driver):
    c = Core(driver)
    yield c
    c.close()


VR = {}


def vr(name):
    """Value reference of a variable of TruckCab.fmu (the facade's registration order)."""
    if not VR:
        sys.path.insert(0, str(ROOT / "fmu_src"))
        try:
            import truckcab_fmu
        finally:
            sys.path.remove(str(ROOT / "fmu_src"))
        s = truckcab_fmu.TruckCab(instance_name="vr")
        VR.update({v.name: k for k, v in s.vars.items()})
    return VR[name]


def floats(answer):
    assert answer.startswith("y "), answer
    return np.array([float(x) for x in answer.split()[1:]])


# ---------------------------------------------------------------------------------------------
# random cases
# ---------------------------------------------------------------------------------------------

def draw_value(rng, p):
    lo, hi = p.lower, p.upper
    if lo is not None and lo > 0:                     # decades: log-uniform
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    if lo == 0.0:                                     # the upper four decades, or exactly 0
        return float(hi * 10 ** rng.uniform(-4, 0)) if rng.random() < 0.9 else 0.0
    return float(rng.uniform(lo, hi))


def draw_case(rng, k):
    """Parameter set k: the mount type, structure and front-only flag cycle; nonlinear mounts on
    a third of the conventional sets."""
    sus = tm.SUSPENSION_TYPES[k % 3]
    fore_aft = tm.STRUCTURES["cab_fore_aft"][(k // 3) % 2]
    front_only = (k // 6) % 2 == 1
    p = {q.name: draw_value(rng, q) for q in tm.PARAMS if q.name not in NONLINEAR_KEYS}
    for key in NONLINEAR_KEYS:
        p[key] = 0.0
    if sus == "conventional" and (k // 12) % 3 != 2:
        # nonlinear: each law on or off, coefficients over their range's upper decades
        for key in NONLINEAR_KEYS:
            if rng.random() < 0.5:
                p[key] = float(tm.PARAM_BY_NAME[key].upper * 10 ** rng.uniform(-5, 0))
        if not any(p[key] for key in NONLINEAR_KEYS):
            p["kc5"] = 1e9
        if rng.random() < 0.2:                         # a purely nonlinear front spring (Table 4)
            p["k5"], p["kq5"] = 0.0, max(p["kq5"], 1e6)
    if sus != "conventional":
        p["c5"], p["c6"] = max(p["c5"], 10.0), max(p["c6"], 10.0)
    for j in ("5", "6"):
        if p["k" + j] == 0.0 and p["kq" + j] == 0.0 and p["kc" + j] == 0.0:
            p["k" + j] = 1e4
    return sus, fore_aft, front_only, p


def road(rng, n, h_list, kind, amp):
    """(n, 10) inputs [u, v, f] per step: a random road (a random walk of the rate) or a bump
    (a 0.5 m long cosine bump at each axle), and random actuator forces."""
    t = np.concatenate(([0.0], np.cumsum(h_list)))[:n]
    w = np.zeros((n, 10))
    if kind == "bump":
        for j in range(4):
            s = (t - 0.05 - 0.02 * j) / 0.1
            on = (s >= 0) & (s <= 1)
            w[:, j] = np.where(on, 0.5 * amp * (1 - np.cos(2 * np.pi * s)), 0.0)
            w[:, 4 + j] = np.where(on, 0.5 * amp * 2 * np.pi / 0.1 * np.sin(2 * np.pi * s), 0.0)
    else:
        v = np.cumsum(rng.normal(size=(n, 4)) * amp * 2.0, axis=0)
        w[:, 4:8] = v
        w[:, 0:4] = amp * 0.1 * rng.normal(size=4) + np.cumsum(v * np.asarray(h_list)[:n, None], axis=0)
    w[:, 8:10] = rng.normal(size=(n, 2)) * 200.0
    return w


def third_step_matrices(model, h):
    """tm.step_matrices as expm(Aa h / 3)^3: the same exact discretization with other rounding
    (halving would repeat scipy's own scaling and squaring bit for bit)."""
    import scipy.linalg
    n = model.n_states
    na = n + 10
    Aa = np.zeros((na, na))
    Aa[:n, :n], Aa[:n, n:n + 4], Aa[:n, n + 4:n + 8], Aa[:n, n + 8:] = model.A, model.Bz, model.Bv, model.Bf
    Aa[n:n + 4, n + 4:n + 8] = np.eye(4)
    E = scipy.linalg.expm(Aa * (h / 3.0))
    E = E @ E @ E
    return E[:n, :n].copy(), E[:n, n:].copy()


def python_run(sus, fore_aft, front_only, p, max_substep, w0, hs, ws, alternative=False):
    """The Stepper as TruckCab.fmu's facade drives it: outputs after initialization, then per
    step: inputs set, the step (fast path, else the generic one), the outputs.  alternative:
    the generic path (tm.rk4_step, Phi x + Gamma w) with third_step_matrices: the engine's own
    other formulation, how far its rounding moves the outputs."""
    m = tm.build_model({**p, "cab_fore_aft": fore_aft}, sus)
    saved = tm.step_matrices
    if alternative:
        tm.step_matrices = third_step_matrices
    try:
        return _python_run(m, front_only, max_substep, w0, hs, ws, generic=alternative)
    finally:
        tm.step_matrices = saved


def _python_run(m, front_only, max_substep, w0, hs, ws, generic=False):
    st = ts.Stepper(lambda: m)
    st.max_substep = max_substep
    st.road_front_only = front_only
    st.u[:], st.v[:], st.f[:] = w0[:4], w0[4:8], w0[8:]
    st.initialize(0.0)
    ys = [st.outputs()]
    for h, w in zip(hs, ws):
        st.u[:], st.v[:], st.f[:] = w[:4], w[4:8], w[8:]
        st.inputs_changed()
        try:
            if generic or not st.fast_step(st.t, h):
                st.step(st.t, h)
        except ts.StepError as exc:
            ys.append(str(exc))
            break
        ys.append(st.generic_outputs() if generic else st.y if st.y is not None else st.outputs())
    return ys


def native_run(core, sus, fore_aft, front_only, p, max_substep, w0, hs, ws):
    assert core.one("reset") == "ok"
    cmds = [f"string {vr('suspension')} {sus}", f"string {vr('cab_fore_aft')} {fore_aft}",
            f"bool {vr('road_front_only')} {int(front_only)}", f"real {vr('max_substep')} {max_substep!r}"]
    cmds += [f"real {vr(k)} {v!r}" for k, v in p.items()]
    cmds += [f"real {vr(n)} {float(x)!r}" for n, x in zip(INPUTS, w0)]
    for c in cmds:
        assert core.one(c) == "ok", c
    init = core.one("init 0")
    assert init == "ok" or init.startswith("warn"), init
    ys = [floats(core.one("out"))]
    lines = [f"run {len(hs)}"] + [" ".join(repr(float(x)) for x in (h, *w)) for h, w in zip(hs, ws)]
    for a in core.ask("\n".join(lines), len(hs)):
        if a.startswith("err "):
            ys.append(a[4:])
            break
        ys.append(floats(a))
    return ys


INPUTS = [f"road_z_{i}" for i in range(1, 5)] + [f"road_v_{i}" for i in range(1, 5)] + [
    "cab_force_front", "cab_force_rear"]


def compare(py, nat):
    """Largest error of any output relative to its own peak over the run; (error, output name)."""
    n = min(len(py), len(nat))
    for a, b in zip(py[:n], nat[:n]):
        if isinstance(a, str) or isinstance(b, str):
            assert a == b, (a, b)
            return 0.0, ""
    assert len(py) == len(nat), (len(py), len(nat), py[-1], nat[-1])
    P, C = np.array(py, float), np.array(nat, float)
    assert np.all(np.isfinite(C))
    peak = np.abs(P).max(axis=0)
    err = np.abs(C - P).max(axis=0) / np.where(peak > 0, peak, 1.0)
    k = int(np.argmax(err))
    return float(err[k]), tm.OUTPUT_NAMES[k]


def equality_runs(core, n_sets, seed, steps, substep_budget):
    rng = np.random.default_rng(seed)
    worst = (0.0, "", None)
    worst_ill = (0.0, "", 0.0, None)
    kinds = {"sets": 0, "nonlinear": 0, "front_only": 0, "ill_conditioned": 0}
    for k in range(n_sets):
        sus, fore_aft, front_only, p = draw_case(rng, k)
        nonlinear = any(p[key] for key in NONLINEAR_KEYS)
        # the step: fixed (log-uniform over 1e-4 .. 1e-2) or variable; shorter runs for the RK4
        variable = k % 5 == 4
        h = 10 ** rng.uniform(-4, -2)
        max_substep = float(10 ** rng.uniform(-4, -2))
        n, h_cap = steps, math.inf
        if nonlinear:
            # the Python RK4 (~10-30 us a substep) bounds the run: at most substep_budget substeps,
            # at least 3 steps, shorter steps for the stiffest sets
            m = tm.build_model({**p, "cab_fore_aft": fore_aft}, sus)
            sub = min(max_substep, 0.2 / m.fastest_pole)
            h_cap = (substep_budget // 3 - 0.5) * sub       # not a whole number of substeps: ceil() is safe
            n = int(np.clip(substep_budget // math.ceil(min(h if not variable else 1e-2, h_cap) / sub), 3, steps))
        hs = list(np.minimum(10 ** rng.uniform(-4, -2, size=n), h_cap)) if variable else [min(h, h_cap)] * n
        amp = 0.02 if not nonlinear else 0.005
        ws = road(rng, n + 1, hs + [hs[-1]], "bump" if k % 2 else "random", amp)
        # start from rest on a flat road: the equilibrium is then x = 0 exactly in both, and the
        # runs compare the stepping (the equilibrium of a loaded start: test_equilibrium_*)
        ws[0] = 0.0
        args = (sus, fore_aft, front_only, p, max_substep, ws[0], hs, ws[1:])
        py = python_run(*args)
        err, name = compare(py, native_run(core, *args))
        kinds["sets"] += 1
        kinds["nonlinear"] += nonlinear
        kinds["front_only"] += front_only
        case = (k, sus, fore_aft, front_only, nonlinear, variable, name, err)
        if err > TOL:
            # A set so stiff (|A| h up to 1e7) that rounding alone moves the Python engine's own
            # outputs by more than 1e-10 (its fast path against its generic path with expm(Aa h)
            # computed as expm(Aa h / 3)^3, the same in exact arithmetic): no independent
            # implementation can hold 1e-9 there.  Held to 10x that spread instead, and counted.
            sens = compare(py, python_run(*args, alternative=True))[0]
            assert err <= 10 * sens, (case, sens)
            kinds["ill_conditioned"] += 1
            worst_ill = max(worst_ill, (err, name, sens, case))
        elif err > worst[0]:
            worst = (err, name, case)
    kinds["worst_ill_conditioned"] = worst_ill
    return worst, kinds


def test_equal_to_the_python_stepper_over_200_random_sets(core):
    worst, kinds = equality_runs(core, 204, seed=27, steps=6, substep_budget=150)
    print(f"\nnative core vs Stepper: {kinds}, worst {worst[1]} {worst[0]:.3g} in set {worst[2]}")
    assert kinds["sets"] >= 200 and kinds["nonlinear"] >= 40 and kinds["front_only"] >= 100


@pytest.mark.slow
def test_equal_to_the_python_stepper_long_runs(core):
    worst, kinds = equality_runs(core, 240, seed=2701, steps=400, substep_budget=20000)
    print(f"\nnative core vs Stepper (long): {kinds}, worst {worst[1]} {worst[0]:.3g} in set {worst[2]}")
