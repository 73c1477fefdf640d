"""Issue 32: every String parameter has an Integer twin, for hosts that drop String bindings
(OMSimulator's SSP import): TruckCab's suspension_id and cab_fore_aft_id, RoadProfile's road_id
(with the event's numbers), CabController's law_id (tests/test_init_mode.py).  Python FMUs FMI 2.0
and 3.0 and the native TruckCab: the twin gives the run its String gives; out of range it is refused
with status Error and one log line naming it and its range, changing nothing; the FMU state keeps it.
Truths: the same FMU run with the String, and the road profile itself (road_profiles)."""
import numpy as np
import pytest

from fmu_src import road_profiles as rp
from fmu_src import truckcab_model as tm
from test_init_mode import Slave

INPUTS = {"road_z_1": 0.01, "road_z_2": -0.004, "road_z_3": 0.002, "road_z_4": 0.0, "cab_force_front": 300.0}
SIGNALS = ["cab_z", "seat_az", "cab_defl_front", "cab_stroke_front", "tractor_pitch"]


def _truck_paths(fmu_path):
    d = fmu_path.parent
    return {"python2": d / "TruckCab.fmu", "python3": d / "fmi3" / "TruckCab.fmu",
            "native2": d / "native" / "TruckCab.fmu", "native3": d / "native" / "fmi3" / "TruckCab.fmu"}


def _run(s, steps=40, h=0.005):
    """From initialization with INPUTS, then steps with the front road rising: SIGNALS after each step."""
    s.set(**INPUTS)
    s.fmu.exitInitializationMode()
    rows = []
    for k in range(steps):
        s.set(road_z_1=0.01 + 0.02 * np.sin(0.3 * k), road_v_1=0.02 * 0.3 / h * np.cos(0.3 * k))
        s.fmu.doStep(k * h, h)
        rows.append(s.get(SIGNALS))
    return np.array(rows)


def _refused(s, call):
    """call() must fail with status Error (FMPy raises) and add exactly one error line; returns it."""
    before = len(s.log(3))
    with pytest.raises(Exception, match="status 3"):
        call()
    lines = s.log(3)[before:]
    assert len(lines) == 1, lines
    return lines[0]


@pytest.mark.slow                     # the fmu_path fixture builds the FMUs
@pytest.mark.parametrize("which", ["python2", "python3", "native2", "native3"])
@pytest.mark.parametrize("sus, fore_aft", [("eic", "mount_plane"), ("ecd", "tractor_cg"),
                                           ("conventional", "tractor_cg")])
def test_truckcab_twins_run_as_the_strings(fmu_path, tmp_path, which, sus, fore_aft):
    path = _truck_paths(fmu_path)[which]
    by_string = Slave(path, tmp_path, "strings")
    by_string.enter()
    by_string.set(suspension=sus, cab_fore_aft=fore_aft)
    want = _run(by_string)
    by_string.close()
    s = Slave(path, tmp_path, "twins")
    s.enter()
    s.set(suspension="conventional", cab_fore_aft="mount_plane")        # the twins win over the Strings
    s.set_int("suspension_id", tm.SUSPENSION_TYPES.index(sus) + 1)
    s.set_int("cab_fore_aft_id", tm.STRUCTURES["cab_fore_aft"].index(fore_aft) + 1)
    line = _refused(s, lambda: s.set_int("suspension_id", 4))
    assert "suspension_id = 4 is out of range: must be >= 0 and <= 3" in line and "3: ecd" in line, line
    line = _refused(s, lambda: s.set_int("cab_fore_aft_id", -1))
    assert "cab_fore_aft_id = -1 is out of range: must be >= 0 and <= 2" in line, line
    get_int = s.fmu.getInt32 if s.v3 else s.fmu.getInteger
    assert list(get_int(s.vr(["suspension_id", "cab_fore_aft_id"]))) == [
        tm.SUSPENSION_TYPES.index(sus) + 1, tm.STRUCTURES["cab_fore_aft"].index(fore_aft) + 1]   # nothing changed
    got = _run(s)
    assert np.array_equal(got, want)
    assert np.max(np.abs(want)) > 0
    # fixed once initialized; the state keeps the twin (a state from another choice restores it)
    _refused(s, lambda: s.set_int("suspension_id", 1))
    state = s.fmu.getFMUState()
    s.fmu.reset()
    s.enter()
    assert list(get_int(s.vr(["suspension_id"]))) == [0]
    s.fmu.setFMUState(state)
    assert list(get_int(s.vr(["suspension_id"]))) == [tm.SUSPENSION_TYPES.index(sus) + 1]
    s.fmu.doStep(40 * 0.005, 0.005)
    assert np.all(np.isfinite(s.get(SIGNALS)))
    s.close()


@pytest.mark.slow                     # the fmu_path fixture builds the FMUs
def test_eic_differs_from_conventional_so_the_twin_test_can_fail(fmu_path, tmp_path):
    runs = []
    for sus in ("conventional", "eic"):
        s = Slave(_truck_paths(fmu_path)["python2"], tmp_path, sus)
        s.enter()
        s.set(suspension=sus)
        runs.append(_run(s, steps=10))
        s.close()
    assert np.max(np.abs(runs[0] - runs[1])) > 1e-6


ROADS = ["paper", "iso8608:B", "iso8608:H", "bump:height=0.08,length=0.7,at=1", "pothole:depth=0.03,at=2",
         "step:height=-0.02,at=1.5", "sweep:amplitude=0.004,f0=1,f1=9,length=30,at=0.5"]


@pytest.mark.slow                     # the fmu_path fixture builds the FMUs
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("spec", ROADS)
def test_road_id_gives_the_road_the_string_gives(fmu_path, tmp_path, version, spec):
    path = (fmu_path.parent if version == 2 else fmu_path.parent / "fmi3") / "RoadProfile.fmu"
    speed, h, n = 10.0, 0.01, 60
    numbers = rp.road_numbers(spec)
    out = {}
    for how in ("string", "number"):
        s = Slave(path, tmp_path, how)
        s.enter()
        s.set(speed=speed)
        s.set_int("seed", 4)
        if how == "string":
            s.set(road=spec)
        else:
            s.set(road="bump")                           # road_id wins over the String
            s.set_int("road_id", numbers["road_id"])
            s.set(**{k: v for k, v in numbers.items() if k != "road_id"})
        s.fmu.exitInitializationMode()
        rows = [s.get(["road_z_1", "road_v_1"])]
        for k in range(n):
            s.fmu.doStep(k * h, h)
            rows.append(s.get(["road_z_1", "road_v_1"]))
        out[how] = np.array(rows)
        s.close()
    assert np.array_equal(out["number"], out["string"])
    prof = rp.road_from_spec(spec, speed, seed=4)
    if isinstance(prof, rp.RandomRoad):
        prof = rp.SumOfSines(*prof.components(2000.0))
    x = speed * h * np.arange(n + 1)
    z = prof.elevation(x)
    assert np.max(np.abs(out["number"][:, 0] - z)) <= 1e-12 * max(np.max(np.abs(z)), 1e-3)
    assert np.max(np.abs(z)) > 1e-4


@pytest.mark.slow                     # the fmu_path fixture builds the FMUs
@pytest.mark.parametrize("version", [2, 3])
def test_road_numbers_out_of_range_are_refused(fmu_path, tmp_path, version):
    path = (fmu_path.parent if version == 2 else fmu_path.parent / "fmi3") / "RoadProfile.fmu"
    s = Slave(path, tmp_path, "bad")
    s.enter()
    line = _refused(s, lambda: s.set_int("road_id", 14))
    assert "road_id = 14 is out of range: must be >= 0 and <= 13" in line and "13: sweep" in line, line
    line = _refused(s, lambda: s.set(event_size=1.5))
    assert "event_size = 1.5 m is out of range: must be >= -1 and <= 1" in line, line
    s.set_int("road_id", 11)                             # pothole, depth 0: valid number, no pothole
    s.set(event_size=0.0)
    with pytest.raises(Exception, match="status 3"):
        s.fmu.exitInitializationMode()
    assert any("road_id = 11 chooses 'pothole:depth=0.0" in m and "depth = event_size" in m for m in s.log(3)), \
        s.messages
    s.close()


def test_csv_roads_have_no_number():
    assert rp.road_numbers("csv:/no/such/file.csv") is None
    assert rp.road_numbers("sweep") == {"road_id": 13, "event_size": 0.005, "sweep_f0": 0.5, "sweep_f1": 20.0,
                                        "event_length": 1000.0, "event_at": 0.0}
