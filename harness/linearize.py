"""Equivalent (Gaussian statistical) linearization of the nonlinear cab mounts (section 8).

The paper solves its nonlinear springs and square-law dampers "through the use of the
equivalent linearization technique": each nonlinear force is replaced by the linear one
that minimizes the mean-square error for the response it produces, assumed zero-mean
Gaussian.  For a force F(y) of a Gaussian y with standard deviation sigma, the minimizer
is k_eq = E[F(y) y] / E[y^2] (= E[F'(y)] by Stein's lemma).  With
E[|y|^3] = 2 sqrt(2/pi) sigma^3 and E[y^4] = 3 sigma^4:

* linear-square spring  F = k_l y + K_n y|y|  ->  k_eq = k_l + 2 sqrt(2/pi) K_n sigma_y
* linear-cube spring    F = k_l y + K_n y^3   ->  k_eq = k_l + 3 K_n sigma_y^2
* square-law damper     F = c y' + c_n y'|y'| ->  c_eq = c + 2 sqrt(2/pi) c_n sigma_v

(spring and damper separately: for jointly Gaussian (y, y') the linearization of a force
F_s(y) + F_d(y') gives E[dF/dy] = E[F_s'], E[dF/dy'] = E[F_d'].)  sigma_y and sigma_v are the
rms deflection and deflection rate of the linear model with k_eq, c_eq, from the exact
frequency-domain solution (harness.frequency): a fixed point, found by iteration.

Where it breaks down: the response is assumed Gaussian.  A stiffening spring with a small
linear part (k_l = 0) makes the deflection platykurtic (fewer large excursions), and the
linearization then misses the higher-order spectral content the nonlinear force creates
(harmonics, intermodulation).  The time-domain FMU is the truth; harness.paper.reproduce puts both
side by side with the kurtosis of the deflection measured on the run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Dict, Mapping, Optional, Tuple

import numpy as np

from fmu_src import truckcab_model as tm
from harness import frequency as fq
from harness import iso2631 as iso
from harness.road import paper_psd

SQRT_8_OVER_PI = 2.0 * math.sqrt(2.0 / math.pi)      # E|y|^3 / sigma^3 = E[2|y|] / sigma
NL_KEYS = ("kq5", "kq6", "kc5", "kc6", "cn5", "cn6")


def e_abs3(sigma):
    """E[|y|^3] of a zero-mean Gaussian y with standard deviation sigma."""
    return SQRT_8_OVER_PI * np.asarray(sigma, dtype=float) ** 3


def e_y4(sigma):
    """E[y^4] of a zero-mean Gaussian (3 sigma^4)."""
    return 3.0 * np.asarray(sigma, dtype=float) ** 4


def k_eq_square(kq, sigma):
    """Equivalent stiffness of K_n y|y| (N/m) for Gaussian y of rms sigma (m): E[F y]/E[y^2]."""
    return kq * e_abs3(sigma) / np.asarray(sigma, dtype=float) ** 2


def k_eq_cube(kc, sigma):
    """Equivalent stiffness of K_n y^3 (N/m) for Gaussian y of rms sigma (m)."""
    return kc * e_y4(sigma) / np.asarray(sigma, dtype=float) ** 2


def c_eq_square_law(cn, sigma_v):
    """Equivalent damping of c_n v|v| (N.s/m) for Gaussian v of rms sigma_v (m/s)."""
    return cn * e_abs3(sigma_v) / np.asarray(sigma_v, dtype=float) ** 2


def equivalent_mounts(params: Mapping[str, float], sigma_y, sigma_v) -> Dict[str, float]:
    """The linear mount parameters (k5, k6, c5, c6; nonlinear terms 0) equivalent to the
    nonlinear ones of ``params`` at rms deflections sigma_y (2,) m and rates sigma_v (2,) m/s."""
    p = {**tm.DEFAULTS, **params}
    out = {}
    for j, i in enumerate("56"):
        out[f"k{i}"] = p[f"k{i}"] + float(k_eq_square(p[f"kq{i}"], sigma_y[j]) + k_eq_cube(p[f"kc{i}"], sigma_y[j]))
        out[f"c{i}"] = p[f"c{i}"] + float(c_eq_square_law(p[f"cn{i}"], sigma_v[j]))
        out.update({f"kq{i}": 0.0, f"kc{i}": 0.0, f"cn{i}": 0.0})
    return {**params, **out}


_MOUNT_OUTPUTS = ("cab_defl_front", "cab_defl_rear", "cab_defl_rate_front", "cab_defl_rate_rear")


def mount_rms(params: Mapping[str, float], suspension: str = "conventional", spatial_psd: Callable = paper_psd,
              band: Tuple[float, float] = fq.ROAD_BAND, n_per_hz: int = 200) -> Tuple[np.ndarray, np.ndarray]:
    """rms deflection (2,) m and rate (2,) m/s of the linear model (frequency domain, band)."""
    sp = fq.output_spectra(tm.build_model(params, suspension), spatial_psd, band, n_per_hz, outputs=_MOUNT_OUTPUTS)
    r = [iso.band_rms_from_psd(sp.f, sp.psd[o], *band) for o in _MOUNT_OUTPUTS]
    return np.array(r[:2]), np.array(r[2:])


@dataclass
class Linearization:
    """Fixed point of the equivalent linearization.

    params: the equivalent linear parameters (SI); k_eq, c_eq: (2,) front, rear, N/m and
    N.s/m; sigma_y (m), sigma_v (m/s): (2,) rms deflection and rate at the fixed point;
    metrics: the six ride metrics of the equivalent linear model (SI)."""

    params: Dict[str, float]
    k_eq: np.ndarray
    c_eq: np.ndarray
    sigma_y: np.ndarray
    sigma_v: np.ndarray
    metrics: Dict[str, float]
    iterations: int
    converged: bool
    history: list = field(default_factory=list)


def linearize(params: Optional[Mapping[str, float]] = None, suspension: str = "conventional",
              spatial_psd: Callable = paper_psd, band: Tuple[float, float] = fq.ROAD_BAND,
              n_per_hz: Optional[int] = None, tol: float = 1e-9, max_iter: int = 200) -> Linearization:
    """Equivalent linearization of the nonlinear mounts of ``params`` on the random road
    ``spatial_psd``, iterated to a fixed point of (k_eq, c_eq) <-> (sigma_y, sigma_v).

    With all nonlinear coefficients 0 the equivalent model *is* the model: the metrics are
    frequency.analyze's exactly (no iteration).  n_per_hz: None, the metrics by analyze's
    default quadrature and the mount rms on the 200-per-Hz grid; an integer, both on that grid."""
    grid = n_per_hz or 200
    params = dict(params or {})
    p = {**tm.DEFAULTS, **params}
    tm.check_parameters(params, suspension)
    if not any(p[k] for k in NL_KEYS):
        sy, sv = mount_rms(params, suspension, spatial_psd, band, grid)
        m = fq.analyze(params, suspension, spatial_psd, band, n_per_hz)
        return Linearization(params, np.array([p["k5"], p["k6"]]), np.array([p["c5"], p["c6"]]), sy, sv, m, 0, True)
    # start: 10 mm and 0.1 m/s (a typical cab mount).  Unknowns z = log(sigma) (4,), residual
    # g(z) = log(sigma of the model linearized at z) - z.  g is decreasing (stiffer -> smaller
    # sigma), so plain iteration oscillates: the first step halves it, then a componentwise
    # secant step (superlinear), falling back to the halved step when the secant is unsafe.
    def residual(z):
        lin = equivalent_mounts(params, np.exp(z[:2]), np.exp(z[2:]))
        ny, nv = mount_rms(lin, suspension, spatial_psd, band, grid)
        return np.log(np.concatenate([ny, nv])) - z

    z = np.log([0.01, 0.01, 0.1, 0.1])
    g = residual(z)
    z_prev, g_prev = None, None
    history = [float(np.max(np.abs(g)))]
    converged = history[-1] < tol
    it = 0
    while not converged and it < max_iter:
        it += 1
        step = 0.5 * g
        if z_prev is not None:
            dg = g - g_prev
            ok = np.abs(dg) > 1e-14
            slope = np.where(ok, dg / np.where(ok, z - z_prev, 1.0), -2.0)   # dg/dz, about -1..-2
            secant = -g / np.where(slope < -1e-3, slope, -2.0)
            step = np.where((slope < -1e-3) & (np.abs(secant) <= 2 * np.abs(g) + 1e-12), secant, step)
        z_prev, g_prev = z, g
        z = z + step
        g = residual(z)
        history.append(float(np.max(np.abs(g))))
        converged = history[-1] < tol
    z = z + g                                   # sigma of the last linearization (the fixed point)
    sy, sv = np.exp(z[:2]), np.exp(z[2:])
    lin = equivalent_mounts(params, sy, sv)
    m = fq.analyze(lin, suspension, spatial_psd, band, n_per_hz)
    return Linearization(lin, np.array([lin["k5"], lin["k6"]]), np.array([lin["c5"], lin["c6"]]),
                         sy, sv, m, it, converged, history)
