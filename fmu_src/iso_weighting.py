"""ISO 2631-1:1997 frequency weightings Wk and Wd as analog filters (Annex A).

The filter design lives here, beside the FMU sources, because CabController.fmu
ships it (the skyhook and LQR laws shape their gain with Wk); harness.iso2631
builds the ride metrics on it and re-exports these names.
"""
from __future__ import annotations

import math
from typing import Tuple

import numpy as np

# ISO 2631-1:1997 Table A.2 parameters: f1, f2, Q1(=Q2), f3, f4, Q4, f5, Q5, f6, Q6
_PARAMS = {
    "Wk": dict(f1=0.4, f2=100.0, q1=1 / math.sqrt(2), f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91),
    "Wd": dict(f1=0.4, f2=100.0, q1=1 / math.sqrt(2), f3=2.0, f4=2.0, q4=0.63, f5=None, q5=None, f6=None, q6=None),
}


class WeightingError(ValueError):
    """A frequency weighting other than Wk and Wd was asked for; the message says which exist."""


def _check_name(name: str) -> str:
    key = {"wk": "Wk", "wd": "Wd"}.get(str(name).lower())
    if key is None:
        raise WeightingError(f"weighting {name!r} is unknown: use 'Wk' (vertical) or 'Wd' (horizontal)")
    return key


def weighting_zpk(name: str) -> Tuple[np.ndarray, np.ndarray, float]:
    """Analog zeros, poles (rad/s) and gain of Wk or Wd (ISO 2631-1 Annex A)."""
    p = _PARAMS[_check_name(name)]
    w = {k: 2 * math.pi * p[k] for k in ("f1", "f2", "f3", "f4", "f5", "f6") if p[k] is not None}

    def quad_roots(wn, q):
        return np.roots([1.0, wn / q, wn * wn])

    zeros = [0.0, 0.0, -w["f3"]]                                      # Hh: s^2 ; Ht: (s + w3)
    poles = [*quad_roots(w["f1"], p["q1"]), *quad_roots(w["f2"], p["q1"]), *quad_roots(w["f4"], p["q4"])]
    gain = w["f2"] ** 2 * w["f4"] ** 2 / w["f3"]                      # Hl numerator, Ht gain
    if p["f5"] is not None:                                           # Hs: upward step
        zeros += list(quad_roots(w["f5"], p["q5"]))
        poles += list(quad_roots(w["f6"], p["q6"]))
    return np.array(zeros, dtype=complex), np.array(poles, dtype=complex), gain


def weighting(name: str, f) -> np.ndarray:
    """Complex ISO 2631-1:1997 frequency weighting Wk or Wd at frequencies f (Hz)."""
    z, p, k = weighting_zpk(name)
    s = 2j * np.pi * np.asarray(f, dtype=float)
    num = np.prod(s[..., None] - z, axis=-1)
    den = np.prod(s[..., None] - p, axis=-1)
    return k * num / den


def weighting_sos(name: str, fs: float) -> np.ndarray:
    """Digital Wk/Wd at sampling rate fs (Hz) by the bilinear transform, as SOS."""
    import scipy.signal          # here: a ride's start needs the names, not the filters
    z, p, k = weighting_zpk(name)
    zd, pd, kd = scipy.signal.bilinear_zpk(z, p, k, fs)
    return scipy.signal.zpk2sos(zd, pd, kd)
