"""Readings of the paper: which parameters and which road definition the model is run with.

The paper leaves places open (its road PSD convention, the seat point, ...); a *reading*
fixes them.  A reading changes only parameters and the road's definition, never the
equations: the FMU is the same model under every reading.  See docs/paper-reading.md.

* ``stated`` (the default): the paper as printed and read in docs/model.md:
  s(n0) = 100e-6 m^3/cycle taken as a one-sided PSD, seat point at the cab CG, the cab held
  fore-aft at its mount plane.  It is the default because it is the paper's text taken
  literally; every number the project printed before readings existed is this reading's.
* ``paper``: the best-supported reading, the one that reproduces the paper's Tables 3-5 best
  among the readings its text allows (docs/paper-reading.md, structure x reading):
  - structure: the cab's CG moves fore-aft with the tractor's CG (``cab_fore_aft =
    tractor_cg``), the one constraint the paper's "nine degrees of freedom" leave;
  - Table 1's "h5 = 2.2" read as the tractor CG to the front cab mount: b5 = 2.2 - b6 = 1.5 m;
  - the EIC mount's deflection read as the stroke of its conventional pair (``stroke``);
  - the road at its printed, one-sided level (s(n0) = 100e-6 m^3/cycle);
  - the seat point fitted: 0.7 m behind and 1.1 m below the cab CG (``seat_x``, ``seat_z``).
* ``mount-plane``: the calibrated reading of the mount-plane structure (the ``paper`` reading
  before the structure study): road level x 0.5 (the printed s(n0) read as two-sided) and the
  seat point 0.5 m above the cab CG.
The paper's road level applies to the paper road (``--road paper``); ISO 8608 classes are
one-sided by the standard and measured/event roads are what they are under every reading.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, Mapping, Optional, Tuple

from harness.errors import BadOption
from harness.road import RandomRoad, Road, paper_psd, road_from_spec as _road_from_spec

READINGS = ("stated", "paper", "mount-plane")
DEFAULT_READING = "stated"
# the readings `truckcab reproduce` runs in full (every reading's fit is in the report)
REPORT_READINGS = ("stated", "paper")


@dataclass(frozen=True)
class ScaledPSD:
    """The paper's road PSD (eq. (1)) times ``scale`` (picklable, for parallel runs)."""

    scale: float = 1.0

    @property
    def kinks(self):
        return paper_psd.kinks

    def __call__(self, n):
        return self.scale * paper_psd(n)


@dataclass(frozen=True)
class Reading:
    """A reading: parameter values (SI, model names; structural choices such as cab_fore_aft
    as strings), the paper road's PSD scale, and the suspension types whose printed
    "deflection" the reading takes as the stroke (the mount deflection without the series
    spring's share, the FMU's cab_stroke_*) instead of the total mount deflection."""

    name: str
    params: Dict[str, object] = field(default_factory=dict)
    psd_scale: float = 1.0
    description: str = ""
    # fitted values: parameter (or "psd_scale", "stroke") -> what it means physically
    meaning: Dict[str, str] = field(default_factory=dict)
    stroke: Tuple[str, ...] = ()


_READINGS = {
    "stated": Reading("stated", {}, 1.0, "the paper as printed (docs/model.md): one-sided s(n0) = 100e-6 m^3, "
                      "seat point at the cab CG"),
    "paper": Reading(
        "paper", {"cab_fore_aft": "tractor_cg", "b5": 1.5, "seat_x": -0.7, "seat_z": -1.1}, 1.0,
        "best supported by Tables 3-5 (docs/paper-reading.md): cab CG held fore-aft with the tractor CG, "
        "b5 = 1.5 m (h5 = 2.2 m to the front mount), EIC deflection = stroke of the conventional pair, "
        "printed one-sided road level, seat point 0.7 m behind and 1.1 m below the cab CG",
        {"cab_fore_aft": "tractor_cg: the cab's CG moves fore-aft with the tractor's CG (x_c = x_t); the "
                         "paper's nine coordinates have no cab fore-aft one and it names only the fifth "
                         "wheel's constraints",
         "b5": "1.5 m: Table 1's h5 = 2.2 m is the tractor CG to the front cab mount, so the cab CG is "
               "2.2 - b6 = 1.5 m ahead of the tractor CG (mounts 2.2 and 0.6 m ahead of it)",
         "stroke": "eic: the EIC deflection is the stroke of its conventional spring-damper pair, without "
                   "the series spring's share F/k55 (the paper: a conventional system in series with a spring)",
         "psd_scale": "1.0: the printed s(n0) = 100e-6 m^3/cycle as the paper says, one-sided (fitted: 1.02)",
         "seat_x": "-0.7 m (fitted): the vertical acceleration is taken 0.7 m behind the cab CG, 0.2 m ahead of "
                   "the rear mount; at the CG fore-aft the fit is 0.160 instead of 0.091",
         "seat_z": "-1.1 m (fitted): the fore-aft acceleration point is 0.1 m below the mount plane, at the "
                   "cab floor where the seat is attached; in this structure only |seat_z| matters "
                   "(seat_ax = -seat_z th_c''), and the mount plane itself (-1.0 m) gives 0.100"},
        stroke=("eic",)),
    "mount-plane": Reading(
        "mount-plane", {"seat_z": 0.5}, 0.5,
        "the mount-plane structure calibrated (docs/paper-reading.md): s(n0) read as two-sided (one-sided "
        "50e-6 m^3), seat point 0.5 m above the cab CG",
        {"psd_scale": "0.5: the printed s(n0) = 100e-6 m^3/cycle is the two-sided level; one-sided it is 50e-6",
         "seat_z": "0.5 m: the acceleration point is at seat height, 0.5 m above the cab CG (1.5 m above the "
                   "mount plane); only the longitudinal acceleration depends on it"}),
}


def get(name: str = DEFAULT_READING) -> Reading:
    """The reading called ``name`` (stated | paper | mount-plane)."""
    try:
        return _READINGS[name]
    except KeyError:
        raise BadOption(f"reading {name!r} is unknown: use one of {', '.join(READINGS)}") from None


def params(name: str = DEFAULT_READING, overrides: Optional[Mapping[str, float]] = None) -> Dict[str, object]:
    """The reading's parameters with ``overrides`` on top (SI, model names)."""
    return {**get(name).params, **(overrides or {})}


def paper_deflection(name: str, metrics: Mapping[str, float], suspension: str) -> Tuple[Dict[str, float], str]:
    """``metrics`` (with the STROKE_KEYS) with defl_front_rms/defl_rear_rms as the reading takes
    the paper's deflection: the stroke (stroke_*_rms) for the reading's ``stroke`` types, the
    total mount deflection otherwise.  When they are the stroke, the total stays as
    defl_total_front_rms/defl_total_rear_rms.  Returns (metrics, what defl_*_rms are, in words)."""
    out = dict(metrics)
    if suspension in get(name).stroke and suspension != "conventional":
        missing = [k for k in ("stroke_front_rms", "stroke_rear_rms") if k not in out]
        if missing:
            raise ValueError(f"reading {name!r} takes the {suspension} deflection as the stroke: "
                             f"the metrics lack {', '.join(missing)}")
        out["defl_total_front_rms"], out["defl_total_rear_rms"] = out["defl_front_rms"], out["defl_rear_rms"]
        out["defl_front_rms"], out["defl_rear_rms"] = out["stroke_front_rms"], out["stroke_rear_rms"]
        return out, ("stroke: defl_*_rms are the stroke of the conventional pair (stroke_*_rms, without the "
                     "series spring's share); the total mount deflection is defl_total_*_rms")
    return out, "total: defl_*_rms are the total mount deflection (cab point minus frame point)"


def spatial_psd(name: str = DEFAULT_READING) -> Callable:
    """The paper road's spatial PSD under the reading, m^3 (one-sided, n in cycles/m)."""
    s = get(name).psd_scale
    return paper_psd if s == 1.0 else ScaledPSD(s)


def road_from_spec(name: str, spec: str, speed: float, seed: int = 0,
                   f_band: Tuple[float, float] = (0.1, 40.0)) -> Road:
    """harness.road.road_from_spec, with the paper road defined by the reading."""
    road = _road_from_spec(spec, speed, seed, f_band)
    if isinstance(road, RandomRoad) and road.name == "paper" and get(name).psd_scale != 1.0:
        road = RandomRoad(spatial_psd(name), road.n_min, road.n_max, road.seed, name="paper")
    return road


def setup(name: str = DEFAULT_READING,
          overrides: Optional[Mapping[str, float]] = None) -> Tuple[Dict[str, float], Callable]:
    """(parameters, paper-road spatial PSD) of a reading: what every analysis takes."""
    return params(name, overrides), spatial_psd(name)


def psd_from_spec(name: str, spec: str, option: str = "--road-psd") -> Callable:
    """The spatial PSD of a random-road spec (paper | iso8608:A..H) under the reading, for the
    frequency-domain commands; any other spec is refused naming ``option``."""
    from fmu_src.road_profiles import RoadError
    from fmu_src.truckcab_model import DEFAULTS
    if str(spec).partition(":")[0].strip().lower() not in ("paper", "iso8608"):
        raise BadOption(f"{option} {spec!r}: use paper or iso8608:A..H")   # a csv: path is never opened
    try:
        road = road_from_spec(name, spec, DEFAULTS["speed"])
    except RoadError as exc:            # iso8608:Z: the road's own reason, under the option's name
        raise BadOption(f"{option} {spec!r}: {exc}") from None
    if not isinstance(road, RandomRoad):
        raise BadOption(f"{option} {spec!r}: use paper or iso8608:A..H")
    return road.psd
