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
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability

import truckcab_model as tm
from fmi_plumbing import GuardedSlave, InputError, attr_setter, item_getter, item_setter
from pythonfmu.variables import Real
from road_input import FrontHistory, pieces

IN = Fmi2Causality.input
OUT = Fmi2Causality.output
PAR = Fmi2Causality.parameter

ROAD_Z = [f"road_z_{i}" for i in range(1, 5)]
ROAD_V = [f"road_v_{i}" for i in range(1, 5)]
ACTUATORS = ["cab_force_front", "cab_force_rear"]
AXLE_NAMES = ["tractor front axle", "tractor rear axle", "semitrailer first axle", "semitrailer second axle"]
MAX_SUBSTEP_DEFAULT = 1e-3
N_IN = 2 * tm.N_ROAD + tm.N_ACT           # 10 inputs: road_z_*, road_v_*, cab_force_*
NX_MAX = 2 * tm.N_Q + 2                   # largest state (EIC/ECD)


@functools.lru_cache(maxsize=None)
def _output_dependencies():
    """Inputs with direct feedthrough to each output, from the model's own
    D matrices (union over the suspension types and the cab's fore-aft structures)."""
    deps = {name: set() for name in tm.OUTPUT_NAMES}
    for sus, fore_aft in ((s, c) for s in tm.SUSPENSION_TYPES for c in tm.STRUCTURES["cab_fore_aft"]):
        m = tm.build_model({"cab_fore_aft": fore_aft}, suspension=sus)
        for i, name in enumerate(tm.OUTPUT_NAMES):
            for j in range(4):
                if abs(m.Dz[i, j]) > 0 or abs(m.Dv[i, j]) > 0:
                    deps[name] |= {ROAD_Z[j], ROAD_V[j]}
            for j in range(2):
                if abs(m.Df[i, j]) > 1e-12 * np.abs(m.Df).max():
                    deps[name].add(ACTUATORS[j])
    order = ROAD_Z + ROAD_V + ACTUATORS
    return {k: sorted(v, key=order.index) for k, v in deps.items()}


def _mount_projection(m, na):
    """(4, na) map of [u, v, f, x] to the mount deflections and deflection rates (front, rear)."""
    P = np.zeros((4, na))
    P[0:2, N_IN:N_IN + tm.N_Q] = m.mount_rows
    P[2:4, N_IN + tm.N_Q:N_IN + 2 * tm.N_Q] = m.mount_rows
    return P


def _output_matrix(m, s_out):
    """(n_out, 10 + n): y = Cy x + Dz (u + v s) + Dv v + Df f as one matrix over [u, v, f, x]
    (s: time since the inputs were set; nonlinear mount forces not included)."""
    return np.hstack((m.Dz, m.Dz * s_out + m.Dv, m.Df, m.Cy))


def _law(p):
    """Nonlinear mount coefficients (kq5, kq6, kc5, kc6, cn5, cn6): the force beyond the linear
    one is kq y|y| + kc y^3 + cn y'|y'| (tm.TruckModel.nonlinear_force, with Python floats)."""
    return p["kq5"], p["kq6"], p["kc5"], p["kc6"], p["cn5"], p["cn6"]


class TruckCab(GuardedSlave):
    """Tractor-semitrailer with a suspended cab (9 DOF, planar)."""

    description = ("Planar ride model of a tractor-semitrailer with a suspended cab: 9 DOF, "
                   "conventional/EIC/ECD cab mounts, nonlinear springs and square-law dampers")

    # The hot calls (set the 10 inputs, step, get outputs) run through precomputed
    # fast paths; False runs the plain generic ones instead (the tests compare both).
    fast = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.params = dict(tm.DEFAULTS)
        self.suspension = "conventional"
        self.cab_fore_aft = tm.STRUCTURE_DEFAULTS["cab_fore_aft"]
        self.road_front_only = False
        self.max_substep = MAX_SUBSTEP_DEFAULT
        # one vector [u (4), v (4), f (2), x (n), nonlinear mount forces (2)], so that a step
        # and the outputs are each one matrix product over it; u, v, f, x are views into it
        self._z = np.zeros(N_IN + NX_MAX + 2)
        self.u = self._z[0:4]         # road elevation inputs, m
        self.v = self._z[4:8]         # road rate inputs, m/s
        self.f = self._z[8:10]        # actuator forces, N
        self.t = 0.0
        self.x = None                 # state (a view into _z), built at initialization
        self.s_out = 0.0              # time since the inputs were applied, for outputs
        self.history = FrontHistory()
        self._model = None
        self._disc = OrderedDict()
        self._fastc = {}              # per-model fast-path matrices (see _fast_step_data/_fast_out_matrix)
        self._y = None
        self._f_at_x = None           # nonlinear mount forces at x, kept between fast RK4 steps
        self._in_slot = {}            # input value reference -> index into _z
        self._out_row = {}            # output value reference -> output row
        self._set_plan = {}           # tuple(vrs) -> where the values go in _z (False: not all inputs)
        self._get_plan = {}           # tuple(vrs) -> output rows (False: not all outputs)
        self._register()

    # -- variables ---------------------------------------------------------
    def _register(self):
        def inp(slot, name, arr, i, **kw):      # an input: self.<arr>[i], a new value drops the outputs
            var = self.add_real(name, item_getter(self, arr, i, float), item_setter(self, arr, i, self._inputs_changed),
                                **kw)
            self._in_slot[var.value_reference] = slot

        def fixed(attr):                       # a setting: a new value drops the cached step matrices
            return attr_setter(self, attr, self._fastc.clear)

        for i in range(4):
            inp(i, ROAD_Z[i], "u", i, causality=IN, unit="m",
                start=0.0, description=f"Road elevation under the {AXLE_NAMES[i]} (from static equilibrium)")
        for i in range(4):
            inp(4 + i, ROAD_V[i], "v", i, causality=IN, unit="m/s",
                start=0.0, description=f"Road vertical rate under the {AXLE_NAMES[i]}; the road is "
                f"taken as {ROAD_Z[i]} + {ROAD_V[i]} * (time since the step began) over each step")
        for i, m in enumerate(tm.MOUNTS):
            inp(8 + i, ACTUATORS[i], "f", i, causality=IN, unit="N",
                start=0.0, description=f"Actuator force between cab and frame at the {m} mount "
                "(+ pushes them apart), held over a step")
        deps = _output_dependencies()
        for k, (name, unit, desc) in enumerate(tm.OUTPUTS):
            var = self.add_real(name, self._output(k), causality=OUT, unit=unit, description=desc,
                                depends_on=deps[name])
            self._out_row[var.value_reference] = k
        self.add_string("suspension", lambda: self.suspension, fixed("suspension"),
                        description="Cab suspension type: conventional | eic (elastically isolated "
                        "conventional) | ecd (elastically connected damper)")
        self.add_string("cab_fore_aft", lambda: self.cab_fore_aft, attr_setter(self, "cab_fore_aft", self._forget_model),
                        description=tm.STRUCTURE_DESCRIPTIONS["cab_fore_aft"])
        self.add_boolean("road_front_only", lambda: self.road_front_only, fixed("road_front_only"),
                         description="If true only road_z_1/road_v_1 are read; the other axles get them "
                         "delayed by distance/speed (eq. 3)")
        self.add_real("max_substep", lambda: self.max_substep, fixed("max_substep"), causality=PAR,
                      unit="s", min=1e-6, max=0.01, variability=Fmi2Variability.fixed,
                      description="Largest RK4 substep for nonlinear cab mounts (linear mounts are integrated "
                      "exactly and ignore it)")
        for p in tm.PARAMS:
            self.add_real(p.name, item_getter(self, "params", p.name),
                          item_setter(self, "params", p.name, self._forget_model), causality=PAR,
                          unit=p.unit, description=p.description, start=p.default,
                          min=p.lower, max=p.upper)

    def _inputs_changed(self):
        self.s_out = 0.0
        self._y = None

    def _forget_model(self):
        self._f_at_x = None
        self._model = None
        self._disc.clear()
        self._fastc.clear()
        self._y = None

    def _output(self, k):
        def get():
            if self._y is None:
                self._y = self._outputs()
            return float(self._y[k])
        return get

    # -- fast paths for the hot calls -------------------------------------------
    def set_real(self, vrs, values):
        """Inputs only: one table look-up, one finite check over the batch, one write.
        Anything else (parameters, a non-finite value) takes the generic path, which
        validates value by value and names the culprit."""
        if self.fast:
            key = tuple(vrs)
            where = self._set_plan.get(key)
            if where is None:
                where = self._plan_set(key)
            if where is not False:
                try:
                    total = sum(values)        # NaN/inf anywhere (or overflow) -> total - total is NaN
                except TypeError:              # not numbers: the generic path reports it
                    total = math.nan
                if total - total == 0.0:
                    self._z[where] = values
                    self.s_out = 0.0
                    self._y = None
                    return
        self._set_values(Real, vrs, values, float)

    def _plan_set(self, key):
        slots = [self._in_slot.get(vr) for vr in key]
        if not key or None in slots or len(set(slots)) != len(slots):
            where = False
        elif slots == list(range(slots[0], slots[0] + len(slots))):
            where = slice(slots[0], slots[0] + len(slots))
        else:
            where = np.array(slots)
        if len(self._set_plan) < 256:
            self._set_plan[key] = where
        return where

    def get_real(self, vrs):
        """Outputs only: all outputs computed once per step (in the step's own product for
        linear mounts, else when first read: one matrix product), then indexed."""
        if self.fast:
            key = tuple(vrs)
            rows = self._get_plan.get(key)
            if rows is None:
                rows = self._plan_get(key)
            if rows is not False:
                y = self._y
                if y is None:
                    try:
                        y = self._y = self._outputs()
                    except Exception:
                        return super().get_real(vrs)     # reports the problem
                return [y[i] for i in rows]
        return super().get_real(vrs)

    def _plan_get(self, key):
        rows = [self._out_row.get(vr) for vr in key]
        rows = False if not key or None in rows else tuple(rows)
        if len(self._get_plan) < 256:
            self._get_plan[key] = rows
        return rows

    def do_step(self, current_time, step_size):
        if self.fast and self.mode == "step" and not self.road_front_only:
            d = self._fastc.get("step")
            if d is None or d[0] != step_size:
                d = self._fast_step_data(step_size)
            t = self.t
            if d is not None and abs(current_time - t) <= 1e-9 * max(1.0, abs(t)):
                h, xs, S, zv, buf, xnew, n, rk4 = d
                try:
                    # the inputs were checked finite when set: no per-step input check
                    if rk4 is None:
                        # [x+; y+] = S [u, v, f, x]: the step and the outputs at its end in one product
                        S.dot(zv, out=buf)
                        vals = buf.tolist()
                        y = vals[n:]
                    else:
                        f_end = self._rk4_fast(rk4, xnew)
                        vals = xnew.tolist()
                    if not math.isfinite(sum(vals)) and not np.all(np.isfinite(xnew)):
                        raise InputError(f"the state became non-finite in the step from t = {current_time} s; "
                                         "reduce max_substep or check the parameters")
                    self._z[xs] = xnew
                    if rk4 is not None:
                        # the mount forces at x+ (kept for the next step's first stage) and the outputs
                        na = rk4[1]
                        self._z[na], self._z[na + 1] = self._f_at_x = f_end
                        y = rk4[7].dot(rk4[8]).tolist()
                    self.t = current_time + h
                    self.s_out = h
                    self._y = y
                except InputError as exc:
                    self.report(f"fmi2DoStep: {exc}")
                except Exception as exc:  # a bug must not take the host down
                    self.report(f"fmi2DoStep: internal error {type(exc).__name__}: {exc}")
                return True
        return super().do_step(current_time, step_size)   # validation messages, front-only mode

    def _fast_step_data(self, h):
        """(h, state slice of _z, S, view of _z it multiplies, result buffer, its state part,
        n states, RK4 data or None), cached per step size; None when h is not a valid step.
        Linear: S = [Gamma | Phi; C_h] with the outputs y+ = C_h [u, v, f, x] after the step."""
        if not (0.0 < h < math.inf):
            return None
        key = ("step", round(h * 1e12))
        d = self._fastc.get(key)
        if d is None:
            try:
                d = self._build_step_data(h)
            except Exception:
                return None                      # the generic path reports it
            if len(self._fastc) > 256:
                self._fastc.clear()
            self._fastc[key] = d
        self._fastc["step"] = d
        return d

    def _build_step_data(self, h):
        m = self.model
        n = m.n_states
        na = N_IN + n
        xs = slice(N_IN, na)
        if not m.nonlinear:
            phi, gamma = self._phi_gamma(h)
            M = np.hstack((gamma, phi))
            # outputs at the end of the step: y = Cw w + Cx x+ with x+ = M z, so y = (Cw [I 0] + Cx M) z
            C = _output_matrix(m, h)
            Cw = np.hstack((C[:, :N_IN], np.zeros((C.shape[0], n))))
            S = np.vstack((M, Cw + C[:, N_IN:] @ M))
            buf = np.empty(S.shape[0])
            return h, xs, S, self._z[:na], buf, buf[:n], n, None
        # RK4 on the augmented linear system X = [u, v, f, x], X' = Aa X + Ga F(P X), whose
        # u' = v makes every stage's road u0 + v0 s exact.  All stages are linear maps of
        # Y = [X, F1, F2, F3, F4] (the stage forces, 2 each): precompute them once.
        nsub = tm.rk4_substeps(m, h, self.max_substep)
        hs = h / nsub
        ny = na + 8
        Aa = np.zeros((na, na))
        Aa[0:4, 4:8] = np.eye(4)
        Aa[N_IN:, 0:4], Aa[N_IN:, 4:8], Aa[N_IN:, 8:10], Aa[N_IN:, N_IN:] = m.Bz, m.Bv, m.Bf, m.A
        Ga = np.zeros((na, 2))
        Ga[N_IN:] = m.G
        P = _mount_projection(m, na)
        X = np.eye(na, ny)

        def F(i):                                   # stage i's forces as a map of Y
            e = np.zeros((2, ny))
            e[:, na + 2 * i:na + 2 * i + 2] = np.eye(2)
            return e

        K1 = Aa @ X + Ga @ F(0)
        X2 = X + 0.5 * hs * K1
        K2 = Aa @ X2 + Ga @ F(1)
        X3 = X + 0.5 * hs * K2
        K3 = Aa @ X3 + Ga @ F(2)
        X4 = X + hs * K3
        K4 = Aa @ X4 + Ga @ F(3)
        Xn = X + hs / 6.0 * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
        stages = (P.copy(), (P @ X2)[:, :na + 2].copy(), (P @ X3)[:, :na + 4].copy(), (P @ X4)[:, :na + 6].copy())
        work = np.zeros(ny)
        Cout = np.hstack((_output_matrix(m, h), m.Hy))        # outputs after the step, over [u, v, f, x, F(x)]
        rk4 = (nsub, na, work, np.empty(na), [(E, work[:na + 2 * i]) for i, E in enumerate(stages)], Xn,
               _law(m.params), Cout, self._z[:na + 2])
        return h, xs, None, None, None, np.empty(n), n, rk4

    def _rk4_fast(self, rk4, xnew):
        """RK4 substeps from _z into xnew; returns the mount forces (F5, F6) at xnew."""
        nsub, na, w, tmp, stages, Xn, (kq5, kq6, kc5, kc6, cn5, cn6) = rk4[:7]
        E1 = stages[0][0]
        w[:na] = self._z[:na]
        f1 = self._f_at_x                           # the forces at the current x, from the last step
        for _ in range(nsub):
            if f1 is None:
                y5, y6, d5, d6 = E1.dot(w[:na]).tolist()
                f1 = (y5 * (kq5 * abs(y5) + kc5 * y5 * y5) + cn5 * d5 * abs(d5),
                      y6 * (kq6 * abs(y6) + kc6 * y6 * y6) + cn6 * d6 * abs(d6))
            w[na], w[na + 1] = f1
            f1 = None
            i = na + 2
            for E, wv in stages[1:]:                # stage deflections/rates -> stage forces
                y5, y6, d5, d6 = E.dot(wv).tolist()
                w[i] = y5 * (kq5 * abs(y5) + kc5 * y5 * y5) + cn5 * d5 * abs(d5)
                w[i + 1] = y6 * (kq6 * abs(y6) + kc6 * y6 * y6) + cn6 * d6 * abs(d6)
                i += 2
            Xn.dot(w, out=tmp)
            w[:na] = tmp
        xnew[:] = w[N_IN:na]
        y5, y6, d5, d6 = E1.dot(w[:na]).tolist()
        return (y5 * (kq5 * abs(y5) + kc5 * y5 * y5) + cn5 * d5 * abs(d5),
                y6 * (kq6 * abs(y6) + kc6 * y6 * y6) + cn6 * d6 * abs(d6))

    def _outputs(self):
        """All outputs (list) at the current time."""
        if not self.fast or self.road_front_only or self.x is None:
            return self._compute_outputs().tolist()
        last = self._fastc.get("out")
        if last is None or last[0] != self.s_out:
            key = ("out", round(self.s_out * 1e12))
            last = self._fastc.get(key)
            if last is None:
                last = self._fastc[key] = self._build_out_data(self.s_out)
            self._fastc["out"] = last
        s_out, C, zv, law, P, i = last
        if law is not None:               # nonlinear mount forces at x, into the slots after x
            kq5, kq6, kc5, kc6, cn5, cn6 = law
            y5, y6, d5, d6 = P.dot(zv[:i]).tolist()
            self._z[i] = y5 * (kq5 * abs(y5) + kc5 * y5 * y5) + cn5 * d5 * abs(d5)
            self._z[i + 1] = y6 * (kq6 * abs(y6) + kc6 * y6 * y6) + cn6 * d6 * abs(d6)
        return C.dot(zv).tolist()

    def _build_out_data(self, s_out):
        # y = Cy x + Dz (u + v s) + Dv v + Df f (+ Hy F_nl(x)): one matrix over _z
        m = self.model
        na = N_IN + m.n_states
        nl = m.nonlinear
        C = np.hstack((_output_matrix(m, s_out),) + ((m.Hy,) if nl else ()))
        if len(self._fastc) > 256:
            self._fastc.clear()
        if not nl:
            return s_out, C, self._z[:na], None, None, na
        return s_out, C, self._z[:na + 2], _law(m.params), _mount_projection(m, na), na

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
        elif name in tm.STRUCTURES:
            try:
                tm.check_structure(name, value)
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
                self._model = tm.build_model({**self.params, "cab_fore_aft": self.cab_fore_aft}, self.suspension)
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
        self._put_state(self._equilibrium(z0))
        self._y = None

    def _put_state(self, x):
        """Store the state in _z; self.x is the view."""
        self._f_at_x = None                     # the mount forces cached for the fast RK4 step
        if x is None:
            self.x = None
            return
        n = len(x)
        self._z[N_IN:N_IN + n] = x
        self.x = self._z[N_IN:N_IN + n]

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
        self._put_state(x)
        self.t = t + h
        self.s_out = h
        self._y = None
        if self.road_front_only:
            self.history.prune(self.t - self._delays().max() - h)

    # -- FMU state -------------------------------------------------------
    def state_dict(self):
        return {"params": dict(self.params), "suspension": self.suspension, "cab_fore_aft": self.cab_fore_aft,
                "road_front_only": self.road_front_only, "max_substep": self.max_substep,
                "u": self.u.copy(), "v": self.v.copy(), "f": self.f.copy(), "t": self.t,
                "x": None if self.x is None else self.x.copy(), "s_out": self.s_out,
                "history": self.history.state()}

    def load_state_dict(self, s):
        validate_state(s)          # as strictly as fmi2Set*: nothing changes unless all of it is valid
        fore_aft = s.get("cab_fore_aft", tm.STRUCTURE_DEFAULTS["cab_fore_aft"])   # absent in older states
        rebuild = s["params"] != self.params or s["suspension"] != self.suspension or fore_aft != self.cab_fore_aft
        self.params = dict(s["params"])
        self.suspension = s["suspension"]
        self.cab_fore_aft = fore_aft
        self.road_front_only = bool(s["road_front_only"])
        self.max_substep = float(s["max_substep"])
        # in place: the input variables' getters/setters hold these arrays
        self.u[:] = s["u"]; self.v[:] = s["v"]; self.f[:] = s["f"]
        self.t = float(s["t"])
        self._put_state(None if s["x"] is None else np.array(s["x"], dtype=float))
        self.s_out = float(s["s_out"])
        self.history = FrontHistory.from_state(s["history"])
        if rebuild:
            self._forget_model()
        self._fastc.pop("step", None)       # max_substep may differ
        self._y = None


STATE_KEYS = ("params", "suspension", "road_front_only", "max_substep", "u", "v", "f", "t", "x", "s_out",
              "history")
# keys a state may lack (states saved before they existed): the default is taken
OPTIONAL_STATE_KEYS = ("cab_fore_aft",)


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
    if "cab_fore_aft" in s and s["cab_fore_aft"] not in tm.STRUCTURES["cab_fore_aft"]:
        raise InputError(f"FMU state: cab_fore_aft = {s['cab_fore_aft']!r} is not allowed: use one of "
                         f"{', '.join(tm.STRUCTURES['cab_fore_aft'])}")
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
        _finite_vector(s, "x", tm.state_count(s["suspension"]))
    h = s["history"]
    if not isinstance(h, dict) or not all(k in h for k in ("t", "z", "v", "z_flat")):
        raise InputError("FMU state: history must have t, z, v and z_flat")
    lengths = {len(h[k]) if isinstance(h[k], (list, tuple, np.ndarray)) else -1 for k in ("t", "z", "v")}
    if len(lengths) != 1 or -1 in lengths:
        raise InputError("FMU state: history t, z, v must be lists of one length")
    vals = np.asarray([*h["t"], *h["z"], *h["v"], h["z_flat"]], dtype=float)
    if not np.all(np.isfinite(vals)) or np.any(np.diff(np.asarray(h["t"], dtype=float)) <= 0):
        raise InputError("FMU state: history must be finite with increasing times")
