"""Spread of the time-domain rms over road seeds around the exact frequency-domain
value, against the length of the run (the Monte Carlo study montecarlo_seeds.toml).

    python examples/montecarlo_spread.py RESULTS [--metric az_w85_rms]

Prints, per duration, the mean and standard deviation over the seeds of
(time-domain / frequency-domain - 1) and the largest deviation, and draws them
(RESULTS/spread_<metric>.png): each seed's point, mean +- one standard deviation,
and the frequency-domain value as the zero line.
"""
import argparse
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from harness.plots import _plt, _save
from harness.sweep_plots import columns


def spread(table, metric):
    """{duration: relative deviations (n_seeds,)} and the frequency-domain value."""
    c = columns(table)
    exact = [v for m, v in zip(c["method"], c[metric]) if m == "frequency"]
    if len(exact) != 1:
        raise SystemExit(f"expected one frequency-domain case, found {len(exact)}")
    out = {}
    for m, d, v in zip(c["method"], c["duration"], c[metric]):
        if m == "time":
            out.setdefault(d, []).append(v / exact[0] - 1)
    return {d: np.array(v) for d, v in sorted(out.items())}, exact[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="the sweep's --out folder")
    ap.add_argument("--metric", default="az_w85_rms", help="metric column (default az_w85_rms)")
    args = ap.parse_args()
    out = Path(args.results)
    dev, exact = spread(pq.read_table(out / "results.parquet"), args.metric)
    print(f"{args.metric}: frequency domain {exact:.4g}; time domain over the seeds, relative to it:")
    print(f"{'duration, s':>11} {'seeds':>5} {'mean':>8} {'std':>8} {'max |dev|':>10}")
    for d, r in dev.items():
        print(f"{d:11g} {r.size:5d} {r.mean():8.2%} {r.std(ddof=1):8.2%} {np.abs(r).max():10.2%}")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ds = np.array(list(dev))
    for d, r in dev.items():
        ax.plot(np.full(r.size, d), 100 * r, "o", color="0.6", ms=3)
    m = np.array([r.mean() for r in dev.values()])
    s = np.array([r.std(ddof=1) for r in dev.values()])
    ax.errorbar(ds, 100 * m, 100 * s, fmt="o-", capsize=4, label="mean +- 1 std over the seeds")
    ax.axhline(0.0, color="k", lw=1, label=f"frequency domain ({exact:.3f})")
    ax.set_xscale("log")
    ax.set_xticks(ds, [f"{d:g}" for d in ds])
    ax.minorticks_off()
    ax.set_xlabel("duration of the run, s")
    ax.set_ylabel(f"{args.metric}: time / frequency domain - 1, %")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path = _save(plt, fig, out / f"spread_{args.metric}.png", "time-domain rms around the exact value")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
