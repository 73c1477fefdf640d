"""Benchmark: the native TruckCab.fmu (dist/native/, plain C) beside the Python TruckCab.fmu, in one run.

    python benchmarks/bench_native.py [--json] [--steps 20000] [--rounds 15] [--ride-repeat 2] [--quick]

Prints (``--json``: the same numbers as one JSON object)

* one communication step (set the 10 inputs, fmi2DoStep, get 4 outputs) through the harness's own
  stepping loop (harness.simulate.step_loop on FMPy's FMU2Slave / FMU3Slave) for the native FMI 2.0
  and FMI 3.0 FMUs and TruckCab.fmu, linear mounts and linear-square (RK4) mounts, interleaved in
  short rounds (the minimum over the rounds: a shared machine's preemption is not the FMU's cost),
  and the speed-up native / Python of each; the target is >= 2x;
* one step in a plain C host (tests/c_host/native_host.c, compiled here): the whole loop's wall
  time over the steps, linear and nonlinear (targets: <= 1 us and <= 3 us);
* `truckcab ride` (defaults, 180 s of the paper road) in fresh processes with ``--fmu
  dist/native/TruckCab.fmu`` and with the default FMU: wall time, real-time factor (target >= 120),
  and whether the printed metrics are the same to the printed digits;
* the ride's simulation alone (road generation, FMU instance, the 180 000 steps) in this process:
  what is left of the command without Python's start, its imports, the metrics, the CSV and the
  three figures.

Nothing here is a test: run it by hand, on an idle machine for the absolute figures.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from fmu_src import truckcab_model as tm  # noqa: E402
from harness import build, native  # noqa: E402
from harness.road import road_from_spec  # noqa: E402
from harness.simulate import ROAD_V, ROAD_Z, ensure_fmu, step_loop  # noqa: E402

INPUTS = ROAD_Z + ROAD_V + ["cab_force_front", "cab_force_rear"]
OUTPUTS = ["seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear"]
NONLINEAR = {"kq5": 2e6, "kq6": 2e6}          # linear-square springs on both mounts, N/m^2
DT = 0.001


def _inputs(n: int) -> np.ndarray:
    t = DT * np.arange(n)
    z, v = road_from_spec("paper", tm.DEFAULTS["speed"], seed=0).axle_inputs(
        tm.DEFAULTS["speed"], t, tm.axle_positions(tm.DEFAULTS))
    return np.hstack([z, v, np.zeros((n, 2))])


class Loop:
    """One FMU instance, initialized, and the harness's step_loop over n steps."""

    def __init__(self, path: Path, params: dict, many: bool = True):
        from harness.simulate import FMUSession
        self.s = FMUSession(path, rebuild="never")
        self.many = many                # False: the native FMU too by one ctypes call per FMI call
        self.params = params
        self.in_vr = [self.s.vr[n] for n in INPUTS]
        self.out_vr = [self.s.vr[n] for n in OUTPUTS]

    def run(self, u: np.ndarray):
        s = self.s
        s.begin(0.0)
        if self.params:
            s.set(list(self.params), list(self.params.values()))
        s.call(s.fmu.exitInitializationMode)
        out = np.empty((u.shape[0], len(OUTPUTS)))
        import harness.simulate as sim
        saved = sim._step_many
        if not self.many:
            sim._step_many = lambda fmu: None
        try:
            t0 = time.perf_counter()
            step_loop(s.fmu, self.in_vr, u, self.out_vr, out, 0.0, DT)
            return (time.perf_counter() - t0) / (u.shape[0] - 1), out
        finally:
            sim._step_many = saved

    def close(self):
        self.s.close()


def harness_steps(paths: dict, steps: int, rounds: int) -> dict:
    """us per step through step_loop, the minimum over interleaved rounds, per FMU and mount kind."""
    u = _inputs(steps)
    res = {}
    for kind, params in (("linear", {}), ("nonlinear", NONLINEAR)):
        loops = {name: Loop(p[0], params, p[1]) if isinstance(p, tuple) else Loop(p, params)
                 for name, p in paths.items()}
        best = {name: np.inf for name in loops}
        outs = {}
        try:
            for _ in range(rounds):
                for name, lp in loops.items():
                    dt, outs[name] = lp.run(u)
                    best[name] = min(best[name], dt)
        finally:
            for lp in loops.values():
                lp.close()
        ref = outs["python"]
        peak = np.abs(ref).max(axis=0)
        res[kind] = {name: {"us_per_step": 1e6 * b,
                            "worst_error_of_peak": float((np.abs(outs[name] - ref).max(axis=0) / peak).max())}
                     for name, b in best.items()}
        for name in paths:
            if name != "python":
                res[kind][name]["speedup_vs_python"] = best["python"] / best[name]
    return res


def c_host_steps(unzipped: Path, guid: str, steps: int, tmp: Path) -> dict:
    """Wall time per step of the plain C host over ``steps`` steps (the loop only: the run minus a
    one-step run of the same process), linear and nonlinear."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    exe = tmp / "native_host"
    subprocess.run([cc, "-O2", "-o", str(exe), str(ROOT / "tests" / "c_host" / "native_host.c"), "-ldl"], check=True)
    u = _inputs(steps)[:, :8]
    np.savetxt(tmp / "in.txt", u, fmt="%.17g")
    lib = unzipped / "binaries" / "linux64" / "TruckCab.so"
    out = {}
    for kind, params in (("linear", {}), ("nonlinear", NONLINEAR)):
        base = [str(exe), "--fmi", "2", "--lib", str(lib), "--guid", guid, "--dt", repr(DT),
                "--inputs", str(tmp / "in.txt")]
        for i in range(8):
            base += ["--input", str(i)]
        for n in OUTPUTS:
            base += ["--output", str(10 + tm.OUTPUT_NAMES.index(n))]
        for k, v in params.items():
            base += ["--param", f"{55 + [p.name for p in tm.PARAMS].index(k)}={v!r}"]

        best = np.inf
        for _ in range(5):          # the loop's own time, printed by the host (--timing 1)
            r = subprocess.run(base + ["--steps", str(steps), "--timing", "1"], capture_output=True, text=True,
                               check=True)
            best = min(best, float(re.search(r"loop_s=([0-9.e+-]+)", r.stderr).group(1)))
        out[kind] = {"us_per_step": 1e6 * best / steps}
    return out


RIDE_LINE = re.compile(r"^(\w+)\s+(-?[0-9.]+)\s+\S+")


def ride(fmu: Path, repeat: int) -> dict:
    """`truckcab ride` (defaults: 180 s) in fresh processes: the best wall time and the printed metrics."""
    best, text = np.inf, ""
    with tempfile.TemporaryDirectory() as d:
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "harness.cli", "ride", "--fmu", str(fmu), "-q", "--out", d],
                               capture_output=True, text=True, check=True, cwd=ROOT,
                               env={**os.environ, "PYTHONPATH": str(ROOT)})
            best = min(best, time.perf_counter() - t0)
            text = r.stdout
    printed = {m[1]: m[2] for m in map(RIDE_LINE.match, text.splitlines()) if m}
    return {"wall_s": best, "real_time_factor": 180.0 / best, "printed": printed}


def ride_simulation(fmu: Path, repeat: int) -> dict:
    """The simulation inside `truckcab ride` (its defaults: the paper road, 180 s, 1 ms), in this
    process: road generation, FMU extraction and instantiation, the steps; the best wall time."""
    from harness.simulate import simulate
    speed = tm.DEFAULTS["speed"]
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate(road_from_spec("paper", speed, seed=0), speed, 180.0, DT, {}, "conventional", fmu=fmu)
        best = min(best, time.perf_counter() - t0)
    return {"wall_s": best, "real_time_factor": 180.0 / best}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--ride-repeat", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="fewer steps and rounds, one ride each")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.rounds, args.ride_repeat = 4000, 4, 1
    py = ensure_fmu(None)
    nat2, nat3 = native.default_native_path(2), native.default_native_path(3)
    for p in (nat2, nat3):
        ensure_fmu(p)
    # native: step_loop's one C call per run of steps (truckcab_step_many); native_calls: the same
    # FMU by three ctypes calls a step, as every other FMU (TruckCab.fmu's rows)
    res = {"harness_loop": harness_steps({"python": py, "native": nat2, "native_calls": (nat2, False),
                                          "native_fmi3": nat3, "python_fmi3": build.default_fmu3_path()},
                                         args.steps, args.rounds)}
    with tempfile.TemporaryDirectory() as d:
        import zipfile
        d = Path(d)
        with zipfile.ZipFile(nat2) as z:
            z.extractall(d / "u")
        guid = re.search(r'guid="([^"]+)"', (d / "u" / "modelDescription.xml").read_text()).group(1)
        res["c_host"] = c_host_steps(d / "u", guid, args.steps, d)
    rides = {"python": ride(py, args.ride_repeat), "native": ride(nat2, args.ride_repeat)}
    res["ride"] = {k: {"wall_s": v["wall_s"], "real_time_factor": v["real_time_factor"]} for k, v in rides.items()}
    res["ride"]["same_printed_metrics"] = rides["python"]["printed"] == rides["native"]["printed"]
    res["ride"]["printed"] = rides["native"]["printed"]
    res["ride_simulation"] = {"python": ride_simulation(py, args.ride_repeat),
                              "native": ride_simulation(nat2, args.ride_repeat)}
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    print("one step through harness.simulate.step_loop (us, min over rounds; speed-up vs TruckCab.fmu):")
    for kind, rows in res["harness_loop"].items():
        for name, r in rows.items():
            extra = f"  x{r['speedup_vs_python']:.1f}" if "speedup_vs_python" in r else ""
            print(f"  {kind:9s} {name:12s} {r['us_per_step']:7.2f}{extra}  (outputs within "
                  f"{r['worst_error_of_peak']:.1e} of their peak)")
    print("one step in the plain C host (native FMI 2.0, us):")
    for kind, r in res["c_host"].items():
        print(f"  {kind:9s} {r['us_per_step']:.3f}")
    print("truckcab ride (defaults, 180 s of road):")
    for k in ("python", "native"):
        r = res["ride"][k]
        print(f"  {k:7s} {r['wall_s']:.2f} s wall, {r['real_time_factor']:.0f}x real time")
    print(f"  same printed metrics: {res['ride']['same_printed_metrics']}")
    print("the ride's simulation alone (road, FMU instance, 180 000 steps; in this process):")
    for k in ("python", "native"):
        r = res["ride_simulation"][k]
        print(f"  {k:7s} {r['wall_s']:.2f} s wall, {r['real_time_factor']:.0f}x real time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
