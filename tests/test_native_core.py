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
import shutil
import subprocess
import sys
import threading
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
import gen_native  # noqa: E402 -- build-time module of fmu_src/native, imported from its folder

sys.path.remove(str(NATIVE))

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to compile the native core")


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    exe = tmp_path_factory.mktemp("native") / "native_core_driver"
    # -O1: the generated model code is long and runs once per parameter set; -ffp-contract=off as
    # the FMU's build: no fused multiply-add, every product rounded as in Python
    subprocess.run(["gcc", "-std=c99", "-O1", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{NATIVE}",
                    str(DRIVER), *map(str, SOURCES), "-lm", "-o", str(exe)], check=True)
    return exe


class Core:
    """One driver process: commands in, answers out."""

    def __init__(self, exe):
        self.p = subprocess.Popen([str(exe)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)

    def ask(self, line, n_answers=1):
        """Send line(s), read n_answers lines.  A long batch is written by a thread: the
        driver answers while it reads, and both pipes would fill up otherwise."""
        def write():
            self.p.stdin.write(line + "\n")
            self.p.stdin.flush()
        if len(line) < 16384:
            write()
            return [self.p.stdout.readline().rstrip("\n") for _ in range(n_answers)]
        writer = threading.Thread(target=write)
        writer.start()
        out = [self.p.stdout.readline().rstrip("\n") for _ in range(n_answers)]
        writer.join()
        return out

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


def python_run(sus, fore_aft, front_only, p, max_substep, w0, hs, ws, perturb_a=None):
    """The Stepper as TruckCab.fmu's facade drives it: outputs after initialization, then per
    step: inputs set, the step (fast path, else the generic one), the outputs.  perturb_a: a seed;
    every non-zero entry of A is then moved by one rounding (relative 2^-53, random signs): how far
    the problem itself moves the outputs when its matrix is rounded otherwise (the native core's
    A, built by the generated C, differs from build_model's by a few ulps).  The model is the
    facade's: ts.stepping_model, the native core's matrices bit for bit."""
    m = ts.stepping_model({**p, "cab_fore_aft": fore_aft}, sus)
    if perturb_a is not None:
        flip = np.random.default_rng(perturb_a).choice([-1.0, 1.0], size=m.A.shape)
        m.A = m.A * (1.0 + flip * 2.0 ** -53)
    return _python_run(m, front_only, max_substep, w0, hs, ws)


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


def drawn_runs(n_sets, seed, steps, substep_budget, distinct_steps=None):
    """The random runs of the equality tests: (k, args of python_run / native_run, nonlinear)."""
    rng = np.random.default_rng(seed)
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
        if variable and distinct_steps:
            # long variable-step runs revisit a pool of step sizes: each new size of a stiff set
            # costs a double-double exponential (0.1 s in Python), each revisit a cache hit
            hs = list(np.minimum(rng.choice(10 ** rng.uniform(-4, -2, size=distinct_steps), size=n), h_cap))
        else:
            hs = list(np.minimum(10 ** rng.uniform(-4, -2, size=n), h_cap)) if variable else [min(h, h_cap)] * n
        amp = 0.02 if not nonlinear else 0.005
        ws = road(rng, n + 1, hs + [hs[-1]], "bump" if k % 2 else "random", amp)
        # start from rest on a flat road: the equilibrium is then x = 0 exactly in both, and the
        # runs compare the stepping (the equilibrium of a loaded start: test_equilibrium_*)
        ws[0] = 0.0
        yield k, (sus, fore_aft, front_only, p, max_substep, ws[0], hs, ws[1:]), nonlinear


def equality_runs(core, n_sets, seed, steps, substep_budget, distinct_steps=None):
    """Every set's every output within TOL of its peak (asserted); the worst set and the counts."""
    worst = (0.0, "", None)
    kinds = {"sets": 0, "nonlinear": 0, "front_only": 0}
    for k, args, nonlinear in drawn_runs(n_sets, seed, steps, substep_budget, distinct_steps):
        sus, fore_aft, front_only, variable = args[0], args[1], args[2], k % 5 == 4
        err, name = compare(python_run(*args), native_run(core, *args))
        kinds["sets"] += 1
        kinds["nonlinear"] += nonlinear
        kinds["front_only"] += front_only
        case = (k, sus, fore_aft, front_only, nonlinear, variable, name, err)
        # no escape for ill-conditioned sets: both engines step the same matrices (truckcab_gen.py)
        # and sum the products of stiff steps and road_front_only pieces in one order (sum_rows)
        assert err <= TOL, case
        worst = max(worst, (err, name, case))
    return worst, kinds


@pytest.mark.slow
def test_equal_to_the_python_stepper_over_200_random_sets(core):
    worst, kinds = equality_runs(core, 204, seed=27, steps=6, substep_budget=150)
    print(f"\nnative core vs Stepper: {kinds}, worst {worst[1]} {worst[0]:.3g} in set {worst[2]}")
    assert kinds["sets"] >= 200 and kinds["nonlinear"] >= 40 and kinds["front_only"] >= 100


@pytest.mark.slow
def test_equal_to_the_python_stepper_long_runs(core):
    worst, kinds = equality_runs(core, 240, seed=2701, steps=400, substep_budget=20000, distinct_steps=12)
    print(f"\nnative core vs Stepper (long): {kinds}, worst {worst[1]} {worst[0]:.3g} in set {worst[2]}")


def exact_run(args, digits=60):
    """The run of python_run(*args) without road_front_only in mpmath at `digits` digits: expm of
    the augmented matrix (mpmath's own Taylor scaling and squaring) and every step and output
    product, over the same double matrices (the ones both engines step, ts.stepping_model's).  An
    independent reference."""
    mpmath = pytest.importorskip("mpmath")
    sus, fore_aft, front_only, p, _, w0, hs, ws = args
    assert not front_only
    m = ts.stepping_model({**p, "cab_fore_aft": fore_aft}, sus)
    n, Aa = m.n_states, tm.augmented_matrix(m)
    with mpmath.workdps(digits):
        Cy, Dz, Dv, Df = (mpmath.matrix(a.tolist()) for a in (m.Cy, m.Dz, m.Dv, m.Df))
        expm = {}

        def out(x, w, s):
            u, v, f = (mpmath.matrix([float(q) for q in part]) for part in (w[:4], w[4:8], w[8:]))
            return np.array((Cy * x + Dz * (u + v * mpmath.mpf(s)) + Dv * v + Df * f).tolist(), float).ravel()
        x = mpmath.matrix(n, 1)
        ys = [out(x, np.asarray(w0), 0.0)]
        for h, w in zip(hs, ws):
            if h not in expm:
                expm[h] = mpmath.expm(mpmath.matrix(Aa.tolist()) * mpmath.mpf(float(h)))
            x = (expm[h] * mpmath.matrix(list(x) + [mpmath.mpf(float(q)) for q in w]))[:n, 0]
            ys.append(out(x, np.asarray(w), float(h)))
    return ys


@pytest.mark.slow
def test_stiff_sets_against_an_exact_reference(core):
    """Three of the default test's stiff sets (41: ECD, 85: EIC, 113: ECD; ||Aa h||_1 = 1.1e7, 2.7e6,
    3.4e6) against a 60-digit run (about 15 s of mpmath each).  With scipy's expm in double both
    engines were 5e-10 .. 3e-8 off it (eps ||Aa h||_1 carried through the squarings); with the
    double-double exponential of stiff steps (tm.expm_double_double, tc_expm_dd) sets 85 and 113
    are within 1e-10.  Set 41 is ill-conditioned: one rounding of A moves its outputs by ~1e-8, so
    both engines are held to 10x that there (and to each other within 1e-9 by the equality test)."""
    pytest.importorskip("mpmath")
    picked = {k: args for k, args, _ in drawn_runs(114, 27, 6, 150) if k in (41, 85, 113)}
    for k, args in picked.items():
        exact = exact_run(args)
        py, nat = python_run(*args), native_run(core, *args)
        e_py, e_nat = compare(exact, py)[0], compare(exact, nat)[0]
        print(f"\nset {k}: Python engine {e_py:.2g}, native core {e_nat:.2g} of the peak from the exact run")
        if k == 41:
            sens = compare(py, python_run(*args, perturb_a=1))[0]
            assert sens > 1e-9 and max(e_py, e_nat) <= 10 * sens, (k, sens, e_py, e_nat)
        else:
            assert max(e_py, e_nat) <= 1e-10, (k, e_py, e_nat)


# ---------------------------------------------------------------------------------------------
# the generated code is the Python model's
# ---------------------------------------------------------------------------------------------

def test_generated_code_follows_the_python_sources():
    """truckcab_gen.c records the digest of the Python files it was generated from: a change to
    the model (a parameter, a mount type, an output, an equation) fails here until
    `python fmu_src/native/gen_native.py` is run again."""
    digest = gen_native.source_digest()
    for path in (NATIVE / "truckcab_gen.c", NATIVE / "truckcab_gen.h", ROOT / "fmu_src" / "truckcab_gen.py"):
        assert f"sources sha256 {digest}" in path.read_text(), (
            f"{path.name} is stale: run `{gen_native.COMMAND}` and commit the result")


@pytest.mark.slow
def test_generated_code_is_up_to_date(tmp_path):
    """Regenerating gives the committed files byte for byte (~20 s of sympy), the Python twin too."""
    gen_native.main(["--out", str(tmp_path)])
    for name, there in (("truckcab_gen.c", NATIVE), ("truckcab_gen.h", NATIVE), ("truckcab_gen.py", ROOT / "fmu_src")):
        assert (tmp_path / name).read_text() == (there / name).read_text(), f"{name} differs"


def test_tables_are_the_facade_variables():
    """Every parameter of tm.PARAMS is in the native table with its value reference, unit,
    range and start; the variable table has every variable of TruckCab.fmu."""
    text = (NATIVE / "truckcab_gen.c").read_text()
    for q in tm.PARAMS:
        line = next(ln for ln in text.splitlines() if ln.startswith(f'    {{"{q.name}", "{q.unit}"'))
        assert f'"{q.range_text()}", {vr(q.name)}u, {float(q.default)!r},' in line, line
    vr("m_c")
    for name, k in VR.items():
        assert f'    {{"{name}", ' in text and f"{k}u, " in text, name


def test_matrices_equal_build_model(core):
    rng = np.random.default_rng(5)
    differ = 0
    for k in range(12):
        sus, fore_aft, _, p = draw_case(rng, k)
        assert core.one("reset") == "ok"
        for c in [f"string {vr('suspension')} {sus}", f"string {vr('cab_fore_aft')} {fore_aft}"] + [
                f"real {vr(n)} {v!r}" for n, v in p.items()]:
            assert core.one(c) == "ok", c
        ans = core.ask("mats", 12)
        got = {a.split()[0]: np.array([float(x) for x in a.split()[1:]]) for a in ans[1:]}
        m = tm.build_model({**p, "cab_fore_aft": fore_aft}, sus)
        twin = ts.stepping_model({**p, "cab_fore_aft": fore_aft}, sus)
        assert int(ans[0].split()[1]) == m.n_states
        for name, stride in (("A", 20), ("Bz", 4), ("Bv", 4), ("Bf", 2), ("G", 2), ("Cy", 20), ("Dz", 4),
                             ("Dv", 4), ("Df", 2), ("Hy", 2), ("mount_rows", 9)):
            ref = getattr(m, name)
            c = got[name].reshape(-1, stride)[:ref.shape[0], :ref.shape[1]]
            # the generated C is build_model's equations: equal to rounding
            assert np.abs(c - ref).max() <= 1e-14 * np.abs(ref).max(), (k, name)
            # the Python engine steps the generated statements (truckcab_gen.py): the same bits
            assert np.array_equal(c, getattr(twin, name)), (k, name, np.abs(c - getattr(twin, name)).max())
            differ += int(np.sum(c != ref))
    assert differ > 0                        # build_model's numpy products round otherwise: why the twin


# ---------------------------------------------------------------------------------------------
# numerics
# ---------------------------------------------------------------------------------------------

def test_expm_and_spectral_radius(core):
    import scipy.linalg
    rng = np.random.default_rng(8)
    for n, scale in ((2, 0.01), (5, 1.0), (20, 3.0), (30, 0.1), (30, 50.0)):
        a = rng.normal(size=(n, n)) * scale
        text = " ".join(repr(float(x)) for x in a.ravel())
        e = np.array([float(x) for x in core.one(f"expm {n} {text}").split()[1:]]).reshape(n, n)
        ref = scipy.linalg.expm(a)
        assert np.abs(e - ref).max() <= 1e-12 * np.abs(ref).max(), (n, scale)
        # the Python engine's twin of tc_expm (road_front_only pieces): the same bits, where scipy's
        # BLAS/LAPACK round otherwise
        assert np.array_equal(ts.expm_like_core(a), e), (n, scale)
        assert n < 5 or not np.array_equal(ref, e)
        if n <= 20:
            r = float(core.one(f"radius {n} {text}").split()[1])
            assert r == pytest.approx(np.abs(np.linalg.eigvals(a)).max(), rel=1e-12)


def test_double_double_expm_of_a_stiff_matrix(core):
    """tm.expm_double_double on a stiff 8 x 8 matrix (poles -1 .. -1e8, ||A||_1 ~ 1e9) within 4 ulps of
    the largest entry from a 40-digit mpmath exponential of the same double matrix, where scipy's expm
    in double is off by far more; tc_expm_dd gives the same bits."""
    mpmath = pytest.importorskip("mpmath")
    import scipy.linalg
    rng = np.random.default_rng(3)
    V = rng.normal(size=(8, 8))
    a = V @ np.diag(-np.logspace(0, 8, 8)) @ np.linalg.inv(V)
    with mpmath.workdps(40):
        ref = np.array(mpmath.expm(mpmath.matrix(a.tolist())).tolist(), float)
    scale = np.abs(ref).max()
    e = tm.expm_double_double(a)
    assert np.abs(e - ref).max() <= 4 * np.spacing(scale), np.abs(e - ref).max() / scale
    assert np.abs(scipy.linalg.expm(a) - ref).max() > 1e4 * np.spacing(scale)     # what it is for
    text = " ".join(repr(float(x)) for x in a.ravel())
    c = np.array([float(x) for x in core.one(f"expmdd 8 {text}").split()[1:]]).reshape(8, 8)
    assert np.array_equal(c, e)


@pytest.mark.parametrize("v", [1e-6, 0.01, 1e20, 123456.0, 1.5e-5, -0.0, 1e16, 9999999999999998.0, 0.1,
                               80 / 3.6, math.nan, -math.inf, 5e-324, 1.7976931348623157e308, 1e-4, -2.5])
def test_repr_is_pythons(core, v):
    assert core.one(f"repr {v!r}") == f"s {v!r}"


# ---------------------------------------------------------------------------------------------
# bad values: the Python FMU's messages, nothing changed
# ---------------------------------------------------------------------------------------------

def python_message(fn):
    try:
        fn()
    except tm.ParameterError as exc:
        return str(exc)
    return None


def test_range_messages_are_the_python_ones(core):
    rng = np.random.default_rng(11)
    for q in tm.PARAMS:
        bad = [math.nan, math.inf]
        if q.lower is not None:
            bad += [q.lower - abs(q.lower) * 0.5 - 1.0] + ([q.lower] if q.lower_open else [])
        if q.upper is not None:
            bad += [q.upper * (1 + rng.uniform(0.01, 3))]
        for v in bad:
            want = python_message(lambda q=q, v=v: tm.check_ranges({q.name: v}))
            assert want is not None
            assert core.one(f"real {vr(q.name)} {v!r}") == "err " + want
    assert core.one(f"real {vr('max_substep')} 0.5") == (
        "err max_substep = 0.5 s is out of range: must be >= 1e-06 and <= 0.01")
    assert core.one(f"real {vr('road_z_2')} nan") == "err road_z_2 = nan is not finite"
    assert core.one(f"real {vr('seat_az')} 1") == "err seat_az is an output and cannot be set"
    assert core.one(f"string {vr('suspension')} soft") == (
        "err suspension = 'soft' is not allowed: use one of conventional, eic, ecd")
    assert core.one(f"string {vr('cab_fore_aft')} roof") == "err " + python_message(
        lambda: tm.check_structure("cab_fore_aft", "roof"))


@pytest.mark.parametrize("sus,over", [
    ("conventional", {"k5": 0.0}), ("eic", {"c6": 0.0}), ("ecd", {"kq5": 1.0}), ("eic", {"cn6": 2.0}),
    ("conventional", {"k6": 0.0, "kc6": 0.0}), ("ecd", {"k5": 0.0})])
def test_combination_messages_are_the_python_ones(core, sus, over):
    want = python_message(lambda: tm.check_combination({**tm.DEFAULTS, **over}, sus))
    assert want is not None
    for c in [f"string {vr('suspension')} {sus}"] + [f"real {vr(k)} {v!r}" for k, v in over.items()]:
        assert core.one(c) == "ok"                       # before initialization: any order
    assert core.one("init 0") == "err " + want
    assert core.one("out").startswith("err ")            # no model, no NaN either


def test_after_initialization_a_change_must_leave_a_valid_model(core):
    assert core.one("init 0") == "ok"
    want = python_message(lambda: tm.check_combination({**tm.DEFAULTS, "k5": 0.0}, "conventional"))
    assert core.one(f"real {vr('k5')} 0") == "err " + want
    assert core.one(f"string {vr('suspension')} eic") == (
        "err suspension is a fixed parameter: set it before initialization or after fmi2Reset")
    assert core.one(f"real {vr('k5')} 1.5e5") == "ok"     # tunable
    assert core.ask("run 1\n0.001 " + " ".join(["0.0"] * 10))[0].startswith("y ")
    assert core.ask("run 1\n-1 " + " ".join(["0.0"] * 10))[0] == (
        "err communication step size = -1.0 s: must be > 0 and finite")


# ---------------------------------------------------------------------------------------------
# initialization mode, equilibrium, state
# ---------------------------------------------------------------------------------------------

LOADED = [0.01, -0.004, 0.006, 0.002, 0.0, 0.0, 0.0, 0.0, 300.0, -150.0]


@pytest.mark.parametrize("sus,extra,front_only", [
    ("conventional", {}, False), ("eic", {}, False), ("ecd", {"cab_fore_aft": "tractor_cg"}, False),
    ("conventional", {"kq5": 2e6, "kc6": 5e8, "cn5": 2e4}, False), ("conventional", {"k5": 0.0, "kc5": 5e8}, False),
    ("conventional", {}, True), ("eic", {"kq5": 0.0}, True)])
def test_equilibrium_and_initialization_mode_outputs(core, sus, extra, front_only):
    """A loaded start (road and actuator forces non-zero): the outputs read before
    initialization (issue 32) equal those after it, and both the Python engine's."""
    fore_aft = extra.pop("cab_fore_aft", "mount_plane") if "cab_fore_aft" in extra else "mount_plane"
    p = {**tm.DEFAULTS, **extra}
    cmds = [f"string {vr('suspension')} {sus}", f"string {vr('cab_fore_aft')} {fore_aft}",
            f"bool {vr('road_front_only')} {int(front_only)}"] + [f"real {vr(k)} {v!r}" for k, v in extra.items()]
    cmds += [f"real {vr(n)} {x!r}" for n, x in zip(INPUTS, LOADED)]
    for c in cmds:
        assert core.one(c) == "ok"
    before = floats(core.one("out"))
    assert core.one("init 0") == "ok"
    after = floats(core.one("out"))
    py = np.array(python_run(sus, fore_aft, front_only, p, 1e-3, np.array(LOADED), [], [])[0])
    assert np.all(np.isfinite(before))
    assert np.abs(before - after).max() <= 1e-12 * np.abs(py).max()
    # each output to 1e-9 of itself, plus 1e-12 of the largest (rates and forces that are zero in
    # exact arithmetic come out as rounding, ~1e-11 N of a 300 N force)
    assert np.all(np.abs(after - py) <= 1e-9 * np.abs(py) + 1e-12 * np.abs(py).max())


@pytest.mark.parametrize("sus,extra,front_only", [
    ("conventional", {}, False), ("ecd", {}, True), ("conventional", {"kq5": 2e6, "cn6": 1e4}, False),
    ("conventional", {"kc5": 5e8}, True)])
def test_state_round_trips_and_restores_in_another_instance(core, sus, extra, front_only):
    rng = np.random.default_rng(4)
    hs = list(10 ** rng.uniform(-4, -2.3, size=60))
    ws = road(rng, 61, hs + [hs[-1]], "random", 0.01)
    for c in [f"string {vr('suspension')} {sus}", f"bool {vr('road_front_only')} {int(front_only)}"] + [
            f"real {vr(k)} {v!r}" for k, v in extra.items()]:
        assert core.one(c) == "ok"
    assert core.one("init 0") == "ok"

    def run(a, b):
        lines = [f"run {b - a}"] + [" ".join(repr(float(x)) for x in (h, *w)) for h, w in zip(hs[a:b], ws[a + 1:b + 1])]
        return [floats(y) for y in core.ask("\n".join(lines), b - a)]
    run(0, 30)
    assert core.one("save 0").startswith("ok ")
    first = run(30, 60)
    assert core.one("load 0") == "ok"
    assert np.array_equal(np.array(run(30, 60)), np.array(first))          # bit for bit
    assert core.one("load_into_new 0") == "ok"
    assert np.array_equal(np.array(run(30, 60)), np.array(first))


def test_a_bad_state_is_refused_and_changes_nothing(core, driver, tmp_path):
    assert core.one("init 0") == "ok"
    assert core.one("load 3").startswith("err FMU state: not a TruckCab state")
    y = core.one("out")
    assert core.ask("run 1\n0.002 " + " ".join(["0.0"] * 10))[0].startswith("y ")
    assert y.startswith("y ")
