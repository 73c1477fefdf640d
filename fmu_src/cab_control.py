"""Active and semi-active cab suspension control laws (CabController.fmu).

The equations only; the FMI view is cab_controller_fmu.py, the closed loop in
the frequency domain harness/active/__init__.py (over augmented_plant).  Pure numpy/scipy.

Sign conventions (TruckCab's): the actuator force f_j (N) acts between cab and
frame at mount j (front, rear), + pushes them apart; the deflection y_j is cab
minus frame, + extended.  f_j * dy_j/dt > 0 means the actuator delivers energy.

Laws (the command f_cmd, N, per mount):

* ``passive``      f_cmd = 0.
* ``skyhook``      f_cmd = -c_sky * v_cab,j (absolute cab velocity at the mount).
* ``groundhook``   f_cmd = +c_gnd * v_frame,j (a damper from the frame to the
                   ground: the frame receives -f_j).
* ``semi-active``  a controllable damper following skyhook: the damping
                   coefficient c = -f_sky y' / y'^2 clipped to [c_min, c_max]
                   (c_min when skyhook asks for a force the damper cannot give),
                   force -c y': it opposes the deflection rate, so it can only
                   dissipate.
* ``lqr``          full-state feedback f_cmd = -K X, X = [x (18, TruckCab's
                   conventional-mount state from its outputs), f (2, actuator
                   states), x_w (Wk weighting filter states)], K from the
                   continuous Riccati equation for
                   J = E[a_w^2/a_ref^2 + sum_j y_j^2/y_ref^2 + sum_j f_cmd,j^2/f_ref^2],
                   a_w the ISO 2631-1 Wk-weighted seat acceleration, a_ref = 1 m/s2.
                   The filter's input is the design model's seat_az, Caz x + Daz f, from the
                   state measurements and the controller's own force, not the seat_az input
                   (it has direct feedthrough from the force: its value would depend on the
                   host's coupling order); no law reads seat_az now.

Actuator: the command is saturated to |f| <= f_max, then a first-order lag
f' = 2 pi f_b (f_cmd - f) gives the force (semi-active: the lag acts on the
damping coefficient, the valve).  The controller is sampled: the law is
evaluated at each communication point from the measurements there and the
command held over the step; lag and weighting filter are integrated exactly
for the held input.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Mapping, Optional, Tuple

import numpy as np
import scipy.linalg
import scipy.signal

try:                                 # the harness imports this file as fmu_src.cab_control
    from . import iso_weighting, truckcab_model as tm
except ImportError:                  # CabController.fmu: flat in resources/, siblings by bare name
    import iso_weighting
    import truckcab_model as tm

LAWS = ("passive", "skyhook", "groundhook", "semi-active", "lqr")
MOUNTS = tm.MOUNTS
FORCES = ("cab_force_front", "cab_force_rear")
# the measurements, named as the TruckCab outputs they connect to
INPUTS = ("cab_vz_front", "cab_vz_rear", "frame_vz_front", "frame_vz_rear",
          "cab_defl_front", "cab_defl_rear", "cab_defl_rate_front", "cab_defl_rate_rear",
          "seat_az") + tm.STATE_OUTPUTS
_IDX = {n: i for i, n in enumerate(INPUTS)}
I_CAB_V = [_IDX["cab_vz_front"], _IDX["cab_vz_rear"]]
I_FRAME_V = [_IDX["frame_vz_front"], _IDX["frame_vz_rear"]]
I_RATE = [_IDX["cab_defl_rate_front"], _IDX["cab_defl_rate_rear"]]
I_AZ = _IDX["seat_az"]
I_STATE = [_IDX[n] for n in tm.STATE_OUTPUTS]


class ControlError(tm.ParameterError):
    """A controller parameter or measurement is not acceptable; the message names it.  A
    truckcab_model.ParameterError (so a ValueError): the harness reports it as a user's mistake."""


@dataclass(frozen=True)
class CParam:
    name: str
    default: float
    unit: str
    lower: float
    upper: float
    description: str
    lower_open: bool = False

    def check(self, value: float) -> None:
        v = float(value)
        low_bad = v <= self.lower if self.lower_open else v < self.lower
        if not math.isfinite(v) or low_bad or v > self.upper:
            lo = f"> {self.lower:g}" if self.lower_open else f">= {self.lower:g}"
            raise ControlError(f"{self.name} = {v!r} {self.unit} is out of range: must be {lo} and "
                               f"<= {self.upper:g}")


PARAMS: Tuple[CParam, ...] = (
    CParam("c_sky", 10e3, "N.s/m", 0.0, 1e6, "Skyhook gain per mount (skyhook and semi-active laws)"),
    CParam("c_gnd", 5e3, "N.s/m", 0.0, 1e6, "Groundhook gain per mount (groundhook law)"),
    CParam("c_min", 500.0, "N.s/m", 0.0, 1e6, "Smallest damping coefficient of the semi-active damper"),
    CParam("c_max", 30e3, "N.s/m", 0.0, 1e6, "Largest damping coefficient of the semi-active damper"),
    CParam("f_max", 6000.0, "N", 0.0, 1e6, "Actuator force saturation |f| <= f_max (all laws)"),
    CParam("actuator_bandwidth", 20.0, "Hz", 0.0, 1000.0,
           "Actuator first-order lag corner frequency f_b: f' = 2 pi f_b (f_cmd - f)", lower_open=True),
    CParam("lqr_defl_ref", 0.01, "m", 0.0, 1.0,
           "LQR: deflection that costs as much as 1 m/s2 of Wk-weighted seat acceleration", lower_open=True),
    CParam("lqr_force_ref", 1000.0, "N", 0.0, 1e6,
           "LQR: actuator command that costs as much as 1 m/s2 of Wk-weighted seat acceleration",
           lower_open=True),
)
PARAM_BY_NAME = {p.name: p for p in PARAMS}
DEFAULTS = {p.name: p.default for p in PARAMS}


def check_parameters(law: str, params: Mapping[str, float]) -> Dict[str, float]:
    """All parameters (defaults filled in) after range and combination checks."""
    if law not in LAWS:
        raise ControlError(f"law = {law!r} is not allowed: use one of {', '.join(LAWS)}")
    for name, value in params.items():
        if name not in PARAM_BY_NAME:
            raise ControlError(f"unknown controller parameter {name!r}; known: {', '.join(PARAM_BY_NAME)}")
        PARAM_BY_NAME[name].check(value)
    p = {**DEFAULTS, **{k: float(v) for k, v in params.items()}}
    if p["c_min"] > p["c_max"]:
        raise ControlError(f"c_min = {p['c_min']:g} N.s/m must not exceed c_max = {p['c_max']:g} N.s/m")
    return p


# ---------------------------------------------------------------------------
# LQR design on TruckCab's linear model
# ---------------------------------------------------------------------------


def weighting_ss() -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ISO 2631-1 Wk as a balanced state space (Aw, Bw, Cw, Dw); input m/s2, output m/s2."""
    z, p, k = iso_weighting.weighting_zpk("Wk")
    A, B, C, D = scipy.signal.zpk2ss(z, p, k)
    A, B, C = np.real(A), np.real(B), np.real(C)
    # scale the states (the companion form spans many decades)
    _, T = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    s = T[0] if isinstance(T, tuple) else np.diag(T)
    A = (A * s[None, :]) / s[:, None]
    return A, B / s[:, None], C * s[None, :], np.real(np.atleast_2d(D))


@dataclass
class LinearLaw:
    """f_cmd = Ky y + Kf f + Kw x_w (y the INPUTS vector, f the actuator forces),
    x_w' = Aw x_w + Bw a,  a = Wy y + Wf f  the weighting filter's input (m/s2)."""

    Ky: np.ndarray      # (2, n_in)
    Kf: np.ndarray      # (2, 2)
    Kw: np.ndarray      # (2, n_w)
    Aw: np.ndarray      # (n_w, n_w)
    Bw: np.ndarray      # (n_w, 1)
    Wy: Optional[np.ndarray] = None     # (1, n_in); None: zeros (no filter)
    Wf: Optional[np.ndarray] = None     # (1, 2)
    A_design: Optional[np.ndarray] = None

    def __post_init__(self):
        if self.Wy is None:
            self.Wy = np.zeros((1, len(INPUTS)))
        if self.Wf is None:
            self.Wf = np.zeros((1, 2))


def design_model(model: Optional["tm.TruckModel"] = None) -> "tm.TruckModel":
    return model if model is not None else tm.build_model()


@dataclass
class AugmentedPlant:
    """TruckCab's linear model with the actuator lags and the Wk weighting filter, the command
    still open (a law closes the loop).  States X = [x (n, TruckCab's), f (2, the actuator
    forces), x_w (nw, the filter's)]:

        x'   = A x + Bf f + Bz u + Bv u'
        f'   = 2 pi f_b (f_cmd - f)
        x_w' = Aw x_w + Bw seat_az,    seat_az = its row of Cy x + Df f + Dz u + Dv u'

    so X' = A X + B f_cmd + Bz u + Bv u' (u, u': the road inputs, truckcab_model.N_ROAD)."""

    A: np.ndarray       # (N, N), N = n + 2 + nw
    B: np.ndarray       # (N, 2): the command f_cmd
    Bz: np.ndarray      # (N, N_ROAD)
    Bv: np.ndarray      # (N, N_ROAD)
    n: int
    nw: int


def augmented_plant(model: "tm.TruckModel", bandwidth_hz: float, Aw: np.ndarray, Bw: np.ndarray) -> AugmentedPlant:
    """The plant [x, f, x_w] of ``model`` with actuators of corner frequency ``bandwidth_hz``
    and the weighting filter (Aw, Bw) on the seat's vertical acceleration (nw = 0: none).
    The LQR is designed on it; harness.active closes it with a law for the frequency domain."""
    n, nw = model.n_states, Aw.shape[0]
    wa = 2 * math.pi * bandwidth_hz
    iaz = model.output_index("seat_az")
    Caz, Daz = model.Cy[iaz][None, :], model.Df[iaz][None, :]
    N = n + 2 + nw
    A = np.zeros((N, N))
    A[:n, :n] = model.A
    A[:n, n:n + 2] = model.Bf
    A[n:n + 2, n:n + 2] = -wa * np.eye(2)
    A[n + 2:, :n] = Bw @ Caz
    A[n + 2:, n:n + 2] = Bw @ Daz
    A[n + 2:, n + 2:] = Aw
    B = np.zeros((N, 2))
    B[n:n + 2] = wa * np.eye(2)
    Bz = np.zeros((N, tm.N_ROAD))
    Bv = np.zeros((N, tm.N_ROAD))
    Bz[:n], Bv[:n] = model.Bz, model.Bv
    Bz[n + 2:], Bv[n + 2:] = Bw @ model.Dz[iaz][None, :], Bw @ model.Dv[iaz][None, :]
    return AugmentedPlant(A=A, B=B, Bz=Bz, Bv=Bv, n=n, nw=nw)


def lqr_design(p: Mapping[str, float], model: Optional["tm.TruckModel"] = None) -> LinearLaw:
    """State-feedback gain on the augmented model [x, f, x_w] (module docstring; augmented_plant)."""
    m = design_model(model)
    if m.suspension != "conventional" or m.n_states != 2 * tm.N_Q:
        raise ControlError("the lqr law is designed on the conventional-mount model (its state is TruckCab's "
                           "outputs); use suspension = conventional")
    Aw, Bw, Cw, Dw = weighting_ss()
    plant = augmented_plant(m, p["actuator_bandwidth"], Aw, Bw)
    A, B, n, N = plant.A, plant.B, plant.n, plant.A.shape[0]
    iaz = m.output_index("seat_az")
    Caz, Daz = m.Cy[iaz][None, :], m.Df[iaz][None, :]
    # performance outputs: a_w / a_ref, y_j / y_ref
    Cz = np.zeros((3, N))
    Cz[0, :n] = (Dw @ Caz)[0]
    Cz[0, n:n + 2] = (Dw @ Daz)[0]
    Cz[0, n + 2:] = Cw[0]
    for j, mount in enumerate(MOUNTS):
        Cz[1 + j, :n] = m.Cy[m.output_index(f"cab_defl_{mount}")] / p["lqr_defl_ref"]
    Q = Cz.T @ Cz
    R = np.eye(2) / p["lqr_force_ref"] ** 2
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    Ky = np.zeros((2, len(INPUTS)))
    Ky[:, I_STATE] = -K[:, :n]
    # the filter's input: the design model's seat_az row Caz x + Daz f (what the augmented plant assumes)
    # from the state measurements and the controller's own force, not the measured seat_az input: that has
    # direct feedthrough from the force, so its value would depend on the host's coupling order
    Wy, Wf = np.zeros((1, len(INPUTS))), np.zeros((1, 2))
    Wy[0, I_STATE], Wf[0] = Caz[0], Daz[0]
    return LinearLaw(Ky=Ky, Kf=-K[:, n:n + 2], Kw=-K[:, n + 2:], Aw=Aw, Bw=Bw, Wy=Wy, Wf=Wf,
                     A_design=A - B @ K)


def linear_law(law: str, p: Mapping[str, float], model: Optional["tm.TruckModel"] = None) -> LinearLaw:
    """The law as matrices (every law but semi-active is linear)."""
    if law == "lqr":
        return lqr_design(p, model)
    if law == "semi-active":
        raise ControlError("semi-active is not a linear law")
    Ky = np.zeros((2, len(INPUTS)))
    for j in range(2):
        if law == "skyhook":
            Ky[j, I_CAB_V[j]] = -p["c_sky"]
        elif law == "groundhook":
            Ky[j, I_FRAME_V[j]] = p["c_gnd"]
    return LinearLaw(Ky=Ky, Kf=np.zeros((2, 2)), Kw=np.zeros((2, 0)), Aw=np.zeros((0, 0)), Bw=np.zeros((0, 1)))


# ---------------------------------------------------------------------------
# The sampled controller
# ---------------------------------------------------------------------------


# Deflection rates below this (m/s) are no motion: the semi-active damper stays at c_min.  From
# rest the rate and the skyhook force are rounding (1e-19 .. 1e-12); c = -f_sky/rate then took
# c_min or c_max by their signs, and the valve's lag kept that choice for tens of ms, so two hosts
# whose measurements differed by an ulp gave runs 5e-5 apart.  A real valve cannot act on 1e-9 m/s.
RATE_RESOLUTION = 1e-9


def semi_active_coefficient(f_sky: np.ndarray, rate: np.ndarray, c_min: float, c_max: float) -> np.ndarray:
    """Damping coefficient (N.s/m) that best gives the skyhook force f_sky (N) with a
    damper force -c * rate (rate in m/s), c in [c_min, c_max]; shapes (2,).  |rate| <=
    RATE_RESOLUTION: c_min."""
    num = -f_sky * rate                       # > 0: skyhook asks for a dissipative force
    den = rate * rate
    c = np.divide(num, den, out=np.zeros_like(num), where=np.abs(rate) > RATE_RESOLUTION)
    return np.clip(c, c_min, c_max)


class Controller:
    """State and step of one controller.  ``outputs(y)`` gives the two forces for
    the measurements y (INPUTS order, (n_in,)); ``step(y, h)`` advances by h s
    with y held."""

    def __init__(self, law: str, params: Mapping[str, float], model: Optional["tm.TruckModel"] = None):
        self.law = law
        self.p = check_parameters(law, params)
        self.lin = None if law in ("semi-active", "passive") else linear_law(law, self.p, model)
        nw = 0 if self.lin is None else self.lin.Aw.shape[0]
        self.f = np.zeros(2)                  # actuator force (active laws), N
        self.c = np.full(2, self.p["c_min"])  # damping coefficient (semi-active), N.s/m
        self.xw = np.zeros(nw)                # weighting filter states
        self._disc = {}

    # -- the law ---------------------------------------------------------
    def command(self, y: np.ndarray) -> np.ndarray:
        """Saturated force command (active laws) or damping command (semi-active)."""
        p = self.p
        if self.law == "passive":
            return np.zeros(2)
        if self.law == "semi-active":
            f_sky = -p["c_sky"] * y[I_CAB_V]
            return semi_active_coefficient(f_sky, y[I_RATE], p["c_min"], p["c_max"])
        lin = self.lin
        f = lin.Ky @ y + lin.Kf @ self.f + lin.Kw @ self.xw
        return np.clip(f, -p["f_max"], p["f_max"])

    def outputs(self, y: np.ndarray) -> np.ndarray:
        """Actuator forces now, N (2,).  Semi-active: -c y' from the measured rate (feedthrough)."""
        if self.law == "passive":
            return np.zeros(2)
        if self.law == "semi-active":
            rate = np.where(np.isfinite(y[I_RATE]), y[I_RATE], 0.0)
            return np.clip(-self.c * rate, -self.p["f_max"], self.p["f_max"])
        return self.f.copy()

    def _matrices(self, h: float):
        key = round(h * 1e12)
        hit = self._disc.get(key)
        if hit is None:
            a = math.exp(-2 * math.pi * self.p["actuator_bandwidth"] * h)
            if self.lin is not None and self.lin.Aw.size:
                nw = self.lin.Aw.shape[0]
                M = np.zeros((nw + 1, nw + 1))
                M[:nw, :nw] = self.lin.Aw
                M[:nw, nw:] = self.lin.Bw
                E = scipy.linalg.expm(M * h)
                hit = (a, E[:nw, :nw], E[:nw, nw])
            else:
                hit = (a, None, None)
            if len(self._disc) > 64:
                self._disc.clear()
            self._disc[key] = hit
        return hit

    def step(self, y: np.ndarray, h: float) -> None:
        if self.law == "passive":
            return
        a, phi, gam = self._matrices(h)
        cmd = self.command(y)
        if self.law == "semi-active":
            self.c = a * self.c + (1 - a) * cmd
            return
        if phi is not None:
            self.xw = phi @ self.xw + gam * (self.lin.Wy[0] @ y + self.lin.Wf[0] @ self.f)
        self.f = a * self.f + (1 - a) * cmd

    def state(self) -> Dict[str, np.ndarray]:
        return {"f": self.f.copy(), "c": self.c.copy(), "xw": self.xw.copy()}

    def load(self, s: Mapping[str, np.ndarray]) -> None:
        self.f = np.array(s["f"], dtype=float)
        self.c = np.array(s["c"], dtype=float)
        self.xw = np.array(s["xw"], dtype=float)
