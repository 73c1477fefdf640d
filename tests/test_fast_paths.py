"""The FMU's fast paths (set the inputs, step, read the outputs) against the plain generic
paths they replace: same numbers to 1e-12 of each signal's size, same validation.

The facade is driven directly in Python (the methods pythonfmu's binary calls), one instance
with ``fast = False`` beside one with the fast paths on.
"""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

SRC = Path(__file__).resolve().parent.parent / "fmu_src"
INPUTS = [f"road_z_{i}" for i in range(1, 5)] + [f"road_v_{i}" for i in range(1, 5)] + [
    "cab_force_front", "cab_force_rear"]


@pytest.fixture(scope="module")
def facade():
    sys.path.insert(0, str(SRC))
    try:
        import truckcab_fmu
        yield truckcab_fmu
    finally:
        sys.path.remove(str(SRC))


def make(facade, fast, params=None, suspension="conventional", max_substep=None):
    s = facade.TruckCab(instance_name="fast" if fast else "plain")
    s.fast = fast
    vr = {v.name: k for k, v in s.vars.items()}
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.set_string([vr["suspension"]], [suspension])
    if max_substep:
        s.set_real([vr["max_substep"]], [max_substep])
    if params:
        s.set_real([vr[k] for k in params], list(params.values()))
    s.set_real([vr[k] for k in INPUTS], [0.01, 0.0, -0.005, 0.002, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    s.exit_initialization_mode()
    assert s.mode == "step" and not s.log_queue
    return s, vr


def drive(s, vr, n, h, seed, tune=None):
    """n steps of random inputs; the inputs set as one batch of ten, as a shuffled subset
    and as single values; outputs read in a scrambled order.  Returns (n, k) outputs and states."""
    rng = np.random.default_rng(seed)
    outs = ["cab_defl_rear", "seat_az", "tire_force_3", "seat_ax", "mount_force_front", "cab_defl_front",
            "cab_az", "axle_z_4", "trailer_pitch"]
    ys, xs = [], []
    t = 0.0
    for k in range(n):
        u = rng.normal(size=10) * np.r_[0.01 * np.ones(4), 0.2 * np.ones(4), 300.0, 300.0]
        if k % 3 == 0:
            s.set_real([vr[c] for c in INPUTS], u.tolist())
        elif k % 3 == 1:
            order = rng.permutation(10)[:7]
            s.set_real([vr[INPUTS[i]] for i in order], u[order].tolist())
        else:
            s.set_real([vr["road_v_2"]], [float(u[5])])
        ys.append(s.get_real([vr["seat_az"], vr["tire_force_1"]]))   # direct feedthrough, before the step
        if tune is not None and k == n // 2:
            s.set_real([vr[p] for p in tune], list(tune.values()))    # tunable in step mode
        s.do_step(t, h)
        t += h
        ys.append(s.get_real([vr[o] for o in outs[: 3 + k % 7]]) + [math.nan] * (6 - k % 7))
        ys.append(s.get_real([vr[o] for o in outs]))                   # a second read of the same step
        xs.append(s.x.copy())
    assert not s.log_queue, s.log_queue
    return np.array(ys[1::3]), np.array(ys[2::3]), np.array(ys[0::3]), np.array(xs)


def assert_same(a, b, rtol=1e-12):
    """Equal within rtol of each column's largest magnitude (signals cross zero)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    assert np.array_equal(np.isnan(a), np.isnan(b))
    scale = np.nanmax(np.abs(b), axis=0)
    assert np.all(scale > 0)
    err = np.nanmax(np.abs(a - b), axis=0) / scale
    assert err.max() <= rtol, err.max()


@pytest.mark.parametrize("case", [
    dict(),
    dict(suspension="ecd"),
    dict(suspension="eic", tune={"k5": 1.4e5, "c6": 7e3}),
    dict(params={"kq5": 2e6, "kc6": 5e8, "cn5": 2e4}),                    # RK4, one substep
    dict(params={"kq6": 1e6, "cn6": 1e4}, max_substep=3e-4, h=0.002),      # RK4, 7 substeps
])
def test_fast_paths_equal_plain_paths(facade, case):
    h = case.get("h", 0.001)
    got, want = [], []
    for fast, store in ((True, got), (False, want)):
        s, vr = make(facade, fast, case.get("params"), case.get("suspension", "conventional"),
                     case.get("max_substep"))
        store.extend(drive(s, vr, 600, h, seed=3, tune=case.get("tune")))
        if fast:
            assert s._fastc and s._set_plan and s._get_plan, "the fast paths were not taken"
    for a, b in zip(got, want):
        assert_same(a, b)
    # the run moved: not a comparison of zeros
    assert np.nanstd(want[1][:, 1]) > 0.1


def test_variable_steps_and_rereading_inputs(facade):
    """Step sizes that change every step (one cached matrix per size) and inputs read
    back through get_real (the generic path) agree too."""
    res = []
    for fast in (True, False):
        s, vr = make(facade, fast)
        t, out = 0.0, []
        for k in range(200):
            h = (0.5e-3, 1e-3, 2e-3)[k % 3]
            s.set_real([vr["road_z_1"], vr["road_v_1"]], [0.01 * math.sin(9 * t), 0.09 * math.cos(9 * t)])
            s.do_step(t, h)
            t += h
            out.append(s.get_real([vr["seat_az"], vr["road_z_1"], vr["cab_defl_front"]]))
        res.append(np.array(out))
    assert_same(res[0], res[1])
    assert np.array_equal(res[0][:, 1], res[1][:, 1])


def test_fast_set_keeps_the_batch_rule_and_names_the_variable(facade):
    s, vr = make(facade, True)
    ids = [vr[c] for c in INPUTS]
    s.set_real(ids, [0.001 * i for i in range(10)])
    before = s.get_real(ids)
    bad = [0.5] * 10
    bad[6] = math.nan
    s.set_real(ids, bad)
    assert s.get_real(ids) == before                       # nothing half-written
    (msg,) = [m for m in s.log_queue]
    assert "road_v_3" in msg.msg and "not finite" in msg.msg
    s.log_queue.clear()
    s.set_real([vr["road_z_2"], vr["cab_force_rear"]], [1.0, -math.inf])
    assert "cab_force_rear" in s.log_queue[0].msg and s.get_real(ids) == before
    s.log_queue.clear()
    # an output in the batch is refused as a whole
    s.set_real([vr["road_z_1"], vr["seat_az"]], [0.3, 1.0])
    assert "seat_az is an output" in s.log_queue[0].msg and s.get_real(ids) == before
    s.log_queue.clear()
    # a fixed parameter after initialization, with inputs in the same batch
    s.set_real([vr["road_z_1"], vr["max_substep"]], [0.3, 1e-4])
    assert "fixed parameter" in s.log_queue[0].msg and s.get_real(ids) == before
    s.log_queue.clear()
    # huge but finite values overflow the batch sum: still accepted, by the generic path
    s.set_real([vr["cab_force_front"], vr["cab_force_rear"]], [1.7e308, 1.7e308])
    assert not s.log_queue and s.get_real([vr["cab_force_front"]]) == [1.7e308]


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_fast_step_reports_like_the_plain_one(facade):
    s, vr = make(facade, True)
    s.do_step(0.5, 1e-3)                                    # wrong time
    assert "fmi2DoStep at t = 0.5 s but the FMU is at t = 0.0 s" in s.log_queue[-1].msg
    s.do_step(0.0, -1e-3)
    assert "communication step size = -0.001 s" in s.log_queue[-1].msg
    s.log_queue.clear()
    # a state that overflows: reported, and the FMU keeps its last finite state
    s.set_real([vr["road_z_2"]], [1.7e308])                # the tire force alone overflows
    assert not s.log_queue
    x0 = s.x.copy()
    s.do_step(0.0, 1e-3)
    assert "the state became non-finite" in s.log_queue[-1].msg
    assert np.array_equal(s.x, x0) and s.t == 0.0
