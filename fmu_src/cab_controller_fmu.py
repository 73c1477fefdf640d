"""CabController: FMI 2.0 co-simulation facade over cab_control.

Inputs are TruckCab outputs of the same names (connect them one to one),
outputs the two actuator forces (connect to TruckCab's cab_force_front/rear).
The laws and the actuator are in cab_control.py; this file is only the FMI view.
"""
from __future__ import annotations

import math

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Variability

import cab_control as cc
import truckcab_model as tm
from fmi_plumbing import (GuardedSlave, InputError, attr_setter, by_number, check_number, item_getter, item_setter,
                          number_description)

IN = Fmi2Causality.input
OUT = Fmi2Causality.output
PAR = Fmi2Causality.parameter
_TRUCK_OUT = {name: (unit, desc) for name, unit, desc in tm.OUTPUTS}


class CabController(GuardedSlave):
    """Active / semi-active cab suspension controller for TruckCab."""

    description = ("Cab suspension controller for TruckCab: passive, skyhook, groundhook, semi-active "
                   "(skyhook-clipped damper) and LQR state feedback, with force saturation and actuator lag")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.law = "passive"
        self.law_id = 0                 # 0: the law is `law`; k = 1..5: cc.LAWS[k - 1] (for hosts without strings)
        self.params = dict(cc.DEFAULTS)
        self.y = np.zeros(len(cc.INPUTS))
        self.ctrl = None
        self._initial = (None, None)    # before initialization: ((law, params), the controller it will start as)
        for i, name in enumerate(cc.INPUTS):
            unit, desc = _TRUCK_OUT[name]
            self.add_real(name, item_getter(self, "y", i, float), item_setter(self, "y", i), causality=IN,
                          unit=unit, start=0.0,
                          description=f"Measurement: TruckCab output {name} ({desc})")
        for j, (name, mount) in enumerate(zip(cc.FORCES, tm.MOUNTS)):
            self.add_real(name, self._force(j), causality=OUT, unit="N",
                          depends_on=[f"cab_defl_rate_{mount}"],
                          description=f"Actuator force at the {mount} cab mount, + pushes cab and frame apart "
                          "(connect to TruckCab's input of the same name)")
        self.add_string("law", lambda: self.law, attr_setter(self, "law"),
                        description="Control law: " + " | ".join(cc.LAWS))
        for p in cc.PARAMS:
            self.add_real(p.name, item_getter(self, "params", p.name), item_setter(self, "params", p.name),
                          causality=PAR,
                          variability=Fmi2Variability.fixed, unit=p.unit, start=p.default,
                          min=p.lower, max=p.upper, description=p.description)
        # (registered last: the value references before it stay as they were)
        # a host that drops String parameters (OMSimulator's SSP import) chooses the law by number
        self.add_integer("law_id", lambda: self.law_id, attr_setter(self, "law_id"), start=0,
                         description=number_description("Control law", cc.LAWS, "law"))

        # value reference -> position in y, for the fast path of set_real
        self._in_pos = {vr: cc.INPUTS.index(v.name) for vr, v in self.vars.items() if v.name in cc.INPUTS}

    def set_real(self, vrs, values):
        """Measurements every step: one vectorized check instead of the generic
        per-value path (which still handles everything else, errors included)."""
        if self.mode == "step":
            pos = [self._in_pos.get(vr) for vr in vrs]
            vals = np.asarray(values, dtype=float)
            if None not in pos and vals.shape == (len(pos),) and np.all(np.isfinite(vals)):
                self.y[pos] = vals
                return
        super().set_real(vrs, values)

    def _force(self, j):
        def get():
            ctrl = self.ctrl if self.ctrl is not None else self.initial_controller()
            return float(ctrl.outputs(self.y)[j])
        return get

    def initial_controller(self) -> cc.Controller:
        """Before initialization (Initialization Mode): the controller initialization will start,
        for the law and parameters set so far (its actuator at rest: force 0, the semi-active
        damper at c_min), so that the outputs read now are those read after initialization.
        Rebuilt when the law or a parameter changed (the LQR design once per setting);
        initialize takes it over.  An invalid setting raises InputError (the getter reports it)."""
        key = (self.active_law, tuple(self.params.items()))
        if self._initial[0] != key:
            try:
                self._initial = (key, cc.Controller(self.active_law, self.params))
            except cc.ControlError as exc:
                raise InputError(str(exc)) from None
        return self._initial[1]

    # -- validation ----------------------------------------------------------
    @property
    def active_law(self) -> str:
        """The law in force: law_id's if it is not 0, else law's."""
        return by_number(cc.LAWS, self.law_id, self.law)

    def validate_set(self, name, value):
        if name == "law_id":
            check_number(name, value, cc.LAWS, "law")
        elif name == "law":
            if value not in cc.LAWS:
                raise InputError(f"law = {value!r} is not allowed: use one of {', '.join(cc.LAWS)}")
        elif name in cc.PARAM_BY_NAME:
            try:
                cc.PARAM_BY_NAME[name].check(value)
            except cc.ControlError as exc:
                raise InputError(str(exc)) from None
        elif self.mode == "step" and not math.isfinite(value):
            # before initialization a host may pass on TruckCab's not yet defined outputs
            raise InputError(f"measurement {name} = {value!r} is not finite")

    def initial_dependencies(self):
        # the actuator starts at rest (force 0) for every law but semi-active: -clip(c_min rate, f_max)
        return {name: [f"cab_defl_rate_{mount}", "law", "law_id", "c_min", "f_max"]
                for name, mount in zip(cc.FORCES, tm.MOUNTS)}

    def initialize(self):
        self.ctrl = self.initial_controller()
        self._initial = (None, None)     # it steps from now on: never handed out again

    def step(self, t, h):
        bad = [n for n, v in zip(cc.INPUTS, self.y) if not math.isfinite(v)]
        if bad:
            raise InputError(f"measurement {bad[0]} = {self.y[cc.INPUTS.index(bad[0])]!r} is not finite")
        self.ctrl.step(self.y, h)
        f = self.ctrl.outputs(self.y)
        if not math.isfinite(sum(f)):               # an output not finite after a step is an error
            j = [math.isfinite(v) for v in f].index(False)
            raise InputError(f"output {cc.FORCES[j]} = {f[j]!r} is not finite after the step from t = {t} s")

    # -- FMU state -------------------------------------------------------
    def state_dict(self):
        return {"law": self.law, "law_id": self.law_id, "params": dict(self.params), "y": self.y.copy(),
                "ctrl": None if self.ctrl is None else self.ctrl.state()}

    def load_state_dict(self, s):
        law_id = int(s.get("law_id", 0))                 # absent in states saved before it existed
        if not 0 <= law_id <= len(cc.LAWS):
            raise InputError(f"FMU state: law_id = {law_id!r} is out of range: must be >= 0 and <= {len(cc.LAWS)}")
        before = self.active_law
        self.law, self.law_id = s["law"], law_id
        rebuild = self.ctrl is None or self.active_law != before or s["params"] != self.params
        self.params = dict(s["params"])
        self.y[:] = s["y"]
        if s["ctrl"] is None:
            self.ctrl = None
            return
        if rebuild:
            self.ctrl = cc.Controller(self.active_law, self.params)
        self.ctrl.load(s["ctrl"])
