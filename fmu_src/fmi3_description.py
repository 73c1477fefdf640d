"""The FMI 3.0 model description of a GuardedSlave; no physics here.

The FMI 3.0 twin of each FMU (build_fmu.py, dist/fmi3/) runs the same Python
slave as the FMI 2.0 one, with the same value references; this module writes
its modelDescription.xml from the slave's own variables and metadata
(fmi_plumbing.VarSpec), as fmi_plumbing.complete_model_description does for
FMI 2.0:

* Real -> Float64, Integer -> Int32, Boolean -> Boolean, String -> String
  (with a <Start value=.../> child, as FMI 3.0 writes string start values);
  names, descriptions, causalities, variabilities, start values, units,
  min/max unchanged.
* `suspension` and the controller's `law` stay String parameters: their
  values are names, which FMI 3.0's String type carries directly, so a host
  sets the same text as for FMI 2.0 and the slave checks it (an Enumeration
  would need an integer mapping in every host and in the slave); their
  Integer twins (`suspension_id`, `law_id`, ...: hosts that drop Strings)
  are Int32.
* FMI 3.0 asks for exactly one independent variable: `time` (s) gets the
  value reference after the slave's last one; the FMU's binary answers it.
* UnitDefinitions with base units, the default experiment, LogCategories,
  ModelStructure with Output (dependencies by value reference, as in FMI 3.0)
  and InitialUnknown entries (their dependencies: GuardedSlave.initial_dependencies).
Used at build time only (build_fmu.py); nothing here runs inside the FMU.
"""
from __future__ import annotations

import datetime
import math
from typing import Dict, Optional
from xml.etree.ElementTree import Element, SubElement, indent, tostring

from pythonfmu import __version__ as PYTHONFMU_VERSION
from pythonfmu.enums import Fmi2Causality
from pythonfmu.variables import Boolean, Integer, Real, String

from fmi_plumbing import UNIT_BASE, initial_unknown_attributes

TYPE_TAG = {Real: "Float64", Integer: "Int32", Boolean: "Boolean", String: "String"}

LOG_CATEGORIES = {
    "logStatusWarning": "Log messages with fmi3Warning status.",
    "logStatusDiscard": "Log messages with fmi3Discard status.",
    "logStatusError": "Log messages with fmi3Error status.",
    "logStatusFatal": "Log messages with fmi3Fatal status.",
    "logAll": "Log all messages.",
}


def time_value_reference(slave) -> int:
    """Value reference of the independent variable `time`: the one after the slave's last."""
    return max(slave.vars) + 1 if slave.vars else 0


def _start_text(var) -> Optional[str]:
    if isinstance(var, Boolean):
        return "true" if var.getter() else "false"
    if isinstance(var, Integer):
        return str(int(var.getter()))
    if isinstance(var, String):
        return str(var.getter())
    value = float(var.getter())
    return repr(value) if math.isfinite(value) else None


def _needs_start(var) -> bool:
    return var.causality in (Fmi2Causality.input, Fmi2Causality.parameter)


def model_description(slave, instantiation_token: str, model_identifier: str,
                      generation_tool: Optional[str] = None) -> str:
    """modelDescription.xml text (FMI 3.0, co-simulation) for ``slave``, a GuardedSlave instance."""
    meta: Dict = getattr(slave, "meta", {})
    attrib = {"fmiVersion": "3.0", "modelName": slave.modelName or model_identifier,
              "instantiationToken": instantiation_token}
    for attr in ("description", "author", "version", "license", "copyright"):
        value = getattr(type(slave), attr, getattr(slave, attr, None))
        if value is not None:
            attrib[attr] = str(value)
    attrib["generationTool"] = generation_tool or f"TruckCab build_fmu.py (PythonFMU {PYTHONFMU_VERSION} slave)"
    attrib["generationDateAndTime"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    attrib["variableNamingConvention"] = "flat"
    root = Element("fmiModelDescription", attrib)

    SubElement(root, "CoSimulation", {
        "modelIdentifier": model_identifier,
        "needsExecutionTool": "true",                 # a Python 3 with numpy and scipy (as the FMI 2.0 one)
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false",
        "providesPerElementDependencies": "false",
        "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false",
        "canHandleVariableCommunicationStepSize": "true",
    })

    used = sorted({m.unit for m in meta.values() if m.unit} | {"s"})
    units = SubElement(root, "UnitDefinitions")
    for u in used:
        unit = SubElement(units, "Unit", name=u)
        SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNIT_BASE[u].items()})

    cats = SubElement(root, "LogCategories")
    for name, desc in LOG_CATEGORIES.items():
        SubElement(cats, "Category", name=name, description=desc)

    ex = getattr(type(slave), "default_experiment", getattr(slave, "default_experiment", None))
    if ex is not None:
        e = {}
        for key, value in (("startTime", ex.start_time), ("stopTime", ex.stop_time),
                           ("tolerance", ex.tolerance), ("stepSize", ex.step_size)):
            if value is not None:
                e[key] = repr(float(value))
        SubElement(root, "DefaultExperiment", e)

    mv = SubElement(root, "ModelVariables")
    tvr = time_value_reference(slave)
    SubElement(mv, "Float64", {"name": "time", "valueReference": str(tvr), "causality": "independent",
                               "variability": "continuous", "unit": "s",
                               "description": "Simulation time (the FMU's communication point)"})
    vr_of = {}
    for vr, var in slave.vars.items():
        tag = TYPE_TAG[type(var)] if type(var) in TYPE_TAG else next(
            t for cls, t in TYPE_TAG.items() if isinstance(var, cls))
        vr_of[var.name] = vr
        a = {"name": var.name, "valueReference": str(vr)}
        if var.description:
            a["description"] = var.description
        a["causality"] = var.causality.name
        if var.variability is not None:
            a["variability"] = var.variability.name
        spec = meta.get(var.name)
        if tag == "Float64" and spec is not None:
            if spec.unit:
                a["unit"] = spec.unit
            if spec.min is not None:
                a["min"] = f"{spec.min:.16g}"
            if spec.max is not None:
                a["max"] = f"{spec.max:.16g}"
        start = _start_text(var) if _needs_start(var) else None
        if start is not None and tag != "String":
            a["start"] = start
        el = SubElement(mv, tag, a)
        if start is not None and tag == "String":
            SubElement(el, "Start", value=start)

    ms = SubElement(root, "ModelStructure")
    outputs = [(vr, v) for vr, v in slave.vars.items() if v.causality == Fmi2Causality.output]
    for vr, v in outputs:
        spec = meta.get(v.name)
        deps = list((spec.depends_on if spec is not None else None) or ())
        a = {"valueReference": str(vr), "dependencies": " ".join(str(vr_of[d]) for d in deps)}
        if deps:
            a["dependenciesKind"] = " ".join("dependent" for _ in deps)
        SubElement(ms, "Output", a)
    initial = slave.initial_dependencies() if hasattr(slave, "initial_dependencies") else {}
    for vr, v in outputs:
        # in Initialization Mode on inputs and parameters alike (no attribute: on all knowns)
        SubElement(ms, "InitialUnknown", {"valueReference": str(vr),
                                          **initial_unknown_attributes(initial.get(v.name), vr_of.get)})

    indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"
