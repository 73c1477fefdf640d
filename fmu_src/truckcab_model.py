"""Planar ride model of a tractor-semitrailer with a suspended cab.

The one source of the equations: the FMU (`truckcab_fmu.py`) integrates them
in time, the harness (`harness/frequency.py`) evaluates them in frequency
(the paper's eq. (4)-(5)).  Pure numpy/scipy, no FMI imports.

Reading of the paper (see docs/model.md):

* x forward, z up, pitch positive nose-up.  A point (a, h) of a body (a ahead
  of, h above its CG) moves by dz = z + a*theta, dx = x - h*theta.
* 9 generalized coordinates q = [z_c, th_c, z_t, th_t, th_s, z_1, z_2, z_3, z_4]
  (cab heave/pitch, tractor heave/pitch, semitrailer pitch, axle heaves).
* The tractor CG runs at constant speed (x_t = 0).  The king pin moves with
  the fifth wheel (vertically and fore-aft).  The cab is held fore-aft by one
  of two structures (``cab_fore_aft``): its mount plane moves with the frame
  (mount_plane, the default) or its CG moves with the tractor's CG
  (tractor_cg).  These constraints give the semitrailer's heave and fore-aft
  motion and the cab's fore-aft motion, which carry kinetic energy and so
  enter the mass matrix (build_bodies); the seat's fore-aft acceleration is
  that of its point on the constrained cab.
* Motions are measured from static equilibrium; gravity drops out.

The model is *assembled* from bodies, points and elements by small-motion
kinematics: every matrix entry follows from the geometry table, none is typed.

State vector x = [q (9), dq/dt (9), w (internal mount states, 0 or 2)]:
the EIC and ECD mounts have one internal deflection each.
Inputs: road elevation u (4, m), road rate du/dt (4, m/s), actuator force
f (2, N) acting between cab and frame at the front and rear mounts
(positive pushes them apart).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

# ---------------------------------------------------------------------------
# Parameters: name, default, unit, description, bounds
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Param:
    """One model parameter (SI units).

    ``lower``/``upper`` bound the physically meaningful range; ``lower_open``
    says whether ``lower`` itself is excluded (e.g. a mass must be > 0).
    """

    name: str
    default: float
    unit: str
    description: str
    lower: Optional[float] = None
    lower_open: bool = False
    upper: Optional[float] = None

    def range_text(self) -> str:
        lo = "" if self.lower is None else (f"> {self.lower:g}" if self.lower_open else f">= {self.lower:g}")
        hi = "" if self.upper is None else f"<= {self.upper:g}"
        return " and ".join(t for t in (lo, hi) if t) or "any finite value"


def _positive(name, default, unit, description, lower, upper):
    """A quantity a truck has in [lower, upper] (lower > 0: a mass, an inertia, a spring)."""
    return Param(name, default, unit, description, lower=lower, upper=upper)


def _nonneg(name, default, unit, description, upper):
    return Param(name, default, unit, description, lower=0.0, upper=upper)


def _length(name, default, description):
    return Param(name, default, "m", description, lower=0.0, upper=50.0)


PARAMS: Tuple[Param, ...] = (
    # masses and inertias (Table 1)
    _positive("m_c", 950.0, "kg", "Cab mass", 50.0, 5e3),
    _positive("I_c", 800.0, "kg.m2", "Cab pitch moment of inertia about its CG", 10.0, 2e4),
    _positive("m_t", 3450.0, "kg", "Tractor (sprung) mass", 500.0, 3e4),
    _positive("I_t", 9500.0, "kg.m2", "Tractor pitch moment of inertia about its CG", 100.0, 3e5),
    _positive("m_s", 24800.0, "kg", "Semitrailer (sprung, loaded) mass", 500.0, 1e5),
    _positive("I_s", 200000.0, "kg.m2", "Semitrailer pitch moment of inertia about its CG", 1e3, 1e7),
    _positive("m1", 803.0, "kg", "Tractor front axle (wheel-axle assembly) mass", 20.0, 5e3),
    _positive("m2", 1503.0, "kg", "Tractor rear axle mass", 20.0, 5e3),
    _positive("m3", 1503.0, "kg", "Semitrailer first axle mass", 20.0, 5e3),
    _positive("m4", 1503.0, "kg", "Semitrailer second axle mass", 20.0, 5e3),
    # axle suspensions
    _positive("k1", 400e3, "N/m", "Tractor front axle suspension stiffness", 1e3, 1e8),
    _positive("k2", 700e3, "N/m", "Tractor rear axle suspension stiffness", 1e3, 1e8),
    _positive("k3", 1000e3, "N/m", "Semitrailer first axle suspension stiffness", 1e3, 1e8),
    _positive("k4", 1000e3, "N/m", "Semitrailer second axle suspension stiffness", 1e3, 1e8),
    _nonneg("c1", 33e3, "N.s/m", "Tractor front axle suspension damping", 1e7),
    _nonneg("c2", 58.3e3, "N.s/m", "Tractor rear axle suspension damping", 1e7),
    _nonneg("c3", 83.3e3, "N.s/m", "Semitrailer first axle suspension damping", 1e7),
    _nonneg("c4", 83.3e3, "N.s/m", "Semitrailer second axle suspension damping", 1e7),
    # tires
    _positive("kt1", 2000e3, "N/m", "Front tire vertical stiffness", 1e4, 1e8),
    _positive("kt2", 4000e3, "N/m", "Tractor rear tires vertical stiffness", 1e4, 1e8),
    _positive("kt3", 4000e3, "N/m", "Semitrailer first axle tires vertical stiffness", 1e4, 1e8),
    _positive("kt4", 4000e3, "N/m", "Semitrailer second axle tires vertical stiffness", 1e4, 1e8),
    _nonneg("ct1", 0.7e3, "N.s/m", "Front tire damping", 1e6),
    _nonneg("ct2", 1.2e3, "N.s/m", "Tractor rear tires damping", 1e6),
    _nonneg("ct3", 1.2e3, "N.s/m", "Semitrailer first axle tires damping", 1e6),
    _nonneg("ct4", 1.2e3, "N.s/m", "Semitrailer second axle tires damping", 1e6),
    # geometry (Table 1 as read in docs/model.md)
    _length("b1", 0.65, "Tractor CG to fifth wheel, behind"),
    _length("b2", 2.80, "Tractor CG to front axle, ahead"),
    _length("b3", 3.68, "Semitrailer CG to its first axle, behind"),
    _length("b4", 5.62, "Semitrailer CG to king pin, ahead"),
    _length("b5", 2.20, "Tractor CG to cab CG, ahead"),
    _length("b6", 0.70, "Cab CG to front cab mount, ahead"),
    _length("b7", 0.90, "Cab CG to rear cab mount, behind"),
    _length("b8", 0.85, "Tractor CG to tractor rear axle, behind"),
    _length("b9", 1.15, "Semitrailer axle spread (second axle behind the first)"),
    Param("h1", 0.30, "m", "Fifth wheel above tractor CG", lower=-10.0, upper=10.0),
    Param("h2", 1.00, "m", "Semitrailer CG above king pin", lower=-10.0, upper=10.0),
    Param("h3", 1.00, "m", "Cab CG above the cab-mount plane", lower=-10.0, upper=10.0),
    Param("h_mount", 1.00, "m", "Cab-mount plane above tractor CG (project choice)", lower=-10.0, upper=10.0),
    Param("seat_x", 0.0, "m", "Seat attachment point ahead of cab CG (project choice: at the CG)",
          lower=-10.0, upper=10.0),
    Param("seat_z", 0.0, "m", "Seat attachment point above cab CG (project choice: at the CG)",
          lower=-10.0, upper=10.0),
    # cab suspension (default: paper's conventional optimum, rho = 1e6, Table 3)
    _nonneg("k5", 116e3, "N/m", "Front cab mount spring stiffness (linear part k_l)", 1e8),
    _nonneg("k6", 69.6e3, "N/m", "Rear cab mount spring stiffness (linear part k_l)", 1e8),
    _nonneg("c5", 9.63e3, "N.s/m", "Front cab mount viscous damping", 1e7),
    _nonneg("c6", 5.8e3, "N.s/m", "Rear cab mount viscous damping", 1e7),
    _positive("k55", 1720e3, "N/m", "Front series spring of an EIC or ECD mount (unused when conventional)", 1e3, 1e12),
    _positive("k66", 1032e3, "N/m", "Rear series spring of an EIC or ECD mount (unused when conventional)", 1e3, 1e12),
    _nonneg("kq5", 0.0, "N/m2", "Front mount linear-square spring coefficient K_n, F = k5 y + kq5 y|y| (eq. 7)", 1e10),
    _nonneg("kq6", 0.0, "N/m2", "Rear mount linear-square spring coefficient K_n (eq. 7)", 1e10),
    _nonneg("kc5", 0.0, "N/m3", "Front mount linear-cube spring coefficient K_n, F = k5 y + kc5 y^3 (eq. 8)", 1e12),
    _nonneg("kc6", 0.0, "N/m3", "Rear mount linear-cube spring coefficient K_n (eq. 8)", 1e12),
    _nonneg("cn5", 0.0, "N.s2/m2", "Front mount square-law damper coefficient, F = cn5 v|v| (eq. 9)", 1e8),
    _nonneg("cn6", 0.0, "N.s2/m2", "Rear mount square-law damper coefficient (eq. 9)", 1e8),
    # operating point
    Param("speed", 80.0 / 3.6, "m/s", "Vehicle forward speed (sets the axle input delays)",
          lower=0.5, upper=50.0),
)

PARAM_BY_NAME: Dict[str, Param] = {p.name: p for p in PARAMS}
DEFAULTS: Dict[str, float] = {p.name: p.default for p in PARAMS}

SUSPENSION_TYPES = ("conventional", "eic", "ecd")

# Structural choices: string-valued parameters that change the kinematics (not numbers,
# so not in PARAMS/DEFAULTS).  A params dict may carry them; absent means the default.
# cab_fore_aft, how the cab is held fore-aft (docs/model.md, "Two structures"):
#   mount_plane: the cab's mount plane moves fore-aft with the frame at that plane,
#                x_c = x_t - h_mount th_t - h3 th_c (the cab swings on the frame's pitch);
#   tractor_cg:  the cab's CG moves fore-aft with the tractor's CG, x_c = x_t, no lever
#                through the mount plane.
STRUCTURES: Dict[str, Tuple[str, ...]] = {"cab_fore_aft": ("mount_plane", "tractor_cg")}
STRUCTURE_DEFAULTS: Dict[str, str] = {"cab_fore_aft": "mount_plane"}
STRUCTURE_DESCRIPTIONS: Dict[str, str] = {
    "cab_fore_aft": "How the cab is held fore-aft: mount_plane (the mount plane moves with the frame at "
                    "that plane, x_c = -h_mount th_t - h3 th_c) | tractor_cg (the cab CG moves with the "
                    "tractor CG, x_c = x_t)"}


def structure(params: Mapping, name: str = "cab_fore_aft") -> str:
    """The structural choice ``name`` in ``params`` (its default when absent)."""
    return params.get(name, STRUCTURE_DEFAULTS[name])


def check_structure(name: str, value) -> None:
    """Raise ParameterError unless ``value`` is one of the structural choice's values."""
    if value not in STRUCTURES[name]:
        raise ParameterError(f"{name} = {value!r} is not allowed: use one of {', '.join(STRUCTURES[name])}")

COORDINATES = ("z_c", "th_c", "z_t", "th_t", "th_s", "z_1", "z_2", "z_3", "z_4")
COORDINATE_LABELS = {
    "z_c": "cab bounce", "th_c": "cab pitch", "z_t": "tractor bounce",
    "th_t": "tractor pitch", "th_s": "trailer pitch", "z_1": "front axle hop",
    "z_2": "tractor rear axle hop", "z_3": "trailer axle 1 hop", "z_4": "trailer axle 2 hop",
}
N_Q = len(COORDINATES)
N_ROAD = 4
N_ACT = 2
MOUNTS = ("front", "rear")


class ParameterError(ValueError):
    """A parameter is outside its allowed range; the message names it."""


def check_ranges(params: Mapping[str, float]) -> None:
    """Raise ParameterError naming the first parameter outside its own range."""
    for name, value in params.items():
        if name in STRUCTURES:
            check_structure(name, value)
            continue
        spec = PARAM_BY_NAME.get(name)
        if spec is None:
            raise ParameterError(f"unknown parameter {name!r}")
        v = float(value)
        bad = not math.isfinite(v)
        if spec.lower is not None:
            bad |= v <= spec.lower if spec.lower_open else v < spec.lower
        if spec.upper is not None:
            bad |= v > spec.upper
        if bad:
            raise ParameterError(f"{name} = {v!r} {spec.unit} is out of range: must be {spec.range_text()}")


def check_combination(params: Mapping[str, float], suspension: str) -> None:
    """Raise ParameterError for a combination no mount can have (all parameters given)."""
    if suspension not in SUSPENSION_TYPES:
        raise ParameterError(
            f"suspension = {suspension!r} is not allowed: use one of {', '.join(SUSPENSION_TYPES)}")
    p = params
    for j, (k, c, kq, kc, cn) in enumerate((("k5", "c5", "kq5", "kc5", "cn5"), ("k6", "c6", "kq6", "kc6", "cn6"))):
        if p[k] == 0.0 and p[kq] == 0.0 and p[kc] == 0.0:
            raise ParameterError(f"{k} = 0 N/m leaves the {MOUNTS[j]} cab mount without a spring: "
                                 f"{k} must be > 0 unless {kq} or {kc} is > 0")
        if suspension != "conventional":
            if p[c] <= 0.0:
                raise ParameterError(f"{c} = {p[c]!r} N.s/m: an {suspension.upper()} mount needs a damper, "
                                     f"{c} must be > 0")
            if p[kq] or p[kc] or p[cn]:
                raise ParameterError(f"{kq}/{kc}/{cn} must be 0 for suspension = {suspension!r}: "
                                     "nonlinear laws apply to the conventional mount only")


def check_parameters(params: Mapping[str, float], suspension: str) -> None:
    """Ranges of the given overrides, then the combination with the defaults filled in."""
    check_ranges(params)
    check_combination({**DEFAULTS, **params}, suspension)


# ---------------------------------------------------------------------------
# Kinematics: bodies and points as rows over q
# ---------------------------------------------------------------------------


def _e(name: str) -> np.ndarray:
    row = np.zeros(N_Q)
    row[COORDINATES.index(name)] = 1.0
    return row


@dataclass
class Body:
    """Small-motion kinematics of a rigid body: rows mapping q to the CG's
    heave z, fore-aft x and pitch theta (each shape (9,))."""

    name: str
    mass: float
    inertia: float
    z: np.ndarray
    x: np.ndarray
    th: np.ndarray

    def point_z(self, a: float) -> np.ndarray:
        """Vertical displacement row of the point a ahead of the CG."""
        return self.z + a * self.th

    def point_x(self, h: float) -> np.ndarray:
        """Fore-aft displacement row of the point h above the CG."""
        return self.x - h * self.th


@dataclass
class Element:
    """Spring-damper between two points: deflection y = d @ q - e @ u."""

    name: str
    k: float
    c: float
    d: np.ndarray                    # (9,)
    e: np.ndarray = field(default_factory=lambda: np.zeros(N_ROAD))  # (4,)


def build_bodies(p: Mapping[str, float]) -> Dict[str, Body]:
    """The five bodies' kinematics, constraints included."""
    zero = np.zeros(N_Q)
    tractor = Body("tractor", p["m_t"], p["I_t"], _e("z_t"), zero.copy(), _e("th_t"))
    # king pin (b4 ahead, h2 below the trailer CG) follows the fifth wheel
    # (b1 behind, h1 above the tractor CG), vertically and fore-aft
    th_s = _e("th_s")
    fw_z = tractor.point_z(-p["b1"])
    fw_x = tractor.point_x(p["h1"])
    trailer = Body("semitrailer", p["m_s"], p["I_s"],
                   z=fw_z - p["b4"] * th_s, x=fw_x + (-p["h2"]) * th_s, th=th_s)
    th_c = _e("th_c")
    if structure(p) == "tractor_cg":
        # the cab's CG follows the tractor's CG fore-aft (x_c = x_t = 0): the cab carries no
        # fore-aft kinetic energy, and its seat's fore-aft motion is -seat_z th_c alone
        cab_x = tractor.x.copy()
    else:
        # the cab's mount plane (h3 below the cab CG) follows the frame fore-aft
        cab_x = tractor.point_x(p["h_mount"]) + (-p["h3"]) * th_c
    cab = Body("cab", p["m_c"], p["I_c"], z=_e("z_c"), x=cab_x, th=th_c)
    bodies = {"cab": cab, "tractor": tractor, "semitrailer": trailer}
    for i in range(1, 5):
        bodies[f"axle{i}"] = Body(f"axle{i}", p[f"m{i}"], 0.0, _e(f"z_{i}"), zero.copy(), zero.copy())
    return bodies


def axle_positions(p: Mapping[str, float]) -> np.ndarray:
    """Distance of each axle behind the front axle, m, shape (4,)."""
    kp_behind_front = p["b2"] + p["b1"] + p["b4"]
    return np.array([0.0, p["b2"] + p["b8"], kp_behind_front + p["b3"], kp_behind_front + p["b3"] + p["b9"]])


def axle_delays(p: Mapping[str, float]) -> np.ndarray:
    """Road input delay of each axle behind the front one (eq. (3)), s, shape (4,)."""
    return axle_positions(p) / p["speed"]


def build_elements(p: Mapping[str, float], bodies: Mapping[str, Body]) -> Tuple[List[Element], List[np.ndarray]]:
    """Axle suspensions and tires as elements, and the two cab-mount deflection rows.

    Cab-mount deflection y = cab point minus frame point directly below it.
    """
    t, s, cab = bodies["tractor"], bodies["semitrailer"], bodies["cab"]
    # body points above the axles: tractor front/rear, trailer first/second
    above = [t.point_z(p["b2"]), t.point_z(-p["b8"]),
             s.point_z(-p["b3"]), s.point_z(-p["b3"] - p["b9"])]
    elements = []
    for i in range(4):
        axle = bodies[f"axle{i + 1}"].z
        elements.append(Element(f"suspension{i + 1}", p[f"k{i + 1}"], p[f"c{i + 1}"], axle - above[i]))
        e = np.zeros(N_ROAD)
        e[i] = 1.0
        elements.append(Element(f"tire{i + 1}", p[f"kt{i + 1}"], p[f"ct{i + 1}"], axle.copy(), e))
    mount_rows = [cab.point_z(p["b6"]) - t.point_z(p["b5"] + p["b6"]),
                  cab.point_z(-p["b7"]) - t.point_z(p["b5"] - p["b7"])]
    return elements, mount_rows


def mass_matrix(bodies: Mapping[str, Body]) -> np.ndarray:
    """M from the kinetic energy of every body, heave, fore-aft and pitch. (9, 9), SI."""
    M = np.zeros((N_Q, N_Q))
    for b in bodies.values():
        M += b.mass * (np.outer(b.z, b.z) + np.outer(b.x, b.x)) + b.inertia * np.outer(b.th, b.th)
    return M


# ---------------------------------------------------------------------------
# The assembled linear model
# ---------------------------------------------------------------------------


@dataclass
class TruckModel:
    """Assembled model: second-order matrices and first-order state space.

    Second order (mounts excluded): M q'' + C q' + K q = Ku u + Cu u' - sum_j d_j F_j + sum_j d_j f_j
    First order: x' = A x + Bz u + Bv u' + Bf f  (+ G F_nl for nonlinear mounts)
    Outputs:     y  = Cy x + Dz u + Dv u' + Df f (+ Hy F_nl)
    """

    params: Dict[str, float]
    suspension: str
    M: np.ndarray                  # (9, 9) mass, kg / kg m2
    K: np.ndarray                  # (9, 9) stiffness without the cab mounts
    C: np.ndarray                  # (9, 9) damping without the cab mounts
    Ku: np.ndarray                 # (9, 4) road elevation -> generalized force
    Cu: np.ndarray                 # (9, 4) road rate -> generalized force
    mount_rows: np.ndarray         # (2, 9) cab-mount deflection rows d_j
    elements: List[Element]
    bodies: Dict[str, Body]
    A: np.ndarray                  # (n, n)
    Bz: np.ndarray                 # (n, 4)
    Bv: np.ndarray                 # (n, 4)
    Bf: np.ndarray                 # (n, 2)
    G: np.ndarray                  # (n, 2) nonlinear mount force -> x'
    mount_F: np.ndarray            # (2, n) linear mount force in terms of x
    output_names: Tuple[str, ...]
    Cy: np.ndarray
    Dz: np.ndarray
    Dv: np.ndarray
    Df: np.ndarray
    Hy: np.ndarray                 # (n_out, 2) nonlinear mount force -> outputs

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def nonlinear(self) -> bool:
        p = self.params
        return any(p[k] != 0.0 for k in ("kq5", "kq6", "kc5", "kc6", "cn5", "cn6"))

    @functools.cached_property
    def fastest_pole(self) -> float:
        """Largest |eigenvalue| of A, 1/s (sets the RK4 substep for nonlinear mounts)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A))))

    @property
    def K_total(self) -> np.ndarray:
        """Stiffness with conventional mount springs included (9, 9)."""
        k = np.array([self.params["k5"], self.params["k6"]])
        return self.K + self.mount_rows.T @ np.diag(k) @ self.mount_rows

    def output_index(self, name: str) -> int:
        return self.output_names.index(name)

    # -- nonlinear part ---------------------------------------------------
    def nonlinear_force(self, x: np.ndarray) -> np.ndarray:
        """Nonlinear mount force beyond the linear k y + c y', N, shape (2,) (or (2, m))."""
        p = self.params
        q, v = x[:N_Q], x[N_Q:2 * N_Q]
        y = self.mount_rows @ q
        yd = self.mount_rows @ v
        kq = np.array([p["kq5"], p["kq6"]])
        kc = np.array([p["kc5"], p["kc6"]])
        cn = np.array([p["cn5"], p["cn6"]])
        if y.ndim == 2:
            kq, kc, cn = kq[:, None], kc[:, None], cn[:, None]
        return kq * y * np.abs(y) + kc * y ** 3 + cn * yd * np.abs(yd)

    def derivative(self, x, u, ud, f) -> np.ndarray:
        """x' for state x (n,), road u, u' (4,), actuator f (2,)."""
        dx = self.A @ x + self.Bz @ u + self.Bv @ ud + self.Bf @ f
        if self.nonlinear:
            dx = dx + self.G @ self.nonlinear_force(x)
        return dx

    def outputs(self, x, u, ud, f) -> np.ndarray:
        """All outputs (see output_names) for state x and inputs."""
        y = self.Cy @ x + self.Dz @ u + self.Dv @ ud + self.Df @ f
        if self.nonlinear:
            y = y + self.Hy @ self.nonlinear_force(x)
        return y

    def energy(self, x: np.ndarray) -> float:
        """Kinetic plus elastic energy of a conventional-mount model, J."""
        q, v = x[:N_Q], x[N_Q:2 * N_Q]
        return 0.5 * v @ self.M @ v + 0.5 * q @ self.K_total @ q


OUTPUTS = (
    ("seat_az", "m/s2", "Vertical acceleration of the seat attachment point"),
    ("seat_ax", "m/s2", "Longitudinal (fore-aft) acceleration of the seat attachment point"),
    ("cab_defl_front", "m", "Front cab mount dynamic deflection y (cab minus frame, + = extended)"),
    ("cab_defl_rear", "m", "Rear cab mount dynamic deflection y (cab minus frame, + = extended)"),
    ("cab_defl_rate_front", "m/s", "Front cab mount deflection rate"),
    ("cab_defl_rate_rear", "m/s", "Rear cab mount deflection rate"),
    ("cab_z", "m", "Cab CG heave"),
    ("cab_pitch", "rad", "Cab pitch (+ nose-up)"),
    ("cab_x", "m", "Cab CG fore-aft displacement relative to the tractor CG's steady motion"),
    ("cab_az", "m/s2", "Cab CG vertical acceleration"),
    ("cab_pitch_acc", "rad/s2", "Cab pitch acceleration"),
    ("tractor_z", "m", "Tractor CG heave"),
    ("tractor_pitch", "rad", "Tractor pitch (+ nose-up)"),
    ("trailer_z", "m", "Semitrailer CG heave (follows the king pin)"),
    ("trailer_pitch", "rad", "Semitrailer pitch (+ nose-up)"),
    ("trailer_x", "m", "Semitrailer CG fore-aft displacement"),
    ("axle_z_1", "m", "Tractor front axle heave"),
    ("axle_z_2", "m", "Tractor rear axle heave"),
    ("axle_z_3", "m", "Semitrailer first axle heave"),
    ("axle_z_4", "m", "Semitrailer second axle heave"),
    ("tire_force_1", "N", "Dynamic tire force, front axle (+ = more compression)"),
    ("tire_force_2", "N", "Dynamic tire force, tractor rear axle"),
    ("tire_force_3", "N", "Dynamic tire force, semitrailer first axle"),
    ("tire_force_4", "N", "Dynamic tire force, semitrailer second axle"),
    ("mount_force_front", "N", "Passive force in the front cab mount (+ = tension, pulls cab down)"),
    ("mount_force_rear", "N", "Passive force in the rear cab mount (+ = tension, pulls cab down)"),
    # measurements for a cab controller (CabController.fmu): absolute velocities
    ("cab_vz_front", "m/s", "Absolute vertical velocity of the cab at the front mount"),
    ("cab_vz_rear", "m/s", "Absolute vertical velocity of the cab at the rear mount"),
    ("frame_vz_front", "m/s", "Absolute vertical velocity of the tractor frame below the front cab mount"),
    ("frame_vz_rear", "m/s", "Absolute vertical velocity of the tractor frame below the rear cab mount"),
    ("cab_vz", "m/s", "Cab CG vertical velocity"),
    ("cab_pitch_rate", "rad/s", "Cab pitch rate"),
    ("tractor_vz", "m/s", "Tractor CG vertical velocity"),
    ("tractor_pitch_rate", "rad/s", "Tractor pitch rate"),
    ("trailer_pitch_rate", "rad/s", "Semitrailer pitch rate"),
    ("axle_vz_1", "m/s", "Tractor front axle vertical velocity"),
    ("axle_vz_2", "m/s", "Tractor rear axle vertical velocity"),
    ("axle_vz_3", "m/s", "Semitrailer first axle vertical velocity"),
    ("axle_vz_4", "m/s", "Semitrailer second axle vertical velocity"),
    # the stroke: the mount deflection without the series spring's share (y - F_s/k_s)
    ("cab_stroke_front", "m", "Front cab mount stroke: EIC the conventional spring-damper pair's deflection, "
     "ECD the damper's stroke, conventional = cab_defl_front"),
    ("cab_stroke_rear", "m", "Rear cab mount stroke: EIC the conventional spring-damper pair's deflection, "
     "ECD the damper's stroke, conventional = cab_defl_rear"),
)
OUTPUT_NAMES = tuple(o[0] for o in OUTPUTS)
STROKE_OUTPUTS = ("cab_stroke_front", "cab_stroke_rear")
# the outputs equal to q and dq/dt, in COORDINATES order: the full state of a
# conventional-mount model, for state feedback (CabController's lqr law)
STATE_OUTPUTS = ("cab_z", "cab_pitch", "tractor_z", "tractor_pitch", "trailer_pitch",
                 "axle_z_1", "axle_z_2", "axle_z_3", "axle_z_4",
                 "cab_vz", "cab_pitch_rate", "tractor_vz", "tractor_pitch_rate", "trailer_pitch_rate",
                 "axle_vz_1", "axle_vz_2", "axle_vz_3", "axle_vz_4")


def state_count(suspension: str) -> int:
    """Length of the state vector: q and q' (2 N_Q), plus one internal state per mount
    for EIC and ECD (the series spring's end)."""
    return 2 * N_Q + (0 if suspension == "conventional" else 2)


def build_model(params: Optional[Mapping[str, float]] = None, suspension: str = "conventional",
                check: bool = True) -> TruckModel:
    """Assemble the model for parameter overrides ``params`` (SI) and a cab suspension type."""
    p = {**DEFAULTS, **(params or {})}
    if check:
        check_parameters(p, suspension)
    bodies = build_bodies(p)
    elements, mount_rows = build_elements(p, bodies)
    D = np.array(mount_rows)                                  # (2, 9)
    M = mass_matrix(bodies)
    # sum over elements of k d d^T etc., as products of the stacked rows
    Ed = np.array([el.d for el in elements])                  # (n_el, 9)
    Ee = np.array([el.e for el in elements])                  # (n_el, 4)
    ke = np.array([el.k for el in elements])[:, None]
    ce = np.array([el.c for el in elements])[:, None]
    K, C = Ed.T @ (ke * Ed), Ed.T @ (ce * Ed)
    Ku, Cu = Ed.T @ (ke * Ee), Ed.T @ (ce * Ee)

    k = np.array([p["k5"], p["k6"]])
    c = np.array([p["c5"], p["c6"]])
    ks = np.array([p["k55"], p["k66"]])
    n = state_count(suspension)
    nw = n - 2 * N_Q
    iq, iv, iw = slice(0, N_Q), slice(N_Q, 2 * N_Q), slice(2 * N_Q, n)

    # mount force F_j = Fx[j] @ x; internal states w_j' = Wx[j] @ x
    Fx = np.zeros((2, n))
    Wx = np.zeros((nw, n))
    for j in range(2):
        if suspension == "conventional":           # F = k y + c y'
            Fx[j, iq] = k[j] * D[j]
            Fx[j, iv] = c[j] * D[j]
        elif suspension == "eic":                  # F = ks (y - w) = k w + c w'
            Fx[j, iq] = ks[j] * D[j]
            Fx[j, 2 * N_Q + j] = -ks[j]
            Wx[j] = Fx[j] / c[j]
            Wx[j, 2 * N_Q + j] -= k[j] / c[j]
        else:                                      # ECD: F = k y + ks (y - w), c w' = ks (y - w)
            Fx[j, iq] = (k[j] + ks[j]) * D[j]
            Fx[j, 2 * N_Q + j] = -ks[j]
            Wx[j, iq] = ks[j] / c[j] * D[j]
            Wx[j, 2 * N_Q + j] = -ks[j] / c[j]

    Minv = np.linalg.inv(M)
    A = np.zeros((n, n))
    A[iq, iv] = np.eye(N_Q)
    A[iv, iq] = -Minv @ K
    A[iv, iv] = -Minv @ C
    A[iv] -= Minv @ D.T @ Fx
    A[iw] = Wx
    Bz = np.zeros((n, N_ROAD)); Bz[iv] = Minv @ Ku
    Bv = np.zeros((n, N_ROAD)); Bv[iv] = Minv @ Cu
    Bf = np.zeros((n, N_ACT)); Bf[iv] = Minv @ D.T
    G = -Bf.copy()                                 # nonlinear mount force acts like -f

    # ---- outputs -------------------------------------------------------
    cab, tr, st = bodies["cab"], bodies["tractor"], bodies["semitrailer"]
    seat_z_row = cab.point_z(p["seat_x"])
    seat_x_row = cab.point_x(p["seat_z"])
    n_out = len(OUTPUTS)
    Cy = np.zeros((n_out, n)); Dz = np.zeros((n_out, N_ROAD))
    Dv = np.zeros((n_out, N_ROAD)); Df = np.zeros((n_out, N_ACT)); Hy = np.zeros((n_out, 2))
    idx = {name: i for i, name in enumerate(OUTPUT_NAMES)}

    def disp(name, row):
        Cy[idx[name], iq] = row

    def rate(name, row):
        Cy[idx[name], iv] = row

    def acc(name, row):                            # row @ q'' = row @ (x' rows of q')
        Cy[idx[name]] = row @ A[iv]
        Dz[idx[name]] = row @ Bz[iv]
        Dv[idx[name]] = row @ Bv[iv]
        Df[idx[name]] = row @ Bf[iv]
        Hy[idx[name]] = row @ G[iv]

    acc("seat_az", seat_z_row)
    acc("seat_ax", seat_x_row)
    acc("cab_az", cab.z)
    acc("cab_pitch_acc", cab.th)
    for j, m in enumerate(MOUNTS):
        disp(f"cab_defl_{m}", D[j])
        rate(f"cab_defl_rate_{m}", D[j])
        if suspension == "conventional":
            disp(f"cab_stroke_{m}", D[j])
        else:                                      # the internal state w = y - F_s/k_s
            Cy[idx[f"cab_stroke_{m}"], 2 * N_Q + j] = 1.0
        Cy[idx[f"mount_force_{m}"]] = Fx[j]
        Hy[idx[f"mount_force_{m}"], j] = 1.0
    for j, m in enumerate(MOUNTS):
        a = p["b6"] if j == 0 else -p["b7"]
        rate(f"cab_vz_{m}", cab.point_z(a))
        rate(f"frame_vz_{m}", tr.point_z(p["b5"] + a))
    rate("cab_vz", cab.z); rate("cab_pitch_rate", cab.th)
    rate("tractor_vz", tr.z); rate("tractor_pitch_rate", tr.th); rate("trailer_pitch_rate", st.th)
    for i in range(4):
        rate(f"axle_vz_{i + 1}", bodies[f"axle{i + 1}"].z)
    disp("cab_z", cab.z); disp("cab_pitch", cab.th); disp("cab_x", cab.x)
    disp("tractor_z", tr.z); disp("tractor_pitch", tr.th)
    disp("trailer_z", st.z); disp("trailer_pitch", st.th); disp("trailer_x", st.x)
    tires = [el for el in elements if el.name.startswith("tire")]
    for i in range(4):
        disp(f"axle_z_{i + 1}", bodies[f"axle{i + 1}"].z)
        # road pushes up: F = kt (u - z) + ct (u' - z')
        t = tires[i]
        Cy[idx[f"tire_force_{i + 1}"], iq] = -t.k * t.d
        Cy[idx[f"tire_force_{i + 1}"], iv] = -t.c * t.d
        Dz[idx[f"tire_force_{i + 1}"], i] = t.k
        Dv[idx[f"tire_force_{i + 1}"], i] = t.c

    return TruckModel(params=p, suspension=suspension, M=M, K=K, C=C, Ku=Ku, Cu=Cu,
                      mount_rows=D, elements=elements, bodies=bodies, A=A, Bz=Bz, Bv=Bv, Bf=Bf, G=G,
                      mount_F=Fx, output_names=OUTPUT_NAMES, Cy=Cy, Dz=Dz, Dv=Dv, Df=Df, Hy=Hy)


# ---------------------------------------------------------------------------
# Modes
# ---------------------------------------------------------------------------


@dataclass
class Mode:
    frequency_hz: float       # undamped: sqrt(eig(K, M)); damped: |lambda| / 2 pi
    damping_ratio: float
    label: str                # dominant motion by kinetic-energy share
    energy_share: float       # that motion's share of the mode's kinetic energy


_BODY_WORDS = {"cab": "cab", "tractor": "tractor", "semitrailer": "trailer",
               "axle1": "front axle", "axle2": "tractor rear axle",
               "axle3": "trailer axle 1", "axle4": "trailer axle 2"}


def motion_energies(model: "TruckModel", shape: np.ndarray) -> Dict[str, float]:
    """Kinetic energy share of each body motion (bounce, pitch) in a mode
    shape (9,), summing to 1.  Axle heave is called 'hop'."""
    e = {}
    for key, b in model.bodies.items():
        word = _BODY_WORDS[key]
        if key.startswith("axle"):
            e[f"{word} hop"] = b.mass * abs(b.z @ shape) ** 2
            continue
        # the cab's and trailer's fore-aft motions are kinematic consequences
        # of pitch (mount plane and king pin below the CG): count them as pitch
        e[f"{word} bounce"] = b.mass * abs(b.z @ shape) ** 2
        e[f"{word} pitch"] = b.inertia * abs(b.th @ shape) ** 2 + b.mass * abs(b.x @ shape) ** 2
    total = sum(e.values())
    return {k: v / total for k, v in e.items()}


def _label(model: "TruckModel", shape: np.ndarray) -> Tuple[str, float]:
    e = motion_energies(model, shape)
    name = max(e, key=e.get)
    return name, e[name]


def undamped_modes(model: TruckModel) -> List[Mode]:
    """Natural frequencies with every damper removed (tires and springs kept),
    conventional mount springs included.  Sorted by frequency."""
    import scipy.linalg                  # here, not at module import: the FMU's startup (issue 18)
    w2, phi = scipy.linalg.eigh(model.K_total, model.M)
    modes = []
    for i in np.argsort(w2):
        label, share = _label(model, phi[:, i])
        modes.append(Mode(math.sqrt(max(w2[i], 0.0)) / (2 * math.pi), 0.0, label, share))
    return modes


def damped_modes(model: TruckModel) -> List[Mode]:
    """Modes of A: natural frequency |lambda|/2pi, damping ratio -Re(lambda)/|lambda|.
    Oscillatory pairs are reported once; real poles (internal mount states,
    over-damped motions) with frequency |lambda|/2pi and ratio 1."""
    lam, vec = np.linalg.eig(model.A)
    modes = []
    for i in np.argsort(np.abs(lam)):
        if lam[i].imag < -1e-9:
            continue
        shape = vec[:N_Q, i]
        if np.linalg.norm(shape) < 1e-12:          # a pure internal-state pole
            label, share = "cab mount internal", 1.0
        else:
            label, share = _label(model, shape)
        wn = abs(lam[i])
        modes.append(Mode(wn / (2 * math.pi), float(-lam[i].real / wn) if wn > 0 else 1.0, label, share))
    return modes


# ---------------------------------------------------------------------------
# Time integration
# ---------------------------------------------------------------------------


def augmented_matrix(model: TruckModel) -> np.ndarray:
    """Aa (n + 10, n + 10) of the autonomous system [x, u, v, f]: x' = A x + Bz u + Bv v + Bf f, u' = v."""
    n = model.n_states
    na = n + 2 * N_ROAD + N_ACT
    Aa = np.zeros((na, na))
    Aa[:n, :n] = model.A
    Aa[:n, n:n + N_ROAD] = model.Bz
    Aa[:n, n + N_ROAD:n + 2 * N_ROAD] = model.Bv
    Aa[:n, n + 2 * N_ROAD:] = model.Bf
    Aa[n:n + N_ROAD, n + N_ROAD:n + 2 * N_ROAD] = np.eye(N_ROAD)   # u' = v
    return Aa


def step_norm(Ah: np.ndarray) -> float:
    """||Aa h||_1 of the augmented matrix Aa h (largest column sum): above DD_EXPM_NORM the step is
    stiff (its exponential double-double, and the Python engine sums its products in the native
    core's order, truckcab_stepping.sum_rows)."""
    return float(np.abs(Ah).sum(axis=0).max())


def step_matrices(model: TruckModel, h: float, expm=None) -> Tuple[np.ndarray, np.ndarray]:
    """Exact discretization over a step h for inputs linear in time.

    Over [t, t+h] the road is u(t+s) = u0 + v0 s with rate v0 and the
    actuator force f0 is held.  Returns Phi (n, n) and Gamma (n, 10) with
    x(t+h) = Phi x(t) + Gamma [u0; v0; f0].  One matrix exponential of the
    augmented autonomous system [x, u, v, f]: double-double when stiff, else ``expm``
    (a function of the matrix; None: scipy.linalg.expm).
    """
    n = model.n_states
    Ah = augmented_matrix(model) * h
    norm = step_norm(Ah)
    if norm > MAX_EXPM_NORM:
        raise StepTooLong(f"the step h = {h!r} s is too long for these parameters: |Aa h|_1 = {norm:.3g} > "
                          f"{MAX_EXPM_NORM:g}, where its exponential cannot be computed to double precision; "
                          f"use steps <= {h * MAX_EXPM_NORM / norm:.3g} s")
    if norm > DD_EXPM_NORM:
        E = expm_double_double(Ah)
    elif expm is not None:
        E = expm(Ah)
    else:
        import scipy.linalg              # here, not at module import: the FMU's startup (issue 18)
        E = scipy.linalg.expm(Ah)
    return E[:n, :n].copy(), E[:n, n:].copy()


# ---------------------------------------------------------------------------
# The exponential of a stiff step in double-double arithmetic (issue 27)
# ---------------------------------------------------------------------------
#
# Scaling and squaring in double loses about eps ||Aa h||_1 of the slow modes (the rounding of
# the scaled Pade approximant, carried through s squarings): 1e-9 .. 5e-8 of the outputs' peak on
# the stiff parameter sets (poles up to 4e10 rad/s, ||Aa h||_1 up to 5e9).  Above DD_EXPM_NORM the
# exponential is computed in double-double (a value is hi + lo, ~32 digits): a Taylor polynomial
# of degree 30 of Aa h / 2^s with ||Aa h / 2^s||_1 <= 1 (truncation 1/31! = 1.2e-34), then s
# squarings, rounded to double at the end.  Written by hand: numpy and scipy have no extended
# exponential (longdouble is 80-bit at best and gained 5x); fmu_src/native/tc_model.c's
# tc_expm_dd is the same algorithm in the same operation order.  Below the threshold scipy's
# expm is kept: the default sets (||Aa h||_1 <= 164 at h = 1e-2) stay bit for bit.

DD_EXPM_NORM = 1e3
# above this even the double-double exponential loses double precision (its ~1e-32 relative
# rounding times ||Aa h||_1): such a step is refused (a 1e300 s step gave garbage velocities)
MAX_EXPM_NORM = 1e15


class StepTooLong(ValueError):
    """tm.step_matrices: the step is too long for its exponential to be computed (message: the step,
    the norm and the longest step that can be taken)."""

DD_TAYLOR_DEGREE = 30
_DD_SPLIT = 134217729.0                   # 2^27 + 1: Dekker's split of a double into two halves


def _two_prod(a, b):
    """p = fl(a b) and the exact error a b - p (Dekker, elementwise)."""
    p = a * b
    t = _DD_SPLIT * a
    ah = t - (t - a)
    al = a - ah
    t = _DD_SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def _two_sum(a, b):
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _fast_two_sum(a, b):
    s = a + b
    return s, b - (s - a)


def _dd_add(ah, al, bh, bl):
    s, e = _two_sum(ah, bh)
    t, f = _two_sum(al, bl)
    s, e = _fast_two_sum(s, e + t)
    return _fast_two_sum(s, e + f)


def _dd_matmul(Ah, Al, Bh, Bl):
    """(Ah + Al)(Bh + Bl) in double-double, (n, n) each.  The n products of each entry are summed
    pairwise ([0 + 1, 2 + 3, ...], the odd last one carried, until one is left): vectorized here,
    the same order in tc_model.c's loops."""
    ah, al, bh, bl = Ah[:, :, None], Al[:, :, None], Bh[None, :, :], Bl[None, :, :]   # (i, k, j)
    p, e = _two_prod(ah, bh)
    Sh, Sl = _fast_two_sum(p, e + (ah * bl + al * bh))
    while Sh.shape[1] > 1:
        m = Sh.shape[1] // 2
        h2, l2 = _dd_add(Sh[:, 0:2 * m:2], Sl[:, 0:2 * m:2], Sh[:, 1:2 * m:2], Sl[:, 1:2 * m:2])
        if Sh.shape[1] % 2:
            h2, l2 = np.concatenate((h2, Sh[:, -1:]), axis=1), np.concatenate((l2, Sl[:, -1:]), axis=1)
        Sh, Sl = h2, l2
    return Sh[:, 0], Sl[:, 0]


def expm_double_double(A: np.ndarray) -> np.ndarray:
    """exp(A) of a square A (n, n) in double-double, rounded to double (section comment)."""
    n = A.shape[0]
    norm = float(np.abs(A).sum(axis=0).max())
    s = max(0, math.frexp(norm)[1]) if norm > 0 else 0       # ||A||_1 < 2^s
    As = A * 2.0 ** -s                                       # exact
    zero, eye = np.zeros((n, n)), np.eye(n)
    Xh, Xl = eye.copy(), zero.copy()
    for k in range(DD_TAYLOR_DEGREE, 0, -1):                 # Horner: X = I + As X / k
        Ph, Pl = _dd_matmul(As, zero, Xh, Xl)
        q1 = Ph / k                                          # (Ph + Pl) / k in double-double
        p1, p2 = _two_prod(q1, np.full((n, n), float(k)))
        r, e = _two_sum(Ph, -p1)
        q2 = (r + ((e - p2) + Pl)) / k
        q1, q2 = _fast_two_sum(q1, q2)
        Xh, Xl = _dd_add(eye, zero, q1, q2)
    for _ in range(s):
        Xh, Xl = _dd_matmul(Xh, Xl, Xh, Xl)
    return Xh + Xl


def rk4_substeps(model: TruckModel, h: float, h_max: float = 1e-3) -> int:
    """Number of RK4 substeps for a step h: at most h_max long and short
    enough that |lambda| h_sub <= 0.2 for the fastest linear pole."""
    return max(1, int(math.ceil(h / min(h_max, 0.2 / model.fastest_pole))))


def rk4_step(model: TruckModel, x, u0, v0, f0, h: float, nsub: int) -> np.ndarray:
    """Classical RK4 over [0, h] in nsub substeps with the road u0 + v0 s."""
    hs = h / nsub
    for i in range(nsub):
        s = i * hs
        k1 = model.derivative(x, u0 + v0 * s, v0, f0)
        k2 = model.derivative(x + 0.5 * hs * k1, u0 + v0 * (s + 0.5 * hs), v0, f0)
        k3 = model.derivative(x + 0.5 * hs * k2, u0 + v0 * (s + 0.5 * hs), v0, f0)
        k4 = model.derivative(x + hs * k3, u0 + v0 * (s + hs), v0, f0)
        x = x + hs / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


# ---------------------------------------------------------------------------
# Frequency response (the paper's eq. (4))
# ---------------------------------------------------------------------------


MODAL_COND_LIMIT = 1e8      # eigenvector matrix condition number above which A counts as near-defective


@dataclass
class Modal:
    """Eigen-decomposition A = V diag(lam) V^-1 with the inputs in modal coordinates.

    lam: (n,) poles, 1/s; V: (n, n); VinvB: (n, 8) = V^-1 [Bz | Bv];
    cond: 1-norm condition number of V; ok: cond <= MODAL_COND_LIMIT (otherwise A is
    defective or nearly so: repeated poles with too few eigenvectors, e.g. a free cab or a
    critically damped pair, and modal sums lose accuracy)."""

    lam: np.ndarray
    V: np.ndarray
    VinvB: np.ndarray
    cond: float
    ok: bool


def modal_decomposition(model: TruckModel) -> Modal:
    """One eig of A per model (cached on the model)."""
    hit = model.__dict__.get("_modal")
    if hit is not None:
        return hit
    lam, V = np.linalg.eig(model.A)
    try:
        Vinv = np.linalg.inv(V)
        cond = float(np.linalg.norm(V, 1) * np.linalg.norm(Vinv, 1))
    except np.linalg.LinAlgError:
        Vinv, cond = np.full_like(V, np.nan), math.inf
    ok = bool(math.isfinite(cond) and cond <= MODAL_COND_LIMIT)
    out = Modal(lam, V, Vinv @ np.hstack((model.Bz, model.Bv)), cond, ok)
    model.__dict__["_modal"] = out
    return out


def _rows_matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for a tall a (nf, k) and a small b (k, m), as k multiply-adds of columns.

    Not BLAS: on a busy machine OpenBLAS's threaded zgemm for these shapes took up to
    4 ms per call (measured, OpenBLAS 0.3.31, 2 cores under load) against ~0.1 ms here."""
    out = a[:, 0, None] * b[0]
    for k in range(1, a.shape[1]):
        out += a[:, k, None] * b[k]
    return out


def frequency_response(model: TruckModel, f_hz: np.ndarray, outputs: Optional[Sequence[str]] = None,
                       method: str = "auto") -> np.ndarray:
    """Complex response of outputs to the front road elevation q1, with the
    rear axles fed q1 delayed per eq. (3).  Linear model only (nonlinear
    terms are ignored).

    f_hz: (nf,) Hz.  Returns H (n_out, nf): output amplitude per m of road.
    method: "modal" sums the modes in closed form,
    H(s) = C V diag(1/(s - lam)) V^-1 (Bz + s Bv) e(s) + (Dz + s Dv) e(s), one eig for all
    frequencies; "solve" solves (s I - A) X = (Bz + s Bv) e(s) at every frequency (batched);
    "auto" takes the modal sum unless A is defective or nearly so (Modal.ok).
    """
    if method not in ("auto", "modal", "solve"):
        raise ValueError(f"method = {method!r}: use 'auto', 'modal' or 'solve'")
    f_hz = np.atleast_1d(np.asarray(f_hz, dtype=float))
    names = list(outputs) if outputs is not None else list(model.output_names)
    rows = [model.output_index(nm) for nm in names]
    Cy, Dz, Dv = model.Cy[rows], model.Dz[rows], model.Dv[rows]
    s = 2j * np.pi * f_hz                                   # (nf,)
    delay = np.exp(-np.outer(s, axle_delays(model.params)))  # (nf, 4)
    if method != "solve":
        md = modal_decomposition(model)
        if md.ok or method == "modal":
            Es = np.hstack((delay, s[:, None] * delay))           # (nf, 8): [e, s e]
            Q = _rows_matmul(Es, md.VinvB.T) / (s[:, None] - md.lam[None, :])   # modal coordinates (nf, n)
            H = _rows_matmul(Q, (Cy @ md.V).T) + _rows_matmul(Es, np.hstack((Dz, Dv)).T)   # (nf, n_out)
            return H.T
    n = model.n_states
    # (s I - A) X = (Bz + s Bv) e, solved for all frequencies at once
    lhs = s[:, None, None] * np.eye(n)[None] - model.A[None]
    rhs = np.einsum("nk,fk->fn", model.Bz, delay) + s[:, None] * np.einsum("nk,fk->fn", model.Bv, delay)
    X = np.linalg.solve(lhs, rhs[..., None])[..., 0]          # (nf, n)
    H = X @ Cy.T + (delay @ Dz.T) + s[:, None] * (delay @ Dv.T)  # (nf, n_out)
    return H.T
