"""ISO 2631 whole-body vibration metrics.

ISO 2631-1:1997 (Annex A) weightings Wk (vertical) and Wd (horizontal) are
built from the standard's analog transfer functions
W(s) = Hh(s) Hl(s) Ht(s) Hs(s) (band limits, acceleration-velocity
transition with its Q, upward step).  ``weighting(name, f)`` returns the
complex response; ``weight_signal`` filters a sampled signal once, causally
(a zero-phase filter would apply |W|^2).  Filtering uses the bilinear
transform at an internal rate of at least 4 kHz (the signal is first
resampled with a polyphase filter), which keeps the digital response within
1 % of the analog one from 0.5 to 80 Hz for any input rate >= 500 Hz.

The paper predates 1997: its weighting is the older ISO 2631 (1978/1985)
one, flat 4-8 Hz vertical and 1-2 Hz horizontal ("w85" here), with the
fatigue-decreased-proficiency (FDP) boundaries.  Below 1 Hz that standard is
silent; this project extends its asymptotes (vertical sqrt(f/4), horizontal
1) down to the paper's 0.1 Hz.
"""
from __future__ import annotations

import math
from typing import Dict, Sequence, Tuple

import numpy as np

from fmu_src.iso_weighting import weighting, weighting_sos, weighting_zpk  # noqa: F401 (public here too)
from harness.errors import BadOption, OutOfRange

AXIS_WEIGHTING = {"z": "Wk", "x": "Wd", "y": "Wd"}
# axis multiplying factors k for a seated person (ISO 2631-1 clause 7.2.3 / 8.2.3)
AXIS_FACTORS = {"health": {"x": 1.4, "y": 1.4, "z": 1.0}, "comfort": {"x": 1.0, "y": 1.0, "z": 1.0}}
# comfort reactions, ISO 2631-1 Annex C (overlapping bands), m/s2
COMFORT_SCALE = (
    (0.0, 0.315, "not uncomfortable"),
    (0.315, 0.63, "a little uncomfortable"),
    (0.5, 1.0, "fairly uncomfortable"),
    (0.8, 1.6, "uncomfortable"),
    (1.25, 2.5, "very uncomfortable"),
    (2.0, math.inf, "extremely uncomfortable"),
)
# preferred one-third-octave centre frequencies, Hz
THIRD_OCTAVE_CENTRES = np.array([0.1, 0.125, 0.16, 0.2, 0.25, 0.315, 0.4, 0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0,
                                 2.5, 3.15, 4.0, 5.0, 6.3, 8.0, 10.0, 12.5, 16.0, 20.0, 25.0, 31.5, 40.0, 50.0,
                                 63.0, 80.0, 100.0])
MIN_FILTER_RATE = 4000.0


FILTER_CHUNK = 1 << 20       # samples at the internal rate per chunk (memory bound of weight_signal)
_RESAMPLE_MARGIN = 32        # input samples of context per chunk side (resample_poly's filter spans 10)


def weight_signal(a, fs: float, name: str) -> np.ndarray:
    """Frequency-weighted acceleration (same units and length as a), filtered once, causally.

    a: (n,) samples at fs Hz.  Resampled to >= 4 kHz, bilinear-filtered, taken back.
    Done in chunks (the filter state carried over, the polyphase resampler given
    context on both sides), so the memory used is the (n,) result plus one chunk,
    whatever the duration; the result equals the one-piece computation to rounding.
    """
    import scipy.signal          # here: importing this module (metric names, tables) stays light
    a = np.asarray(a, dtype=float)
    if not (fs > 0):
        raise OutOfRange(f"fs = {fs!r} Hz: must be > 0")
    up = max(1, int(math.ceil(MIN_FILTER_RATE / fs)))
    sos = weighting_sos(name, fs * up)
    if up == 1:
        return scipy.signal.sosfilt(sos, a)
    out = np.empty_like(a)
    zi = np.zeros((sos.shape[0], 2))
    block = max(1024, FILTER_CHUNK // up)
    m = _RESAMPLE_MARGIN
    for k0 in range(0, a.size, block):
        k1 = min(a.size, k0 + block)
        lo, hi = max(0, k0 - m), min(a.size, k1 + m)
        hi_rate = scipy.signal.resample_poly(a[lo:hi], up, 1)[(k0 - lo) * up:(k1 - lo) * up]
        y, zi = scipy.signal.sosfilt(sos, hi_rate, zi=zi)
        out[k0:k1] = y[::up]
    return out


def rms(a) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.mean(a * a)))


def weighted_rms(a, fs: float, name: str, settle: float = 0.0) -> float:
    """ISO 2631-1 weighted rms (m/s2) of acceleration a (m/s2) sampled at fs,
    ignoring the first ``settle`` seconds of the weighted signal."""
    aw = weight_signal(a, fs, name)
    return rms(aw[int(round(settle * fs)):])


def running_rms(aw, fs: float, tau: float = 1.0) -> np.ndarray:
    """Running rms with linear integration over tau s (ISO 2631-1 eq. (2)); (n,) array,
    the first tau s use the samples available."""
    aw = np.asarray(aw, dtype=float)
    n = max(1, int(round(tau * fs)))
    c = np.concatenate(([0.0], np.cumsum(aw * aw)))
    i = np.arange(1, aw.size + 1)
    lo = np.maximum(0, i - n)
    return np.sqrt((c[i] - c[lo]) / (i - lo))


def mtvv(aw, fs: float, tau: float = 1.0) -> float:
    """Maximum transient vibration value: max of the 1 s running rms, m/s2
    (the full windows only; one cumulative sum of the record's size)."""
    aw = np.asarray(aw, dtype=float)
    n = max(1, int(round(tau * fs)))
    if aw.size < n:
        return rms(aw)
    c = np.concatenate(([0.0], np.cumsum(aw * aw)))
    best = 0.0
    for k0 in range(n, c.size, 1 << 16):          # window sums in pieces: no second full-size array
        k1 = min(c.size, k0 + (1 << 16))
        best = max(best, float((c[k0:k1] - c[k0 - n:k1 - n]).max()))
    return math.sqrt(max(best, 0.0) / n)


def vdv(aw, fs: float) -> float:
    """Vibration dose value (integral of aw^4 dt)^(1/4), m/s^1.75."""
    aw = np.asarray(aw, dtype=float)
    return float((np.sum(aw ** 4) / fs) ** 0.25)


def crest_factor(aw) -> float:
    aw = np.asarray(aw, dtype=float)
    r = rms(aw)
    return float(np.max(np.abs(aw)) / r) if r > 0 else math.nan


def vibration_total_value(awx: float, awy: float, awz: float, purpose: str = "comfort") -> float:
    """a_v = sqrt(kx^2 awx^2 + ky^2 awy^2 + kz^2 awz^2), seated person, m/s2."""
    k = AXIS_FACTORS[purpose]
    return math.sqrt((k["x"] * awx) ** 2 + (k["y"] * awy) ** 2 + (k["z"] * awz) ** 2)


def comfort_reaction(a_w: float) -> str:
    """Likely reaction (ISO 2631-1 Annex C) to an overall weighted rms a_w (m/s2);
    where bands overlap both names are given."""
    names = [name for lo, hi, name in COMFORT_SCALE if lo <= a_w < hi]
    return " / ".join(names)


def need_additional_methods(aw, fs: float) -> Dict[str, float]:
    """ISO 2631-1 6.3: ratios that call for running rms/VDV beside the basic method."""
    r = rms(aw)
    T = len(aw) / fs
    return {"crest_factor": crest_factor(aw), "mtvv_ratio": mtvv(aw, fs) / r,
            "vdv_ratio": vdv(aw, fs) / (r * T ** 0.25)}


# ---------------------------------------------------------------------------
# Older ISO 2631 (1978/1985): the paper's weighting and the FDP boundaries
# ---------------------------------------------------------------------------

FDP_EXPOSURES = ("24h", "16h", "8h", "4h", "2.5h", "1h", "25min", "16min", "1min")
_FDP_FLAT = {  # rms m/s2 in the most sensitive band
    "z": (0.14, 0.212, 0.315, 0.53, 0.71, 1.18, 1.80, 2.12, 2.80),
    "x": (0.10, 0.15, 0.224, 0.355, 0.50, 0.85, 1.25, 1.50, 2.00),
}


def weighting_1985(f, axis: str = "z") -> np.ndarray:
    """Older ISO 2631 weighting (magnitude, 1 in the most sensitive band).

    Vertical: sqrt(f/4) below 4 Hz, 1 for 4-8 Hz, 8/f above.
    Horizontal: 1 below 2 Hz, 2/f above.  The sub-1 Hz parts extend the
    1-4 Hz (vertical) and 1-2 Hz (horizontal) laws (project choice).
    """
    f = np.asarray(f, dtype=float)
    if axis == "z":
        return np.where(f < 4.0, np.sqrt(np.maximum(f, 0) / 4.0), np.where(f <= 8.0, 1.0, 8.0 / np.maximum(f, 1e-300)))
    if axis in ("x", "y"):
        return np.where(f <= 2.0, 1.0, 2.0 / np.maximum(f, 1e-300))
    raise BadOption(f"axis {axis!r} is unknown: use 'z', 'x' or 'y'")


def fdp_boundary(f, exposure: str = "8h", axis: str = "z") -> np.ndarray:
    """Fatigue-decreased-proficiency boundary, rms m/s2 per one-third-octave
    band at centre frequency f (Hz): flat-band value / weighting_1985."""
    if exposure not in FDP_EXPOSURES:
        raise BadOption(f"exposure {exposure!r} is unknown: use one of {', '.join(FDP_EXPOSURES)}")
    flat = _FDP_FLAT["z" if axis == "z" else "x"][FDP_EXPOSURES.index(exposure)]
    return flat / weighting_1985(f, axis)


def exposure_limit(f, exposure: str = "8h", axis: str = "z") -> np.ndarray:
    """ISO 2631 (1985) exposure limit = 2 x FDP boundary, m/s2."""
    return 2.0 * fdp_boundary(f, exposure, axis)


def reduced_comfort_boundary(f, exposure: str = "8h", axis: str = "z") -> np.ndarray:
    """ISO 2631 (1985) reduced-comfort boundary = FDP / 3.15, m/s2."""
    return fdp_boundary(f, exposure, axis) / 3.15


def fdp_boundary_psd(f, exposure: str = "8h", axis: str = "z") -> np.ndarray:
    """FDP boundary expressed as an acceleration PSD, (m/s2)^2/Hz: the band
    rms squared spread over the one-third-octave bandwidth (2^(1/6) - 2^(-1/6)) f.
    This is how the boundary is drawn on a PSD (the paper's Figs 5-6)."""
    f = np.asarray(f, dtype=float)
    return fdp_boundary(f, exposure, axis) ** 2 / ((2 ** (1 / 6) - 2 ** (-1 / 6)) * f)


# ---------------------------------------------------------------------------
# Spectra and band values
# ---------------------------------------------------------------------------


def acceleration_psd(a, fs: float, resolution: float = 0.05) -> Tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD of a (m/s2) at resolution ~``resolution`` Hz
    (Hann windows of 1/resolution s, 50 % overlap).  Returns f (Hz), S ((m/s2)^2/Hz)."""
    import scipy.signal
    a = np.asarray(a, dtype=float)
    nper = min(a.size, int(round(fs / resolution)))
    hop = nper - nper // 2                      # scipy's default 50 % overlap
    nseg = 1 + (a.size - nper) // hop
    per_call = max(1, (1 << 22) // nper)        # segments per call: bounded memory on long records
    if nseg <= per_call:
        return scipy.signal.welch(a, fs=fs, nperseg=nper, detrend="constant")
    total, count = 0.0, 0
    for s0 in range(0, nseg, per_call):         # the mean over all segments, in groups of segments
        k = min(per_call, nseg - s0)
        f, p = scipy.signal.welch(a[s0 * hop:s0 * hop + (k - 1) * hop + nper], fs=fs, nperseg=nper,
                                  detrend="constant")
        total, count = total + p * k, count + k
    return f, total / count


def band_rms_from_psd(f, psd, f_lo: float, f_hi: float, weight=None) -> float:
    """sqrt(integral over [f_lo, f_hi] of |weight|^2 psd df) on the grid f (trapezoid)."""
    f = np.asarray(f, dtype=float)
    g = np.asarray(psd, dtype=float) * (1.0 if weight is None else np.abs(weight) ** 2)
    lo, hi = max(f_lo, f[0]), min(f_hi, f[-1])
    if hi <= lo:
        return 0.0
    # the band edges fall between grid points: integrate the linear interpolant exactly
    inner = (f > lo) & (f < hi)
    x = np.concatenate(([lo], f[inner], [hi]))
    y = np.concatenate(([np.interp(lo, f, g)], g[inner], [np.interp(hi, f, g)]))
    return float(math.sqrt(max(np.trapezoid(y, x), 0.0)))


def third_octave_edges(centres: Sequence[float] = THIRD_OCTAVE_CENTRES) -> Tuple[np.ndarray, np.ndarray]:
    """Lower and upper edges (Hz, each (n,)) of the one-third-octave bands of nominal centres ``centres``.

    Base-10 bands (IEC 61260, which ISO 2631-1 Table 3 numbers its bands by): band x has the
    exact midband 10^(x/10) Hz, x = round(10 log10(nominal)), and edges 10^((x -+ 1/2)/10), so
    consecutive bands tile the axis with neither gap nor overlap (edges around the nominal
    values, as nominal x 2^(+-1/6) would give, leave gaps of up to 1.6 %: 1.40-1.43 Hz)."""
    x = np.round(10.0 * np.log10(np.asarray(centres, dtype=float)))
    return 10.0 ** ((x - 0.5) / 10.0), 10.0 ** ((x + 0.5) / 10.0)


def third_octave_rms(f, psd, centres: Sequence[float] = THIRD_OCTAVE_CENTRES, weight=None
                     ) -> Tuple[np.ndarray, np.ndarray]:
    """rms in each one-third-octave band (third_octave_edges) from a PSD on grid f:
    (centres (n,) Hz, rms (n,) in the PSD's unit^(1/2)); weight (nf,): a weighting's
    response on f (|weight|^2 multiplies the PSD), None for the unweighted bands."""
    centres = np.asarray(centres, dtype=float)
    lo, hi = third_octave_edges(centres)
    out = np.array([band_rms_from_psd(f, psd, a, b, weight) for a, b in zip(lo, hi)])
    return centres, out


def third_octave_rms_signal(a, fs: float, centres: Sequence[float] = THIRD_OCTAVE_CENTRES) -> np.ndarray:
    """rms (n,) of a (m,) sampled at fs Hz in each one-third-octave band (third_octave_edges):
    ideal band filters over the record, i.e. Parseval on one FFT of the whole record (bins
    with lo <= f < hi), so the bands' energies add up exactly to the energy of the record
    band-limited to [lo of the first, hi of the last]."""
    from scipy import fft          # numpy's pocketfft, the same bits, twice as fast on a record's odd lengths
    a = np.asarray(a, dtype=float)
    spec = fft.rfft(a)
    e = 2.0 * (spec.real ** 2 + spec.imag ** 2) / a.size ** 2     # mean square per bin (one-sided)
    if a.size % 2 == 0:
        e[-1] *= 0.5                                             # the Nyquist bin is its own mirror
    cum = np.concatenate(([0.0], np.cumsum(e)))
    k = np.arange(e.size + 1) * fs / a.size                      # bin k's frequency; a band takes [lo, hi)
    lo, hi = third_octave_edges(centres)
    i0, i1 = np.searchsorted(k[:-1], lo), np.searchsorted(k[:-1], hi)
    return np.sqrt(np.maximum(cum[i1] - cum[i0], 0.0))


def weighted_rms_from_psd(f, psd, name: str = "Wk", f_lo: float = 0.1, f_hi: float = 30.0) -> float:
    """ISO 2631-1:1997 weighted rms from a PSD (m/s2)."""
    return band_rms_from_psd(f, psd, f_lo, f_hi, weighting(name, f))


def weighted_rms_1985_from_psd(f, psd, axis: str = "z", f_lo: float = 0.1, f_hi: float = 30.0) -> float:
    """Older-ISO (paper) weighted rms from a PSD (m/s2), default band 0.1-30 Hz as the paper."""
    return band_rms_from_psd(f, psd, f_lo, f_hi, weighting_1985(f, axis))


def weight_signal_1985(a, fs: float, axis: str = "z", f_lo: float = 0.1, f_hi: float = 30.0) -> np.ndarray:
    """Older-ISO weighting applied in the frequency domain (it has no rational
    filter form): FFT, multiply by the weighting inside [f_lo, f_hi], inverse FFT."""
    from scipy import fft          # as in third_octave_rms_signal
    a = np.asarray(a, dtype=float)
    f = np.fft.rfftfreq(a.size, 1.0 / fs)
    w = weighting_1985(f, axis) * ((f >= f_lo) & (f <= f_hi))
    return fft.irfft(fft.rfft(a) * w, n=a.size)
