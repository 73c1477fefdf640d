"""Figures (matplotlib, Agg backend: files only, no display needed)."""
from __future__ import annotations

from pathlib import Path
from typing import Dict, Mapping, Sequence

import numpy as np

from harness import iso2631 as iso


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(plt, fig, path: Path, title: str) -> Path:
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def time_history(res: np.ndarray, path: Path, title: str = "") -> Path:
    """Seat accelerations and cab mount deflections against time."""
    plt = _plt()
    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    t = res["time"]
    ax[0].plot(t, res["road_z_1"] * 1e3, lw=0.6, label="road under front axle")
    ax[0].set_ylabel("road, mm")
    ax[1].plot(t, res["seat_az"], lw=0.5, label="seat_az (vertical)")
    ax[1].plot(t, res["seat_ax"], lw=0.5, label="seat_ax (longitudinal)")
    ax[1].set_ylabel("acceleration, m/s$^2$")
    ax[2].plot(t, res["cab_defl_front"] * 1e3, lw=0.5, label="cab_defl_front")
    ax[2].plot(t, res["cab_defl_rear"] * 1e3, lw=0.5, label="cab_defl_rear")
    ax[2].set_ylabel("deflection, mm")
    ax[2].set_xlabel("time, s")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(loc="upper right", fontsize=8)
    return _save(plt, fig, path, title)


def psd_with_boundaries(f: np.ndarray, psd: Mapping[str, np.ndarray], path: Path, title: str = "",
                        exposures: Sequence[str] = ("8h", "1h")) -> Path:
    """Seat acceleration PSDs (vertical, longitudinal) against the older ISO 2631
    fatigue-decreased-proficiency boundaries, drawn as PSD (band rms^2 over the
    one-third-octave bandwidth), as in the paper's Figs 5-6."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    fb = np.logspace(np.log10(0.5), np.log10(40), 200)
    for ax, (key, axis, label) in zip(axes, [("seat_az", "z", "vertical"), ("seat_ax", "x", "longitudinal")]):
        for name, curve in psd.items():
            if name.startswith(key):
                ax.loglog(f, curve, lw=1.0, label=name.replace(key, label).strip())
        for e, ls in zip(exposures, ["--", ":"]):
            ax.loglog(fb, iso.fdp_boundary_psd(fb, e, axis), "k" + ls, lw=1.0, label=f"ISO 2631 FDP {e}")
        ax.set_xlim(0.5, 40)
        band = (f >= 0.5) & (f <= 30)
        top = max(float(np.max(c[band])) for n, c in psd.items() if n.startswith(key))
        ax.set_ylim(top * 1e-5, top * 30)     # the road band ends at 40 Hz: keep its edge off the scale
        ax.set_xlabel("frequency, Hz")
        ax.set_ylabel("PSD, (m/s$^2$)$^2$/Hz")
        ax.set_title(f"seat {label} acceleration")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return _save(plt, fig, path, title)


def tradeoff(curves: Dict[str, Dict[str, np.ndarray]], path: Path, title: str = "") -> Path:
    """Weighted rms acceleration (vertical, longitudinal) against the mean rms
    cab deflection, one line per suspension variant (the paper's Figs 3-4)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for name, c in curves.items():
        d = 0.5 * (c["defl_front_rms"] + c["defl_rear_rms"]) * 1e3
        axes[0].plot(d, c["az_w85_rms"], "o-", ms=3, label=name)
        axes[1].plot(d, c["ax_w85_rms"], "o-", ms=3, label=name)
    for ax, lab in zip(axes, ["vertical", "longitudinal"]):
        ax.set_xlabel("mean rms cab deflection, mm")
        ax.set_ylabel(f"weighted rms {lab} acceleration, m/s$^2$ (older ISO)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    return _save(plt, fig, path, title)
