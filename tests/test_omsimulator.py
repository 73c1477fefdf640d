"""Issue 32: the project's SSP in OpenModelica's OMSimulator, against FMPy's SSP simulation.

Runs only where TRUCKCAB_OMSIMULATOR names the OMSimulator binary (OMSimulator is not a Python
package and is not installed here; docs/hosts.md, "OMSimulator", says what it needs).  Each case
writes the active SSP with one parameter set (OMSimulator applies only the last set it reads),
OMSimulator's annotation carrying the step (it ignores --stepSize for an SSP), every String
parameter also as its Integer twin (it drops String bindings: law_id, suspension_id, road_id), and
runs it: RoadProfile -> TruckCab (the passive set: the controller's forces are zero), the closed loop
with CabController (skyhook, LQR), and a non-default suspension (eic) on a non-default road
(iso8608:B) chosen by the twins alone, FMI 2.0 and 3.0.  OMSimulator exits 0 even when the
simulation failed, so its log is searched for errors and its result file for every communication
point.  It writes two rows per communication point: the first right after the step, the last after
the input transfer; they are compared with the FMPy master (harness.active.system) sampled the same
two ways, to 1e-9 of each signal's peak, in the coupling of FMPy's own SSP simulator (jacobi).
OMSimulator's transfer follows the outputs' dependencies instead (the master's order="consistent");
the two agree because no law reads an output with direct feedthrough (the LQR's Wk filter takes the
design model's seat_az from the states and its own force: docs/active.md).
"""
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fmu_src import cab_control as cc
from harness import active
from harness.active import ssp

OMS = os.environ.get("TRUCKCAB_OMSIMULATOR")
pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    not OMS, reason="TRUCKCAB_OMSIMULATOR is not set (it names the OMSimulator binary; docs/hosts.md, OMSimulator)")]
STEP, STOP = ssp.STEP_SIZE, 2.0
N = int(round(STOP / STEP))
SIGNALS = ["seat_az", "cab_defl_front", "cab_defl_rate_rear", "cab_vz_front", "tractor_pitch", "cab_stroke_front",
           "road_z_1"]
# what OMSimulator prints when a run failed although it exits 0
FAILURE_WORDS = ("error", "returned NAN", "failed", "Unable to")
# its one expected error: the String bindings (law, road, suspension) it drops; their Integer twins stand in
DROPPED_STRING = "Unknown ParameterBinding-type"
SPEED = 80 / 3.6


def omsimulator_cases():
    """The study's passive, skyhook and lqr sets (paper road, seed 2) and eic on iso8608:B (passive law)."""
    cases = {k: v for k, v in ssp.study_cases(seed=2, speed=SPEED).items() if k in ("passive", "skyhook", "lqr")}
    cases["eic_iso8608B"] = ssp.case("passive", suspension="eic", road="iso8608:B", seed=2, speed=SPEED)
    return cases


def read_oms_csv(path, component="truck"):
    """OMSimulator's result CSV -> {"step": {signal: (N + 1,)}, "transfer": {...}}: at each time the
    first row (right after the step) and the last (after the input transfer)."""
    with open(path) as f:
        head = [h.strip().strip('"') for h in f.readline().split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    k = np.rint(data[:, 0] / STEP).astype(int)
    first = np.r_[0, np.flatnonzero(np.diff(k)) + 1]
    last = np.r_[first[1:] - 1, len(k) - 1]
    cols = {h.rsplit(".", 1)[-1]: j for j, h in enumerate(head) if h.rsplit(".", 2)[-2:-1] == [component]}
    out = {}
    for which, rows in (("step", first), ("transfer", last)):
        out[which] = {"k": k[rows], **{s: data[rows, cols[s]] for s in SIGNALS if s in cols}}
    return out


@pytest.fixture(scope="module")
def oms():
    path = Path(OMS)
    if not (path.is_file() and os.access(path, os.X_OK)):
        pytest.fail(f"TRUCKCAB_OMSIMULATOR = {OMS!r} is not an executable file")
    return path


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", ["passive", "skyhook", "lqr", "eic_iso8608B"])
def test_the_ssp_in_omsimulator_equals_fmpys_ssp_simulation(oms, fmu_path, tmp_path, version, name):
    from fmu_src import road_profiles as rp
    fmu = Path(fmu_path) if version == 2 else Path(fmu_path).parent / "fmi3" / "TruckCab.fmu"
    cases = omsimulator_cases()
    c = cases[name]
    path = ssp.write_ssp(tmp_path / f"{name}{version}.ssp", cases, fmu=fmu, stop_time=STOP, only=name)
    result = tmp_path / f"{name}{version}.csv"
    run = subprocess.run([str(oms), str(path), f"--resultFile={result}", f"--stopTime={STOP!r}"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=900)
    log = run.stdout + run.stderr
    lines = log.splitlines()
    dropped = sum(DROPPED_STRING in line for line in lines)
    strings = sum(isinstance(v, str) for comp in c.values() for v in comp.values())
    # its closing count ("info:    3 errors") must be the dropped String bindings, no other error
    assert f"info:    {dropped} errors" in lines, log[-3000:]
    bad = [line for line in lines if any(w.lower() in line.lower() for w in FAILURE_WORDS)
           and DROPPED_STRING not in line and line != f"info:    {dropped} errors"]
    assert run.returncode == 0 and dropped == strings == 3 and not bad, log[-3000:]
    got = read_oms_csv(result)
    args = ssp.master_arguments(c)
    worst = {}
    for sample in ("step", "transfer"):
        with active.system(fmu=fmu, **args) as s:
            ref = s.run(STEP, N, record={"truck": SIGNALS, "controller": list(cc.FORCES)}, order="jacobi",
                        sample=sample)
        g = got[sample]
        assert list(g["k"]) == list(range(N + 1)), "OMSimulator did not reach every communication point"
        for sig in SIGNALS:
            want = np.asarray(ref["truck"][sig])
            err = np.max(np.abs(g[sig] - want)) / np.max(np.abs(want))
            worst[f"{sample}:{sig}"] = err
            assert err <= 1e-9, (sample, sig, err)
    if args["law"] != "passive":
        assert np.abs(ref["controller"]["cab_force_front"]).max() > 100.0     # the loop is closed
    # the twins chose what the Strings say: the road is RoadProfile's road (independent of both
    # masters: the profile itself at x = v t), the eic's stroke is not its deflection
    t = STEP * np.arange(N + 1)
    prof = rp.road_from_spec(c["road"]["road"], SPEED, seed=2)
    z = rp.SumOfSines(*prof.components(2000.0)).elevation(SPEED * t)
    assert np.max(np.abs(got["transfer"]["road_z_1"] - z)) <= 1e-9 * np.max(np.abs(z))
    eic = np.max(np.abs(got["step"]["cab_stroke_front"] - got["step"]["cab_defl_front"]))
    assert (eic > 1e-3 * np.max(np.abs(got["step"]["cab_defl_front"]))) == (args["suspension"] == "eic")
    print(f"omsimulator | FMI {version}.0 {name} | largest difference from FMPy's SSP simulation (jacobi), of the "
          f"peak: {max(worst.values()):.2g} ({max(worst, key=worst.get)})")
