"""Cab suspension optimization: J = sigma_aw^2 + rho (sigma_yf^2 + sigma_yr^2)/2 (eq. (6)).

sigma_aw: the paper-weighted (older ISO 2631, 0.1-30 Hz) vertical seat rms,
m/s2; sigma_y: rms cab mount deflections, m; J in (m/s2)^2, rho in 1/s^4.
J is evaluated exactly in the frequency domain (harness.frequency).

``hooke_jeeves`` is the paper's pattern search, written by hand: scipy has
no Hooke-Jeeves.  It searches in log(parameter), so springs and dampers stay
positive, within box bounds, and stops when every step is below ``tol``.
``minimize_scipy`` runs scipy's bounded Powell on the same objective for
comparison.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from fmu_src import truckcab_model as tm
from harness import frequency as fq
from harness.errors import BadOption, OutOfRange
from harness.output import print_table, strict_json
from harness.road import paper_psd

OPT_N_PER_HZ = None         # quadrature for J: the modal Gauss-Legendre rule (frequency.modal_rule), ~4e-9 relative
# search box (project choice): springs 20-2000 kN/m (softer than 20 kN/m per mount lets the
# 950 kg cab sag > 0.2 m under its weight), dampers 0.5-50 kN.s/m, series springs 50 kN/m-100 MN/m
BOUNDS = {"k5": (20e3, 2e6), "k6": (20e3, 2e6), "c5": (500.0, 50e3), "c6": (500.0, 50e3),
          "k55": (50e3, 1e8), "k66": (50e3, 1e8)}
# The paper's Table 3: vertical weighted acceleration in g, deflections in cm (its
# "m (x 10^2)" column), rates in kN/m and kNs/m.  Every row prints three numbers under the
# four acceleration/deflection headings: read as vertical, front, rear (the longitudinal
# column is lost in the garbled table).
PAPER_TABLE3 = {
    ("conventional", 1e4): dict(az_g=0.122, defl_f_cm=0.714, defl_r_cm=0.714,
                                k5=60, k6=57.0, k55=None, k66=None, c5=7.72, c6=4.75),
    ("conventional", 1e6): dict(az_g=0.146, defl_f_cm=0.537, defl_r_cm=0.462,
                                k5=116, k6=69.6, k55=None, k66=None, c5=9.63, c6=5.8),
    ("eic", 1e4): dict(az_g=0.153, defl_f_cm=0.621, defl_r_cm=0.319,
                       k5=100, k6=91.2, k55=1720, k66=1032, c5=8.3, c6=8.6),
    ("eic", 1e6): dict(az_g=0.188, defl_f_cm=0.374, defl_r_cm=0.307,
                       k5=172, k6=103.2, k55=1720, k66=780, c5=14.3, c6=8.6),
    ("ecd", 1e4): dict(az_g=0.126, defl_f_cm=0.810, defl_r_cm=0.430,
                       k5=58, k6=80.4, k55=1420, k66=852, c5=7.14, c6=7.1),
    ("ecd", 1e6): dict(az_g=0.180, defl_f_cm=0.436, defl_r_cm=0.356,
                       k5=172, k6=103.0, k55=1720, k66=1032, c5=14.3, c6=8.6),
}
G = 9.80665


@dataclass
class SearchResult:
    x: np.ndarray
    fun: float
    evaluations: int
    iterations: int
    converged: bool
    log: List[Tuple[int, float, float]] = field(default_factory=list)   # (iteration, J, largest step)


def hooke_jeeves(fun: Callable[[np.ndarray], float], x0: Sequence[float], step: float | Sequence[float] = 0.5,
                 tol: float = 1e-6, shrink: float = 0.5, lower=None, upper=None,
                 max_evaluations: int = 100000) -> SearchResult:
    """Hooke-Jeeves pattern search (1961): exploratory moves along each axis,
    pattern moves along the last improvement, steps halved when nothing helps.

    Minimises fun over the box [lower, upper]; converged when every step < tol.
    """
    x = np.array(x0, dtype=float)
    n = x.size
    d = np.full(n, float(step)) if np.isscalar(step) else np.array(step, dtype=float)
    lo = np.full(n, -np.inf) if lower is None else np.asarray(lower, dtype=float)
    hi = np.full(n, np.inf) if upper is None else np.asarray(upper, dtype=float)
    cache: Dict[bytes, float] = {}
    evals = 0

    def f(p):
        nonlocal evals
        p = np.clip(p, lo, hi)
        key = p.tobytes()
        if key not in cache:
            evals += 1
            cache[key] = float(fun(p))
        return cache[key], p

    def explore(base, fb):
        b = base.copy()
        for i in range(n):
            for sgn in (1.0, -1.0):
                trial = b.copy()
                trial[i] += sgn * d[i]
                ft, trial = f(trial)
                if ft < fb:
                    b, fb = trial, ft
                    break
        return b, fb

    fx, x = f(x)
    log = [(0, fx, float(d.max()))]
    it = 0
    while d.max() >= tol and evals < max_evaluations:
        it += 1
        xn, fn = explore(x, fx)
        if fn < fx:
            # pattern moves while they keep paying
            while evals < max_evaluations:
                fp, xp = f(xn + (xn - x))
                x, fx = xn, fn
                xq, fq_ = explore(xp, fp)
                if fq_ < fx:
                    xn, fn = xq, fq_
                else:
                    break
        else:
            d *= shrink
        log.append((it, fx, float(d.max())))
    return SearchResult(x, fx, evals, it, bool(d.max() < tol), log)


# ---------------------------------------------------------------------------
# The suspension problem
# ---------------------------------------------------------------------------


def design_variables(suspension: str) -> List[str]:
    return ["k5", "k6", "c5", "c6"] + ([] if suspension == "conventional" else ["k55", "k66"])


def objective(params: Mapping[str, float], suspension: str, rho: float, spatial_psd=paper_psd,
              n_per_hz: Optional[int] = OPT_N_PER_HZ, stroke: Sequence[str] = ()) -> Tuple[float, Dict[str, float]]:
    """J and the metrics; ``stroke``: the suspension types whose deflection in J (and in the
    metrics' defl_*_rms) is the stroke, as a reading takes the paper's deflection."""
    as_stroke = suspension in stroke and suspension != "conventional"
    m = fq.analyze(params, suspension, spatial_psd, n_per_hz=n_per_hz, strokes=as_stroke)
    if as_stroke:
        m = {**{k: m[k] for k in fq.METRIC_KEYS}, "defl_front_rms": m["stroke_front_rms"],
             "defl_rear_rms": m["stroke_rear_rms"]}
    return fq.performance_index(m, rho), m


@dataclass
class Optimum:
    suspension: str
    rho: float
    params: Dict[str, float]
    J: float
    metrics: Dict[str, float]
    evaluations: int
    iterations: int
    converged: bool
    seconds: float
    at_bound: List[str]
    log: List[Tuple[int, float, float]]
    method: str


def optimize(suspension: str = "conventional", rho: float = 1e6, base: Optional[Mapping[str, float]] = None,
             spatial_psd=paper_psd, method: str = "hooke-jeeves", tol: float = 1e-4,
             x0: Optional[Mapping[str, float]] = None, stroke: Sequence[str] = ()) -> Optimum:
    """Minimise J over the cab springs and dampers (and k55/k66 for EIC/ECD).

    Search in log space from ``x0`` (default: the model defaults), within BOUNDS.
    """
    if not (rho >= 0 and math.isfinite(rho)):
        raise OutOfRange(f"rho = {rho!r}: must be >= 0 and finite")
    names = design_variables(suspension)
    base = dict(base or {})
    start = {**tm.DEFAULTS, **base, **(x0 or {})}
    z0 = np.log([start[k] for k in names])
    lo = np.log([BOUNDS[k][0] for k in names])
    hi = np.log([BOUNDS[k][1] for k in names])

    def fun(z):
        p = {**base, **dict(zip(names, np.exp(z)))}
        return objective(p, suspension, rho, spatial_psd, stroke=stroke)[0]

    t0 = time.perf_counter()
    if method == "hooke-jeeves":
        r = hooke_jeeves(fun, z0, step=0.5, tol=tol, lower=lo, upper=hi)
        z, evals, its, conv, log = r.x, r.evaluations, r.iterations, r.converged, r.log
    elif method == "scipy":
        r = minimize_scipy(fun, z0, lo, hi, tol)
        z, evals, its, conv, log = r.x, r.nfev, r.nit, bool(r.success), []
    else:
        raise BadOption(f"method {method!r} is unknown: use hooke-jeeves or scipy")
    seconds = time.perf_counter() - t0
    best = {**base, **dict(zip(names, np.exp(z)))}
    J, metrics = objective(best, suspension, rho, spatial_psd, stroke=stroke)
    at_bound = [k for k, zi, a, b in zip(names, z, lo, hi) if min(zi - a, b - zi) < 1e-3]
    return Optimum(suspension, rho, {k: best[k] for k in names}, J, metrics, evals, its, conv, seconds,
                   at_bound, log, method)


def minimize_scipy(fun, z0, lo, hi, tol):
    import scipy.optimize
    return scipy.optimize.minimize(fun, z0, method="Powell", bounds=list(zip(lo, hi)),
                                   options={"xtol": tol, "ftol": 1e-10, "maxfev": 20000})


def neighbours_not_better(opt: Optimum, rel: float = 0.01, base=None, spatial_psd=paper_psd) -> bool:
    """J at the optimum is no larger than at each of the 3^n - 1 grid neighbours
    (each variable times 1 - rel, 1, 1 + rel; points outside the bounds skipped)."""
    import itertools
    names = list(opt.params)
    for signs in itertools.product((-1, 0, 1), repeat=len(names)):
        if not any(signs):
            continue
        p = {k: v * (1 + s * rel) for (k, v), s in zip(opt.params.items(), signs)}
        if any(not (BOUNDS[k][0] <= p[k] <= BOUNDS[k][1]) for k in p):
            continue
        J, _ = objective({**(base or {}), **p}, opt.suspension, opt.rho, spatial_psd)
        if J < opt.J * (1 - 1e-12):
            return False
    return True


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------


def optimum_row(o: Optimum) -> Dict:
    """One optimum as a flat record: the keys `truckcab optimize --json` prints for it
    (suspension, rho, J, the design variables, the metrics, the search's counts and flags)."""
    m = o.metrics
    return {"suspension": o.suspension, "rho": o.rho, "J": o.J, **{k: v for k, v in o.params.items()},
            **m, "evaluations": o.evaluations, "iterations": o.iterations, "converged": o.converged,
            "seconds": o.seconds, "at_bound": o.at_bound, "method": o.method}


def table3(base=None, spatial_psd=paper_psd, method="hooke-jeeves", x0=None, stroke=(),
           progress: bool = False) -> List[Optimum]:
    """The six optimizations of Table 3 (progress: a line on stderr, harness.progress)."""
    from harness.progress import Progress
    cases = [(s, rho) for s in tm.SUSPENSION_TYPES for rho in (1e4, 1e6)]
    out = []
    with Progress(len(cases), "Table 3", unit="optimizations", enabled=progress) as bar:
        for s, rho in cases:
            out.append(optimize(s, rho, base, spatial_psd, method,
                                x0={k: v for k, v in (x0 or {}).items() if k in design_variables(s)}, stroke=stroke))
            bar.update(len(out))
    return out


def format_table3(results: Sequence[Optimum]) -> str:
    """Markdown table: ours beside the paper's Table 3 (paper values in brackets)."""
    def fmt(v, scale=1.0, nd=3):
        return "-" if v is None else f"{v * scale:.{nd}f}"

    lines = ["| type | rho | az w85, g | defl front, mm | defl rear, mm | k5, kN/m | k6, kN/m | "
             "k55, kN/m | k66, kN/m | c5, kNs/m | c6, kNs/m | J, (m/s2)^2 | evals |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for o in results:
        p = PAPER_TABLE3[(o.suspension, o.rho)]
        m, q = o.metrics, o.params
        cell = lambda ours, paper: f"{ours} ({paper})"  # noqa: E731
        lines.append("| " + " | ".join([
            o.suspension, f"{o.rho:.0e}",
            cell(fmt(m["az_w85_rms"] / G), fmt(p["az_g"])),
            cell(fmt(m["defl_front_rms"], 1e3, 2), fmt(p["defl_f_cm"], 10, 2)),
            cell(fmt(m["defl_rear_rms"], 1e3, 2), fmt(p["defl_r_cm"], 10, 2)),
            cell(fmt(q["k5"], 1e-3, 1), fmt(p["k5"], 1, 1)), cell(fmt(q["k6"], 1e-3, 1), fmt(p["k6"], 1, 1)),
            cell(fmt(q.get("k55"), 1e-3, 0), fmt(p["k55"], 1, 0)),
            cell(fmt(q.get("k66"), 1e-3, 0), fmt(p["k66"], 1, 0)),
            cell(fmt(q["c5"], 1e-3, 2), fmt(p["c5"], 1, 2)), cell(fmt(q["c6"], 1e-3, 2), fmt(p["c6"], 1, 2)),
            f"{o.J:.4g}", str(o.evaluations)]) + " |")
    return "\n".join(lines)


def split_set(params: Mapping[str, float], suspension: str, table3: bool = False):
    """``--set`` for optimize: values of design variables are the start point (they must lie in
    the search box), every other value is held fixed.  Returns (base, x0)."""
    names = set(design_variables(suspension)) | (set(BOUNDS) if table3 else set())
    x0 = {k: v for k, v in params.items() if k in names}
    for k, v in x0.items():
        lo, hi = BOUNDS[k]
        if not (lo <= v <= hi):
            unit = "N.s/m" if k.startswith("c") else "N/m"
            raise OutOfRange(f"--set {k}={v:g}: a start point of the search must lie in its box "
                             f"{lo:g}..{hi:g} {unit}")
    return {k: v for k, v in params.items() if k not in names}, x0


def cli(args, params: Dict[str, float]) -> int:
    from harness import readings
    psd = readings.psd_from_spec(getattr(args, "reading", "stated"), args.road_psd)
    base, x0 = split_set(params, args.suspension, args.table3)
    stroke = readings.get(getattr(args, "reading", "stated")).stroke     # the reading's deflection in J
    from harness.progress import Progress
    if args.table3:
        results = table3(base, psd, args.method, x0, stroke, progress=True)
        if args.json:
            print(strict_json({"command": "optimize", "table3": [optimum_row(o) for o in results]}))
        else:
            print("Table 3: TruckCab optimum (the paper's value in brackets); J with sigma_aw in m/s2, y in m")
            print(format_table3(results))
        return 0
    with Progress(None, f"optimizing the {args.suspension} mount ({args.method})"):
        o = optimize(args.suspension, args.rho, base, psd, args.method, x0=x0, stroke=stroke)
    start = {k: float({**tm.DEFAULTS, **base, **x0}[k]) for k in o.params}
    if args.json:
        print(strict_json({"command": "optimize", "optimum": optimum_row(o), "start": start, "fixed": base,
                           "log": o.log}))
        return 0
    print(f"{o.method} on J = sigma_aw^2 + rho (sigma_yf^2 + sigma_yr^2)/2, rho = {o.rho:g} "
          f"(sigma_aw older-ISO weighted, m/s2; y in m), {o.suspension} mount")
    print("start: " + ", ".join(f"{k} = {v:.5g}" for k, v in start.items())
          + ("; fixed: " + ", ".join(f"{k} = {v:.5g}" if not isinstance(v, str) else f"{k} = {v}"
                                   for k, v in base.items() if k != "speed") if len(base) > 1 else ""))
    shown = sorted(set(range(0, len(o.log), max(1, len(o.log) // 12))) | {len(o.log) - 1}) if o.log else []
    for it, J, step in (o.log[i] for i in shown):      # about 12 iterations and the last, each once
        print(f"  iteration {it:4d}  J = {J:.6g}  largest log-step {step:.2g}")
    print("optimum:")
    for k, v in o.params.items():
        unit = "N.s/m" if k.startswith("c") else "N/m"
        flag = "  (at bound)" if k in o.at_bound else ""
        print(f"  {k:<4} = {v:12.5g} {unit}{flag}")
    print(f"J = {o.J:.6g} (m/s2)^2 after {o.evaluations} evaluations, {o.iterations} iterations, "
          f"{o.seconds:.1f} s, converged: {o.converged}")
    print_table(o.metrics)
    return 0
