"""Cross-check reference results shipped with the FMU (FMI cross-check style).

TruckCab_in.csv   10 s of the paper road at 80 km/h, all eight road inputs
TruckCab_ref.csv  key outputs of the FMU over the default experiment driven by _in.csv
TruckCab_ref.opt  StartTime, StopTime, StepSize, RelTol

CSV rules followed: comma separated, a header of quoted variable names with
"time" first, one row per communication point, each file under 1 MB.  The
reference is computed from the input values as written (parsed back), so
replaying _in.csv reproduces _ref.csv to the printed digits.
"""
from __future__ import annotations

import csv
import zipfile
from pathlib import Path
from typing import Dict, Sequence

import numpy as np

START, STOP, STEP = 0.0, 10.0, 0.002
REL_TOL = 1e-6
SEED = 0
INPUTS = [f"road_z_{i}" for i in range(1, 5)] + [f"road_v_{i}" for i in range(1, 5)]
REF_OUTPUTS = ["seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear", "cab_z", "cab_pitch",
               "tractor_pitch", "trailer_pitch", "tire_force_1", "mount_force_front"]


def write_csv(path: Path, columns: Dict[str, np.ndarray], fmt: str = "%.10g") -> None:
    names = list(columns)
    data = np.column_stack([columns[n] for n in names])
    with open(path, "w", newline="") as fh:
        fh.write(",".join(f'"{n}"' for n in names) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt=fmt)


def read_csv(path: Path) -> Dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}


def reference_inputs() -> Dict[str, np.ndarray]:
    """The paper road at 80 km/h under each axle, sampled every STEP s."""
    from fmu_src import truckcab_model as tm
    from harness.road import road_from_spec
    speed = tm.DEFAULTS["speed"]
    t = START + STEP * np.arange(int(round((STOP - START) / STEP)) + 1)
    z, v = road_from_spec("paper", speed, seed=SEED).axle_inputs(speed, t, tm.axle_positions(tm.DEFAULTS))
    cols = {"time": t}
    for j in range(4):
        cols[INPUTS[j]] = z[:, j]
    for j in range(4):
        cols[INPUTS[4 + j]] = v[:, j]
    return cols


def replay(fmu: Path, inputs: Dict[str, np.ndarray], outputs: Sequence[str] = REF_OUTPUTS) -> Dict[str, np.ndarray]:
    """Run the FMU with FMPy's own master (fmpy.simulate_fmu, the FMI cross-check
    tool) on an _in.csv table, default parameters, output at every step.  Not the
    harness's driver: the reference stays independent of it, and building the FMU
    (which writes the reference) does not depend on harness.simulate."""
    import fmpy
    t = inputs["time"]
    step = float(t[1] - t[0])
    names = [n for n in inputs if n != "time"]
    signals = np.zeros(t.size, dtype=[("time", float)] + [(n, float) for n in names] +
                       [(n, float) for n in ("cab_force_front", "cab_force_rear")])
    for n in ["time", *names]:
        signals[n] = inputs[n]
    res = fmpy.simulate_fmu(str(fmu), start_time=float(t[0]), stop_time=float(t[-1]), step_size=step,
                            output_interval=step, input=signals, output=list(outputs), validate=False)
    return {"time": res["time"], **{o: res[o] for o in outputs}}


def add_reference_results(fmu: Path, out_dir: Path) -> None:
    """Write the three files to out_dir and into the FMU under extra/."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    f_in = out_dir / "TruckCab_in.csv"
    f_ref = out_dir / "TruckCab_ref.csv"
    f_opt = out_dir / "TruckCab_ref.opt"
    write_csv(f_in, reference_inputs(), fmt="%.9g")
    ref = replay(fmu, read_csv(f_in))
    write_csv(f_ref, ref)
    f_opt.write_text(f"StartTime, {START}\nStopTime, {STOP}\nStepSize, {STEP}\nRelTol, {REL_TOL}\n")
    for f in (f_in, f_ref):
        if f.stat().st_size >= 1_000_000:
            raise RuntimeError(f"{f.name} is {f.stat().st_size} bytes: the cross-check rules ask for < 1 MB")
    with zipfile.ZipFile(fmu, "a", zipfile.ZIP_DEFLATED) as z:
        for f in (f_in, f_ref, f_opt):
            z.write(f, f"extra/{f.name}")
