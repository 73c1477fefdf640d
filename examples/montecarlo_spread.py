"""Spread of the time-domain rms over road seeds around the exact frequency-domain
value, against the length of the run (the Monte Carlo study montecarlo_seeds.toml).

    python examples/montecarlo_spread.py truckcab_out/sweep/montecarlo [--metric az_w85_rms]

Prints, per duration, the mean and standard deviation over the seeds of
(time-domain / frequency-domain - 1) and the largest deviation, and draws them
(RESULTS/spread_<metric>.png).
"""
import argparse
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from harness.sweep.plots import spread_by_duration, spread_plot


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="the sweep's --out folder")
    ap.add_argument("--metric", default="az_w85_rms", help="metric column (default az_w85_rms)")
    args = ap.parse_args()
    out = Path(args.results)
    table = pq.read_table(out / "results.parquet")
    dev, exact = spread_by_duration(table, args.metric)
    print(f"{args.metric}: frequency domain {exact:.4g}; time domain over the seeds, relative to it:")
    print(f"{'duration, s':>11} {'seeds':>5} {'mean':>8} {'std':>8} {'max |dev|':>10}")
    for d, r in dev.items():
        print(f"{d:11g} {r.size:5d} {r.mean():8.2%} {r.std(ddof=1):8.2%} {np.abs(r).max():10.2%}")
    print(f"wrote {spread_plot(table, args.metric, out / f'spread_{args.metric}.png')}")


if __name__ == "__main__":
    main()
