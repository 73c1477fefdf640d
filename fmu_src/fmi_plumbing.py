"""FMI 2.0 plumbing shared by the TruckCab facade; no physics here.

What pythonfmu 0.7.0 leaves out and this module adds:

* Declarative variables with SI unit, min/max and description, and a
  complete model description: UnitDefinitions (with base units), units on
  every Real, output dependencies and InitialUnknowns.
* Guarded calls: no Python exception ever leaves a call (pythonfmu would turn
  it into fmi2Fatal and destroy the instance).  Problems are logged with
  status Error and the call returns normally; the FMU's binary
  (fmi2_bridge.c) turns "an error was logged" into fmi2Error.
* Whole-batch validation: a set call with one bad value changes nothing.
* A complete, JSON-serialized FMU state (numpy arrays included), instead of
  pythonfmu's registered-variables-only state.
"""
from __future__ import annotations

import copy
import json
import math
import re
from dataclasses import dataclass
from typing import Any, Callable, Dict, Optional, Sequence

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

# unit -> exponents of (kg, m, s, rad) for UnitDefinitions/BaseUnit
UNIT_BASE = {
    "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2}, "m": {"m": 1}, "s": {"s": 1},
    "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "rad": {"rad": 1},
    "rad/s2": {"rad": 1, "s": -2}, "rad/s": {"rad": 1, "s": -1}, "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "N/m2": {"kg": 1, "m": -1, "s": -2}, "N/m3": {"kg": 1, "m": -2, "s": -2},
    "N.s2/m2": {"kg": 1, "m": -1}, "Hz": {"s": -1},
}


class InputError(ValueError):
    """A value the host set is not acceptable; the message names it and the allowed range."""


@dataclass
class VarSpec:
    """Metadata pythonfmu does not carry."""

    unit: Optional[str] = None
    min: Optional[float] = None
    max: Optional[float] = None
    depends_on: Optional[Sequence[str]] = None   # outputs: inputs with direct feedthrough


def item_getter(owner, attr: str, key, conv: Optional[Callable] = None) -> Callable[[], Any]:
    """Getter of ``owner.<attr>[key]`` (the container looked up at each call: a state
    load may replace it), converted by ``conv`` if given."""
    if conv is None:
        return lambda: getattr(owner, attr)[key]
    return lambda: conv(getattr(owner, attr)[key])


def item_setter(owner, attr: str, key, then: Optional[Callable[[], None]] = None) -> Callable[[Any], None]:
    """Setter of ``owner.<attr>[key]``; ``then()`` runs after it (to drop what the value invalidates)."""
    def set_(value):
        getattr(owner, attr)[key] = value
        if then is not None:
            then()
    return set_


def attr_setter(owner, attr: str, then: Optional[Callable[[], None]] = None) -> Callable[[Any], None]:
    """Setter of ``owner.<attr>``; ``then()`` runs after it."""
    def set_(value):
        setattr(owner, attr, value)
        if then is not None:
            then()
    return set_


# -- Integer twins of String parameters (hosts that drop String bindings: OMSimulator's SSP import) --
def by_number(names: Sequence[str], number: int, chosen: str) -> str:
    """The choice in force: names[number - 1] for number 1..len(names), else ``chosen`` (0: the String's)."""
    return names[number - 1] if number else chosen


def check_number(name: str, value: int, names: Sequence[str], twin: str) -> None:
    """Raise InputError unless ``value`` is 0..len(names) (the Integer twin ``name`` of String ``twin``)."""
    if not 0 <= value <= len(names):
        raise InputError(f"{name} = {value!r} is out of range: must be >= 0 and <= {len(names)} "
                         f"(0: as {twin} says; {', '.join(f'{k}: {n}' for k, n in enumerate(names, 1))})")


def number_description(what: str, names: Sequence[str], twin: str) -> str:
    """The model description's text of an Integer twin."""
    return (f"{what} by number, for hosts without String parameters: 0 = as {twin} says; "
            + ", ".join(f"{k} = {n}" for k, n in enumerate(names, start=1)) + f" (overrides {twin})")


class GuardedSlave(Fmi2Slave):
    """Fmi2Slave whose calls never raise and whose model description is complete.

    Subclasses register variables with ``add_real``/``add_string``/``add_boolean``,
    implement ``validate_set(name, value)`` (raise InputError to reject a value),
    ``step(t, h)``, ``initialize()`` and ``state_dict()``/``load_state_dict()``.
    """

    # the same for every TruckCab FMU (each sets its own description)
    author = "TruckCab developers"
    version = "0.1.0"
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.meta: Dict[str, VarSpec] = {}
        self.mode = "instantiated"                    # -> "initialization" -> "step"
        self.start_time = 0.0
        # the FMI 3.0 binary (fmi3_bridge.c) passes fmi_version=3: messages then name its functions
        self.fmi_version = 3 if kwargs.get("fmi_version") == 3 else 2

    # -- registration ---------------------------------------------------
    def _add(self, cls, name, getter, setter, causality, variability, description, spec, **kw):
        var = cls(name, causality=causality, variability=variability, description=description,
                  getter=getter, setter=setter, **kw)
        self.register_variable(var, nested=False)
        self.meta[name] = spec
        return var

    def add_real(self, name, getter, setter=None, *, causality, description, unit=None,
                 min=None, max=None, variability=None, depends_on=None, start=None):
        if variability is None:
            variability = (Fmi2Variability.continuous if causality in (Fmi2Causality.input, Fmi2Causality.output)
                           else Fmi2Variability.tunable)
        return self._add(Real, name, getter, setter, causality, variability, description,
                         VarSpec(unit, min, max, depends_on), start=start)

    def add_string(self, name, getter, setter, *, description, variability=Fmi2Variability.fixed):
        return self._add(String, name, getter, setter, Fmi2Causality.parameter, variability, description, VarSpec())

    def add_integer(self, name, getter, setter, *, description, variability=Fmi2Variability.fixed, start=None):
        return self._add(Integer, name, getter, setter, Fmi2Causality.parameter, variability, description,
                         VarSpec(), start=start)

    def add_boolean(self, name, getter, setter, *, description, variability=Fmi2Variability.fixed):
        return self._add(Boolean, name, getter, setter, Fmi2Causality.parameter, variability, description, VarSpec())

    # -- hooks for subclasses --------------------------------------------
    def validate_set(self, name: str, value: Any) -> None:  # pragma: no cover - overridden
        pass

    def initialize(self) -> None:  # pragma: no cover - overridden
        pass

    def step(self, t: float, h: float) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def state_dict(self) -> Dict[str, Any]:  # pragma: no cover - overridden
        return {}

    def initial_dependencies(self) -> Dict[str, Sequence[str]]:
        """Output name -> the knowns (inputs and parameters, by name) it depends on in
        Initialization Mode, for the model description's InitialUnknowns; an output left out
        depends on all knowns.  Build time only (it may take a while)."""
        return {}

    def load_state_dict(self, state: Dict[str, Any]) -> None:  # pragma: no cover - overridden
        pass

    # -- error reporting -------------------------------------------------
    def report(self, message: str, status: Fmi2Status = Fmi2Status.error) -> None:
        if self.fmi_version == 3:
            message = fmi3_names(message)
        self.log(message, status)

    def _guard(self, what: str, fn: Callable[[], Any], fallback: Any = None) -> Any:
        try:
            return fn()
        except InputError as exc:
            self.report(f"{what}: {exc}")
        except Exception as exc:  # a bug must not take the host down
            self.report(model_failed(what, exc, type(self).__name__))
        return fallback

    def _check_vrs(self, kind, vrs) -> None:
        """Raise InputError for a value reference that is no variable, or not one of ``kind``
        (the message names the types in the host's FMI version: Real or Float64)."""
        for vr in vrs:
            var = self.vars.get(vr)
            if var is None:
                raise InputError(f"value reference {vr} is not a variable of {type(self).__name__}; "
                                 "nothing was done")
            if not isinstance(var, kind):
                raise InputError(f"value reference {vr} is {var.name}, a {self._type_name(type(var))} "
                                 f"variable, not a {self._type_name(kind)} one; nothing was done")

    def _type_name(self, kind) -> str:
        return TYPE_NAMES[kind.__name__][self.fmi_version == 3]

    # -- setting values: validate the whole batch, then apply -------------
    def _set_values(self, kind, vrs, values, convert):
        def run():
            pairs = []
            for vr, value in zip(vrs, values):
                self._check_vrs(kind, (vr,))
                var = self.vars[vr]
                if var.causality == Fmi2Causality.output:
                    raise InputError(f"{var.name} is an output and cannot be set")
                if var.setter is None:
                    raise InputError(f"{var.name} cannot be set")
                if var.variability == Fmi2Variability.fixed and self.mode == "step":
                    raise InputError(f"{var.name} is a fixed parameter: set it before initialization "
                                     "or after fmi2Reset")
                value = convert(value)
                self.validate_set(var.name, value)
                pairs.append((var, value))
            for var, value in pairs:
                var.setter(value)
        self._guard("fmi2Set" + kind.__name__, run)

    def set_real(self, vrs, values):
        self._set_values(Real, vrs, values, float)

    def set_boolean(self, vrs, values):
        self._set_values(Boolean, vrs, values, bool)

    def set_string(self, vrs, values):
        self._set_values(String, vrs, values, str)

    def set_integer(self, vrs, values):
        self._set_values(Integer, vrs, values, int)

    def _get_values(self, kind, vrs, get, fallback):
        def run():
            self._check_vrs(kind, vrs)
            return get(vrs)
        return self._guard("fmi2Get" + kind.__name__, run, [fallback] * len(vrs))

    def get_real(self, vrs):
        return self._get_values(Real, vrs, super().get_real, math.nan)

    def get_integer(self, vrs):
        return self._get_values(Integer, vrs, super().get_integer, 0)

    def get_boolean(self, vrs):
        return self._get_values(Boolean, vrs, super().get_boolean, False)

    def get_string(self, vrs):
        return self._get_values(String, vrs, super().get_string, "")

    # -- life cycle --------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = float(start_time)

    def enter_initialization_mode(self):
        self.mode = "initialization"

    def exit_initialization_mode(self):
        def run():
            self.initialize()
            self.mode = "step"
        self._guard("fmi2ExitInitializationMode", run)

    def do_step(self, current_time, step_size):
        def run():
            if self.mode != "step":
                raise InputError("fmi2DoStep before fmi2ExitInitializationMode succeeded")
            if not (step_size > 0.0 and math.isfinite(step_size)):
                raise InputError(f"communication step size = {step_size!r} s: must be > 0 and finite")
            self.step(current_time, step_size)
        self._guard(step_call(current_time, step_size), run)
        return True

    # -- FMU state -------------------------------------------------------
    def _get_fmu_state(self):
        return self._guard("fmi2GetFMUstate", lambda: copy.deepcopy(
            {"mode": self.mode, "start_time": self.start_time, "model": self.state_dict()}), {})

    def _set_fmu_state(self, state):
        def run():
            if not isinstance(state, dict) or "model" not in state:
                raise InputError("not a TruckCab FMU state")
            if state.get("mode") not in ("instantiated", "initialization", "step"):
                raise InputError(f"FMU state: mode {state.get('mode')!r} is not a mode of the FMU")
            t0 = state.get("start_time")
            if isinstance(t0, bool) or not isinstance(t0, (int, float)) or not math.isfinite(t0):
                raise InputError(f"FMU state: start_time = {t0!r} must be a finite number")
            self.load_state_dict(copy.deepcopy(state["model"]))     # validates before changing anything
            self.mode, self.start_time = state["mode"], float(t0)
        self._guard("fmi2SetFMUstate", run)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return json.dumps(_to_jsonable(state), allow_nan=True).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        try:
            return _from_jsonable(json.loads(data.decode("utf-8")))
        except Exception:
            return {}   # _set_fmu_state reports it

    # -- model description -------------------------------------------------
    def to_xml(self, model_options: Optional[Dict[str, str]] = None):
        root = super().to_xml(model_options if model_options is not None else {})
        complete_model_description(root, self.vars, self.meta, self.initial_dependencies())
        return root


# pythonfmu's variable classes -> the type's name in FMI 2.0 and in FMI 3.0
TYPE_NAMES = {"Real": ("Real", "Float64"), "Integer": ("Integer", "Int32"), "Boolean": ("Boolean", "Boolean"),
              "String": ("String", "String")}


def step_call(t: float, h: float) -> str:
    """fmi2DoStep with its arguments, for a message (fmi3_names makes it fmi3DoStep)."""
    return f"fmi2DoStep(currentCommunicationPoint = {t!r} s, communicationStepSize = {h!r} s)"


def model_failed(what: str, exc: Exception, model: str) -> str:
    """The message of an exception no check foresaw: the call and its arguments (what), that the
    model failed on them, and the exception, so that the host can tell it from a refused argument."""
    return (f"{what}: the model {model} failed on these arguments ({type(exc).__name__}: {exc}); "
            "the values set are accepted by every check, so this is a defect of the FMU: please report it")


# FMI 2.0 function names -> their FMI 3.0 counterparts (the rest only change the prefix)
FMI3_NAMES = {"SetReal": "SetFloat64", "GetReal": "GetFloat64", "SetInteger": "SetInt32",
              "GetInteger": "GetInt32", "GetFMUstate": "GetFMUState", "SetFMUstate": "SetFMUState",
              "SerializeFMUstate": "SerializeFMUState", "DeSerializeFMUstate": "DeserializeFMUState",
              "SetupExperiment": "EnterInitializationMode"}


def fmi3_names(message: str) -> str:
    """``message`` with every fmi2 function name replaced by the FMI 3.0 one (fmi2SetReal -> fmi3SetFloat64)."""
    return re.sub(r"\bfmi2([A-Za-z]+)", lambda m: "fmi3" + FMI3_NAMES.get(m[1], m[1]), message)


def _to_jsonable(obj):
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": obj.tolist(), "dtype": str(obj.dtype), "shape": list(obj.shape)}
    if isinstance(obj, dict):
        return {k: _to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    return obj


def _from_jsonable(obj):
    if isinstance(obj, dict):
        if "__ndarray__" in obj:
            return np.array(obj["__ndarray__"], dtype=obj["dtype"]).reshape(obj["shape"])
        return {k: _from_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_from_jsonable(v) for v in obj]
    return obj


def initial_unknown_attributes(deps: Optional[Sequence[str]], ref: Callable[[str], int]) -> Dict[str, str]:
    """The dependency attributes of an InitialUnknown: ``deps`` (names, None: all knowns, no
    attribute) as the references ``ref`` gives them (FMI 2.0: indices, FMI 3.0: value references),
    in increasing order, as the standard asks."""
    if deps is None:
        return {}
    refs = sorted(ref(d) for d in deps)
    attrs = {"dependencies": " ".join(map(str, refs))}
    if refs:
        attrs["dependenciesKind"] = " ".join("dependent" for _ in refs)
    return attrs


def complete_model_description(root, variables, meta: Dict[str, VarSpec],
                               initial: Optional[Dict[str, Sequence[str]]] = None) -> None:
    """Add UnitDefinitions, units/min/max and a full ModelStructure to pythonfmu's XML
    (``initial``: GuardedSlave.initial_dependencies)."""
    from xml.etree.ElementTree import Element, SubElement

    used = sorted({m.unit for m in meta.values() if m.unit})
    units = Element("UnitDefinitions")
    for u in used:
        unit = SubElement(units, "Unit", name=u)
        SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNIT_BASE[u].items()})
    # schema order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
    children = list(root)
    pos = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
    root.insert(pos, units)

    index = {}
    mv = root.find("ModelVariables")
    for i, (sv, var) in enumerate(zip(mv.findall("ScalarVariable"), variables.values())):
        index[var.name] = i + 1
        spec = meta.get(var.name)
        real = sv.find("Real")
        if spec is None or real is None:
            continue
        if spec.unit:
            real.set("unit", spec.unit)
        if spec.min is not None:
            real.set("min", f"{spec.min:.16g}")
        if spec.max is not None:
            real.set("max", f"{spec.max:.16g}")

    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = [v for v in variables.values() if v.causality == Fmi2Causality.output]
    out_node = SubElement(structure, "Outputs")
    init_node = SubElement(structure, "InitialUnknowns")
    for v in outputs:
        deps = meta[v.name].depends_on or ()
        dep_idx = " ".join(str(index[d]) for d in deps)
        attrs = {"index": str(index[v.name]), "dependencies": dep_idx}
        if deps:
            attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
        SubElement(out_node, "Unknown", attrs)
    for v in outputs:
        # in Initialization Mode on inputs and parameters alike (no attribute: on all knowns)
        SubElement(init_node, "Unknown", {"index": str(index[v.name]),
                                          **initial_unknown_attributes((initial or {}).get(v.name), index.get)})
