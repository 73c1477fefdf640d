"""Active cab suspension: CabController.fmu in the loop with TruckCab.fmu.

Truths used: TruckCab's own passive run (bit for bit), the closed loop's exact
steady-state response to the same road cosines (frequency domain, eq. (4)
with the controller composed in), the law's own bounds (saturation, a damper
only dissipates), the Riccati design's eigenvalues, and the other FMI hosts.
"""
import numpy as np
import pytest

from fmu_src import cab_control as cc
from fmu_src import truckcab_model as tm
from harness import active, frequency as fq
from harness.road import road_from_spec
from helpers import (HOST_N, HOST_OUTS, HOST_STEP, RawFMU, active_host_case, check_active_ssp_in_the_ecos_command_line,
                     ecospy_or_skip, fmpy_master, libcosimpy_or_skip)

SPEED = 80 / 3.6
# docs/active.md, paper road, 80 km/h, exact (frequency domain): passive and skyhook c_sky = 10 kN.s/m
PASSIVE_AZ_WK = 2.0596
SKYHOOK_AZ_WK = 1.5634


@pytest.fixture(scope="module")
def cab_system(fmu_path):
    s = active.system(fmu=fmu_path)
    yield s
    s.close()


@pytest.fixture(scope="module")
def paper_road():
    return road_from_spec("paper", SPEED, seed=0)


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.slow
@pytest.mark.parametrize("law, cparams", [("passive", {}), ("skyhook", {"c_sky": 0.0}),
                                          ("groundhook", {"c_gnd": 0.0})])
def test_passive_law_and_zero_gains_reproduce_truckcab_exactly(cab_system, session, paper_road, law, cparams):
    from harness.simulate import simulate
    res = active.simulate(paper_road, SPEED, 3.0, 0.001, law=law, cparams=cparams, sys_=cab_system)
    ref = simulate(paper_road, SPEED, 3.0, 0.001, session=session)
    for o in ("seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear"):
        assert np.array_equal(res[o], ref[o]), o
    assert not np.any(res["cab_force_front"]) and not np.any(res["cab_force_rear"])
    assert np.abs(ref["seat_az"]).max() > 1.0


def test_frequency_domain_passive_law_is_the_passive_model():
    got = active.analyze(law="passive", n_per_hz=50)
    assert {k: got[k] for k in fq.METRIC_KEYS} == pytest.approx(fq.analyze(n_per_hz=50), rel=1e-12)
    assert got["act_force_front_rms"] == 0 and got["act_power_mean"] == 0


@pytest.mark.slow
def test_skyhook_lowers_the_weighted_rms_by_the_studys_numbers(cab_system, paper_road):
    exact = active.analyze(law="skyhook", cparams={"c_sky": 10e3})
    assert exact["az_wk_rms"] == pytest.approx(SKYHOOK_AZ_WK, abs=1e-3)
    assert active.analyze(law="passive")["az_wk_rms"] == pytest.approx(PASSIVE_AZ_WK, abs=1e-3)
    # the co-simulation over 30 s of the paper road against the exact response to the
    # same road cosines on the same window: the study measured +2.1 % at this step (the
    # coupling delay), so within 3 %; and far below the passive value
    res = active.simulate(paper_road, SPEED, 30.0, 0.001, law="skyhook", cparams={"c_sky": 10e3},
                          sys_=cab_system)
    got = active.time_metrics(res, 0.001, settle=5.0)
    cl = active.closed_loop_model(tm.build_model(), "skyhook", {"c_sky": 10e3})
    want = active.steady_state_metrics(cl, paper_road, res["time"], 5.0)
    assert got["az_wk_rms"] == pytest.approx(want["az_wk_rms"], rel=0.03)
    assert got["az_wk_rms"] > want["az_wk_rms"]          # the delay costs, it never helps here
    passive = active.steady_state_metrics(tm.build_model(), paper_road, res["time"], 5.0)
    assert got["az_wk_rms"] < 0.8 * passive["az_wk_rms"]


@pytest.mark.slow
def test_saturation_holds_at_every_step(cab_system, paper_road):
    res = active.simulate(paper_road, SPEED, 5.0, 0.002, law="skyhook", cparams={"c_sky": 50e3, "f_max": 400.0},
                          sys_=cab_system)
    for f in cc.FORCES:
        assert np.abs(res[f]).max() <= 400.0
        assert np.abs(res[f]).max() > 0.99 * 400.0      # the limit was reached
    lqr = active.simulate(paper_road, SPEED, 5.0, 0.002, law="lqr", cparams={"f_max": 300.0}, sys_=cab_system)
    assert np.abs(lqr["cab_force_front"]).max() <= 300.0 < 1.01 * np.abs(lqr["cab_force_front"]).max()


@pytest.mark.slow
def test_semi_active_damper_never_injects_energy(cab_system, paper_road):
    """Consistent coupling: the damper's force -c y' uses the rate at the same
    communication point; force * deflection rate <= 0 at every step and
    c_min |y'| <= |f| <= c_max |y'|."""
    cp = {"c_sky": 20e3, "c_min": 300.0, "c_max": 20e3}
    res = active.simulate(paper_road, SPEED, 5.0, 0.001, law="semi-active", cparams=cp, order="consistent",
                          sys_=cab_system)
    for f, r in zip(cc.FORCES, active.RATES):
        power = res[f] * res[r]
        assert np.all(power <= 0.0)
        assert np.all(np.abs(res[f]) <= cp["c_max"] * np.abs(res[r]) * (1 + 1e-12))
        assert np.all(np.abs(res[f]) >= cp["c_min"] * np.abs(res[r]) * (1 - 1e-12))
        assert np.abs(res[f]).max() > 500.0
    # with the jacobi order the force uses the previous step's rate: energy flows in only
    # where the rate changes sign within a step, a small share of what is dissipated
    jac = active.simulate(paper_road, SPEED, 5.0, 0.001, law="semi-active", cparams=cp, sys_=cab_system)
    p = jac["cab_force_front"] * jac["cab_defl_rate_front"]
    assert np.sum(np.maximum(p, 0)) < 0.01 * np.sum(np.maximum(-p, 0))


def test_semi_active_coefficient_clips_to_the_damper():
    c = cc.semi_active_coefficient(np.array([-100.0, 100.0]), np.array([0.1, 0.1]), 50.0, 500.0)
    assert c.tolist() == [500.0, 50.0]         # 1000 N.s/m asked -> c_max; energy asked -> c_min
    c = cc.semi_active_coefficient(np.array([-20.0, 5.0]), np.array([0.1, 0.0]), 50.0, 500.0)
    assert c == pytest.approx([200.0, 50.0], rel=1e-12)
    # rounding-level rates (a start from rest) are no motion: c_min whatever their signs, not
    # c_max by the sign of a 1e-19 m/s rate; just above the resolution the law acts
    for f_sky, rate in ((-1e-16, 1e-19), (1e-16, -1e-19), (-3e-9, 1e-9), (-1.0, 0.0)):
        assert cc.semi_active_coefficient(np.array([f_sky]), np.array([rate]), 50.0, 500.0).tolist() == [50.0]
    assert cc.semi_active_coefficient(np.array([-3e-7]), np.array([1.5e-9]), 50.0, 500.0) == pytest.approx([200.0])


def test_lqr_design_is_stable_and_better_than_passive():
    poles = active.closed_loop_poles(law="lqr")
    assert poles.real.max() < 0
    p = cc.check_parameters("lqr", {})
    design = cc.lqr_design(p)
    assert np.linalg.eigvals(design.A_design).real.max() < 0
    # the composed loop is the Riccati design's closed loop: same eigenvalues
    assert np.sort_complex(poles) == pytest.approx(np.sort_complex(np.linalg.eigvals(design.A_design)), rel=1e-6)
    m = active.analyze(law="lqr")
    assert m["az_wk_rms"] < 0.6 * PASSIVE_AZ_WK


@pytest.mark.slow
def test_lqr_cosimulation_matches_the_frequency_domain(cab_system):
    """The road cosines of one realization through the co-simulation (0.5 ms:
    the coupling delay is small) and through the exact closed loop: within 1 %."""
    road = road_from_spec("paper", SPEED, seed=3)
    step = 0.0005
    res = active.simulate(road, SPEED, 15.0, step, law="lqr", cparams={"f_max": 1e6}, sys_=cab_system)
    exact = active.steady_state_metrics(active.closed_loop_model(tm.build_model(), "lqr"), road,
                                        res["time"], 4.0)
    got = active.time_metrics(res, step, settle=4.0)
    for k in fq.METRIC_KEYS:
        assert got[k] == pytest.approx(exact[k], rel=0.01), k


@pytest.mark.slow
def test_coupling_delay_error_is_first_order_in_the_step(cab_system):
    """The co-simulation's deviation from the exact closed loop halves with the step:
    it is the one-step coupling delay (and hold), not a modelling difference."""
    road = road_from_spec("paper", SPEED, seed=4)
    cl = active.closed_loop_model(tm.build_model(), "skyhook", {"c_sky": 10e3})
    err = []
    for step in (0.002, 0.001):
        res = active.simulate(road, SPEED, 12.0, step, law="skyhook", cparams={"c_sky": 10e3}, sys_=cab_system)
        exact = active.steady_state_metrics(cl, road, res["time"], 4.0)
        err.append(active.time_metrics(res, step, settle=4.0)["az_wk_rms"] / exact["az_wk_rms"] - 1)
    assert 0.01 < err[0] < 0.08
    assert err[0] / err[1] == pytest.approx(2.0, rel=0.2)


@pytest.mark.parametrize("law", cc.LAWS)
def test_no_law_reads_the_measured_seat_az(law):
    """seat_az has direct feedthrough from the force; the LQR's Wk filter takes the design model's
    Caz x + Daz f instead, which for a consistent measurement is the same number."""
    rng = np.random.default_rng(1)
    m = tm.build_model()
    x, f = rng.normal(size=m.n_states) * 1e-2, np.array([300.0, -200.0])
    y = m.Cy @ x + m.Df @ f                                   # consistent measurements (no road feedthrough)
    meas = np.array([y[m.output_index(n)] for n in cc.INPUTS])
    runs = []
    for az in (meas[cc.I_AZ], 1e3):
        c = cc.Controller(law, {})
        c.f[:] = f
        for _ in range(3):
            c.step(np.r_[meas[:cc.I_AZ], az, meas[cc.I_AZ + 1:]], 0.002)
        runs.append(np.r_[c.f, c.c, c.xw])
    assert np.array_equal(runs[0], runs[1])
    if law == "lqr":
        lin = cc.linear_law("lqr", cc.check_parameters("lqr", {}))
        assert float(lin.Wy[0] @ meas + lin.Wf[0] @ f) == pytest.approx(meas[cc.I_AZ], rel=1e-12)
        assert np.any(runs[0][4:])


@pytest.mark.slow
@pytest.mark.parametrize("law", ["passive", "skyhook", "groundhook", "lqr"])
def test_every_law_but_the_semi_active_damper_is_the_same_in_every_coupling_order(fmu_path, law):
    """No law reads an output with direct feedthrough (the LQR's Wk filter takes the design model's
    seat_az from the state measurements and its own force, not TruckCab's seat_az), so jacobi (FMPy's
    SSP simulator, libcosim, ecos) and consistent (OMSimulator) give the same run, to rounding."""
    sig = ("seat_az", "cab_defl_front", "cab_defl_rate_rear", "tractor_pitch")
    runs = []
    with active.system(law, {}, road_params={"road": "paper", "seed": 5, "speed": SPEED}, fmu=fmu_path) as s:
        for order in ("jacobi", "consistent"):
            runs.append(s.run(0.001, 1500, record={"truck": sig, "controller": list(cc.FORCES)}, order=order,
                              sample="step"))
    for comp, names in (("truck", sig), ("controller", cc.FORCES)):
        for n in names:
            a, b = runs[0][comp][n], runs[1][comp][n]
            peak = np.max(np.abs(a))
            assert peak > 0 or law == "passive", n
            assert np.max(np.abs(a - b)) <= 1e-12 * max(peak, 1e-300) or np.array_equal(a, b), (n, _rel(a, b))
    if law == "lqr":
        assert np.max(np.abs(runs[0]["controller"]["cab_force_front"])) > 100.0


@pytest.mark.slow
@pytest.mark.parametrize("law, cparams", [("lqr", {}), ("semi-active", {"c_sky": 15e3})])
def test_ssp_in_libcosim_and_ecospy_matches_the_fmpy_master(fmu_path, tmp_path, law, cparams):
    """Both hosts couple as the master's jacobi order; libcosim's observer samples
    outputs right after the step, ecos after the next transfer (differs for
    seat_az, which has feedthrough from the actuator force): test both."""
    from fmpy import read_model_description
    path, c, truck = active_host_case(fmu_path, tmp_path, law, cparams)
    refs = {s: fmpy_master(fmu_path, c, truck, law, cparams, s) for s in ("step", "transfer")}
    assert _rel(refs["step"]["truck"]["seat_az"], refs["transfer"]["truck"]["seat_az"]) > 1e-3
    vr = {k: {v.name: v.valueReference for v in read_model_description(str(p)).modelVariables}
          for k, p in active.fmu_paths(fmu_path).items()}

    libcosimpy_or_skip()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    ex = CosimExecution.from_ssp_file(str(path), int(round(HOST_STEP * 1e9)))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    idx = {i.name.decode(): i.index for i in ex.slave_infos()}
    got = {o: [] for o in HOST_OUTS + list(cc.FORCES)}
    for _ in range(HOST_N):
        assert ex.step()
        for o, val in zip(HOST_OUTS, obs.last_real_values(idx["truck"], [vr["truck"][o] for o in HOST_OUTS])):
            got[o].append(val)
        for o, val in zip(cc.FORCES, obs.last_real_values(idx["controller"], [vr["controller"][o] for o in cc.FORCES])):
            got[o].append(val)
    ref = refs["step"]
    for o in HOST_OUTS:
        assert _rel(np.array(got[o]), ref["truck"][o][1:]) < 1e-6, ("libcosim", o)
    for o in cc.FORCES:
        assert _rel(np.array(got[o]), ref["controller"][o][1:]) < 1e-6, ("libcosim", o)

    ecospy_or_skip()
    from ecospy.EcosSimulation import EcosSimulation
    got = {o: [] for o in HOST_OUTS + list(cc.FORCES)}
    with EcosSimulation(step_size=HOST_STEP, ssp_path=str(path)) as sim:
        sim.init(parameter_set="case")
        for _ in range(HOST_N):
            sim.step()
            for o in HOST_OUTS:
                got[o].append(sim.get_real(f"truck::{o}"))
            for o in cc.FORCES:
                got[o].append(sim.get_real(f"controller::{o}"))
        sim.terminate()
    ref = refs["transfer"]
    for o in HOST_OUTS:
        assert _rel(np.array(got[o]), ref["truck"][o][1:]) < 1e-6, ("ecospy", o)
    for o in cc.FORCES:
        assert _rel(np.array(got[o]), ref["controller"][o][1:]) < 1e-6, ("ecospy", o)
    assert np.abs(ref["controller"]["cab_force_front"]).max() > 100.0


@pytest.mark.slow
def test_ssp_in_the_ecos_command_line(fmu_path, tmp_path):
    """The C++ ecos executable loads the .ssp (host environment from harness.hosts);
    its CSV has six decimals, so the match is to that precision."""
    check_active_ssp_in_the_ecos_command_line(fmu_path, tmp_path)


@pytest.mark.parametrize("name", ["TruckCab.fmu", "CabController.fmu"])
def test_fmus_pass_fmpy_validate(fmu_path, name):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(fmu_path.parent / name)) == []


def test_controller_fmu_reports_bad_values_as_fmi2error(fmu_path):
    """Each bad value is refused by the FMI call that carries it (fmi2Error, FMPy's
    FMICallException naming that call) with a log message naming the variable and the rule."""
    from fmpy.fmi1 import FMICallException
    r = RawFMU(fmu_path.parent / "CabController.fmu", "controller")
    try:
        with pytest.raises(FMICallException, match=r"^fmi2SetReal failed with status 3 \(error\)") as exc:
            r.setup(params={"f_max": -1.0})
        assert exc.value.status == 3
        assert any("f_max" in m and ">= 0" in m for _, _, m in r.messages)
        assert r.messages[-1][2].startswith("fmi2SetReal: f_max = -1.0 N is out of range")
        r.fmu.reset()
        r.setup(strings={"law": "skyhook"}, params={"c_sky": 1e4})
        r.set(cab_vz_front=0.1)
        r.fmu.doStep(0.0, 0.001)
        r.fmu.doStep(0.001, 0.001)
        f = r.get("cab_force_front")[0]
        assert -1e4 * 0.1 < f < 0                       # skyhook pushes against the upward motion, lagged
        with pytest.raises(FMICallException, match=r"^fmi2SetReal failed with status 3 \(error\)"):
            r.set(cab_vz_rear=float("nan"))
        assert "cab_vz_rear" in r.messages[-1][2] and "not finite" in r.messages[-1][2]
        assert r.get("cab_force_front")[0] == f         # nothing changed, the instance is usable
        r.fmu.doStep(0.002, 0.001)
        r.fmu.reset()
        with pytest.raises(FMICallException, match=r"^fmi2SetString failed with status 3 \(error\)"):
            r.setup(strings={"law": "bang-bang"})
        assert "passive, skyhook" in r.messages[-1][2]
        assert r.messages[-1][2].startswith("fmi2SetString: law = 'bang-bang' is not allowed")
        r.fmu.reset()
        with pytest.raises(FMICallException, match=r"^fmi2ExitInitializationMode failed with status 3 \(error\)"):
            r.setup(strings={"law": "semi-active"}, params={"c_min": 2e4, "c_max": 1e4})
        assert "c_min" in r.messages[-1][2]
        assert r.messages[-1][2].startswith("fmi2ExitInitializationMode: c_min = 20000 N.s/m must not exceed")
    finally:
        r.close()


@pytest.mark.slow
def test_ride_controller_command(capsys, tmp_path, fmu_path):
    import json
    from harness.cli import main
    argv = ["ride", "--controller", "skyhook", "--set", "controller.c_sky=12e3", "--set", "k5=120e3",
            "--duration", "6", "--json", "--out", str(tmp_path), "--fmu", str(fmu_path)]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    # the passive ride's keys (the strokes too, issue 30) and the actuator's
    assert (set(fq.METRIC_KEYS) | {"az_vdv", "stroke_front_rms", "stroke_rear_rms"} | set(active.ACTIVE_KEYS)
            == set(doc["metrics"]))
    assert doc["inputs"]["controller"]["parameters"]["c_sky"] == 12e3
    assert doc["inputs"]["parameters"]["k5"] == 120e3
    assert 100 < doc["metrics"]["act_force_front_rms"] < doc["metrics"]["act_force_front_peak"] <= 6000
    assert "cab_force_front" in (tmp_path / "ride.csv").read_text().splitlines()[0]
    for bad, words in [(["--set", "controller.c_sky=1"], "needs --controller"),
                       (["--controller", "lqr", "--set", "controller.f_max=-1"], "f_max"),
                       (["--controller", "bang"], "law = 'bang'"),
                       (["--controller", "lqr", "--set", "controller.zz=1"], "unknown controller parameter")]:
        assert main(["ride", "--duration", "6", "--out", str(tmp_path), "--fmu", str(fmu_path), *bad]) == 2
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1, err


@pytest.mark.parametrize("law", ["lqr", "semi-active"])
def test_controller_fmu_state_round_trip(fmu_path, law):
    """Get/set and serialization of the controller's whole state (actuator, valve,
    weighting filter): a continuation from a restored state is bit-identical."""
    r = RawFMU(fmu_path.parent / "CabController.fmu", "state")
    f = r.fmu
    try:
        r.setup(strings={"law": law})
        rng = np.random.default_rng(1)
        inputs = [dict(zip(cc.INPUTS, rng.normal(0, 0.05, len(cc.INPUTS)))) for _ in range(6)]

        def steps(k0, k1):
            out = []
            for k in range(k0, k1):
                r.set(**inputs[k])
                f.doStep(k * 0.001, 0.001)
                out.append(r.get(*cc.FORCES))
            return out
        steps(0, 3)
        state = f.getFMUstate()
        first = steps(3, 6)
        blob = f.serializeFMUstate(state)
        f.freeFMUstate(state)
        state = f.deSerializeFMUstate(blob)
        f.setFMUstate(state)
        f.freeFMUstate(state)
        again = steps(3, 6)
        assert again == first and np.abs(first).max() > 0
    finally:
        r.close()
