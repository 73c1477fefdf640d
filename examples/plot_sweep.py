"""Figures of a finished sweep: a metric against a parameter, and the trade-off
scatter of weighted acceleration against deflection with its Pareto front.

    python examples/plot_sweep.py truckcab_out/sweep/damping --x zeta [--y az_w85_rms] [--by suspension,ks_ratio]
"""
import argparse
from pathlib import Path

import pyarrow.parquet as pq

from harness.sweep.plots import metric_vs_parameter, tradeoff_scatter


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="the sweep's --out folder")
    ap.add_argument("--x", required=True, help="parameter column for the x axis, e.g. zeta")
    ap.add_argument("--y", default="az_w85_rms", help="metric column (default az_w85_rms)")
    ap.add_argument("--by", default="suspension,ks_ratio", help="columns that make one line each")
    args = ap.parse_args()
    out = Path(args.results)
    table = pq.read_table(out / "results.parquet")
    by = [b for b in args.by.split(",") if b]
    a = metric_vs_parameter(table, args.y, args.x, out / f"{args.y}_vs_{args.x}.png", by=by,
                            title=f"{args.y} against {args.x}")
    roads = ", ".join(sorted({str(r) for r in table.column("road").to_pylist()}))
    b, front = tradeoff_scatter(table, out / "tradeoff.png", args.y, by=by[:1],
                                title=f"trade-off and its Pareto front, road {roads}")
    print(f"wrote {a} and {b} ({int(front.sum())} of {front.size} cases on the Pareto front)")


if __name__ == "__main__":
    main()
