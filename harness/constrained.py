"""Constrained cab-mount design (`truckcab optimize` with a constraint or --minimize).

Minimise one metric of the linear model on a random road, over the mount's springs and
dampers in optimize.BOUNDS (searched in log(parameter)), subject to the limits a designer sets:

* ``max_stroke_rms`` (m): each mount's stroke rms (frequency.analyze's stroke_*_rms);
* ``max_crossings_per_hour`` at ``travel`` (m): each mount's Rice rate of |stroke| crossing the
  travel, both levels counted (harness.travel);
* ``bounce_hz``, ``pitch_hz`` (lo, hi): the cab's bounce and pitch natural frequencies: the
  undamped mode (dampers removed, mounts at their static stiffness) with the largest cab
  bounce (pitch) share of kinetic energy (truckcab_model.motion_energies, as `truckcab modes`
  labels its modes);
* ``max_sag`` (m): each mount's static deflection under the cab's weight (``static_sag``).

The metric (``minimize``): ``wk_rms`` (az_wk_rms, m/s2), ``J`` (eq. (6) with rho, as
`truckcab optimize` minimises it) or ``a8``: A(8) = k a_w of the governing axis, k = 1.4 for x
and 1 for z (ISO 2631-1 / Directive 2002/44/EC), for an 8 h exposure A(8) = a_w; from the
frequency-domain metrics by harness.exposure.from_spectrum, as `analyze` reports it.

Method: scipy.optimize.minimize(method="SLSQP") with finite-difference gradients, each
constraint normalised (value / limit - 1), started from the best feasible points of a Sobol
sample of the box (scipy.stats.qmc) and from the given start; with no feasible point, a
phase-one minimisation of the squared violation says how close the box comes.  Nothing here
is written by hand but the bookkeeping: the paper's Hooke-Jeeves stays in harness/optimize.py.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from fmu_src import truckcab_model as tm
from fmu_src import truckcab_stepping as ts
from harness import frequency as fq, travel
from harness.errors import BadOption, UserError
from harness.optimize import BOUNDS, design_variables, objective
from harness.road import paper_psd

MINIMIZE = ("wk_rms", "a8", "J")
MINIMIZE_UNITS = {"wk_rms": "m/s2", "a8": "m/s2", "J": "(m/s2)^2"}
G = 9.80665
FEASIBLE_TOL = 1e-6        # a normalised constraint value >= -FEASIBLE_TOL counts as met
ACTIVE_TOL = 1e-3          # ... and <= ACTIVE_TOL as active (value within 0.1 % of its limit)
SOBOL_POINTS = 32


class Infeasible(UserError):
    """No design in the box meets every constraint (the message says how close the box comes)."""


@dataclass
class Limits:
    """The designer's constraints (SI: m, Hz, 1/h); None: not constrained."""
    max_stroke_rms: Optional[float] = None
    max_crossings_per_hour: Optional[float] = None
    travel: Optional[float] = None
    bounce_hz: Optional[Tuple[float, float]] = None
    pitch_hz: Optional[Tuple[float, float]] = None
    max_sag: Optional[float] = None

    def any(self) -> bool:
        return any(v is not None for k, v in self.__dict__.items() if k != "travel")


def static_sag(model: tm.TruckModel) -> np.ndarray:
    """Each mount's static compression (front, rear), m (+ = compressed), under gravity on every
    body, the road level: the equilibrium x' = 0 of the model's own state equations with the
    weights as generalized forces (EIC: the series springs carry the load too; ECD: the damper's
    leg carries none).  The equilibrium is truckcab_stepping.static_equilibrium, the FMUs' own."""
    n = tm.N_Q
    weight = -G * sum(b.mass * b.z for b in model.bodies.values())          # generalized forces (9,)
    load = np.zeros(model.n_states)
    load[n:2 * n] = np.linalg.solve(model.M, weight)
    x = ts.static_equilibrium(model, load)[0]
    return -(model.mount_rows @ x[:n])


def static_stiffness(params: Mapping[str, float], suspension: str) -> np.ndarray:
    """Each mount's static stiffness (front, rear), N/m: k (conventional, ECD: its damper's leg
    carries no static load) or the series k k_s / (k + k_s) (EIC)."""
    p = {**tm.DEFAULTS, **params}
    k = np.array([p["k5"], p["k6"]], dtype=float)
    if suspension == "eic":
        ks = np.array([p["k55"], p["k66"]], dtype=float)
        k = k * ks / (k + ks)
    return k


def cab_frequencies(params: Mapping[str, float], suspension: str) -> Tuple[float, float]:
    """(bounce, pitch) natural frequencies of the cab, Hz: the undamped modes of the whole
    vehicle (every damper removed, each mount its static stiffness: `truckcab modes`'s undamped
    table for a conventional mount), the mode with the largest cab bounce (cab pitch) share of
    kinetic energy (truckcab_model.motion_energies).  Undamped, so that the band is a property
    of the springs: a heavily damped cab has no oscillatory bounce mode of its own."""
    import scipy.linalg
    k = static_stiffness(params, suspension)
    dampers = ("c1", "c2", "c3", "c4", "ct1", "ct2", "ct3", "ct4", "c5", "c6")
    model = tm.build_model({**params, "k5": k[0], "k6": k[1], **{c: 0.0 for c in dampers}}, "conventional",
                           check=False)
    w2, phi = scipy.linalg.eigh(model.K_total, model.M)
    shares = [tm.motion_energies(model, phi[:, i]) for i in range(w2.size)]
    f = np.sqrt(np.maximum(w2, 0.0)) / (2 * math.pi)
    return (float(f[int(np.argmax([e["cab bounce"] for e in shares]))]),
            float(f[int(np.argmax([e["cab pitch"] for e in shares]))]))


def a8(metrics: Mapping[str, float], hours: float = 8.0) -> float:
    """A(8) of ``hours`` a day, m/s2: harness.exposure's (max(az_wk_rms, 1.4 ax_wd_rms) sqrt(hours / 8),
    the seat's axes the model has; y is zero in a planar model)."""
    from harness import exposure
    return float(exposure.from_spectrum(metrics["az_wk_rms"], metrics["ax_wd_rms"], hours)["a8"])


def evaluate(params: Mapping[str, float], suspension: str, rho: float = 1e6, spatial_psd: Callable = paper_psd,
             travel_m: Optional[float] = None, stroke: Sequence[str] = ()) -> Dict[str, float]:
    """Everything a constraint or objective may ask of one design (SI): the metrics with the
    strokes, J, a8, stroke and stroke-rate rms per mount, crossings_per_hour_* at travel_m,
    bounce_hz, pitch_hz, sag_front, sag_rear."""
    J, metrics = objective(params, suspension, rho, spatial_psd, stroke=stroke)
    model = tm.build_model(params, suspension)
    sx, sv = travel.stroke_sigmas(model, spatial_psd)
    out = {**metrics, "J": J, "a8": a8(metrics), "wk_rms": metrics["az_wk_rms"]}
    bounce, pitch = cab_frequencies(params, suspension)
    sag = static_sag(model)
    for j, m in enumerate(travel.MOUNTS):
        out[f"stroke_{m}_rms"] = float(sx[j])
        out[f"stroke_rate_{m}_rms"] = float(sv[j])
        out[f"sag_{m}"] = float(sag[j])
        if travel_m is not None:
            out[f"crossings_per_hour_{m}"] = float(3600.0 * travel.crossings_per_second(travel_m, sx[j], sv[j]))
    out.update(bounce_hz=bounce, pitch_hz=pitch)
    return out


@dataclass(frozen=True)
class Constraint:
    """value(ev) <= limit ("max") or >= limit ("min"); g = normalised margin (>= 0: met)."""
    name: str             # the evaluated quantity (a key of ``evaluate``)
    kind: str             # "max" | "min"
    limit: float
    unit: str
    log: bool = False     # compared in log (crossing rates span decades)

    def g(self, ev: Mapping[str, float]) -> float:
        v = ev[self.name]
        if not math.isfinite(v):
            return -1.0
        if self.log:
            r = math.log(max(v, 1e-300) / self.limit)
            return -r if self.kind == "max" else r
        return (1.0 - v / self.limit) if self.kind == "max" else (v / self.limit - 1.0)


def constraints(limits: Limits) -> List[Constraint]:
    out = []
    for m in travel.MOUNTS:
        if limits.max_stroke_rms is not None:
            out.append(Constraint(f"stroke_{m}_rms", "max", limits.max_stroke_rms, "m"))
        if limits.max_crossings_per_hour is not None:
            out.append(Constraint(f"crossings_per_hour_{m}", "max", limits.max_crossings_per_hour, "1/h", log=True))
        if limits.max_sag is not None:
            out.append(Constraint(f"sag_{m}", "max", limits.max_sag, "m"))
    for key in ("bounce_hz", "pitch_hz"):
        band = getattr(limits, key)
        if band is not None:
            out += [Constraint(key, "min", band[0], "Hz"), Constraint(key, "max", band[1], "Hz")]
    return out


@dataclass
class ConstrainedOptimum:
    suspension: str
    minimize: str
    value: float                      # the minimised metric at the optimum
    params: Dict[str, float]          # the varied design variables
    evaluation: Dict[str, float]      # evaluate() at the optimum
    constraints: List[Dict]           # name, kind, limit, value, unit, margin, active
    active: List[str]
    at_bound: List[str]
    evaluations: int
    seconds: float
    method: str = "SLSQP"
    starts: int = 0
    messages: List[str] = field(default_factory=list)


def optimize_constrained(suspension: str = "conventional", minimize: str = "wk_rms", limits: Optional[Limits] = None,
                         base: Optional[Mapping[str, float]] = None, spatial_psd: Callable = paper_psd,
                         rho: float = 1e6, x0: Optional[Mapping[str, float]] = None,
                         variables: Optional[Sequence[str]] = None, stroke: Sequence[str] = ()) -> ConstrainedOptimum:
    """Minimise ``minimize`` (MINIMIZE) over ``variables`` (default: the mount's design variables)
    in BOUNDS subject to ``limits``; the other parameters from ``base`` (SI, speed included),
    the start from ``x0`` (default the model defaults).  Raises Infeasible (one line) when no
    point of the box meets every constraint."""
    import scipy.optimize
    from scipy.stats import qmc
    limits = limits or Limits()
    if minimize not in MINIMIZE:
        raise BadOption(f"--minimize {minimize}: one of {', '.join(MINIMIZE)}")
    names = list(variables or design_variables(suspension))
    bad = [v for v in names if v not in design_variables(suspension)]
    if bad or not names:
        raise BadOption(f"--vary {','.join(names)}: the {suspension} mount's design variables are "
                        f"{', '.join(design_variables(suspension))}")
    if limits.max_crossings_per_hour is not None and limits.travel is None:
        raise BadOption("--max-crossings-per-hour needs --travel MM (the level whose crossings are counted)")
    base = dict(base or {})
    start = {**tm.DEFAULTS, **base, **(x0 or {})}
    lo = np.log([BOUNDS[k][0] for k in names])
    hi = np.log([BOUNDS[k][1] for k in names])
    cons = constraints(limits)
    cache: Dict[bytes, Dict[str, float]] = {}

    def ev(z) -> Dict[str, float]:
        z = np.clip(np.asarray(z, dtype=float), lo, hi)
        key = z.tobytes()
        if key not in cache:
            cache[key] = evaluate({**base, **dict(zip(names, np.exp(z)))}, suspension, rho, spatial_psd,
                                  limits.travel, stroke)
        return cache[key]

    t0 = time.perf_counter()
    z_start = np.clip(np.log([start[k] for k in names]), lo, hi)
    scale = abs(ev(z_start)[minimize]) or 1.0
    fun = lambda z: ev(z)[minimize] / scale  # noqa: E731
    gs = lambda z: np.array([c.g(ev(z)) for c in cons])  # noqa: E731
    violation = lambda z: float(np.sum(np.minimum(gs(z), 0.0) ** 2)) if cons else 0.0  # noqa: E731

    # the starts: the given point and the best feasible (else least violating) Sobol points
    sample = lo + (hi - lo) * qmc.Sobol(len(names), scramble=False).random(SOBOL_POINTS)
    points = [z_start] + list(sample)
    feasible = [z for z in points if violation(z) <= FEASIBLE_TOL ** 2]
    ranked = sorted(feasible, key=fun)[:2] if feasible else [min(points, key=violation)]
    if feasible and not any(np.array_equal(z_start, z) for z in ranked):
        ranked.append(z_start)
    best = None
    sl_cons = [{"type": "ineq", "fun": (lambda z, c=c: c.g(ev(z)))} for c in cons]
    for z in ranked:
        r = scipy.optimize.minimize(fun, z, method="SLSQP", bounds=list(zip(lo, hi)), constraints=sl_cons,
                                    options={"ftol": 1e-10, "maxiter": 200})
        zr = np.clip(r.x, lo, hi)
        if violation(zr) <= FEASIBLE_TOL ** 2 and (best is None or fun(zr) < fun(best)):
            best = zr
    if best is None and feasible:             # SLSQP left the feasible set: the best sample point
        best = min(feasible, key=fun)
    if best is None:                          # phase one: how close the box comes
        r = scipy.optimize.minimize(violation, ranked[0], method="L-BFGS-B", bounds=list(zip(lo, hi)))
        zr = np.clip(r.x, lo, hi)
        if violation(zr) <= FEASIBLE_TOL ** 2:     # feasible after all: optimise from there
            r = scipy.optimize.minimize(fun, zr, method="SLSQP", bounds=list(zip(lo, hi)), constraints=sl_cons,
                                        options={"ftol": 1e-10, "maxiter": 200})
            best = np.clip(r.x, lo, hi) if violation(np.clip(r.x, lo, hi)) <= FEASIBLE_TOL ** 2 else zr
        else:
            e = ev(zr)
            worst = sorted(((c.g(e), c) for c in cons), key=lambda t: t[0])
            missed = "; ".join(_describe(c, e[c.name]) for g, c in worst if g < -FEASIBLE_TOL)
            point = ", ".join(f"{k} = {v:.4g}" for k, v in zip(names, np.exp(zr)))
            raise Infeasible(f"the constraints cannot all be met by the {suspension} mount in the search box "
                             f"(varying {', '.join(names)}): the closest design ({point}) still has {missed}")
    e = ev(best)
    rows = []
    for c in cons:
        g = c.g(e)
        rows.append({"name": c.name, "kind": c.kind, "limit": c.limit, "value": e[c.name], "unit": c.unit,
                     "margin": g, "active": bool(abs(g) <= ACTIVE_TOL)})
    at_bound = [k for k, zi, a, b in zip(names, best, lo, hi) if min(zi - a, b - zi) < 1e-3]
    return ConstrainedOptimum(suspension, minimize, e[minimize], dict(zip(names, np.exp(best).tolist())), e, rows,
                              [r["name"] + (" >=" if r["kind"] == "min" else " <=") for r in rows if r["active"]],
                              at_bound, len(cache), time.perf_counter() - t0, starts=len(ranked))


def _describe(c: Constraint, value: float) -> str:
    """'stroke_front_rms = 9.1 mm (limit <= 6 mm)' in the units a designer gives."""
    scale, unit = (1e3, "mm") if c.unit == "m" else (1.0, c.unit)
    op = "<=" if c.kind == "max" else ">="
    return f"{c.name} = {value * scale:.4g} {unit} (limit {op} {c.limit * scale:.4g} {unit})"


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------


def limits_from_args(args) -> Limits:
    """The constraint options of `truckcab optimize` (mm, Hz, 1/h) as Limits (SI); BadOption for
    a band whose LO is not below HI or --travel without --max-crossings-per-hour."""
    for opt in ("bounce_hz", "pitch_hz"):
        band = getattr(args, opt)
        if band is not None and not band[0] < band[1]:
            raise BadOption(f"--{opt.replace('_', '-')} {band[0]:g} {band[1]:g}: LO must be below HI (Hz)")
    if args.travel is not None and args.max_crossings_per_hour is None:
        raise BadOption(f"--travel {args.travel:g}: only with --max-crossings-per-hour N (optimize)")
    mm = lambda v: None if v is None else v * 1e-3  # noqa: E731
    return Limits(max_stroke_rms=mm(args.max_stroke_rms), max_crossings_per_hour=args.max_crossings_per_hour,
                  travel=mm(args.travel), bounce_hz=tuple(args.bounce_hz) if args.bounce_hz else None,
                  pitch_hz=tuple(args.pitch_hz) if args.pitch_hz else None, max_sag=mm(args.max_sag))


def wanted(args) -> bool:
    """Whether `truckcab optimize` takes this path: any constraint or --minimize given."""
    return args.minimize is not None or limits_from_args(args).any() or args.vary is not None


def cli(args, params: Dict[str, float]) -> int:
    from harness import readings
    from harness.optimize import split_set
    from harness.output import print_table, strict_json
    from harness.progress import Progress
    if args.table3:
        raise BadOption("--table3: the paper's unconstrained optimizations; not with constraints or --minimize")
    if args.method is not None:
        raise BadOption(f"--method {args.method}: the unconstrained J search's; constraints and --minimize use "
                        "SLSQP (scipy.optimize)")
    limits = limits_from_args(args)
    reading = getattr(args, "reading", "stated")
    psd = readings.psd_from_spec(reading, args.road_psd)
    base, x0 = split_set(params, args.suspension)
    variables = None if args.vary is None else [v.strip() for v in args.vary.split(",") if v.strip()]
    minimize = args.minimize or "J"
    with Progress(None, f"optimizing the {args.suspension} mount under constraints (SLSQP)"):
        o = optimize_constrained(args.suspension, minimize, limits, base, psd, args.rho, x0, variables,
                                 readings.get(reading).stroke)
    metrics = {k: o.evaluation[k] for k in fq.METRIC_KEYS + fq.STROKE_KEYS}
    doc = {"command": "optimize", "constrained": {
        "minimize": minimize, "value": o.value, "unit": MINIMIZE_UNITS[minimize], "method": o.method,
        "params": o.params, "at_bound": o.at_bound, "constraints": o.constraints, "active": o.active,
        "J": o.evaluation["J"], "a8": o.evaluation["a8"], "rho": args.rho, "metrics": metrics,
        "bounce_hz": o.evaluation["bounce_hz"], "pitch_hz": o.evaluation["pitch_hz"],
        "sag_front": o.evaluation["sag_front"], "sag_rear": o.evaluation["sag_rear"],
        "evaluations": o.evaluations, "seconds": o.seconds, "suspension": o.suspension}}
    if args.json:
        print(strict_json(doc))
        return 0
    print(f"SLSQP (scipy.optimize) on {minimize} ({MINIMIZE_UNITS[minimize]}), {o.suspension} mount, "
          f"{len(o.constraints)} constraints; {o.evaluations} evaluations, {o.seconds:.1f} s")
    print("optimum:")
    for k, v in o.params.items():
        unit = "N.s/m" if k.startswith("c") else "N/m"
        print(f"  {k:<4} = {v:12.5g} {unit}" + ("  (at bound)" if k in o.at_bound else ""))
    for r in o.constraints:
        scale, unit = (1e3, "mm") if r["unit"] == "m" else (1.0, r["unit"])
        op = "<=" if r["kind"] == "max" else ">="
        print(f"  {r['name']:<24} {r['value'] * scale:10.4g} {unit:<4} {op} {r['limit'] * scale:<8.4g}"
              + ("  active" if r["active"] else ""))
    print(f"{minimize} = {o.value:.6g} {MINIMIZE_UNITS[minimize]}; active: {', '.join(o.active) or 'none'}; "
          f"cab bounce {o.evaluation['bounce_hz']:.3f} Hz, pitch {o.evaluation['pitch_hz']:.3f} Hz, static sag "
          f"{o.evaluation['sag_front'] * 1e3:.2f} / {o.evaluation['sag_rear'] * 1e3:.2f} mm")
    print_table(metrics)
    return 0
