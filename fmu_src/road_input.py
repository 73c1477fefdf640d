"""Road input over a communication step, as the FMU sees it.

Over a step [t, t+h] each axle's road is a straight line: the elevation set
at t plus the rate set at t times the elapsed time.  With a single road
signal (``road_front_only``) the rear axles see the front axle's line
delayed by their distance behind it divided by the speed (eq. (3)); the
front input history is kept as a list of such lines, so a rear axle's road
may change slope inside a step.  ``pieces`` splits a step at those kinks so
that every piece has straight-line inputs and the exact discretization
applies piece by piece.  Before the first step the road is flat at the
front elevation of the initial state.  No FMI imports.
"""
from __future__ import annotations

from typing import Dict, List, Tuple

import numpy as np


class FrontHistory:
    """Piecewise-linear history of the front road: segments (t_k, z_k, v_k)
    meaning z(t) = z_k + v_k (t - t_k) for t_k <= t < t_{k+1}."""

    def __init__(self, z_flat: float = 0.0):
        self.t: List[float] = []
        self.z: List[float] = []
        self.v: List[float] = []
        self.z_flat = float(z_flat)

    def record(self, t: float, z: float, v: float) -> None:
        if self.t and t <= self.t[-1]:
            # a repeated step (after setting an FMU state) replaces the later segments
            while self.t and self.t[-1] >= t:
                self.t.pop(); self.z.pop(); self.v.pop()
        self.t.append(float(t)); self.z.append(float(z)); self.v.append(float(v))

    def prune(self, t_keep: float) -> None:
        """Drop segments that ended before t_keep."""
        k = 0
        while k + 1 < len(self.t) and self.t[k + 1] <= t_keep:
            k += 1
        if k:
            del self.t[:k], self.z[:k], self.v[:k]

    def at(self, time: float) -> Tuple[float, float]:
        """Front road elevation (m) and rate (m/s) at ``time`` (right-continuous)."""
        if not self.t or time < self.t[0]:
            return self.z_flat, 0.0
        k = int(np.searchsorted(self.t, time, side="right")) - 1
        return self.z[k] + self.v[k] * (time - self.t[k]), self.v[k]

    def breakpoints(self, t0: float, t1: float) -> List[float]:
        """Segment start times strictly inside (t0, t1)."""
        return [tk for tk in self.t if t0 < tk < t1]

    def state(self) -> Dict:
        return {"t": list(self.t), "z": list(self.z), "v": list(self.v), "z_flat": self.z_flat}

    @classmethod
    def from_state(cls, s: Dict) -> "FrontHistory":
        h = cls(s["z_flat"])
        h.t, h.z, h.v = list(s["t"]), list(s["z"]), list(s["v"])
        return h


def pieces(t: float, h: float, delays: np.ndarray, history: FrontHistory,
           tol: float = 1e-9) -> List[Tuple[float, np.ndarray, np.ndarray]]:
    """Split [t, t+h] into pieces with straight-line delayed inputs.

    delays: (4,) s, delays[0] == 0.  Returns [(length, u0 (4,), v0 (4,)), ...]
    with u0, v0 the road elevation and rate of each axle at the piece start.
    """
    cuts = {0.0, h}
    for d in delays[1:]:
        for tk in history.breakpoints(t - d, t + h - d):
            s = tk + d - t
            if tol * max(1.0, h) < s < h - tol * max(1.0, h):
                cuts.add(s)
    cuts = sorted(cuts)
    out = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        # each piece is straight: read it at its midpoint, robust to round-off at the cuts
        mid = 0.5 * (a + b)
        u0 = np.empty(4); v0 = np.empty(4)
        for j, d in enumerate(delays):
            z_mid, v0[j] = history.at(t + mid - d)
            u0[j] = z_mid - v0[j] * (mid - a)
        out.append((b - a, u0, v0))
    return out
