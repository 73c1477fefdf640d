"""TruckCab: FMI 2.0 co-simulation facade over truckcab_model.

Only the FMI view lives here: which variables exist and how they map onto the
stepping engine (registration, getters/setters, the set/get plans of the hot
calls, validation, the FMU state).  The engine (the packed vector, the exact
step, RK4, the outputs) is truckcab_stepping.py, the equations truckcab_model.py,
the FMI plumbing fmi_plumbing.py, the single-road delay line road_input.py.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability

import truckcab_model as tm
from fmi_plumbing import (GuardedSlave, InputError, attr_setter, by_number, check_number, item_getter, item_setter,
                          model_failed, number_description, step_call)
from pythonfmu.variables import Real
from road_input import FrontHistory
from truckcab_stepping import EQUILIBRIUM_TOL, N_IN, StepError, Stepper, stepping_model

IN = Fmi2Causality.input
OUT = Fmi2Causality.output
PAR = Fmi2Causality.parameter

ROAD_Z = [f"road_z_{i}" for i in range(1, 5)]
ROAD_V = [f"road_v_{i}" for i in range(1, 5)]
ACTUATORS = ["cab_force_front", "cab_force_rear"]
AXLE_NAMES = ["tractor front axle", "tractor rear axle", "semitrailer first axle", "semitrailer second axle"]
# the String parameters' Integer twins (for hosts that drop String bindings): name -> (String, its choices)
TWINS = {"suspension_id": ("suspension", tm.SUSPENSION_TYPES),
         "cab_fore_aft_id": ("cab_fore_aft", tm.STRUCTURES["cab_fore_aft"])}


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


# the nonlinear mount terms act on the conventional mount's own spring and damper (tm.check_combination)
_NONLINEAR_LIKE = {"kq5": "k5", "kc5": "k5", "cn5": "c5", "kq6": "k6", "kc6": "k6", "cn6": "c6"}
_SIGNIFICANT = 1e-11         # an entry counts if above this fraction of the terms it is summed from


def _initial_map(m: tm.TruckModel):
    """(M, S): Initialization Mode's outputs y = M [u, v, f] (the static equilibrium the first
    step starts from, as Stepper.equilibrium: x0 = lstsq(A, -(Bz u + Bf f)), velocities zero;
    y = Cy x0 + Dz u + Dv v + Df f) and S, the size of the terms each entry of M is summed from
    (an entry far below it is rounding: a static acceleration or velocity, zero)."""
    rhs = np.hstack((m.Bz, np.zeros_like(m.Bv), m.Bf))
    X = -np.linalg.lstsq(m.A, rhs, rcond=None)[0]
    D = np.hstack((m.Dz, m.Dv, m.Df))
    # the size of a state's share: the largest equilibrium coordinate for that input (the
    # velocities lstsq leaves at rounding level do not count as terms of their own)
    size = np.abs(m.Cy).sum(axis=1)[:, None] * np.abs(X).max(axis=0)[None, :]
    return m.Cy @ X + D, size + np.abs(D)


def _differs(a, b):
    """Rows of the initial maps a = (M, S) and b that differ beyond rounding."""
    return np.any(np.abs(a[0] - b[0]) > _SIGNIFICANT * (a[1] + b[1]), axis=1)


@functools.lru_cache(maxsize=None)
def _initial_dependencies():
    """The knowns (inputs and parameters) each output depends on in Initialization Mode, from the
    initial map (_initial_map) of every suspension type and cab_fore_aft structure: an input if
    its column is not zero, a parameter if a 10 % change (a zero one: to mid-range) changes the
    output's row.  The nonlinear terms count as the linear element they add to; max_substep
    and speed never matter (speed only delays the rear axles, on a road flat before the start).
    Build time only (the model description); for the union over the variants: a superset."""
    order = ROAD_Z + ROAD_V + ACTUATORS
    deps = {name: set() for name in tm.OUTPUT_NAMES}
    maps = {}
    for sus in tm.SUSPENSION_TYPES:
        for fore_aft in tm.STRUCTURES["cab_fore_aft"]:
            base = dict(tm.DEFAULTS)
            maps[sus, fore_aft] = ref = _initial_map(tm.build_model({**base, "cab_fore_aft": fore_aft}, sus))
            M, S = ref
            used = np.abs(M) > _SIGNIFICANT * S
            for p in tm.PARAMS:
                if p.name in _NONLINEAR_LIKE or p.name == "speed":
                    continue
                value = p.default * 1.1 if p.default else 0.5 * (p.lower or 0.0) + 0.5 * (p.upper or 1.0)
                if p.upper is not None:
                    value = min(value, p.upper)
                try:
                    other = _initial_map(tm.build_model({**base, p.name: value, "cab_fore_aft": fore_aft}, sus))
                    rows = _differs(ref, other)
                except tm.ParameterError:        # not a model: count it (a superset is safe)
                    rows = np.ones(len(tm.OUTPUT_NAMES), bool)
                for i in np.flatnonzero(rows):
                    deps[tm.OUTPUT_NAMES[i]].add(p.name)
            for i, name in enumerate(tm.OUTPUT_NAMES):
                deps[name] |= {order[j] for j in np.flatnonzero(used[i])}
    for name in tm.OUTPUT_NAMES:
        d = deps[name]
        d |= {nl for nl, lin in _NONLINEAR_LIKE.items() if lin in d}
        if d & set(ROAD_Z[1:] + ROAD_V[1:]):          # road_front_only replaces them by the front road
            d.add("road_front_only")
    for sus in tm.SUSPENSION_TYPES:                    # the structural choices: rows that differ
        a, b = maps[sus, "mount_plane"], maps[sus, "tractor_cg"]
        for i in np.flatnonzero(_differs(a, b)):
            deps[tm.OUTPUT_NAMES[i]].add("cab_fore_aft")
    for fore_aft in tm.STRUCTURES["cab_fore_aft"]:
        ref = maps["conventional", fore_aft]
        for sus in tm.SUSPENSION_TYPES[1:]:
            for i in np.flatnonzero(_differs(ref, maps[sus, fore_aft])):
                deps[tm.OUTPUT_NAMES[i]].add("suspension")
    for d in deps.values():                            # an Integer twin chooses what its String does
        d |= {twin for twin, (string, _) in TWINS.items() if string in d}
    known = order + ["suspension", "cab_fore_aft", "road_front_only"] + [p.name for p in tm.PARAMS] + list(TWINS)
    return {k: sorted(v, key=known.index) for k, v in deps.items()}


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
        # the String parameters' values and their Integer twins (0: the String's); the choices in force are
        # the properties suspension and cab_fore_aft
        self.choice = {"suspension": "conventional", "cab_fore_aft": tm.STRUCTURE_DEFAULTS["cab_fore_aft"],
                       **{twin: 0 for twin in TWINS}}
        self._model = None
        # time, state, inputs (u, v, f: views into its packed vector z), outputs, the step
        self.stepper = Stepper(lambda: self.model)
        self._in_slot = {}            # input value reference -> index into stepper.z
        self._out_row = {}            # output value reference -> output row
        self._set_plan = {}           # tuple(vrs) -> where the values go in stepper.z (False: not all inputs)
        self._get_plan = {}           # tuple(vrs) -> output rows (False: not all outputs)
        self._initial = (None, None, None)  # Initialization Mode: (what from, the outputs, the model)
        self._register()

    # the stepper's fields, read-only here (tests and benchmarks read them off the slave)
    x = property(lambda self: self.stepper.x, doc="The state (a view into stepper.z), None before initialization.")
    t = property(lambda self: self.stepper.t, doc="The current time, s.")
    _fastc = property(lambda self: self.stepper.cache, doc="The stepper's step and output maps.")

    @property
    def suspension(self) -> str:
        """The suspension type in force: suspension_id's if it is not 0, else suspension's."""
        return by_number(tm.SUSPENSION_TYPES, self.choice["suspension_id"], self.choice["suspension"])

    @property
    def cab_fore_aft(self) -> str:
        """The cab's fore-aft structure in force: cab_fore_aft_id's if it is not 0, else cab_fore_aft's."""
        return by_number(tm.STRUCTURES["cab_fore_aft"], self.choice["cab_fore_aft_id"], self.choice["cab_fore_aft"])

    # -- variables ---------------------------------------------------------
    def _register(self):
        st = self.stepper

        def inp(slot, name, arr, i, **kw):      # an input: stepper.<arr>[i], a new value drops the outputs
            var = self.add_real(name, item_getter(st, arr, i, float), item_setter(st, arr, i, st.inputs_changed),
                                **kw)
            self._in_slot[var.value_reference] = slot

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
        # a new setting drops the stepper's step and output maps
        # (the suspension is part of the model: Initialization Mode's outputs may have built one already)
        self.add_string("suspension", item_getter(self, "choice", "suspension"),
                        item_setter(self, "choice", "suspension", self._forget_model),
                        description="Cab suspension type: conventional | eic (elastically isolated "
                        "conventional) | ecd (elastically connected damper)")
        self.add_string("cab_fore_aft", item_getter(self, "choice", "cab_fore_aft"),
                        item_setter(self, "choice", "cab_fore_aft", self._forget_model),
                        description=tm.STRUCTURE_DESCRIPTIONS["cab_fore_aft"])
        self.add_boolean("road_front_only", lambda: st.road_front_only,
                         attr_setter(st, "road_front_only", st.clear_caches),
                         description="If true only road_z_1/road_v_1 are read; the other axles get them "
                         "delayed by distance/speed (eq. 3)")
        self.add_real("max_substep", lambda: st.max_substep, attr_setter(st, "max_substep", st.clear_caches),
                      causality=PAR, unit="s", min=1e-6, max=0.01, variability=Fmi2Variability.fixed,
                      description="Largest RK4 substep for nonlinear cab mounts (linear mounts are integrated "
                      "exactly and ignore it)")
        for p in tm.PARAMS:
            self.add_real(p.name, item_getter(self, "params", p.name),
                          item_setter(self, "params", p.name, self._forget_model), causality=PAR,
                          unit=p.unit, description=p.description, start=p.default,
                          min=p.lower, max=p.upper)
        # (registered last: the value references before them stay as they were)
        what = {"suspension": "Cab suspension type", "cab_fore_aft": "The cab's fore-aft structure"}
        for twin, (string, names) in TWINS.items():
            self.add_integer(twin, item_getter(self, "choice", twin),
                             item_setter(self, "choice", twin, self._forget_model), start=0,
                             description=number_description(what[string], names, string))

    def _forget_model(self):
        self._model = None
        self.stepper.forget_model()

    def _outputs(self):
        """All outputs (list) at the current time."""
        return self.stepper.outputs() if self.fast else self.stepper.generic_outputs()

    def initial_outputs(self) -> list:
        """All outputs before initialization (Initialization Mode): those the FMU will have at
        start_time once fmi2ExitInitializationMode has put it in the static equilibrium for the
        parameters and inputs set so far (the same engine on a scratch Stepper, so the values are
        the very ones read after initialization).  Recomputed when an input or parameter changed;
        an invalid parameter combination raises InputError (the getter reports it)."""
        st = self.stepper
        m = self.model
        key = (id(m), self.start_time, st.road_front_only, st.max_substep, st.z[:N_IN].tobytes())
        if self._initial[0] != key:
            scratch = Stepper(lambda: m)
            scratch.z[:N_IN] = st.z[:N_IN]
            scratch.road_front_only, scratch.max_substep = st.road_front_only, st.max_substep
            scratch.initialize(self.start_time)
            # the model is kept with them: its id cannot be reused while they are
            self._initial = (key, scratch.outputs() if self.fast else scratch.generic_outputs(), m)
        return self._initial[1]

    def _output(self, k):
        st = self.stepper

        def get():
            if st.x is None:          # not initialized: the outputs initialization will give
                return float(self.initial_outputs()[k])
            if st.y is None:
                st.y = self._outputs()
            return float(st.y[k])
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
                    st = self.stepper
                    st.z[where] = values
                    st.s_out = 0.0
                    st.y = None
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
                st = self.stepper
                y = st.y
                if y is None:
                    if st.x is None:                     # Initialization Mode: the generic getters
                        return super().get_real(vrs)
                    try:
                        y = st.y = st.outputs()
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
        if self.fast and self.mode == "step":
            try:
                # the inputs were checked finite when set: no per-step input check
                done = self.stepper.fast_step(current_time, step_size)
            except StepError as exc:
                self.report(f"{step_call(current_time, step_size)}: {exc}")
                return True
            except Exception as exc:  # a bug must not take the host down
                self.report(model_failed(step_call(current_time, step_size), exc, type(self).__name__))
                return True
            if done:
                return True
        return super().do_step(current_time, step_size)   # validation messages, front-only mode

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
        elif name in TWINS:
            check_number(name, value, TWINS[name][1], TWINS[name][0])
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
                # the native core's matrices, bit for bit (truckcab_stepping.stepping_model)
                self._model = stepping_model({**self.params, "cab_fore_aft": self.cab_fore_aft}, self.suspension)
            except tm.ParameterError as exc:
                raise InputError(str(exc)) from None
        return self._model

    def initialize(self):
        _ = self.model   # raises InputError for an invalid combination
        left = self.stepper.initialize(self.start_time)
        if left > EQUILIBRIUM_TOL:
            self.report(f"the static equilibrium for the initial road was not found (residual "
                        f"acceleration {left:.3g}); the run starts with a transient", Fmi2Status.warning)

    # -- time stepping -------------------------------------------------------
    def step(self, t, h):
        st = self.stepper
        if abs(t - st.t) > 1e-9 * max(1.0, abs(st.t)):
            raise InputError(f"fmi2DoStep at t = {t!r} s but the FMU is at t = {st.t!r} s")
        bad = [n for n, val in zip(ROAD_Z + ROAD_V + ACTUATORS, np.r_[st.u, st.v, st.f])
               if not math.isfinite(val)]
        if bad:
            raise InputError(f"input {bad[0]} is not finite")
        try:
            st.step(t, h)
        except StepError as exc:
            raise InputError(str(exc)) from None

    def initial_dependencies(self):
        return _initial_dependencies()

    # -- FMU state -------------------------------------------------------
    def state_dict(self):
        st = self.stepper
        return {"params": dict(self.params), **self.choice,
                "road_front_only": st.road_front_only, "max_substep": st.max_substep,
                "u": st.u.copy(), "v": st.v.copy(), "f": st.f.copy(), "t": st.t,
                "x": None if st.x is None else st.x.copy(), "s_out": st.s_out,
                "history": st.history.state()}

    def load_state_dict(self, s):
        validate_state(s)          # as strictly as fmi2Set*: nothing changes unless all of it is valid
        st = self.stepper
        before = (self.suspension, self.cab_fore_aft)
        self.choice = state_choice(s)
        rebuild = s["params"] != self.params or (self.suspension, self.cab_fore_aft) != before
        substep = float(s["max_substep"])
        self.params = dict(s["params"])
        st.road_front_only = bool(s["road_front_only"])
        if substep != st.max_substep:
            st.clear_caches()               # the RK4 maps hold the substep count
        st.max_substep = substep
        # in place: the input variables' getters/setters hold these arrays
        st.u[:], st.v[:], st.f[:] = s["u"], s["v"], s["f"]
        st.t = float(s["t"])
        st.put_state(None if s["x"] is None else np.array(s["x"], dtype=float))
        st.s_out = float(s["s_out"])
        st.history = FrontHistory.from_state(s["history"])
        if rebuild:
            self._forget_model()
        st.step_data = None
        st.y = None


STATE_KEYS = ("params", "suspension", "road_front_only", "max_substep", "u", "v", "f", "t", "x", "s_out",
              "history")
# keys a state may lack (states saved before they existed): the default is taken
OPTIONAL_STATE_KEYS = ("cab_fore_aft",) + tuple(TWINS)


def state_choice(s) -> dict:
    """A state's String parameters and Integer twins (TruckCab.choice), defaults for the keys it lacks."""
    return {"suspension": s["suspension"], "cab_fore_aft": s.get("cab_fore_aft", tm.STRUCTURE_DEFAULTS["cab_fore_aft"]),
            **{twin: s.get(twin, 0) for twin in TWINS}}


def state_suspension(s) -> str:
    """The suspension type in force in a (validated) state."""
    return by_number(tm.SUSPENSION_TYPES, s.get("suspension_id", 0), s["suspension"])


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
    for twin, (string, names) in TWINS.items():
        v = s.get(twin, 0)
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(f"FMU state: {twin} = {v!r} is not an integer")
        try:
            check_number(twin, v, names, string)
        except InputError as exc:
            raise InputError(f"FMU state: {exc}") from None
    try:
        tm.check_ranges(params)
        tm.check_combination(params, state_suspension(s))
    except (tm.ParameterError, TypeError, ValueError) as exc:
        raise InputError(f"FMU state: {exc}") from None
    if not isinstance(s["road_front_only"], bool):
        raise InputError("FMU state: road_front_only must be true or false")
    _finite_number(s, "max_substep")
    if not (1e-6 <= s["max_substep"] <= 0.01):
        raise InputError(f"FMU state: max_substep = {s['max_substep']!r} s is out of range: "
                         "must be >= 1e-06 and <= 0.01")
    _finite_vector(s, "u", 4)
    _finite_vector(s, "v", 4)
    _finite_vector(s, "f", 2)
    _finite_number(s, "t")
    _finite_number(s, "s_out", 0.0)
    if s["x"] is not None:
        _finite_vector(s, "x", tm.state_count(state_suspension(s)))
    h = s["history"]
    if not isinstance(h, dict) or not all(k in h for k in ("t", "z", "v", "z_flat")):
        raise InputError("FMU state: history must have t, z, v and z_flat")
    lengths = {len(h[k]) if isinstance(h[k], (list, tuple, np.ndarray)) else -1 for k in ("t", "z", "v")}
    if len(lengths) != 1 or -1 in lengths:
        raise InputError("FMU state: history t, z, v must be lists of one length")
    vals = np.asarray([*h["t"], *h["z"], *h["v"], h["z_flat"]], dtype=float)
    if not np.all(np.isfinite(vals)) or np.any(np.diff(np.asarray(h["t"], dtype=float)) <= 0):
        raise InputError("FMU state: history must be finite with increasing times")
