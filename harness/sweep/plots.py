"""Figures of a sweep's results table (matplotlib, files only).

``table``: the results (a pyarrow.Table as written by ``truckcab sweep``, or a
dict of equal-length columns); only rows with status "ok" are drawn.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, Mapping, Sequence, Tuple

import numpy as np

from harness.errors import BadOption
from harness.plots import pyplot as _plt, save_figure as _save


def columns(table) -> Dict[str, list]:
    """{name: list of values} of the rows with status "ok"."""
    d = table.to_pydict() if hasattr(table, "to_pydict") else {k: list(v) for k, v in dict(table).items()}
    keep = [s == "ok" for s in d.get("status", [])] or [True] * len(next(iter(d.values()), []))
    return {k: [x for x, ok in zip(v, keep) if ok] for k, v in d.items()}


def _num(values) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values])


def groups(cols: Mapping[str, list], by: Sequence[str]) -> Dict[str, np.ndarray]:
    """Row indices per distinct combination of the ``by`` columns, labelled "col=value, ..."."""
    n = len(next(iter(cols.values()), []))
    by = [b for b in by if b in cols and len({str(v) for v in cols[b]}) > 1]
    out: Dict[str, list] = {}
    for i in range(n):
        key = ", ".join(f"{b}={cols[b][i]:g}" if isinstance(cols[b][i], float) else f"{cols[b][i]}"
                        for b in by if cols[b][i] is not None) or "all"
        out.setdefault(key, []).append(i)
    return {k: np.array(v) for k, v in out.items()}


def pareto_front(x, y) -> np.ndarray:
    """Mask of the points no other point beats in both x and y (both minimised);
    NaN points are never on the front.  x, y: (n,)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    mask = np.zeros(x.size, bool)
    best = np.inf
    for i in np.lexsort((y, x)):          # by x, ties by y
        if np.isfinite(x[i]) and np.isfinite(y[i]) and y[i] < best:
            mask[i], best = True, y[i]
    return mask


def metric_vs_parameter(table, metric: str, parameter: str, path, by: Sequence[str] = ("suspension", "ks_ratio",
                        "road", "speed_kmh", "method"), title: str = "") -> Path:
    """``metric`` against ``parameter``, one line per group of the ``by`` columns that vary
    (deflections are drawn in mm)."""
    cols = columns(table)
    for c in (metric, parameter):
        if c not in cols:
            raise BadOption(f"no column {c!r} in the results; columns: {', '.join(cols)}")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    x, y = _num(cols[parameter]), _num(cols[metric])
    scale = 1e3 if metric.startswith("defl") else 1.0
    for label, idx in groups(cols, [b for b in by if b != parameter]).items():
        o = idx[np.argsort(x[idx], kind="stable")]
        ax.plot(x[o], y[o] * scale, "o-", ms=3, lw=1, label=label)
    ax.set_xlabel(parameter)
    from harness.frequency import METRIC_UNITS
    unit = "mm" if scale != 1 else METRIC_UNITS.get(metric, "").replace("m/s2", "m/s$^2$").replace(
        "m/s1.75", "m/s$^{1.75}$")
    ax.set_ylabel(metric + (f", {unit}" if unit else ""))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return _save(plt, fig, Path(path), title)


def tradeoff_scatter(table, path, acceleration: str = "az_w85_rms", by: Sequence[str] = ("suspension",),
                     title: str = "") -> Tuple[Path, np.ndarray]:
    """Weighted rms acceleration against the mean rms cab deflection (front and rear),
    one colour per group, with the Pareto front of all drawn points.
    Returns the figure's path and the front's mask over the "ok" rows."""
    cols = columns(table)
    a = _num(cols[acceleration])
    d = 0.5 * (_num(cols["defl_front_rms"]) + _num(cols["defl_rear_rms"])) * 1e3
    front = pareto_front(d, a)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, idx in groups(cols, by).items():
        ax.plot(d[idx], a[idx], "o", ms=4, alpha=0.7, label=label)
    o = np.flatnonzero(front)[np.argsort(d[front])]
    ax.step(d[o], a[o], "k-", where="post", lw=1.2, label="Pareto front")
    ax.set_xlabel("mean rms cab deflection, mm")
    ax.set_ylabel(f"{acceleration}, m/s$^2$")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return _save(plt, fig, Path(path), title), front


def spread_by_duration(table, metric: str) -> Tuple[Dict[float, np.ndarray], float]:
    """Monte Carlo over road seeds: {duration: time-domain value / frequency-domain value - 1,
    one entry per seed} and the frequency-domain value (the table must hold exactly one
    frequency case of ``metric``)."""
    c = columns(table)
    exact = [v for m, v in zip(c["method"], c[metric]) if m == "frequency"]
    if len(exact) != 1:
        raise BadOption(f"the table needs exactly one frequency-domain case, it has {len(exact)}")
    out: Dict[float, list] = {}
    for m, d, v in zip(c["method"], c["duration"], c[metric]):
        if m == "time":
            out.setdefault(d, []).append(v / exact[0] - 1)
    return {d: np.array(v) for d, v in sorted(out.items())}, exact[0]


def spread_plot(table, metric: str, path, title: str = "time-domain rms around the exact value") -> Path:
    """Each seed's relative deviation against the run's duration, mean +- one standard
    deviation over the seeds, and the frequency-domain value as the zero line."""
    dev, exact = spread_by_duration(table, metric)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ds = np.array(list(dev))
    for d, r in dev.items():
        ax.plot(np.full(r.size, d), 100 * r, "o", color="0.6", ms=3)
    m = np.array([r.mean() for r in dev.values()])
    sd = np.array([r.std(ddof=1) if r.size > 1 else 0.0 for r in dev.values()])
    ax.errorbar(ds, 100 * m, 100 * sd, fmt="o-", capsize=4, label="mean +- 1 std over the seeds")
    ax.axhline(0.0, color="k", lw=1, label=f"frequency domain ({exact:.4g})")
    ax.set_xscale("log")
    ax.set_xticks(ds, [f"{d:g}" for d in ds])
    ax.minorticks_off()
    ax.set_xlabel("duration of the run, s")
    ax.set_ylabel(f"{metric}: time / frequency domain - 1, %")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(plt, fig, Path(path), title)
