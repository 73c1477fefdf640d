"""Benchmark: how fast the FMU, the ride harness and the frequency domain are, measured in one run.

    python benchmarks/bench_speed.py [--json] [--steps 20000] [--chunk 300] [--rounds 60] [--quick]
                                     [--ride-repeat 3] [--only step,ride,help,analyze,table3]

Prints (``--json``: the same numbers as one JSON object)

* one communication step (set the 10 inputs, fmi2DoStep, get 4 outputs) in FMPy's FMU2Slave
  through the harness's lean loop (harness.simulate.step_loop), for TruckCab with linear and
  with linear-square (RK4) mounts, beside a trivial FMU built here with pythonfmu's standard
  export library (10 real inputs, 4 outputs, a step that does nothing); the ratio to it;
* the limit: the same discretized recursion as a numpy loop (scipy.signal.dlsim on the exact
  step matrices; tm.rk4_step for the nonlinear mounts) over the same inputs, and the FMU's
  agreement with it;
* `truckcab ride` (180 s of the paper road) in a fresh process, three times: wall time,
  real-time factor, the time inside the FMU loop, and the ratio ride / FMU loop of each run
  (robust to other load on the machine; the target is 180 s of road in <= 3 s);
* `truckcab --help` against a bare `python -c pass` (the target: under 0.5 s);
* `harness.frequency.analyze` (all six metrics) as a ratio to one eig of the model's A, and its
  agreement with the dense uniform grid (200 points/Hz, batched solve) it replaced;
* Table 3 (six Hooke-Jeeves optimizations) wall time;
* how the cost grows with the duration of a run and with the number of frequency points.

Timings are the minimum over many short interleaved rounds (on a shared machine a long loop
is mostly preemption); the ratios are taken from the same run.  Nothing here is a test: run it by hand.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from fmu_src import truckcab_model as tm  # noqa: E402
from harness import frequency as fq  # noqa: E402
from harness.road import road_from_spec  # noqa: E402
from harness.simulate import ROAD_V, ROAD_Z, ensure_fmu, step_loop  # noqa: E402

INPUTS = ROAD_Z + ROAD_V + ["cab_force_front", "cab_force_rear"]
OUTPUTS = ["seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear"]
NONLINEAR = {"kq5": 2e6, "kq6": 2e6}          # linear-square springs on both mounts, N/m^2
DT = 0.001

TRIVIAL_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Trivial(Fmi2Slave):
    """10 real inputs, 4 real outputs, a step that does nothing."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i in range(10):
            setattr(self, f"u{i}", 0.0)
            self.register_variable(Real(f"u{i}", causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous))
        for i in range(4):
            setattr(self, f"y{i}", 0.0)
            self.register_variable(Real(f"y{i}", causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        return True
'''


def build_trivial(folder: Path) -> Path:
    from pythonfmu.builder import FmuBuilder
    script = folder / "trivial.py"
    script.write_text(TRIVIAL_SLAVE)
    return Path(FmuBuilder.build_FMU(script, dest=folder / "Trivial.fmu"))


def trivial_script(fmu: Path) -> Path:
    return fmu.parent / "trivial.py"


class Instance:
    """One instantiated, initialized FMU in FMPy, driven by harness.simulate.step_loop."""

    def __init__(self, path: Path, name: str, inputs, outputs, params=None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.vr, self.in_vr, self.out_vr = vr, [vr[k] for k in inputs], [vr[k] for k in outputs]
        self.params = params or {}
        self.t = 0.0

    def start(self, first_inputs):
        f = self.fmu
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        if self.params:
            f.setReal([self.vr[k] for k in self.params], list(self.params.values()))
        f.setReal(self.in_vr, list(first_inputs))
        f.exitInitializationMode()
        self.t = 0.0

    def run(self, u: np.ndarray) -> tuple:
        """Steps over u (n, 10) from the current time; returns (seconds per step, outputs (n, 4))."""
        out = np.empty((u.shape[0], len(self.out_vr)))
        t0 = time.perf_counter()
        step_loop(self.fmu, self.in_vr, u, self.out_vr, out, self.t, DT)
        dt = (time.perf_counter() - t0) / (u.shape[0] - 1)
        self.t += (u.shape[0] - 1) * DT
        return dt, out

    def close(self):
        import shutil
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def road_inputs(n: int, seed: int = 0) -> np.ndarray:
    """(n, 10): the paper road under the four axles (elevation, rate), no actuator force."""
    speed = tm.DEFAULTS["speed"]
    t = DT * np.arange(n)
    z, v = road_from_spec("paper", speed, seed=seed).axle_inputs(speed, t, tm.axle_positions(tm.DEFAULTS))
    return np.ascontiguousarray(np.hstack([z, v, np.zeros((n, 2))]))


def equilibrium(m, w0):
    return np.linalg.lstsq(m.A, -(m.Bz @ w0[:4] + m.Bf @ w0[8:10]), rcond=None)[0]


def recursion_linear(m, u):
    """The FMU's linear step as scipy.signal.dlsim on the exact step matrices; outputs after each step."""
    import scipy.signal
    phi, gamma = tm.step_matrices(m, DT)
    rows = [m.output_index(o) for o in OUTPUTS]
    n = m.n_states
    t0 = time.perf_counter()
    _, x, _ = scipy.signal.dlsim((phi, gamma, np.eye(n), np.zeros((n, 10)), DT), u, x0=equilibrium(m, u[0]))
    per_step = (time.perf_counter() - t0) / (u.shape[0] - 1)
    # outputs after step k: the road at the end of the step, u_k + v_k dt
    D = np.hstack((m.Dz[rows], m.Dz[rows] * DT + m.Dv[rows], m.Df[rows]))
    y = x[1:] @ m.Cy[rows].T + u[:-1] @ D.T
    return per_step, y


def recursion_numpy(m, u):
    """The same recursion as a lean numpy loop: x+ = [Gamma | Phi] [w, x], y = C [w, x]."""
    phi, gamma = tm.step_matrices(m, DT)
    rows = [m.output_index(o) for o in OUTPUTS]
    n = m.n_states
    M = np.hstack((gamma, phi))
    C = np.hstack((m.Dz[rows], m.Dz[rows] * DT + m.Dv[rows], m.Df[rows], m.Cy[rows]))
    z = np.zeros(10 + n)
    z[10:] = equilibrium(m, u[0])
    xb = np.empty(n)
    y = np.empty((u.shape[0] - 1, len(rows)))
    t0 = time.perf_counter()
    for k in range(u.shape[0] - 1):
        z[:10] = u[k]
        M.dot(z, out=xb)
        z[10:] = xb
        C.dot(z, out=y[k])
    return (time.perf_counter() - t0) / (u.shape[0] - 1), y


def python_side(fmu_src_slave, steps: int, rounds: int, params=None) -> float:
    """Seconds per step of the slave's own set_real/do_step/get_real called directly in Python
    (what runs inside the FMU, without the FMI binary)."""
    s = fmu_src_slave
    vr = {v.name: k for k, v in s.vars.items()}
    names_in = INPUTS if "road_z_1" in vr else [f"u{i}" for i in range(10)]
    names_out = OUTPUTS if "seat_az" in vr else [f"y{i}" for i in range(4)]
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    if params:
        s.set_real([vr[k] for k in params], list(params.values()))
    s.exit_initialization_mode()
    iv, ov = [vr[k] for k in names_in], [vr[k] for k in names_out]
    u = road_inputs(steps + 1).tolist()
    for k in range(steps):                   # warm up: the step matrices are built on the first step
        s.set_real(iv, u[k])
        s.do_step(k * DT, DT)
    best = math.inf
    for _ in range(rounds):
        t = getattr(s, "t", steps * DT)
        t0 = time.perf_counter()
        for k in range(steps):
            s.set_real(iv, u[k])
            s.do_step(t, DT)
            t += DT
            s.get_real(ov)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def _slaves(trivial_py: Path):
    src = Path(tm.__file__).parent
    sys.path[:0] = [str(src), str(trivial_py.parent)]
    try:
        import trivial
        import truckcab_fmu
    finally:
        del sys.path[:2]
    return trivial.Trivial, truckcab_fmu.TruckCab


def rk4_loop(m, u, x0):
    rows = [m.output_index(o) for o in OUTPUTS]
    nsub = tm.rk4_substeps(m, DT, 1e-3)
    x = x0.copy()
    y = np.empty((u.shape[0] - 1, len(rows)))
    t0 = time.perf_counter()
    for k in range(u.shape[0] - 1):
        x = tm.rk4_step(m, x, u[k, :4], u[k, 4:8], u[k, 8:], DT, nsub)
        y[k] = m.outputs(x, u[k, :4] + DT * u[k, 4:8], u[k, 4:8], u[k, 8:])[rows]
    return (time.perf_counter() - t0) / (u.shape[0] - 1), y


def rel_err(a, b):
    return float(np.max(np.abs(a - b).max(axis=0) / np.abs(b).max(axis=0)))


def fmu_steps(fmu: Path, trivial: Path, steps: int, rounds: int, chunk: int) -> dict:
    u = road_inputs(steps + 1)
    cases = {
        "trivial": Instance(trivial, "trivial", [f"u{i}" for i in range(10)], [f"y{i}" for i in range(4)]),
        "linear": Instance(fmu, "linear", INPUTS, OUTPUTS),
        "nonlinear": Instance(fmu, "nonlinear", INPUTS, OUTPUTS, NONLINEAR),
    }
    best = {k: math.inf for k in cases}
    outs = {}
    try:
        for name, inst in cases.items():           # one whole run each: the outputs to check
            inst.start(u[0])
            _, outs[name] = inst.run(u)
        for _ in range(rounds):                     # then short interleaved rounds: per-step cost
            for name, inst in cases.items():
                dt, _ = inst.run(u[:chunk + 1])
                best[name] = min(best[name], dt)
    finally:
        for inst in cases.values():
            inst.close()
    res = {f"{k}_us": v * 1e6 for k, v in best.items()}
    res["linear_ratio"] = best["linear"] / best["trivial"]
    res["nonlinear_ratio"] = best["nonlinear"] / best["trivial"]
    # the limit: the same recursion as a numpy loop, and the FMU's agreement with it
    m = tm.build_model()
    _, y = recursion_linear(m, u)
    res["recursion_dlsim_us"] = min(recursion_linear(m, u[:chunk + 1])[0] for _ in range(max(3, rounds // 4))) * 1e6
    res["linear_vs_recursion_rel"] = rel_err(outs["linear"][1:], y)
    _, y2 = recursion_numpy(m, u)
    res["recursion_numpy_us"] = min(recursion_numpy(m, u[:chunk + 1])[0] for _ in range(rounds)) * 1e6
    res["linear_vs_numpy_loop_rel"] = rel_err(outs["linear"][1:], y2)
    mn = tm.build_model(NONLINEAR)
    x0 = _fmu_initial_state(fmu, u[0])
    _, y_nl = rk4_loop(mn, u, x0)
    res["recursion_rk4_us"] = min(rk4_loop(mn, u[:chunk + 1], x0)[0] for _ in range(max(3, rounds // 4))) * 1e6
    res["nonlinear_vs_recursion_rel"] = rel_err(outs["nonlinear"][1:], y_nl)
    # the Python side alone (the slaves' methods called directly): what is ours, beside the binary's floor
    Trivial, TruckCab = _slaves(trivial_script(trivial))
    res["python_side_trivial_us"] = python_side(Trivial(instance_name="t"), chunk, rounds) * 1e6
    res["python_side_linear_us"] = python_side(TruckCab(instance_name="l"), chunk, rounds) * 1e6
    res["python_side_nonlinear_us"] = python_side(TruckCab(instance_name="n"), chunk, rounds, NONLINEAR) * 1e6
    return res


def _fmu_initial_state(fmu, w0):
    """The nonlinear static equilibrium exactly as the FMU finds it (its own facade, in Python)."""
    src = Path(tm.__file__).parent
    sys.path.insert(0, str(src))
    try:
        import truckcab_fmu
    finally:
        sys.path.remove(str(src))
    s = truckcab_fmu.TruckCab(instance_name="x")
    vr = {v.name: k for k, v in s.vars.items()}
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.set_real([vr[k] for k in NONLINEAR], list(NONLINEAR.values()))
    s.set_real([vr[k] for k in INPUTS], list(w0))
    s.exit_initialization_mode()
    return s.x.copy()


RIDE_PROBE = textwrap.dedent('''
    import sys, time, json
    t_start = time.perf_counter()
    import harness.simulate as sim
    loop = [0.0]
    inner = sim.step_loop
    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return inner(*a, **k)
        finally:
            loop[0] += time.perf_counter() - t
    sim.step_loop = timed
    from harness.cli import main
    rc = main()                    # as the truckcab program does (sys.argv; its exit path too)
    sys.stderr.write("RIDE_PROBE " + json.dumps({"rc": rc, "loop_s": loop[0],
                     "in_process_s": time.perf_counter() - t_start}) + "\\n")
''')


def ride(fmu: Path, duration: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-c", RIDE_PROBE, "ride", "--duration", str(duration), "--json",
               "--out", tmp, "--fmu", str(fmu)]
        env = {**os.environ, "PYTHONPATH": str(HERE.parent) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        import resource
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    line = [x for x in p.stderr.splitlines() if x.startswith("RIDE_PROBE ")]
    if p.returncode or not line:
        raise RuntimeError(f"truckcab ride failed: {p.stderr[-2000:]}")
    probe = json.loads(line[-1][len("RIDE_PROBE "):])
    return {"duration_s": duration, "wall_s": wall, "cpu_s": cpu, "real_time_factor": duration / wall,
            "fmu_loop_s": probe["loop_s"], "outside_loop_share": 1.0 - probe["loop_s"] / wall,
            "ride_over_loop": wall / probe["loop_s"],
            "loop_us_per_step": probe["loop_s"] / (duration / DT) * 1e6}


def rides(fmu: Path, duration: float, repeat: int) -> dict:
    """``repeat`` rides; each ratio (ride wall / its own FMU loop) from one run, robust to load."""
    runs = [ride(fmu, duration) for _ in range(repeat)]
    best = min(runs, key=lambda r: r["wall_s"])
    return {**best, "runs": runs, "ride_over_loop_range": [min(r["ride_over_loop"] for r in runs),
                                                           max(r["ride_over_loop"] for r in runs)]}


def help_time(repeat: int = 7) -> dict:
    """`truckcab --help` (as python -m harness.cli --help) against a bare `python -c pass`, min wall."""
    env = {**os.environ, "PYTHONPATH": str(HERE.parent) + os.pathsep + os.environ.get("PYTHONPATH", "")}

    def best(cmd):
        t = math.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, env=env, check=True)
            t = min(t, time.perf_counter() - t0)
        return t
    h = best([sys.executable, "-m", "harness.cli", "--help"])
    bare = best([sys.executable, "-c", "pass"])
    return {"help_s": h, "python_start_s": bare, "help_over_start": h / bare}


def _best(fn, repeat, number=1):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def frequency_domain(repeat: int) -> dict:
    m = tm.build_model()
    t_eig = _best(lambda: np.linalg.eig(m.A), repeat, 50)
    t_an = _best(lambda: fq.analyze(), repeat, 5)
    got = fq.analyze()
    # the dense uniform grid it replaced: 200 points/Hz, a batched solve at every frequency
    f = np.linspace(0.1, 40, int(39.9 * 200) + 1)

    def dense():
        H = tm.frequency_response(tm.build_model(), f, OUTPUTS, method="solve")
        sq = fq.temporal_psd(fq.paper_psd, f, m.params["speed"])
        return fq.metrics_from_spectra(fq.Spectra(f, {o: np.abs(H[i]) ** 2 * sq for i, o in enumerate(OUTPUTS)}, sq))

    t_dense = _best(dense, 3)
    want = dense()
    return {"eig_us": t_eig * 1e6, "analyze_ms": t_an * 1e3, "analyze_over_eig": t_an / t_eig,
            "dense_grid_ms": t_dense * 1e3, "dense_over_eig": t_dense / t_eig,
            "analyze_nodes": int(fq.modal_rule(m)[0].size),
            "analyze_vs_dense_rel": max(abs(got[k] / want[k] - 1) for k in fq.METRIC_KEYS)}


def table3() -> dict:
    from harness import optimize as op
    t0, c0 = time.perf_counter(), time.process_time()
    res = op.table3()
    return {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
            "evaluations": int(sum(o.evaluations for o in res))}


def scaling(fmu: Path, repeat: int) -> dict:
    """Cost against the run's length (FMU loop) and the number of frequency points."""
    from harness.simulate import FMUSession
    lengths = [2.0, 4.0, 8.0, 16.0]
    loop_s = {}
    with FMUSession(fmu, rebuild="never") as s:
        for T in lengths:
            u = road_inputs(int(T / DT) + 1)
            best = math.inf
            for _ in range(repeat):
                t0 = time.process_time()           # CPU time: a long run on a shared machine is preempted
                s.run(u[:, :4], u[:, 4:8], DT)
                best = min(best, time.process_time() - t0)
            loop_s[T] = best
    m = tm.build_model()
    points = [500, 1000, 2000, 4000, 8000]
    fr_s = {}
    for nf in points:
        f = np.linspace(0.1, 40, nf)
        fr_s[nf] = _best(lambda f=f: tm.frequency_response(m, f, OUTPUTS), 30, 1)
    return {"fmu_run_s": {f"{k:g}": v for k, v in loop_s.items()},
            "fmu_us_per_step": {f"{k:g}": v / (k / DT) * 1e6 for k, v in loop_s.items()},
            "response_ms": {str(k): v * 1e3 for k, v in fr_s.items()},
            "response_us_per_point": {str(k): v / k * 1e6 for k, v in fr_s.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--steps", type=int, default=20000,
                    help="steps of the whole runs that check agreement (default 20000)")
    ap.add_argument("--chunk", type=int, default=300, help="steps per timed round (default 300)")
    ap.add_argument("--rounds", type=int, default=60, help="interleaved timed rounds; the minimum is kept (default 60)")
    ap.add_argument("--ride-seconds", type=float, default=180.0)
    ap.add_argument("--quick", action="store_true", help="skip Table 3 and the scaling runs")
    ap.add_argument("--ride-repeat", type=int, default=3, help="rides measured (default 3)")
    ap.add_argument("--only", default=None, help="comma-separated parts: step,ride,help,analyze (default all)")
    ap.add_argument("--fmu", default=None, help="TruckCab FMU (default dist/TruckCab.fmu, built if missing)")
    args = ap.parse_args(argv)

    fmu = ensure_fmu(Path(args.fmu) if args.fmu else None)
    out = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                       "load_average": list(os.getloadavg())}}
    parts = set((args.only or "step,ride,help,analyze,table3").split(","))
    if "step" in parts:
        with tempfile.TemporaryDirectory() as tmp:
            trivial = build_trivial(Path(tmp))
            out["step"] = fmu_steps(fmu, trivial, args.steps, args.rounds, args.chunk)
    if "ride" in parts:
        out["ride"] = rides(fmu, args.ride_seconds, args.ride_repeat)
    if "help" in parts:
        out["help"] = help_time()
    if "analyze" in parts:
        out["analyze"] = frequency_domain(args.rounds)
    if not args.quick and "table3" in parts:
        out["table3"] = table3()
        out["scaling"] = scaling(fmu, 3)
    out["machine"]["load_average_end"] = list(os.getloadavg())

    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"machine: {out['machine']['cpus']} CPUs, Python {out['machine']['python']}, load average "
          f"{out['machine']['load_average'][0]:.1f} -> {out['machine']['load_average_end'][0]:.1f} "
          "(minimum over interleaved rounds)")
    if "ride" in out:
        r = out["ride"]
        lo, hi = r["ride_over_loop_range"]
        print(f"truckcab ride, {r['duration_s']:g} s road, fastest of {len(r['runs'])}: {r['wall_s']:.2f} s wall "
              f"({r['cpu_s']:.2f} s CPU, both processes), real-time factor {r['real_time_factor']:.1f}; FMU loop "
              f"{r['fmu_loop_s']:.2f} s ({r['loop_us_per_step']:.1f} us/step); ride / FMU loop "
              f"{r['ride_over_loop']:.2f} (over the runs {lo:.2f}-{hi:.2f}; target: 180 s of road in <= 3 s)")
        print("  runs: " + "; ".join(f"{x['wall_s']:.2f} s wall, loop {x['fmu_loop_s']:.2f} s, "
                                     f"ratio {x['ride_over_loop']:.2f}" for x in r["runs"]))
    if "help" in out:
        h = out["help"]
        print(f"truckcab --help: {h['help_s']:.3f} s wall (min of 7); `python -c pass` {h['python_start_s']:.3f} s "
              f"(target < 0.5 s)")
    if "step" not in out:
        return 0
    s, a = out["step"], out.get("analyze")
    print("one communication step (set 10 inputs, doStep, get 4 outputs), FMPy FMU2Slave, lean loop:")
    print(f"  trivial pythonfmu FMU          {s['trivial_us']:8.1f} us")
    print(f"  TruckCab, linear mounts        {s['linear_us']:8.1f} us   {s['linear_ratio']:5.2f} x trivial")
    print(f"  TruckCab, linear-square (RK4)  {s['nonlinear_us']:8.1f} us   {s['nonlinear_ratio']:5.2f} x trivial")
    print(f"  the limit: numpy recursion     {s['recursion_numpy_us']:8.1f} us   FMU agrees to "
          f"{s['linear_vs_numpy_loop_rel']:.1e} (relative to each output's range)")
    print(f"  scipy.signal.dlsim recursion   {s['recursion_dlsim_us']:8.1f} us   FMU agrees to "
          f"{s['linear_vs_recursion_rel']:.1e}")
    print(f"  the limit: RK4 numpy loop      {s['recursion_rk4_us']:8.1f} us   FMU agrees to "
          f"{s['nonlinear_vs_recursion_rel']:.1e}")
    print(f"  inside the FMU, the Python side alone (set/step/get called directly): trivial "
          f"{s['python_side_trivial_us']:.2f} us, TruckCab linear {s['python_side_linear_us']:.2f} us, "
          f"RK4 {s['python_side_nonlinear_us']:.2f} us; the rest of a step is the FMI binary and FMPy")
    if a is None:
        return 0
    print(f"analyze (six metrics): {a['analyze_ms']:.2f} ms = {a['analyze_over_eig']:.1f} x one eig of A "
          f"({a['eig_us']:.0f} us); {a['analyze_nodes']} frequency nodes; within {a['analyze_vs_dense_rel']:.1e} "
          f"of the dense grid ({a['dense_grid_ms']:.0f} ms = {a['dense_over_eig']:.0f} x eig)")
    if "table3" in out:
        t = out["table3"]
        print(f"Table 3 (six optimizations, {t['evaluations']} evaluations): {t['wall_s']:.2f} s wall, "
              f"{t['cpu_s']:.2f} s CPU")
        c = out["scaling"]
        print("cost vs run length (FMUSession.run, CPU us/step): " +
              ", ".join(f"{k} s: {v:.1f}" for k, v in c["fmu_us_per_step"].items()))
        print("cost vs frequency points (frequency_response, us/point): " +
              ", ".join(f"{k}: {v:.2f}" for k, v in c["response_us_per_point"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
