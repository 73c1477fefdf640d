"""Ride/deflection trade-off curves (the paper's Figs 3-4), in the frequency domain.

Table 2's definitions, with Sum over the two mounts:
  conventional, ECD: w_n = sqrt(Sum k / m_c),  zeta = Sum c / (2 sqrt(m_c Sum k))
  EIC:               w_n = sqrt(k_e / m_c),    zeta = Sum c / (2 sqrt(m_c k_e)),
                     k_e = Sum k ks / (k + ks)   (the series stiffness)
The natural frequency is held at the baseline's (conventional, default k5, k6) and the
damping ratio swept; the stiffness ratio r = ks/k is set per curve.  For EIC the
springs are k = k_base (1 + r)/r so that k_e equals the baseline's; for ECD k = k_base.
Springs and dampers keep the baseline front/rear split.
"""
from __future__ import annotations

import math
from typing import Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from fmu_src import truckcab_model as tm
from harness import frequency as fq
from harness.errors import BadOption, OutOfRange
from harness.road import paper_psd


def natural_frequency(params: Mapping[str, float], suspension: str) -> float:
    """Table 2 cab natural frequency, rad/s."""
    p = {**tm.DEFAULTS, **params}
    k = np.array([p["k5"], p["k6"]])
    if suspension == "eic":
        ks = np.array([p["k55"], p["k66"]])
        return math.sqrt(np.sum(k * ks / (k + ks)) / p["m_c"])
    return math.sqrt(k.sum() / p["m_c"])


def damping_ratio(params: Mapping[str, float], suspension: str) -> float:
    """Table 2 cab damping ratio."""
    p = {**tm.DEFAULTS, **params}
    wn = natural_frequency(p, suspension)
    return (p["c5"] + p["c6"]) / (2 * p["m_c"] * wn)


def variant_params(suspension: str, zeta: float, ratio: Optional[float], base: Mapping[str, float]) -> Dict[str, float]:
    """Mount parameters with the baseline natural frequency, damping ratio zeta and ks/k = ratio."""
    p = {**tm.DEFAULTS, **base}
    k = np.array([p["k5"], p["k6"]])
    if suspension == "eic":
        k = k * (1 + ratio) / ratio
    out = {"k5": k[0], "k6": k[1]}
    if suspension != "conventional":
        out.update(k55=ratio * k[0], k66=ratio * k[1])
    wn = natural_frequency(p, "conventional")                 # baseline's, held fixed
    c_sum = 2 * zeta * p["m_c"] * wn
    split = p["c5"] / (p["c5"] + p["c6"])
    out.update(c5=c_sum * split, c6=c_sum * (1 - split))
    return {**base, **out}


def curves(zetas: Sequence[float] = tuple(np.linspace(0.1, 0.8, 8)), ratios: Sequence[float] = (2, 5, 10, 20),
           base: Optional[Mapping[str, float]] = None, spatial_psd=paper_psd,
           reading: Optional[str] = None) -> Dict[str, Dict[str, np.ndarray]]:
    """Metrics along each curve: {name: {"zeta": (n,), metric: (n,)}}.  reading: defl_*_rms
    are the deflection that reading takes as the paper's (readings.paper_deflection: under
    `paper` the EIC curves' is the stroke); None: the total mount deflection."""
    from harness import readings
    base = dict(base or {})
    out = {}
    variants = [("conventional", None)] + [(s, r) for s in ("eic", "ecd") for r in ratios]

    def point(params, sus):
        if reading is None:
            return fq.analyze(params, sus, spatial_psd)
        return readings.paper_deflection(reading, fq.analyze(params, sus, spatial_psd, strokes=True), sus)[0]
    for sus, r in variants:
        name = sus if r is None else f"{sus} ks/k={r:g}"
        rows = [point(variant_params(sus, z, r, base), sus) for z in zetas]
        out[name] = {"zeta": np.asarray(zetas, dtype=float),
                     **{k: np.array([m[k] for m in rows]) for k in fq.METRIC_KEYS}}
    return out


ZETA_RANGE = (0.0, 10.0)          # damping ratios (exclusive lower bound)
RATIO_RANGE = (0.0, 1e6)          # stiffness ratios k_s/k (exclusive lower bound)
MAX_POINTS = 1000


def _parse_zeta(text: str) -> np.ndarray:
    try:
        lo, hi, n = text.split(":")
        lo, hi, n = float(lo), float(hi), int(n)
    except ValueError:
        raise BadOption(f"--zeta {text!r}: use lo:hi:count, e.g. 0.1:0.8:8") from None
    a, b = ZETA_RANGE
    if not all(math.isfinite(x) and a < x <= b for x in (lo, hi)) or not (lo < hi) or not (2 <= n <= MAX_POINTS):
        raise OutOfRange(f"--zeta {text!r}: damping ratios lo < hi, each > {a:g} and <= {b:g}, "
                         f"count 2..{MAX_POINTS}")
    return np.linspace(lo, hi, n)


def _parse_ratios(text: str):
    try:
        ratios = [float(r) for r in text.split(",") if r.strip()]
    except ValueError:
        raise BadOption(f"--ratios {text!r}: use comma-separated numbers, e.g. 2,5,10") from None
    a, b = RATIO_RANGE
    if not ratios or not all(math.isfinite(r) and a < r <= b for r in ratios):
        raise OutOfRange(f"--ratios {text!r}: stiffness ratios k_s/k must be > {a:g} and <= {b:g}")
    return ratios


def ratio_limits(base: Mapping[str, float]) -> Tuple[float, float]:
    """The stiffness ratios k_s/k whose EIC and ECD springs (variant_params) lie within their
    ranges (truckcab_model.PARAMS) for these base springs: (lowest, highest)."""
    p = {**tm.DEFAULTS, **base}
    lo, hi = RATIO_RANGE[0], RATIO_RANGE[1]
    k_max = tm.PARAM_BY_NAME["k5"].upper
    for k, ks in (("k5", "k55"), ("k6", "k66")):
        kb, s = p[k], tm.PARAM_BY_NAME[ks]
        if kb <= 0:
            continue
        if kb < k_max:
            lo = max(lo, kb / (k_max - kb))        # EIC: k = kb (1 + r)/r <= k_max
        lo = max(lo, s.lower / kb)                 # ECD: k_s = r kb >= its lower bound (EIC's is larger)
        hi = min(hi, s.upper / kb - 1.0)           # EIC: k_s = kb (1 + r) <= its upper bound (ECD's is smaller)
    return lo, hi


def check_designs(zetas: Sequence[float], ratios: Sequence[float], base: Mapping[str, float],
                  zeta_text: str, ratio_text: str) -> None:
    """Every design on the curves within the model's ranges, before any is computed: a spring
    out of range blames --ratios (with the ratios these springs allow), a damper --zeta."""
    lo, hi = ratio_limits(base)
    for sus, r in [("conventional", None)] + [(s, r) for s in ("eic", "ecd") for r in ratios]:
        for z in (min(zetas), max(zetas)):           # the dampers grow with zeta: the ends bound them
            v = variant_params(sus, z, r, base)
            try:
                tm.check_parameters(v, sus)
            except tm.ParameterError as exc:
                spring = next((k for k in ("k5", "k6", "k55", "k66") if k in str(exc).split(" =")[0]), None)
                if spring and r is not None:
                    raise OutOfRange(f"--ratios {ratio_text!r}: k_s/k = {r:g} is out of range for these springs: "
                                     f"must be >= {_sig3(lo, math.ceil)} and <= {_sig3(hi, math.floor)} (it "
                                     f"gives the {sus.upper()} mount {exc})") from None
                raise OutOfRange(f"--zeta {zeta_text!r}: damping ratio {z:g} is out of range for this cab: it "
                                 f"gives the {sus} mount {exc}") from None


def _sig3(x: float, rounding) -> str:
    """x to 3 significant digits, rounded by ``rounding`` (math.ceil for a lower bound: the
    printed bound is itself allowed)."""
    e = math.floor(math.log10(abs(x))) - 2 if x else 0
    return f"{rounding(x / 10 ** e) * 10 ** e:.3g}"


def cli(args, params: Dict[str, float]) -> int:
    from harness import plots
    from harness.output import atomic_write_text, run_folder, strict_json
    from harness import readings
    zetas = _parse_zeta(args.zeta)
    ratios = _parse_ratios(args.ratios)
    check_designs(zetas, ratios, params, args.zeta, args.ratios)
    reading = getattr(args, "reading", "stated")
    psd = readings.psd_from_spec(reading, args.road_psd)
    folder = run_folder(args.out, "tradeoff", 5e6, files=("tradeoff.png", "tradeoff.csv"))
    with folder:
        res = curves(zetas, ratios, params, psd, reading=reading)
        fn = 2 * math.pi
        title = (f"damping ratio {zetas[0]:g}-{zetas[-1]:g} at f_n = "
                 f"{natural_frequency(params, 'conventional') / fn:.2f} Hz, road {args.road_psd}, "
                 f"{args.speed_kmh:g} km/h")
        as_stroke = [t for t in readings.get(reading).stroke if t != "conventional"]
        if as_stroke:               # the reading takes these types' deflection as the stroke
            title += f"; {', '.join(t.upper() for t in as_stroke)} deflection: the stroke (reading {reading})"
        plots.tradeoff(res, folder / "tradeoff.png", title)
        lines = ["curve,zeta," + ",".join(fq.METRIC_KEYS)]
        for name, c in res.items():
            for i, z in enumerate(c["zeta"]):
                lines.append(f"{name},{z:.4g}," + ",".join(f"{c[k][i]:.6g}" for k in fq.METRIC_KEYS))
        atomic_write_text(folder / "tradeoff.csv", "\n".join(lines) + "\n")
        folder.commit()
    out = folder.path
    if args.json:
        print(strict_json({"command": "tradeoff",
                           "curves": {n: {k: v.tolist() for k, v in c.items()} for n, c in res.items()},
                           "deflection": {t: "stroke" if t in as_stroke else "total"
                                          for t in ("conventional", "eic", "ecd")},
                           "files": {"figure": str(out / "tradeoff.png"), "csv": str(out / "tradeoff.csv")}}))
        return 0
    print(f"{'curve':<20} {'zeta':>5} {'az_w85':>8} {'ax_w85':>8} {'defl mean':>10}   (m/s2, mm)")
    for name, c in res.items():
        for i, z in enumerate(c["zeta"]):
            d = 0.5 * (c["defl_front_rms"][i] + c["defl_rear_rms"][i]) * 1e3
            print(f"{name:<20} {z:5.2f} {c['az_w85_rms'][i]:8.3f} {c['ax_w85_rms'][i]:8.3f} {d:10.2f}")
    print(f"wrote {out}/: tradeoff.png, tradeoff.csv")
    return 0
