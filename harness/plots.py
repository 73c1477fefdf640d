"""Figures (matplotlib, Agg backend: files only, no display needed).

``Background`` draws figures in a forked child process, so that matplotlib's import and the
rendering run beside the caller's own work (the FMU run, the metrics, the CSV file) instead
of after it.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Dict, Mapping, Sequence

import numpy as np

from harness import iso2631 as iso


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


class Background:
    """Run figure functions of this module in a child process.

    >>> bg = Background()                 # fork now: the child imports matplotlib meanwhile
    >>> bg.submit("time_history", res, path, title)
    >>> bg.join()                         # every figure written (RuntimeError if one failed)

    Where ``fork`` is not available the figures are drawn at ``submit``, in this process.
    The child is a daemon and is stopped if this object is dropped before ``join``."""

    def __init__(self):
        import multiprocessing as mp
        self._proc = None
        self._pending = 0
        if "fork" in mp.get_all_start_methods():
            ctx = mp.get_context("fork")
            self._jobs, self._done = ctx.SimpleQueue(), ctx.SimpleQueue()
            proc = ctx.Process(target=_serve, args=(self._jobs, self._done), daemon=True)
            try:
                proc.start()
                self._proc = proc
            except OSError:                  # no process to spare: draw inline
                self._proc = None

    def submit(self, name: str, *args, **kwargs) -> None:
        if self._proc is None:
            getattr(sys.modules[__name__], name)(*args, **kwargs)
            return
        self._jobs.put((name, args, kwargs))
        self._pending += 1

    def join(self, timeout: float = 300.0) -> None:
        if self._proc is None:
            return
        errors = [self._done.get() for _ in range(self._pending)]
        self._pending = 0
        self._jobs.put(None)
        self._proc.join(timeout)
        self._proc = None
        failed = [e for e in errors if e]
        if failed:
            raise RuntimeError(f"drawing a figure failed: {failed[0]}")

    def __del__(self):
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.is_alive():
            proc.terminate()


def _serve(jobs, done) -> None:
    """The child's loop: draw each (name, args, kwargs) until None; report '' or the error."""
    try:
        _plt()                             # the import overlaps the parent's work
    except Exception:
        pass                               # reported with the first figure
    while True:
        job = jobs.get()
        if job is None:
            return
        name, args, kwargs = job
        try:
            globals()[name](*args, **kwargs)
            done.put("")
        except Exception as exc:
            done.put(f"{name}: {type(exc).__name__}: {exc}")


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
