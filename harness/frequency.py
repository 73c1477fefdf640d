"""Frequency-domain solution of the paper (eq. (4)-(5)) on the model's own matrices.

X(i w) = (i w I - A)^-1 (B + i w Bv) e(w) q1(i w), e = [1, e^-iw tau12, e^-iw tau13, e^-iw tau14]
(truckcab_model.frequency_response), and the output PSD
S_y(f) = H(f) S_q(f) H(f)^*, S_q(f) = G(f/v)/v (single-sided, m^2/Hz).
Everything here is exact up to the quadrature of the frequency integrals,
done on a fine uniform grid (``n_freq`` points per Hz; the metric changes by
< 1e-4 relative when the grid is halved, see tests).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from fmu_src import truckcab_model as tm
from harness import iso2631 as iso
from harness.road import paper_psd, temporal_psd

# the ride metrics shared by `truckcab ride` (time domain) and `truckcab analyze`
METRIC_KEYS = ("az_wk_rms", "ax_wd_rms", "az_w85_rms", "ax_w85_rms", "defl_front_rms", "defl_rear_rms")
METRIC_UNITS = {"az_wk_rms": "m/s2", "ax_wd_rms": "m/s2", "az_w85_rms": "m/s2", "ax_w85_rms": "m/s2",
                "defl_front_rms": "m", "defl_rear_rms": "m", "az_vdv": "m/s1.75"}
METRIC_DESCRIPTIONS = {
    "az_wk_rms": "seat vertical, ISO 2631-1:1997 Wk weighted rms",
    "ax_wd_rms": "seat longitudinal, ISO 2631-1:1997 Wd weighted rms",
    "az_w85_rms": "seat vertical, older ISO 2631 weighting (the paper's), 0.1-30 Hz",
    "ax_w85_rms": "seat longitudinal, older ISO 2631 weighting (the paper's), 0.1-30 Hz",
    "defl_front_rms": "front cab mount dynamic deflection rms",
    "defl_rear_rms": "rear cab mount dynamic deflection rms",
    "az_vdv": "seat vertical vibration dose value (Wk)",
}
# frequency bands: the paper integrates 0.1-30 Hz with its weighting; the
# 1997 weightings and deflections use the whole band the road excites
PAPER_BAND = (0.1, 30.0)
ROAD_BAND = (0.1, 40.0)


@dataclass
class Spectra:
    """Output PSDs on a frequency grid.  f: (nf,) Hz; psd[name]: (nf,) in unit^2/Hz."""

    f: np.ndarray
    psd: Dict[str, np.ndarray]
    road_psd: np.ndarray


def output_spectra(model: tm.TruckModel, spatial_psd: Callable = paper_psd,
                   band: Tuple[float, float] = ROAD_BAND, n_per_hz: int = 200,
                   outputs: Sequence[str] = ("seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear"),
                   f: Optional[np.ndarray] = None) -> Spectra:
    """PSD of each output for the road ``spatial_psd`` at the model's speed."""
    if f is None:
        f = np.linspace(band[0], band[1], int((band[1] - band[0]) * n_per_hz) + 1)
    H = tm.frequency_response(model, f, outputs)
    sq = temporal_psd(spatial_psd, f, model.params["speed"])
    return Spectra(f, {o: np.abs(H[i]) ** 2 * sq for i, o in enumerate(outputs)}, sq)


def cross_spectrum(model: tm.TruckModel, a: str, b: str, f: np.ndarray, spatial_psd: Callable = paper_psd):
    """Cross-PSD S_ab(f) = H_a S_q H_b^* (complex, unit_a unit_b / Hz)."""
    H = tm.frequency_response(model, f, [a, b])
    return H[0] * temporal_psd(spatial_psd, f, model.params["speed"]) * np.conj(H[1])


def metrics_from_spectra(sp: Spectra, band: Tuple[float, float] = ROAD_BAND,
                         paper_band: Tuple[float, float] = PAPER_BAND) -> Dict[str, float]:
    f, p = sp.f, sp.psd
    return {
        "az_wk_rms": iso.weighted_rms_from_psd(f, p["seat_az"], "Wk", *band),
        "ax_wd_rms": iso.weighted_rms_from_psd(f, p["seat_ax"], "Wd", *band),
        "az_w85_rms": iso.weighted_rms_1985_from_psd(f, p["seat_az"], "z", *paper_band),
        "ax_w85_rms": iso.weighted_rms_1985_from_psd(f, p["seat_ax"], "x", *paper_band),
        "defl_front_rms": iso.band_rms_from_psd(f, p["cab_defl_front"], *band),
        "defl_rear_rms": iso.band_rms_from_psd(f, p["cab_defl_rear"], *band),
    }


def analyze(params: Optional[Mapping[str, float]] = None, suspension: str = "conventional",
            spatial_psd: Callable = paper_psd, band: Tuple[float, float] = ROAD_BAND,
            n_per_hz: int = 200) -> Dict[str, float]:
    """The six ride metrics (METRIC_KEYS, SI) of the linear model on a random road, exactly."""
    model = tm.build_model(params, suspension)
    return metrics_from_spectra(output_spectra(model, spatial_psd, band, n_per_hz), band)


def sines_metrics(model: tm.TruckModel, n: np.ndarray, amplitude: np.ndarray) -> Dict[str, float]:
    """Metrics of the steady response to the road sum_i A_i cos(2 pi n_i x + phi_i),
    at the temporal frequencies f_i = n_i v: mean squares add over frequencies
    (phases do not matter over whole periods)."""
    f = np.asarray(n) * model.params["speed"]
    a2 = 0.5 * np.asarray(amplitude) ** 2
    H = tm.frequency_response(model, f, ["seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear"])
    in_paper = (f >= PAPER_BAND[0]) & (f <= PAPER_BAND[1])

    def ms(h, w=1.0, mask=True):
        return float(np.sqrt(np.sum(np.abs(h * w) ** 2 * a2 * mask)))

    return {
        "az_wk_rms": ms(H[0], iso.weighting("Wk", f)),
        "ax_wd_rms": ms(H[1], iso.weighting("Wd", f)),
        "az_w85_rms": ms(H[0], iso.weighting_1985(f, "z"), in_paper),
        "ax_w85_rms": ms(H[1], iso.weighting_1985(f, "x"), in_paper),
        "defl_front_rms": ms(H[2]),
        "defl_rear_rms": ms(H[3]),
    }


def performance_index(metrics: Mapping[str, float], rho: float) -> float:
    """J = sigma_aw^2 + rho (sigma_yf^2 + sigma_yr^2)/2 (eq. (6) as read in MODEL.md):
    sigma_aw the paper-weighted vertical seat rms in m/s2, deflections in m, J in (m/s2)^2."""
    return metrics["az_w85_rms"] ** 2 + rho * 0.5 * (metrics["defl_front_rms"] ** 2 + metrics["defl_rear_rms"] ** 2)


def time_metrics(res: np.ndarray, step: float, settle: float = 10.0) -> Dict[str, float]:
    """The same metrics from a time-domain run (structured array with seat_az,
    seat_ax, cab_defl_front, cab_defl_rear), skipping the first ``settle`` s.
    Adds az_vdv (Wk, over the analysed part)."""
    fs = 1.0 / step
    i0 = int(round(settle * fs))
    if res.size - i0 < 2:
        raise ValueError(f"the run is not longer than the settling time {settle} s")
    az_w = iso.weight_signal(res["seat_az"], fs, "Wk")[i0:]
    ax_w = iso.weight_signal(res["seat_ax"], fs, "Wd")[i0:]
    az = res["seat_az"][i0:]
    ax = res["seat_ax"][i0:]
    return {
        "az_wk_rms": iso.rms(az_w),
        "ax_wd_rms": iso.rms(ax_w),
        "az_w85_rms": iso.rms(iso.weight_signal_1985(az - az.mean(), fs, "z", *PAPER_BAND)),
        "ax_w85_rms": iso.rms(iso.weight_signal_1985(ax - ax.mean(), fs, "x", *PAPER_BAND)),
        "defl_front_rms": iso.rms(res["cab_defl_front"][i0:] - res["cab_defl_front"][i0:].mean()),
        "defl_rear_rms": iso.rms(res["cab_defl_rear"][i0:] - res["cab_defl_rear"][i0:].mean()),
        "az_vdv": iso.vdv(az_w, fs),
    }
