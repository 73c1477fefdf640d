"""Readings of the paper: which parameters and which road definition the model is run with.

The paper leaves places open (its road PSD convention, the seat point, ...); a *reading*
fixes them.  A reading changes only parameters and the road's definition, never the
equations: the FMU is the same model under every reading.  See docs/paper-reading.md.

* ``stated`` (the default): the paper as printed and read in docs/model.md:
  s(n0) = 100e-6 m^3/cycle taken as a one-sided PSD, seat point at the cab CG.  It is the
  default because it is the paper's text taken literally; every number the project printed
  before readings existed is this reading's.
* ``paper``: the calibrated reading, the one that reproduces the paper's Tables 3-5 best
  among the readings its text and the practice of its time allow (docs/paper-reading.md):
  - road: the printed s(n0) read as a *two-sided* PSD level, so the one-sided PSD the
    model uses is half of it, s(n0) = 50e-6 m^3/cycle (the classic factor 2 between the
    two conventions; every ride metric's rms scales by 1/sqrt(2));
  - seat point 0.5 m above the cab CG (``seat_z``), at the driver's seat height, which the
    paper does not give: it moves only the longitudinal acceleration.
  The paper's road applies to the paper road (``--road paper``); ISO 8608 classes are
  one-sided by the standard and measured/event roads are what they are under every reading.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, Mapping, Optional, Tuple

from harness.road import RandomRoad, Road, paper_psd, road_from_spec as _road_from_spec

READINGS = ("stated", "paper")
DEFAULT_READING = "stated"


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
    """A reading: parameter values (SI, model names) and the paper road's PSD scale."""

    name: str
    params: Dict[str, float] = field(default_factory=dict)
    psd_scale: float = 1.0
    description: str = ""
    # fitted values: parameter (or "psd_scale") -> what it means physically
    meaning: Dict[str, str] = field(default_factory=dict)


_READINGS = {
    "stated": Reading("stated", {}, 1.0, "the paper as printed (docs/model.md): one-sided s(n0) = 100e-6 m^3, "
                      "seat point at the cab CG"),
    "paper": Reading(
        "paper", {"seat_z": 0.5}, 0.5,
        "calibrated to Tables 3-5 (docs/paper-reading.md): s(n0) read as two-sided (one-sided 50e-6 m^3), "
        "seat point 0.5 m above the cab CG",
        {"psd_scale": "0.5: the printed s(n0) = 100e-6 m^3/cycle is the two-sided level; one-sided it is 50e-6",
         "seat_z": "0.5 m: the acceleration point is at seat height, 0.5 m above the cab CG (1.5 m above the "
                   "mount plane); only the longitudinal acceleration depends on it"}),
}


def get(name: str = DEFAULT_READING) -> Reading:
    """The reading called ``name`` (stated | paper)."""
    try:
        return _READINGS[name]
    except KeyError:
        raise ValueError(f"reading {name!r} is unknown: use one of {', '.join(READINGS)}") from None


def params(name: str = DEFAULT_READING, overrides: Optional[Mapping[str, float]] = None) -> Dict[str, float]:
    """The reading's parameters with ``overrides`` on top (SI, model names)."""
    return {**get(name).params, **(overrides or {})}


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


def setup(name: str = DEFAULT_READING, overrides: Optional[Mapping[str, float]] = None) -> Tuple[Dict[str, float], Callable]:
    """(parameters, paper-road spatial PSD) of a reading: what every analysis takes."""
    return params(name, overrides), spatial_psd(name)


def psd_from_spec(name: str, spec: str, option: str = "--road-psd") -> Callable:
    """The spatial PSD of a random-road spec (paper | iso8608:A..H) under the reading, for the
    frequency-domain commands; any other spec is refused naming ``option``."""
    from fmu_src.truckcab_model import DEFAULTS
    road = road_from_spec(name, spec, DEFAULTS["speed"])
    if not isinstance(road, RandomRoad):
        raise ValueError(f"{option} {spec!r}: use paper or iso8608:A..H")
    return road.psd
