"""The calibration study behind the `paper` reading (docs/paper-reading.md), measured.

Each candidate reading of an ambiguous place of the paper is scored against the 55 printed
numbers (harness/paper/__init__.py) in the frequency domain, with four structural indicators the
score alone hides.  ``python -m harness.paper.calibration`` prints the table the study quotes.

Candidates change parameters, the road PSD's level or the older ISO weighting's definition
below 1 Hz.  One candidate (the tractor free fore-aft) changes the kinematics; it is measured
here by a study-only variant of the body kinematics and is *not* offered as a reading,
because a reading never changes the equations.
"""
from __future__ import annotations

import contextlib
import math
from typing import Callable, Dict, List, Mapping, Optional

import numpy as np

from fmu_src import truckcab_model as tm
from harness import frequency as fq
from harness import iso2631 as iso
from harness import paper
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
             free_fore_aft: bool = False) -> Dict:
    """Score and structural indicators of one candidate reading."""
    psd = ScaledPSD(psd_scale)
    wfun = _weighting_variant(weighting)

    def analyze(p, s):
        sp = fq.output_spectra(tm.build_model(p, s), psd, fq.ROAD_BAND, N_PER_HZ)
        m = fq.metrics_from_spectra(sp)
        if weighting != "extend":
            for key, out, axis in (("az_w85_rms", "seat_az", "z"), ("ax_w85_rms", "seat_ax", "x")):
                m[key] = iso.band_rms_from_psd(sp.f, sp.psd[out], *fq.PAPER_BAND, wfun(sp.f, axis))
        return m

    ctx = _free_fore_aft() if free_fore_aft else contextlib.nullcontext()
    with ctx:
        res = paper.evaluate(analyze, base)
        modes = tm.damped_modes(tm.build_model(base))
    ours = {e["row"].key: e["ours"] for e in res}
    lin, cube0, t5 = ours["t3-conventional-1e+06"], ours["t4-linear-cube-0"], ours["t5-square-law"]
    pitch = [m for m in modes if m.label == "tractor pitch"]
    ecd = [e["ratio"]["az_w85_rms"] for e in res if e["row"].suspension == "ecd"]
    return {"score": paper.score(res),
            # paper: rear deflection falls 5.56 -> 4.62 mm from cube k_l = 0 to the linear mount
            "rear_defl_linear_over_cube0": lin["defl_rear_rms"] / cube0["defl_rear_rms"],
            # paper: the square-law damper's az is 1.4 % above the linear one's
            "az_t5_over_linear": t5["az_w85_rms"] / lin["az_w85_rms"],
            "tractor_pitch_zeta": min((m.damping_ratio for m in pitch), default=float("nan")),
            "ecd_az_ratio": float(np.mean(ecd))}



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
    ("seat", "half road, seat 0.5 m above the CG  <- paper reading", {"psd_scale": 0.5, "base": {"seat_z": 0.5}}),
    ("seat", "half road, seat 1.0 m above the CG", {"psd_scale": 0.5, "base": {"seat_z": 1.0}}),
    ("seat", "half road, seat 0.5 m above and 0.5 m ahead", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "seat_x": 0.5}}),
    ("seat", "half road, seat 0.5 m above and 0.5 m behind", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "seat_x": -0.5}}),
    ("mount plane", "paper reading, mount plane at the tractor CG (h_mount 0)", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h_mount": 0.0}}),
    ("mount plane", "paper reading, h_mount 0.5 m", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h_mount": 0.5}}),
    ("mount plane", "paper reading, h_mount 1.5 m", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h_mount": 1.5}}),
    ("mount plane", "paper reading, h_mount 2.0 m", {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h_mount": 2.0}}),
    ("Table 1", "paper reading, b1 <-> h1 (fifth wheel 0.30 m behind, 0.65 m above)",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5, "b1": 0.30, "h1": 0.65}}),
    ("Table 1", "paper reading, h3 = 0.5 (cab CG 0.5 m above the mount plane)",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5, "h3": 0.5}}),
    ("fore-aft", "paper reading, whole vehicle free fore-aft (study only)",
     {"psd_scale": 0.5, "base": {"seat_z": 0.5}, "free_fore_aft": True}),
    ("weighting", "paper reading, weighting held flat below 1 Hz", {"psd_scale": 0.5, "base": {"seat_z": 0.5}, "weighting": "flat"}),
    ("weighting", "paper reading, weighting zero below 1 Hz", {"psd_scale": 0.5, "base": {"seat_z": 0.5}, "weighting": "cut"}),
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


if __name__ == "__main__":
    print(format_study(study()))
