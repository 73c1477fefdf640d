"""RoadProfile: FMI 2.0 co-simulation FMU that outputs the road under four axles.

For hosts that have no road source of their own: connect its road_z_i and
road_v_i outputs to TruckCab's inputs.  The profile is any road of the
harness (road_profiles.road_from_spec): the paper's PSD, ISO 8608 classes,
bumps, potholes, steps, sweeps.  Outputs are the values at the current
time; the front axle is at x = speed * time, axle j at x - x_j.  A host
without String parameters chooses the road by the Integer road_id and the
event's Real numbers (road_profiles.ROAD_KINDS, EVENT_SPEC).
"""
from __future__ import annotations

import math

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Variability

import road_profiles as rp
from fmi_plumbing import (GuardedSlave, InputError, attr_setter, check_number, item_getter, item_setter,
                          number_description)

OUT = Fmi2Causality.output
PAR = Fmi2Causality.parameter
SEED_RANGE = (0, 2 ** 31 - 1)       # numpy's generator seeds are >= 0; fmi2Integer is 32-bit signed
BOUNDS = {"speed": (0.0, 100.0), "x2": (0.0, 100.0), "x3": (0.0, 100.0), "x4": (0.0, 100.0),
          "profile_length": (1.0, 1e6), "f_min": (1e-3, 1e3), "f_max": (1e-3, 1e3)}


class RoadProfile(GuardedSlave):
    """Road elevation and rate under the four axles of TruckCab."""

    description = "Road profile source for TruckCab: paper PSD, ISO 8608 classes A-H and discrete events"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.road = "paper"
        self.seed = 0
        self.p = {"speed": 80 / 3.6, "x2": 3.65, "x3": 12.75, "x4": 13.9, "profile_length": 2000.0,
                  "f_min": 0.1, "f_max": 40.0}
        self.road_id = 0
        self.event = {name: spec[0] for name, spec in rp.EVENT_PARAMS.items()}
        self.t = 0.0
        self._profile = None
        self._y = np.zeros(8)
        self.add_string("road", lambda: self.road, attr_setter(self, "road"),
                        description=f"Road: {rp.ROAD_SPEC_HELP}")
        self.add_integer("seed", lambda: self.seed, attr_setter(self, "seed"), start=0,
                         description=f"Random road seed (random phases), {SEED_RANGE[0]}..{SEED_RANGE[1]}")
        units = {"speed": "m/s", "x2": "m", "x3": "m", "x4": "m", "profile_length": "m", "f_min": "Hz", "f_max": "Hz"}
        desc = {"speed": "Vehicle speed", "x2": "Tractor rear axle behind the front axle",
                "x3": "Semitrailer first axle behind the front axle",
                "x4": "Semitrailer second axle behind the front axle",
                "profile_length": "Length after which a random profile repeats (frequency grid 1/length)",
                "f_min": "Lowest temporal frequency of a random road",
                "f_max": "Highest temporal frequency of a random road"}
        bounds = BOUNDS
        for name in self.p:
            self.add_real(name, item_getter(self, "p", name), item_setter(self, "p", name), causality=PAR,
                          variability=Fmi2Variability.fixed,
                          unit=units[name], description=desc[name],
                          start=self.p[name], min=bounds[name][0], max=bounds[name][1])
        for i in range(4):
            self.add_real(f"road_z_{i + 1}", self._out(i), causality=OUT, unit="m",
                          description=f"Road elevation under axle {i + 1}")
        for i in range(4):
            self.add_real(f"road_v_{i + 1}", self._out(4 + i), causality=OUT, unit="m/s",
                          description=f"Road vertical rate under axle {i + 1}")
        # (registered last: the value references before them stay as they were)
        self.add_integer("road_id", lambda: self.road_id, attr_setter(self, "road_id"), start=0,
                         description=number_description("Road", rp.ROAD_KINDS, "road") + "; an event's numbers are "
                         "event_size, event_length, event_at, sweep_f0, sweep_f1 (csv:PATH has no number)")
        for name, (start, unit, lo, hi, text) in rp.EVENT_PARAMS.items():
            self.add_real(name, item_getter(self, "event", name), item_setter(self, "event", name), causality=PAR,
                          variability=Fmi2Variability.fixed, unit=unit, description=text, start=start, min=lo, max=hi)

    @property
    def road_spec(self) -> str:
        """The road in force: road_id's (with the event parameters) if it is not 0, else road's."""
        return rp.road_by_number(self.road_id, self.event) if self.road_id else self.road

    def _out(self, k):
        def get():
            if self.mode != "step":
                self._preview()
            return float(self._y[k])
        return get

    def _preview(self):
        """Outputs before initialization has finished: the road at the start time
        for the parameters set so far (a master that passes values on in
        initialization mode then starts TruckCab in equilibrium with it).  A
        setting that initialization would refuse raises InputError (the getter
        reports it, with the values NaN and fmi2Error: never a made-up road)."""
        key = (self.road_spec, self.seed, tuple(self.p.values()), self.start_time)
        if getattr(self, "_preview_key", None) != key:
            self._preview_key, self._preview_error = key, None
            try:
                self.initialize()
            except InputError as exc:
                self._preview_error = str(exc)
        if self._preview_error is not None:
            raise InputError(self._preview_error)

    def validate_set(self, name, value):
        if name == "road":
            try:
                rp.road_from_spec(value, 20.0)
            except ValueError as exc:
                raise InputError(str(exc)) from None
        elif name == "road_id":
            check_number(name, value, rp.ROAD_KINDS, "road")
        elif name in rp.EVENT_PARAMS:
            lo, hi = rp.EVENT_PARAMS[name][2:4]
            if not (math.isfinite(value) and lo <= value <= hi):
                raise InputError(f"{name} = {value!r} {rp.EVENT_PARAMS[name][1]} is out of range: must be >= {lo:g} "
                                 f"and <= {hi:g} (its min/max in the model description)")
        elif name == "seed":
            if not SEED_RANGE[0] <= value <= SEED_RANGE[1]:
                raise InputError(f"seed = {value!r} is out of range: must be >= {SEED_RANGE[0]} and "
                                 f"<= {SEED_RANGE[1]}")
        elif name in self.p:
            lo, hi = BOUNDS[name]
            bad = not math.isfinite(value) or value > hi or (value <= lo if name == "speed" else value < lo)
            if bad:
                raise InputError(f"{name} = {value!r} is out of range: must be {'>' if name == 'speed' else '>='} "
                                 f"{lo:g} and <= {hi:g} (its min/max in the model description)")

    def _evaluate(self):
        x = self.p["speed"] * self.t - np.array([0.0, self.p["x2"], self.p["x3"], self.p["x4"]])
        self._y[:4] = self._profile.elevation(x)
        self._y[4:] = self.p["speed"] * self._profile.slope(x)

    def initial_dependencies(self):
        # the road at the start time under axle i: its spec, seed, band, speed and the axle's place
        common = ["road", "seed", "speed", "profile_length", "f_min", "f_max", "road_id", *rp.EVENT_PARAMS]
        return {f"road_{q}_{i + 1}": common + ([f"x{i + 1}"] if i else []) for q in "zv" for i in range(4)}

    def initialize(self):
        if not self.p["f_min"] < self.p["f_max"]:
            raise InputError(f"f_min = {self.p['f_min']} must be below f_max = {self.p['f_max']}")
        spec = self.road_spec
        try:
            prof = rp.road_from_spec(spec, self.p["speed"], seed=int(self.seed),
                                     f_band=(self.p["f_min"], self.p["f_max"]))
        except ValueError as exc:
            if not self.road_id:
                raise InputError(str(exc)) from None
            names = ", ".join(f"{key} = {name}" for key, name in rp.EVENT_SPEC.get(spec.partition(":")[0], ()))
            raise InputError(f"road_id = {self.road_id} chooses {spec!r}{f' ({names})' if names else ''}: "
                             f"{exc}") from None
        if isinstance(prof, rp.RandomRoad):
            # its components (frequency grid, PSD, random phases) once, not at every step
            prof = rp.SumOfSines(*prof.components(self.p["profile_length"]), name=prof.name)
        self._profile = prof
        self.t = self.start_time
        self._evaluate()

    def step(self, t, h):
        self.t = t + h
        self._evaluate()
        if not math.isfinite(self._y.sum()):        # one sum: an output not finite is an error
            k = int(np.flatnonzero(~np.isfinite(self._y))[0])
            name = f"road_{'zv'[k // 4]}_{k % 4 + 1}"
            raise InputError(f"output {name} = {self._y[k]!r} is not finite at t = {self.t} s")

    def state_dict(self):
        return {"t": self.t, "road": self.road, "seed": self.seed, "p": dict(self.p), "road_id": self.road_id,
                "event": dict(self.event)}

    def load_state_dict(self, s):
        # road_id and event are absent in states saved before they existed
        road_id, event = s.get("road_id", 0), {**{n: e[0] for n, e in rp.EVENT_PARAMS.items()}, **s.get("event", {})}
        if isinstance(road_id, bool) or not isinstance(road_id, int) or not 0 <= road_id <= len(rp.ROAD_KINDS):
            raise InputError(f"FMU state: road_id = {road_id!r} is out of range: must be >= 0 and "
                             f"<= {len(rp.ROAD_KINDS)}")
        self.road, self.seed, self.p = s["road"], s["seed"], dict(s["p"])
        self.road_id, self.event = road_id, event
        self.t = s["t"]
        if self.mode == "step":
            self.initialize()
            self.t = s["t"]
            self._evaluate()
