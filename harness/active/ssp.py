"""The active cab system as an SSP 1.0 file (System Structure and Parameterization).

``write_ssp`` writes ``<name>.ssp``: a zip with SystemStructure.ssd and, under
resources/, RoadProfile.fmu, CabController.fmu and TruckCab.fmu.  The system
has the components ``road``, ``controller`` and ``truck`` and the connections
of harness.active.connections(road_fmu=True): RoadProfile's eight road
outputs to TruckCab, the controller's measurements from TruckCab's outputs of
the same names, its two forces to TruckCab's cab_force_front/rear.

Parameter values are ParameterBindings inside each component (inline SSV
ParameterSets), one named set per case so that a host can choose it
(``ecos simulate --parameterSet NAME``); libcosim applies the first set and
OMSimulator the last, so ``write_ssp(..., only=NAME)`` (``--set NAME``) writes a
file with that one set.  What every tool reads (docs/hosts.md, "OMSimulator"):

* every String parameter twice, as the String and as its Integer twin: the controller's
  ``law`` and ``law_id``, TruckCab's ``suspension`` and ``suspension_id`` (``cab_fore_aft``
  and ``cab_fore_aft_id`` when set), RoadProfile's ``road`` and ``road_id`` with an event's
  numbers (event_size, event_length, event_at, sweep_f0, sweep_f1; a csv: road has no number)
  (OMSimulator drops String bindings: "Unknown ParameterBinding-type");
* OMSimulator's vendor annotation in the root system (oms:FixedStepMaster with the
  step: it ignores --stepSize for an SSP, and without the annotation it refuses the
  file, "[NewSystem] internal error"), and one in the DefaultExperiment (its own
  defaults: without it every load warns "Wrong/deprecated content"); the other tools
  skip the annotations.
A csv: road has no number: in OMSimulator RoadProfile keeps its default road (paper).
"""
from __future__ import annotations

import html
import math
import sys
import zipfile
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence

from fmu_src import cab_control as cc
from fmu_src import truckcab_model as tm
from fmu_src.road_profiles import road_numbers
from harness import active

SSD_NS = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
          'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
          'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')
ROAD_OUTPUTS = [f"road_{q}_{i}" for q in "zv" for i in range(1, 5)]
OMS_NS = 'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"'
STEP_SIZE = 0.002          # s, the communication step OMSimulator takes from the annotation


def _oms(content: str) -> str:
    return ('<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations>'
            f'{content}</oms:Annotations></ssc:Annotation></ssd:Annotations>')


def oms_annotation(step_size: float) -> str:
    """OMSimulator's vendor annotation of the root system: its fixed-step master ("oms-ma") at step_size s."""
    return _oms('<oms:SimulationInformation><oms:FixedStepMaster description="oms-ma" '
                f'stepSize="{float(step_size)!r}" relativeTolerance="1e-06"/></oms:SimulationInformation>')


def oms_experiment_annotation(name: str) -> str:
    """OMSimulator's vendor annotation of the DefaultExperiment, holding its own defaults (result file
    <name>_res.mat, every step logged, a buffer of 10 steps; --resultFile overrides the file): without it
    OMSimulator warns "Wrong/deprecated content detected" on every load."""
    return _oms(f'<oms:SimulationInformation resultFile="{name}_res.mat" loggingInterval="0" bufferSize="10"/>')


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return f'<ssv:Boolean value="{str(v).lower()}"/>'
    if isinstance(v, int):
        return f'<ssv:Integer value="{v}"/>'
    if isinstance(v, str):
        return f'<ssv:String value="{html.escape(v, quote=True)}"/>'
    return f'<ssv:Real value="{float(v)!r}"/>'


def _bindings(sets: Mapping[str, Mapping[str, Any]]) -> str:
    if not any(sets.values()):
        return ""
    out = []
    for name, values in sets.items():
        params = "".join(f'<ssv:Parameter name="{k}">{_value(v)}</ssv:Parameter>' for k, v in values.items())
        out.append(f'<ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="{name}">'
                   f'<ssv:Parameters>{params}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
                   '</ssd:ParameterBinding>')
    return "<ssd:ParameterBindings>" + "".join(out) + "</ssd:ParameterBindings>"


def _connectors(inputs: Sequence[str], outputs: Sequence[str]) -> str:
    c = [f'<ssd:Connector name="{n}" kind="input"><ssc:Real/></ssd:Connector>' for n in inputs]
    c += [f'<ssd:Connector name="{n}" kind="output"><ssc:Real/></ssd:Connector>' for n in outputs]
    return "<ssd:Connectors>" + "".join(c) + "</ssd:Connectors>"


def system_structure(cases: Mapping[str, Mapping[str, Mapping[str, Any]]], stop_time: float = 10.0,
                     name: str = "truckcab_active", step_size: float = STEP_SIZE) -> str:
    """SystemStructure.ssd text.  cases: {set name: {component: {parameter: value}}}; step_size (s)
    goes into OMSimulator's annotation."""
    if not (0.0 < step_size < math.inf):
        raise ValueError(f"step_size = {step_size!r} s: must be > 0 and finite")
    def sets(comp):
        return {case: dict(v.get(comp, {})) for case, v in cases.items()}
    conns = "".join(f'<ssd:Connection startElement="{s}" startConnector="{o}" endElement="{d}" endConnector="{i}"/>'
                    for s, o, d, i in active.connections(road_fmu=True))
    truck_out = list(cc.INPUTS)
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {SSD_NS} {OMS_NS} name="{name}" version="1.0">
 <ssd:System name="{name}">
  <ssd:Elements>
   <ssd:Component name="road" source="resources/RoadProfile.fmu" type="application/x-fmu-sharedlibrary">
    {_connectors([], ROAD_OUTPUTS)}{_bindings(sets("road"))}</ssd:Component>
   <ssd:Component name="controller" source="resources/CabController.fmu" type="application/x-fmu-sharedlibrary">
    {_connectors(cc.INPUTS, cc.FORCES)}{_bindings(sets("controller"))}</ssd:Component>
   <ssd:Component name="truck" source="resources/TruckCab.fmu" type="application/x-fmu-sharedlibrary">
    {_connectors(ROAD_OUTPUTS + list(cc.FORCES), truck_out)}{_bindings(sets("truck"))}</ssd:Component>
  </ssd:Elements>
  <ssd:Connections>{conns}</ssd:Connections>
  {oms_annotation(step_size)}
 </ssd:System>
 <ssd:DefaultExperiment startTime="0" stopTime="{stop_time!r}">{oms_experiment_annotation(name)}</ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
'''


def case(law: str = "passive", cparams: Optional[Mapping[str, float]] = None,
         params: Optional[Mapping[str, float]] = None, suspension: str = "conventional",
         road: str = "paper", seed: int = 0, speed: float = 80 / 3.6) -> Dict[str, Dict[str, Any]]:
    """One parameter set: {component: {parameter: value}}, checked."""
    cp = {k: float(v) for k, v in (cparams or {}).items()}
    cc.check_parameters(law, cp)
    p = {**(params or {}), "speed": float(speed)}
    tm.check_parameters(p, suspension)
    x = tm.axle_positions({**tm.DEFAULTS, **p})
    # every String parameter also as its Integer twin (OMSimulator drops String bindings)
    truck = {"suspension": suspension, "suspension_id": tm.SUSPENSION_TYPES.index(suspension) + 1, **p}
    if "cab_fore_aft" in p:
        truck["cab_fore_aft_id"] = tm.STRUCTURES["cab_fore_aft"].index(p["cab_fore_aft"]) + 1
    return {"road": {"road": road, **(road_numbers(road) or {}), "seed": int(seed), "speed": float(speed),
                     "x2": float(x[1]), "x3": float(x[2]), "x4": float(x[3])},
            "controller": {"law": law, "law_id": cc.LAWS.index(law) + 1, **cp},
            "truck": truck}


def master_arguments(c: Mapping[str, Mapping[str, Any]]) -> Dict[str, Any]:
    """A case's values as harness.active.system's keyword arguments (law, cparams, params, suspension,
    road_params): the Integer twins dropped from the controller and the truck (the Strings say the same)."""
    twins = ("law", "law_id", "suspension", "suspension_id", "cab_fore_aft_id")
    return {"law": c["controller"]["law"],
            "cparams": {k: v for k, v in c["controller"].items() if k not in twins},
            "params": {k: v for k, v in c["truck"].items() if k not in twins},
            "suspension": c["truck"]["suspension"], "road_params": dict(c["road"])}


def write_ssp(path: Path, cases: Mapping[str, Mapping[str, Mapping[str, Any]]], fmu: Optional[Path] = None,
              stop_time: float = 10.0, only: Optional[str] = None, step_size: float = STEP_SIZE) -> Path:
    """Write the .ssp (atomically: a .part file moved into place); ``only``: just that parameter set
    (OMSimulator applies the last set it reads, libcosim the first); ``step_size`` (s): OMSimulator's."""
    import os
    import tempfile
    from harness import interrupts
    from harness.output import OutputError, check_folder, check_room
    path = Path(path)
    if only is not None:
        if only not in cases:
            raise ValueError(f"--set {only!r}: no such parameter set; the sets are {', '.join(cases)}")
        cases = {only: cases[only]}
    ssd = system_structure(cases, stop_time, step_size=step_size)
    paths = active.fmu_paths(fmu)
    if path.is_dir():
        raise OutputError(path, "it is a folder, not an .ssp file")
    check_folder(path.parent)
    check_room(path.parent, sum(Path(p).stat().st_size for p in paths.values()) + (1 << 20),
               "free some space or choose another --dest")
    part = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with interrupts.deferred():
            fd, part = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}-", suffix=".part", dir=path.parent)
            os.close(fd)
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd)
            for key, fname in (("road", "RoadProfile.fmu"), ("controller", "CabController.fmu"),
                               ("truck", "TruckCab.fmu")):
                interrupts.check()
                z.write(paths[key], f"resources/{fname}")
        os.chmod(part, 0o644)
        os.replace(part, path)          # whole or absent
        part = None
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(path, exc.strerror or str(exc)) from None
    finally:
        if part is not None:
            with interrupts.deferred():
                try:
                    os.unlink(part)
                except OSError:
                    pass
    return path


def study_cases(road: str = "paper", seed: int = 0, speed: float = 80 / 3.6) -> Dict[str, Dict[str, Dict[str, Any]]]:
    """One parameter set per law at docs/active.md's settings (the semi-active damper
    replaces the passive dampers there)."""
    from harness.active.study import LAWS
    return {name: case(law, cp, tp, road=road, seed=seed, speed=speed) for name, (law, cp, tp) in LAWS.items()}


PROG = "python -m harness.active.ssp"


def main(argv=None) -> int:
    """The command line: every option checked before anything is written, the way `truckcab`
    checks its own (harness.options: one-line errors naming the option, exit 2)."""
    from harness.fmu_file import fmu_option
    from harness.options import FMU_SEED, OneLineParser, number
    STEP_OPTION = number(0.0, 1.0, lo_open=True)
    ap = OneLineParser(prog=PROG, description="write the active cab system as an SSP 1.0 file")
    ap.add_argument("--dest", default=None, help="output .ssp (default dist/TruckCabActive.ssp beside the FMUs)")
    ap.add_argument("--road", default="paper", help="RoadProfile's road spec, as `truckcab ride --road` "
                    "(default paper)")
    ap.add_argument("--seed", type=FMU_SEED, default=0, help="RoadProfile's random road seed, 0..2147483647 "
                    "(default 0)")
    ap.add_argument("--set", default=None, dest="only", metavar="NAME",
                    help="write only this parameter set (for OMSimulator, which applies the last one, and libcosim, "
                    "which applies the first); the sets: passive, skyhook, semi-active, lqr")
    ap.add_argument("--step", type=STEP_OPTION, default=STEP_SIZE,
                    help=f"communication step for OMSimulator's annotation, s (default {STEP_SIZE})")
    ap.add_argument("--fmu", default=None, help="TruckCab.fmu whose siblings go in (dist/fmi3/TruckCab.fmu: the "
                    "FMI 3.0 FMUs; default dist/TruckCab.fmu)")
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:               # --help, or a one-line usage error
        return exc.code if isinstance(exc.code, int) else 2
    from harness import interrupts
    from harness.output import OutputError, check_file_target
    previous = interrupts.install()
    try:
        _check_road(args.road, args.seed)
        fmu_option(args.fmu)
        paths = active.fmu_paths(args.fmu)
        for path in paths.values():         # the siblings of --fmu (or the defaults), checked as --fmu is
            fmu_option(path, f"--fmu {args.fmu}: its sibling" if args.fmu else "the FMU")
        dest = Path(args.dest) if args.dest else paths["truck"].parent / "TruckCabActive.ssp"
        named = f"--dest {args.dest}" if args.dest else None
        try:
            check_file_target(dest, ".ssp file")
            write_ssp(dest, study_cases(args.road, args.seed), fmu=paths["truck"], only=args.only,
                      step_size=args.step)
        except OutputError as exc:
            raise exc.named(named) from None
    except interrupts.Interrupted as exc:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return exc.exit_status
    except (ValueError, OSError, RuntimeError) as exc:     # one line: the option or path and the reason
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    finally:
        interrupts.restore(previous)
    print(f"wrote {dest}: parameter sets {args.only or ', '.join(study_cases())}")
    return 0


def _check_road(spec: str, seed: int) -> None:
    """--road as RoadProfile.fmu will read it (a csv: file must exist now): BadOption or BadFile naming it."""
    from harness.errors import BadFile, BadOption
    from harness.road import RoadError, UnreadableFile, road_from_spec
    try:
        road_from_spec(spec, 80 / 3.6, seed=seed)
    except (RoadError, UnreadableFile) as exc:
        raise (BadFile if isinstance(exc, UnreadableFile) else BadOption)(f"--road {spec}: {exc}") from None


if __name__ == "__main__":
    sys.exit(main())
