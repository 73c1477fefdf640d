"""TruckCab: FMI 2.0 co-simulation facade over truckcab_model.

Only the FMI view lives here: which variables exist, what a step does with
them.  The equations are in truckcab_model.py, the FMI plumbing in
fmi_plumbing.py, the single-road delay line in road_input.py.
"""
from __future__ import annotations

import functools
import math
from collections import OrderedDict

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability

import truckcab_model as tm
from fmi_plumbing import GuardedSlave, InputError
from road_input import FrontHistory, pieces

IN = Fmi2Causality.input
OUT = Fmi2Causality.output
PAR = Fmi2Causality.parameter

ROAD_Z = [f"road_z_{i}" for i in range(1, 5)]
ROAD_V = [f"road_v_{i}" for i in range(1, 5)]
ACTUATORS = ["cab_force_front", "cab_force_rear"]
AXLE_NAMES = ["tractor front axle", "tractor rear axle", "semitrailer first axle", "semitrailer second axle"]
MAX_SUBSTEP_DEFAULT = 1e-3


@functools.lru_cache(maxsize=None)
def _output_dependencies():
    """Inputs with direct feedthrough to each output, from the model's own
    D matrices (union over the suspension types)."""
    deps = {name: set() for name in tm.OUTPUT_NAMES}
    for sus in tm.SUSPENSION_TYPES:
        m = tm.build_model(suspension=sus)
        for i, name in enumerate(tm.OUTPUT_NAMES):
            for j in range(4):
                if abs(m.Dz[i, j]) > 0 or abs(m.Dv[i, j]) > 0:
                    deps[name] |= {ROAD_Z[j], ROAD_V[j]}
            for j in range(2):
                if abs(m.Df[i, j]) > 1e-12 * np.abs(m.Df).max():
                    deps[name].add(ACTUATORS[j])
    order = ROAD_Z + ROAD_V + ACTUATORS
    return {k: sorted(v, key=order.index) for k, v in deps.items()}


class TruckCab(GuardedSlave):
    """Tractor-semitrailer with a suspended cab (9 DOF, planar)."""

    author = "TruckCab developers"
    description = ("Planar ride model of a tractor-semitrailer with a suspended cab: 9 DOF, "
                   "conventional/EIC/ECD cab mounts, nonlinear springs and square-law dampers")
    version = "0.1.0"
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.params = dict(tm.DEFAULTS)
        self.suspension = "conventional"
        self.road_front_only = False
        self.max_substep = MAX_SUBSTEP_DEFAULT
        self.u = np.zeros(4)          # road elevation inputs, m
        self.v = np.zeros(4)          # road rate inputs, m/s
        self.f = np.zeros(2)          # actuator forces, N
        self.t = 0.0
        self.x = None                 # state, built at initialization
        self.s_out = 0.0              # time since the inputs were applied, for outputs
        self.history = FrontHistory()
        self._model = None
        self._disc = OrderedDict()
        self._y = None
        self._register()

    # -- variables ---------------------------------------------------------
    def _register(self):
        for i in range(4):
            self.add_real(ROAD_Z[i], self._getter(self.u, i), self._setter(self.u, i), causality=IN, unit="m",
                          start=0.0, description=f"Road elevation under the {AXLE_NAMES[i]} "
                          "(from static equilibrium)")
        for i in range(4):
            self.add_real(ROAD_V[i], self._getter(self.v, i), self._setter(self.v, i), causality=IN, unit="m/s",
                          start=0.0, description=f"Road vertical rate under the {AXLE_NAMES[i]}; the road is "
                          f"taken as {ROAD_Z[i]} + {ROAD_V[i]} * (time since the step began) over each step")
        for i, m in enumerate(tm.MOUNTS):
            self.add_real(ACTUATORS[i], self._getter(self.f, i), self._setter(self.f, i), causality=IN, unit="N",
                          start=0.0, description=f"Actuator force between cab and frame at the {m} mount "
                          "(+ pushes them apart), held over a step")
        deps = _output_dependencies()
        for k, (name, unit, desc) in enumerate(tm.OUTPUTS):
            self.add_real(name, self._output(k), causality=OUT, unit=unit, description=desc,
                          depends_on=deps[name])
        self.add_string("suspension", lambda: self.suspension, self._set_attr("suspension"),
                        description="Cab suspension type: conventional | eic (elastically isolated "
                        "conventional) | ecd (elastically connected damper)")
        self.add_boolean("road_front_only", lambda: self.road_front_only, self._set_attr("road_front_only"),
                         description="If true only road_z_1/road_v_1 are read; the other axles get them "
                         "delayed by distance/speed (eq. 3)")
        self.add_real("max_substep", lambda: self.max_substep, self._set_attr("max_substep"), causality=PAR,
                      unit="s", min=1e-6, max=0.01, variability=Fmi2Variability.fixed,
                      description="Largest RK4 substep for nonlinear cab mounts (linear mounts are integrated "
                      "exactly and ignore it)")
        for p in tm.PARAMS:
            self.add_real(p.name, self._param_getter(p.name), self._param_setter(p.name), causality=PAR,
                          unit=p.unit, description=p.description, start=p.default,
                          min=p.lower, max=p.upper)

    def _getter(self, arr, i):
        return lambda: float(arr[i])

    def _setter(self, arr, i):
        def set_(value):
            arr[i] = value
            self.s_out = 0.0
            self._y = None
        return set_

    def _set_attr(self, name):
        def set_(value):
            setattr(self, name, value)
        return set_

    def _param_getter(self, name):
        return lambda: self.params[name]

    def _param_setter(self, name):
        def set_(value):
            self.params[name] = value
            self._model = None
            self._disc.clear()
            self._y = None
        return set_

    def _output(self, k):
        def get():
            if self._y is None:
                self._y = self._compute_outputs()
            return float(self._y[k])
        return get

    # -- validation ----------------------------------------------------------
    def validate_set(self, name, value):
        if name in tm.PARAM_BY_NAME:
            try:
                tm.check_ranges({name: value})
                # before initialization the combination is checked at fmi2ExitInitializationMode,
                # so parameters can be set in any order; later a change must leave a valid model
                if self.mode == "step":
                    tm.check_combination({**self.params, name: value}, self.suspension)
            except tm.ParameterError as exc:
                raise InputError(str(exc)) from None
        elif name == "suspension":
            if value not in tm.SUSPENSION_TYPES:
                raise InputError(f"suspension = {value!r} is not allowed: use one of "
                                 f"{', '.join(tm.SUSPENSION_TYPES)}")
        elif name == "max_substep":
            if not (1e-6 <= value <= 0.01):
                raise InputError(f"max_substep = {value!r} s is out of range: must be >= 1e-06 and <= 0.01")
        elif not math.isfinite(value):
            raise InputError(f"{name} = {value!r} is not finite")

    # -- model -----------------------------------------------------------
    @property
    def model(self) -> tm.TruckModel:
        if self._model is None:
            try:
                self._model = tm.build_model(self.params, self.suspension)
            except tm.ParameterError as exc:
                raise InputError(str(exc)) from None
        return self._model

    def _delays(self):
        return tm.axle_delays(self.params)

    def _road_now(self):
        """Road elevation and rate at every axle at the current time (4,), (4,)."""
        if not self.road_front_only:
            return self.u + self.v * self.s_out, self.v.copy()
        z = np.empty(4); v = np.empty(4)
        z[0], v[0] = self.u[0] + self.v[0] * self.s_out, self.v[0]
        for j, d in enumerate(self._delays()[1:], start=1):
            z[j], v[j] = self.history.at(self.t - d) if d > 0 else (z[0], v[0])
        return z, v

    def _compute_outputs(self):
        if self.x is None:
            return np.full(len(tm.OUTPUTS), math.nan)
        z, v = self._road_now()
        return self.model.outputs(self.x, z, v, self.f)

    def initialize(self):
        self.model   # raises InputError for an invalid combination
        self.t = self.start_time
        self.s_out = 0.0
        z0 = self.u.copy()
        if self.road_front_only:
            z0[:] = self.u[0]
            self.history = FrontHistory(z_flat=self.u[0])
        self.x = self._equilibrium(z0)
        self._y = None

    def _equilibrium(self, z0):
        """Static equilibrium for road elevation z0 and actuator force f: x' = 0, velocities zero."""
        m = self.model
        rhs = -(m.Bz @ z0 + m.Bf @ self.f)
        if not np.any(rhs):
            return np.zeros(m.n_states)
        # a purely nonlinear mount (k5 = 0, Table 4's first rows) leaves A singular
        x = np.linalg.lstsq(m.A, rhs, rcond=None)[0]
        if m.nonlinear:
            import scipy.optimize
            nq = tm.N_Q

            def residual(q):      # static: accelerations zero with velocities zero
                xx = np.concatenate((q, np.zeros(nq), x[2 * nq:]))
                return m.derivative(xx, z0, np.zeros(4), self.f)[nq:2 * nq]

            # Levenberg-Marquardt: the cube law's Jacobian is singular at zero deflection
            sol = scipy.optimize.root(residual, x[:nq], method="lm", options={"xtol": 1e-14, "ftol": 1e-14})
            x = np.concatenate((sol.x, np.zeros(nq), x[2 * nq:]))
            left = float(np.abs(residual(sol.x)).max())
            if left > 1e-3:       # m/s2 (rad/s2): far below what a seat would feel
                self.report(f"the static equilibrium for the initial road was not found (residual "
                            f"acceleration {left:.3g}); the run starts with a transient", Fmi2Status.warning)
        return x

    # -- time stepping -------------------------------------------------------
    def _phi_gamma(self, h):
        key = round(h * 1e12)
        hit = self._disc.get(key)
        if hit is None:
            hit = tm.step_matrices(self.model, h)
            self._disc[key] = hit
            if len(self._disc) > 256:
                self._disc.popitem(last=False)
        return hit

    def step(self, t, h):
        if abs(t - self.t) > 1e-9 * max(1.0, abs(self.t)):
            raise InputError(f"fmi2DoStep at t = {t!r} s but the FMU is at t = {self.t!r} s")
        bad = [n for n, val in zip(ROAD_Z + ROAD_V + ACTUATORS, np.r_[self.u, self.v, self.f])
               if not math.isfinite(val)]
        if bad:
            raise InputError(f"input {bad[0]} is not finite")
        m = self.model
        if self.road_front_only:
            self.history.record(self.t, self.u[0], self.v[0])
            delays = self._delays()
            parts = pieces(self.t, h, delays, self.history)
        else:
            parts = [(h, self.u, self.v)]
        x = self.x
        for length, u0, v0 in parts:
            if m.nonlinear:
                x = tm.rk4_step(m, x, u0, v0, self.f, length, tm.rk4_substeps(m, length, self.max_substep))
            else:
                phi, gamma = self._phi_gamma(length)
                x = phi @ x + gamma @ np.concatenate((u0, v0, self.f))
        if not np.all(np.isfinite(x)):
            raise InputError(f"the state became non-finite in the step from t = {t} s; "
                             "reduce max_substep or check the parameters")
        self.x = x
        self.t = t + h
        self.s_out = h
        self._y = None
        if self.road_front_only:
            self.history.prune(self.t - self._delays().max() - h)

    # -- FMU state -------------------------------------------------------
    def state_dict(self):
        return {"params": dict(self.params), "suspension": self.suspension,
                "road_front_only": self.road_front_only, "max_substep": self.max_substep,
                "u": self.u.copy(), "v": self.v.copy(), "f": self.f.copy(), "t": self.t,
                "x": None if self.x is None else self.x.copy(), "s_out": self.s_out,
                "history": self.history.state()}

    def load_state_dict(self, s):
        validate_state(s)          # as strictly as fmi2Set*: nothing changes unless all of it is valid
        rebuild = s["params"] != self.params or s["suspension"] != self.suspension
        self.params = dict(s["params"])
        self.suspension = s["suspension"]
        self.road_front_only = bool(s["road_front_only"])
        self.max_substep = float(s["max_substep"])
        # in place: the input variables' getters/setters hold these arrays
        self.u[:] = s["u"]; self.v[:] = s["v"]; self.f[:] = s["f"]
        self.t = float(s["t"])
        self.x = None if s["x"] is None else np.array(s["x"], dtype=float)
        self.s_out = float(s["s_out"])
        self.history = FrontHistory.from_state(s["history"])
        if rebuild:
            self._model = None
            self._disc.clear()
        self._y = None


STATE_KEYS = ("params", "suspension", "road_front_only", "max_substep", "u", "v", "f", "t", "x", "s_out",
              "history")


def _finite_vector(s, key, n):
    try:
        a = np.asarray(s[key], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"FMU state: {key} is not a numeric vector") from None
    if a.shape != (n,):
        raise InputError(f"FMU state: {key} has shape {a.shape}, must have {n} values")
    if not np.all(np.isfinite(a)):
        raise InputError(f"FMU state: {key} has non-finite values")
    return a


def _finite_number(s, key, lo=-math.inf):
    v = s[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < lo:
        raise InputError(f"FMU state: {key} = {v!r} must be a finite number >= {lo:g}")


def validate_state(s) -> None:
    """Raise InputError unless ``s`` is a complete, consistent TruckCab state (state_dict's form):
    every key, parameters in range and consistent with the suspension, vectors of the right
    length and finite, a well-formed road history."""
    if not isinstance(s, dict):
        raise InputError("FMU state: not a TruckCab state")
    missing = [k for k in STATE_KEYS if k not in s]
    if missing:
        raise InputError(f"FMU state: missing {', '.join(missing)}")
    params = s["params"]
    if not isinstance(params, dict) or set(params) != set(tm.DEFAULTS):
        raise InputError("FMU state: params must give every model parameter, and only those")
    if s["suspension"] not in tm.SUSPENSION_TYPES:
        raise InputError(f"FMU state: suspension = {s['suspension']!r} is not allowed: use one of "
                         f"{', '.join(tm.SUSPENSION_TYPES)}")
    try:
        tm.check_ranges(params)
        tm.check_combination(params, s["suspension"])
    except (tm.ParameterError, TypeError, ValueError) as exc:
        raise InputError(f"FMU state: {exc}") from None
    if not isinstance(s["road_front_only"], bool):
        raise InputError("FMU state: road_front_only must be true or false")
    _finite_number(s, "max_substep")
    if not (1e-6 <= s["max_substep"] <= 0.01):
        raise InputError(f"FMU state: max_substep = {s['max_substep']!r} s is out of range: must be >= 1e-06 and <= 0.01")
    _finite_vector(s, "u", 4)
    _finite_vector(s, "v", 4)
    _finite_vector(s, "f", 2)
    _finite_number(s, "t")
    _finite_number(s, "s_out", 0.0)
    if s["x"] is not None:
        _finite_vector(s, "x", tm.build_model(params, s["suspension"]).n_states)
    h = s["history"]
    if not isinstance(h, dict) or not all(k in h for k in ("t", "z", "v", "z_flat")):
        raise InputError("FMU state: history must have t, z, v and z_flat")
    lengths = {len(h[k]) if isinstance(h[k], (list, tuple, np.ndarray)) else -1 for k in ("t", "z", "v")}
    if len(lengths) != 1 or -1 in lengths:
        raise InputError("FMU state: history t, z, v must be lists of one length")
    vals = np.asarray([*h["t"], *h["z"], *h["v"], h["z_flat"]], dtype=float)
    if not np.all(np.isfinite(vals)) or np.any(np.diff(np.asarray(h["t"], dtype=float)) <= 0):
        raise InputError("FMU state: history must be finite with increasing times")
