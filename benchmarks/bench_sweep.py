"""Benchmark: sweep throughput (cases per second) of a time-domain study on 1 and 2
local worker processes, and the parallel efficiency (target >= 85 % on 2 workers).

    python benchmarks/bench_sweep.py [--cases 16] [--duration 10] [--step 0.001] [--workers 1,2]

Each worker count gets its own local cluster (processes, one thread each); a
warm-up sweep of one case per worker loads the FMU in every worker first, so
the timed sweep measures the steady state a long study runs in: FMU runs, road
synthesis, metrics and the Parquet part files, not the cluster's start.
Efficiency on n workers = rate(n) / (n rate(1)).  Needs an otherwise idle
machine with at least as many cores as workers.  Also printed: the workers'
busy fraction, sum of the cases' compute times / (n x wall time), the share of
the wall time the workers spend inside cases (the rest is the sweep's own
overhead: scheduling, transfers, part files); it holds on a loaded machine too.
"""
import argparse
import tempfile
import time
from pathlib import Path

from harness.sweep.study import Study
from harness.sweep import run_sweep


def study(name, seeds, duration, step):
    return Study(name=name, method="time", roads="iso8608:C", seeds={"range": list(seeds)},
                 duration=duration, step=step, settle=1.0, parameters={"k5": [1.16e5]})


def rate(workers: int, cases: int, duration: float, step: float, fmu):
    """(cases per second, busy fraction) of the timed sweep on ``workers`` processes."""
    from distributed import Client, LocalCluster
    import dask
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp, dask.config.set({"temporary-directory": tmp}), \
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                         scheduler_kwargs={"dashboard": False}, local_directory=tmp) as cl, \
            Client(cl) as client:
        warm = study("warm", (10_000, 10_000 + workers), duration, step)
        run_sweep(warm, Path(tmp) / "warm", client=client, fmu=fmu, progress=False)
        timed = study("timed", (0, cases), duration, step)
        t0 = time.perf_counter()
        res = run_sweep(timed, Path(tmp) / "timed", client=client, fmu=fmu, progress=False)
        wall = time.perf_counter() - t0
    assert res.failed == 0 and res.computed == cases
    busy = sum(res.table.column("elapsed_s").to_pylist()) / (workers * wall)
    return cases / wall, busy


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=16, help="timed cases per worker count (default 16)")
    ap.add_argument("--duration", type=float, default=10.0, help="road per case, s (default 10)")
    ap.add_argument("--step", type=float, default=0.001, help="communication step, s (default 0.001)")
    ap.add_argument("--workers", default="1,2", help="worker counts, comma separated (default 1,2)")
    ap.add_argument("--fmu", default=None, help="FMU (default dist/TruckCab.fmu, built if missing or stale)")
    args = ap.parse_args()
    counts = [int(w) for w in args.workers.split(",")]
    print(f"time-domain study: {args.cases} cases of {args.duration:g} s of road at {args.step:g} s "
          f"({int(round(args.duration / args.step))} FMU steps each)")
    rates = {}
    for n in counts:
        rates[n], busy = rate(n, args.cases, args.duration, args.step, args.fmu)
        eff = f", parallel efficiency {rates[n] / (n * rates[counts[0]] / counts[0]):.1%}" if n != counts[0] else ""
        print(f"{n} worker(s): {rates[n]:6.2f} cases/s ({1 / rates[n]:.2f} s per case), "
              f"workers busy {busy:.1%}{eff}")


if __name__ == "__main__":
    main()
