"""The calibration study behind the `paper` reading (docs/paper-reading.md), measured.

Each candidate reading of an ambiguous place of the paper is scored against the 55 printed
numbers (harness/paper/__init__.py) in the frequency domain, with the structural indicators the
score alone hides.  ``python -m harness.paper.calibration`` prints the tables the study quotes:
first structure x reading (``STRUCTURE_CANDIDATES``, the fits by ``fit_reading``), then the
single places under the mount-plane structure (``CANDIDATES``).

The search is cheap because the seat point and the road level enter the results in closed
form: per printed row the responses of the cab CG's vertical, fore-aft and pitch
accelerations, the deflections and the strokes are computed once (``RowResponses``), and any
seat point (seat_x, seat_z) and level is then a weighted sum (about 0.1 ms for all 55
numbers), the same numbers as a full model build to rounding.

Candidates change parameters, the road PSD's level or the older ISO weighting's definition
below 1 Hz.  One candidate (the tractor free fore-aft) changes the kinematics; it is measured
here by a study-only variant of the body kinematics and is *not* offered as a reading,
because a reading never changes the equations.
"""
from __future__ import annotations

import contextlib
import math
from typing import Callable, Dict, List, Mapping, Optional, Sequence

import numpy as np

from fmu_src import truckcab_model as tm
from harness import frequency as fq
from harness import iso2631 as iso
from harness import paper
from harness import readings
from harness.readings import ScaledPSD

N_PER_HZ = 40


def _weighting_variant(name: str) -> Callable:
    """Older ISO weighting with a different definition below 1 Hz: 'extend' (the project's:
    the 1-4 Hz law sqrt(f/4) continued down), 'flat' (held at its 1 Hz value, 0.5 vertical,
    1 horizontal), 'cut' (zero below 1 Hz: the standard's band starts at 1 Hz)."""
    base = iso.weighting_1985

    def w(f, axis="z"):
        f = np.asarray(f, dtype=float)
        v = base(f, axis)
        if name == "flat":
            return np.where(f < 1.0, base(np.ones_like(f), axis), v)
        if name == "cut":
            return np.where(f < 1.0, 0.0, v)
        return v
    return w


@contextlib.contextmanager
def _free_fore_aft():
    """Study-only kinematics: no fore-aft force at the tires, so the whole vehicle's CG keeps
    its speed (x_t follows from momentum) instead of the tractor CG (the project's choice)."""
    orig = tm.build_bodies

    def bodies(p):
        b = orig(p)
        total = sum(x.mass for x in b.values())
        xt = -sum(x.mass * x.x for x in b.values()) / total
        for x in b.values():
            x.x = xt.copy() if x.name.startswith("axle") else x.x + xt
        return b
    tm.build_bodies = bodies
    try:
        yield
    finally:
        tm.build_bodies = orig


def evaluate(base: Optional[Mapping[str, float]] = None, psd_scale: float = 1.0, weighting: str = "extend",
             free_fore_aft: bool = False, stroke: Sequence[str] = ()) -> Dict:
    """Score and structural indicators of one candidate reading (uniform grid, N_PER_HZ).

    stroke: the suspension types whose printed deflection is read as the stroke (the
    conventional pair's deflection without the series spring's share, readings.Reading)."""
    psd = ScaledPSD(psd_scale)
    wfun = _weighting_variant(weighting)
    outs = ("seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear", "cab_stroke_front", "cab_stroke_rear")

    def analyze(p, s):
        sp = fq.output_spectra(tm.build_model(p, s), psd, fq.ROAD_BAND, N_PER_HZ, outputs=outs)
        m = fq.metrics_from_spectra(sp)
        if weighting != "extend":
            for key, out, axis in (("az_w85_rms", "seat_az", "z"), ("ax_w85_rms", "seat_ax", "x")):
                m[key] = iso.band_rms_from_psd(sp.f, sp.psd[out], *fq.PAPER_BAND, wfun(sp.f, axis))
        if s in stroke:
            m["defl_front_rms"], m["defl_rear_rms"] = m["stroke_front_rms"], m["stroke_rear_rms"]
        return m

    ctx = _free_fore_aft() if free_fore_aft else contextlib.nullcontext()
    with ctx:
        res = paper.evaluate(analyze, base)
        modes = tm.damped_modes(tm.build_model(base))
    return {"score": paper.score(res), **indicators(res, modes)}


# the paper's values of the indicators (Tables 4-5)
PAPER_INDICATORS = {"rear_defl_linear_over_cube0": 0.462 / 0.556, "front_defl_linear_over_cube0": 0.537 / 0.615,
                    "az_t5_over_linear": 0.148 / 0.146}


def indicators(res: Sequence[Dict], modes: Optional[Sequence] = None) -> Dict:
    """The trends the score alone hides, from paper.evaluate's results: deflection of the linear
    rho = 1e6 mount over Table 4's softest (cube, k_l = 0) row, rear and front (paper 0.831,
    0.873: stiffer mounts deflect less); Table 5's vertical acceleration over the linear row's
    (paper 1.014: less damping, more acceleration); the ECD rows' mean vertical ratio; the
    tractor pitch mode's damping ratio (when ``modes`` are given)."""
    ours = {e["row"].key: e["ours"] for e in res}
    lin, cube0, t5 = ours["t3-conventional-1e+06"], ours["t4-linear-cube-0"], ours["t5-square-law"]
    ecd = [e["ratio"]["az_w85_rms"] for e in res if e["row"].suspension == "ecd"]
    out = {"rear_defl_linear_over_cube0": lin["defl_rear_rms"] / cube0["defl_rear_rms"],
           "front_defl_linear_over_cube0": lin["defl_front_rms"] / cube0["defl_front_rms"],
           "az_t5_over_linear": t5["az_w85_rms"] / lin["az_w85_rms"],
           "ecd_az_ratio": float(np.mean(ecd))}
    if modes is not None:
        pitch = [m for m in modes if m.label == "tractor pitch"]
        out["tractor_pitch_zeta"] = min((m.damping_ratio for m in pitch), default=float("nan"))
    return out



# ---------------------------------------------------------------------------
# structure x reading: the fast search
# ---------------------------------------------------------------------------


class RowResponses:
    """The 15 printed rows under one structure and geometry (``base``), with the seat point and
    the road level left open.

    For each row the seat's weighted vertical mean square is a quadratic in seat_x,
    a_z + 2 b_z seat_x + c_z seat_x^2 (seat_az = cab_az + seat_x cab_pitch_acc), the fore-aft one
    a quadratic in seat_z (seat_ax = cab CG fore-aft acceleration - seat_z cab_pitch_acc), and
    every mean square is proportional to the road level: their coefficients, the deflections'
    and the strokes' mean squares are computed once here (the paper road at level 1,
    Gauss-Legendre rule of frequency.analyze)."""

    def __init__(self, base: Optional[Mapping[str, float]] = None):
        self.base = {k: v for k, v in (base or {}).items() if k not in ("seat_x", "seat_z")}
        self.rows = paper.rows()
        self.coef = []
        self.modes = None
        outs = ["cab_az", "cab_pitch_acc", "cab_x", "cab_defl_front", "cab_defl_rear",
                "cab_stroke_front", "cab_stroke_rear"]
        for r in self.rows:
            model = tm.build_model({**self.base, **r.params}, r.suspension)
            f, q = fq.modal_rule(model, fq.paper_psd, fq.ROAD_BAND)
            H = tm.frequency_response(model, f, outs)
            az, pa, ax = H[0], H[1], -(2 * math.pi * f) ** 2 * H[2]      # cab CG fore-aft acceleration
            qz, qx, qd = q[2][1], q[3][1], q[4][1]                        # older ISO z, x; deflections
            def quad(w, u, v):
                return float(w @ np.abs(u) ** 2), float(w @ (u * np.conj(v)).real), float(w @ np.abs(v) ** 2)
            self.coef.append({"az": quad(qz, az, pa), "ax": quad(qx, ax, -pa),
                              "defl": [float(qd @ np.abs(H[i]) ** 2) for i in (3, 4, 5, 6)]})

    def results(self, seat_x: float = 0.0, seat_z: float = 0.0, psd_scale: float = 1.0,
                stroke: Sequence[str] = ()) -> List[Dict]:
        """paper.evaluate's results for a seat point, road level and deflection reading."""
        out = []
        for r, c in zip(self.rows, self.coef):
            a, b, cc = c["az"]
            az2 = a + 2 * b * seat_x + cc * seat_x ** 2
            a, b, cc = c["ax"]
            ax2 = a + 2 * b * seat_z + cc * seat_z ** 2
            yf, yr, sf, sr = c["defl"]
            if r.suspension in stroke:
                yf, yr = sf, sr
            ours = {k: math.sqrt(max(psd_scale * v, 0.0)) for k, v in
                    zip(paper.RESULT_KEYS, (az2, ax2, yf, yr))}
            out.append({"row": r, "ours": ours,
                        "ratio": {k: (ours[k] / v if ours[k] > 0 else 1e-300) for k, v in r.printed.items()}})
        return out

    def score(self, **kw) -> Dict:
        return paper.score(self.results(**kw))


def fit_reading(base: Optional[Mapping[str, float]] = None, stroke: Sequence[str] = (),
                fit: Sequence[str] = ("seat_x", "seat_z", "psd_scale"), fixed: Optional[Mapping[str, float]] = None,
                responses: Optional[RowResponses] = None) -> Dict:
    """Fit the open values ``fit`` (of seat_x, seat_z in m; psd_scale, the road level) to the 55
    numbers (least rms of log(ours/paper)) for a structure and geometry ``base``, with the others
    at ``fixed`` (default: seat at the cab CG, level 1).  Returns the values, score and indicators.

    Nelder-Mead from a few starts (seat_x in -1..1 m, seat_z 0.5 or 1.5 m), level in log."""
    import scipy.optimize
    rr = responses or RowResponses(base)
    vals = {"seat_x": 0.0, "seat_z": 0.0, "psd_scale": 1.0, **{k: v for k, v in (base or {}).items()
                                                               if k in ("seat_x", "seat_z")}, **(fixed or {})}
    names = [n for n in ("seat_x", "seat_z", "psd_scale") if n in fit]

    def unpack(x):
        v = dict(vals)
        for n, xi in zip(names, x):
            v[n] = math.exp(xi) if n == "psd_scale" else xi
        return v

    def cost(x):
        v = unpack(x)
        if abs(v["seat_x"]) > 3 or abs(v["seat_z"]) > 3:      # inside the cab
            return 10.0
        return rr.score(stroke=stroke, **v)["rms_log"]

    best = None
    if names:
        starts = [[{"seat_x": sx, "seat_z": sz, "psd_scale": 0.0}[n] for n in names]
                  for sx in ((-1.0, 0.0, 1.0) if "seat_x" in names else (0.0,))
                  for sz in ((0.5, 1.5) if "seat_z" in names else (0.0,))]
        for x0 in starts:
            r = scipy.optimize.minimize(cost, x0, method="Nelder-Mead",
                                        options={"xatol": 1e-4, "fatol": 1e-7, "maxiter": 2000})
            if best is None or r.fun < best.fun:
                best = r
        v = unpack(best.x)
    else:
        v = vals
    res = rr.results(stroke=stroke, **v)
    return {"values": {n: v[n] for n in ("seat_x", "seat_z", "psd_scale")}, "fitted": names,
            "score": paper.score(res), **indicators(res)}


# the structures and readings the text allows (docs/paper-reading.md quotes the words):
# (label, base parameters, suspension types whose deflection is the stroke)
TRACTOR_CG = {"cab_fore_aft": "tractor_cg"}
H5_FRONT_MOUNT = {"b5": 1.5}       # Table 1's "h5 = 2.2" as tractor CG to front mount (2.2 - b6)
STRUCTURE_CANDIDATES = [
    ("mount_plane", "as printed (b5 2.2, total deflection)", {}, ()),
    ("mount_plane", "h5 = 2.2 to the front mount (b5 1.5)", H5_FRONT_MOUNT, ()),
    ("mount_plane", "EIC deflection = stroke", {}, ("eic",)),
    ("mount_plane", "b5 1.5, EIC stroke", H5_FRONT_MOUNT, ("eic",)),
    ("mount_plane", "EIC stroke, mount plane 2.0 m above the tractor CG", {"h_mount": 2.0}, ("eic",)),
    ("mount_plane", "EIC stroke, h5 = 2.2 as the cab CG's height above the tractor CG (h_mount 1.2)",
     {"h_mount": 1.2}, ("eic",)),
    ("tractor_cg", "as printed (b5 2.2, total deflection)", TRACTOR_CG, ()),
    ("tractor_cg", "h5 = 2.2 to the front mount (b5 1.5)", {**TRACTOR_CG, **H5_FRONT_MOUNT}, ()),
    ("tractor_cg", "EIC deflection = stroke", TRACTOR_CG, ("eic",)),
    ("tractor_cg", "b5 1.5, EIC stroke", {**TRACTOR_CG, **H5_FRONT_MOUNT}, ("eic",)),
    ("tractor_cg", "b5 1.5, EIC and ECD stroke", {**TRACTOR_CG, **H5_FRONT_MOUNT}, ("eic", "ecd")),
    # the whole vehicle free fore-aft (study-only kinematics, _free_fore_aft)
    ("free vehicle + tractor_cg", "b5 1.5, EIC stroke", {**TRACTOR_CG, **H5_FRONT_MOUNT}, ("eic",), True),
    ("free vehicle + mount_plane", "b5 1.5, EIC stroke", H5_FRONT_MOUNT, ("eic",), True),
]
# how the open values are treated: (label, fitted, fixed)
SEAT_LEVEL_VARIANTS = [
    ("level 1 (printed), seat fitted", ("seat_x", "seat_z"), {"psd_scale": 1.0}),
    ("level 1, seat at the CG fore-aft, height fitted", ("seat_z",), {"psd_scale": 1.0, "seat_x": 0.0}),
    ("level 0.5, seat fitted", ("seat_x", "seat_z"), {"psd_scale": 0.5}),
    ("level and seat fitted", ("seat_x", "seat_z", "psd_scale"), {}),
]


def structure_study(candidates=None, variants=None) -> List[Dict]:
    """Every structure x reading candidate under every seat/level variant, fitted."""
    out = []
    for structure, label, base, stroke, *free in (candidates or STRUCTURE_CANDIDATES):
        with (_free_fore_aft() if free and free[0] else contextlib.nullcontext()):
            rr = RowResponses(base)
        for vlabel, fitted, fixed in (variants or SEAT_LEVEL_VARIANTS):
            r = fit_reading(base, stroke, fitted, fixed, responses=rr)
            out.append({"structure": structure, "reading": label, "variant": vlabel, "base": dict(base),
                        "stroke": list(stroke), **r})
    return out


def reading_fit(name: str) -> Dict:
    """Score and indicators of a named reading (harness/readings.py), by the fast search's
    closed forms (the same numbers as `truckcab analyze --json --reading NAME` to ~1e-9)."""
    rd = readings.get(name)
    base = dict(rd.params)
    rr = RowResponses(base)
    res = rr.results(seat_x=base.get("seat_x", 0.0), seat_z=base.get("seat_z", 0.0),
                     psd_scale=rd.psd_scale, stroke=rd.stroke)
    return {"score": paper.score(res), **indicators(res)}


def format_structure_study(rows: List[Dict]) -> str:
    lines = ["| structure | reading | seat, level | seat_x, m | seat_z, m | level | rms log | T3 | T4 | T5 | "
             "within 25 % | worst | y rear lin/cube0 (paper 0.831) | y front lin/cube0 (paper 0.873) | "
             "az T5/lin (paper 1.014) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s, v = r["score"], r["values"]
        lines.append(f"| {r['structure']} | {r['reading']} | {r['variant']} | {v['seat_x']:+.2f} | "
                     f"{v['seat_z']:+.2f} | {v['psd_scale']:.2f} | {s['rms_log']:.3f} | {s['rms_log_table3']:.3f} | "
                     f"{s['rms_log_table4']:.3f} | {s['rms_log_table5']:.3f} | {s['within_25pct']} | "
                     f"{s['worst']:+.0%} | {r['rear_defl_linear_over_cube0']:.3f} | "
                     f"{r['front_defl_linear_over_cube0']:.3f} | {r['az_t5_over_linear']:.3f} |")
    return "\n".join(lines)


# (group, label, kwargs of evaluate)
CANDIDATES = [
    ("road", "stated: s(n0) = 100e-6 m^3/cycle one-sided", {}),
    ("road", "two-sided level: one-sided 50e-6 (x 0.5)", {"psd_scale": 0.5}),
    ("road", "per rad/m: G(n) = 2 pi S(Omega) (x 2 pi)", {"psd_scale": 2 * math.pi}),
    ("road", "per rad/s integrated over Hz (x 1/2 pi)", {"psd_scale": 1 / (2 * math.pi)}),
    ("road", "level x 0.4", {"psd_scale": 0.4}),
    ("road", "level x 0.6", {"psd_scale": 0.6}),
    ("seat", "half road, seat at the CG (0, 0)", {"psd_scale": 0.5, "base": {}}),
    ("seat", "half road, seat 0.5 m below the CG (floor)", {"psd_scale": 0.5, "base": {"seat_z": -0.5}}),
    ("seat", "half road, seat 0.5 m above the CG  <- mount-plane reading",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5}}),
    ("seat", "half road, seat 1.0 m above the CG", {"psd_scale": 0.5, "base": {"seat_z": 1.0}}),
    ("seat", "half road, seat 0.5 m above and 0.5 m ahead", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "seat_x": 0.5}}),
    ("seat", "half road, seat 0.5 m above and 0.5 m behind",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5, "seat_x": -0.5}}),
    ("mount plane", "mount-plane reading, mount plane at the tractor CG (h_mount 0)",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h_mount": 0.0}}),
    ("mount plane", "mount-plane reading, h_mount 0.5 m", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h_mount": 0.5}}),
    ("mount plane", "mount-plane reading, h_mount 1.5 m", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h_mount": 1.5}}),
    ("mount plane", "mount-plane reading, h_mount 2.0 m", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h_mount": 2.0}}),
    ("Table 1", "mount-plane reading, b1 <-> h1 (fifth wheel 0.30 m behind, 0.65 m above)",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5, "b1": 0.30, "h1": 0.65}}),
    ("Table 1", "mount-plane reading, h3 = 0.5 (cab CG 0.5 m above the mount plane)",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h3": 0.5}}),
    ("fore-aft", "mount-plane reading, whole vehicle free fore-aft (study only)",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5}, "free_fore_aft": True}),
    ("weighting", "mount-plane reading, weighting held flat below 1 Hz",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5}, "weighting": "flat"}),
    ("weighting", "mount-plane reading, weighting zero below 1 Hz",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5}, "weighting": "cut"}),
]


def study() -> List[Dict]:
    out = []
    for group, label, kw in CANDIDATES:
        out.append({"group": group, "label": label, **evaluate(**kw)})
    return out


def format_study(rows: List[Dict]) -> str:
    lines = ["| group | candidate | rms log | T3 | T4 | T5 | az | ax | y front | y rear | worst | "
             "y rear lin/cube0 (paper 0.83) | az T5/lin (paper 1.014) | tractor pitch zeta | ECD az ratio |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s = r["score"]
        lines.append(f"| {r['group']} | {r['label']} | {s['rms_log']:.3f} | {s['rms_log_table3']:.3f} | "
                     f"{s['rms_log_table4']:.3f} | {s['rms_log_table5']:.3f} | {s['rms_log_az_w85_rms']:.3f} | "
                     f"{s['rms_log_ax_w85_rms']:.3f} | {s['rms_log_defl_front_rms']:.3f} | "
                     f"{s['rms_log_defl_rear_rms']:.3f} | {s['worst']:+.0%} | {r['rear_defl_linear_over_cube0']:.3f} | "
                     f"{r['az_t5_over_linear']:.3f} | {r['tractor_pitch_zeta']:.2f} | {r['ecd_az_ratio']:.3f} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    from harness.options import OneLineParser
    OneLineParser(prog="python -m harness.paper.calibration",       # no options: --help says what it prints
                  description="print the calibration study of docs/paper-reading.md (markdown tables, "
                              "a few minutes)").parse_args(argv)
    print("## Structure x reading (fitted values by fit_reading)\n")
    print(format_structure_study(structure_study()))
    print("\n## The readings\n")
    print("| reading | rms log | T3 | T4 | T5 | within 25 % | worst | y rear lin/cube0 | y front lin/cube0 "
          "| az T5/lin |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in readings.READINGS:
        r = reading_fit(name)
        s = r["score"]
        print(f"| {name} | {s['rms_log']:.3f} | {s['rms_log_table3']:.3f} | {s['rms_log_table4']:.3f} | "
              f"{s['rms_log_table5']:.3f} | {s['within_25pct']} | {s['worst']:+.0%} ({s['worst_at']}) | "
              f"{r['rear_defl_linear_over_cube0']:.3f} | {r['front_defl_linear_over_cube0']:.3f} | "
              f"{r['az_t5_over_linear']:.3f} |")
    print("\n## Single places under the mount-plane structure\n")
    print(format_study(study()))


if __name__ == "__main__":
    main()
