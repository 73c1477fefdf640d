"""Drive dist/TruckCab.fmu with fmpy.

``FMUSession`` extracts the FMU once and keeps one instance, reset between
runs (fmi2Reset), so sweeps pay the load cost once.  The stepping loop
(``step_loop``) calls the FMU's fmi2SetReal/fmi2DoStep/fmi2GetReal through
fmpy's FMU2Slave bindings on preallocated arrays: every communication step sets all
eight road inputs (elevation and rate) and reads the requested outputs, so
nothing is coarsened or interpolated behind the user's back (fmpy's
simulate_fmu without output_interval would cap a run at 1000 steps).

FMI 2.0 and FMI 3.0 FMUs are both accepted (dist/TruckCab.fmu,
dist/fmi3/TruckCab.fmu): the session reads the model description's version
and drives an FMI 3.0 FMU through fmpy's FMU3Slave, wrapped so that it
answers the FMI 2.0 names the harness uses (``FMU3Session``); ``step_loop``
calls fmi3SetFloat64/fmi3DoStep/fmi3GetFloat64 directly for it.

All pythonfmu instances in one process share one interpreter: run parallel
work in processes (``run_many``, over harness.pool's workers), not threads.

This module is the session and the stepping loop; beside it, each with its own concern:
harness.fmu_file (which FMU: ``ensure_fmu``, the file checks, ``FMUError``),
harness.resources (CPUs, memory, ``check_run_size``) and harness.pool (the worker
processes).  Their public names are re-exported here as the same objects, so
``harness.simulate`` keeps every path scripts use.
"""
from __future__ import annotations

import itertools
import math
import os
import shutil
import tempfile
from ctypes import byref
from pathlib import Path
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence

import numpy as np

from fmu_src import truckcab_model as tm
from harness import interrupts
from harness.errors import BadFile, BadOption, OutOfRange
# the FMU file (FMUError, ensure_fmu, the checks), the machine's resources and the worker
# pool have their own modules; their names are re-exported here, the same objects, since
# harness.simulate is the path scripts use (docs/architecture.md, "Stable Python paths")
from harness.fmu_file import FMUError, check_fmu_file, check_fmu_variables, ensure_fmu  # noqa: F401
from harness.pool import die_with_parent, run_pool  # noqa: F401
from harness.progress import Progress
from harness.resources import (BASE_BYTES, BYTES_PER_OUTPUT, BYTES_PER_STEP_FIXED,  # noqa: F401
                               RIDE_OUTPUT_COUNT, available_memory, cgroup_memory_left,
                               check_inputs_memory, check_run_size, max_workers, memory_needed,
                               run_steps, usable_cpus)
from harness.road import Road

RIDE_OUTPUTS = ("seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear")
assert len(RIDE_OUTPUTS) == RIDE_OUTPUT_COUNT       # memory_needed's default count of outputs
STROKE_OUTPUTS = tm.STROKE_OUTPUTS
ROAD_Z = [f"road_z_{i}" for i in range(1, 5)]
ROAD_V = [f"road_v_{i}" for i in range(1, 5)]


def ride_dtype(outputs: Sequence[str] = RIDE_OUTPUTS) -> np.dtype:
    """The structured dtype ``simulate`` returns: time, road_z_1..4, the outputs (float64)."""
    return np.dtype([("time", float)] + [(c, float) for c in ROAD_Z] + [(o, float) for o in outputs])


def ride_outputs(suspension: str) -> tuple:
    """The FMU outputs `truckcab ride` records: seat accelerations and mount deflections, and
    for EIC/ECD the strokes (for a conventional mount they are the deflections).  Here, beside
    the FMU loop, so that a ride's start imports neither scipy nor the frequency domain."""
    return RIDE_OUTPUTS + (STROKE_OUTPUTS if suspension != "conventional" else ())


def select_outputs(names: Sequence[str], suspension: str, option: str = "--output") -> tuple:
    """`ride --output NAME` (repeatable; ``all``): ride_outputs(suspension), then the named FMU
    outputs not already among them, in the order given.  The names are TruckCab.fmu's outputs
    (truckcab_model.OUTPUTS, from which its model description is written); an unknown one is a
    BadOption naming the closest outputs and where the list is."""
    import difflib
    out = list(ride_outputs(suspension))
    for name in names:
        if name == "all":
            wanted = tm.OUTPUT_NAMES
        elif name in tm.OUTPUT_NAMES:
            wanted = (name,)
        else:
            close = difflib.get_close_matches(name, tm.OUTPUT_NAMES, n=4, cutoff=0.5)
            raise BadOption(f"{option} {name}: TruckCab.fmu has no such output"
                            + (f" (closest: {', '.join(close)})" if close else "")
                            + "; `truckcab ride --help` lists them (--output)")
        out += [w for w in wanted if w not in out]
    return tuple(out)


# the units of a ride record's columns beside the outputs' (truckcab_model.OUTPUTS): time, the
# road under each axle, the actuator forces of a controlled ride
_COLUMN_UNITS = {"time": "s", **{c: "m" for c in ROAD_Z}, **{c: "m/s" for c in ROAD_V},
                 "cab_force_front": "N", "cab_force_rear": "N"}


def column_units(names: Sequence[str]) -> Dict[str, str]:
    """The unit of each of a record's columns that has one (ride.csv's header: ``name [unit]``)."""
    units = {**_COLUMN_UNITS, **{name: unit for name, unit, _ in tm.OUTPUTS}}
    return {n: units[n] for n in names if n in units}


class _Report:
    """Progress's interface over a plain callable(done)."""

    def __init__(self, fn):
        self.update = fn

    def close(self, ok: bool = True) -> None:
        pass


def _fmu3_slave_class():
    """fmpy's FMU3Slave with the FMI 2.0 method names the harness (and harness.active.cosim)
    calls: setReal/getReal -> setFloat64/getFloat64, setInteger/getInteger -> Int32,
    setupExperiment + enterInitializationMode -> fmi3EnterInitializationMode."""
    from fmpy.fmi3 import FMU3Slave

    class FMU3Session(FMU3Slave):
        fmi_version = 3
        _start = (None, 0.0, None)

        def setupExperiment(self, tolerance=None, startTime=0.0, stopTime=None):
            self._start = (tolerance, startTime, stopTime)      # FMI 3.0 passes them on entering initialization

        def enterInitializationMode(self, tolerance=None, startTime=None, stopTime=None):
            tol, t0, t1 = self._start
            return super().enterInitializationMode(tol if tolerance is None else tolerance,
                                                   t0 if startTime is None else startTime,
                                                   t1 if stopTime is None else stopTime)

        def setReal(self, vr, values):
            return self.setFloat64(vr, values)

        def getReal(self, vr):
            return self.getFloat64(vr)

        def setInteger(self, vr, values):
            return self.setInt32(vr, values)

        def getInteger(self, vr):
            return self.getInt32(vr)

        def getString(self, vr):
            return [x.encode() for x in super().getString(vr)]     # bytes, as FMU2Slave returns them

    return FMU3Session


def fmi_major(md) -> int:
    """2 or 3: the FMI version of a model description read by fmpy."""
    return 3 if str(md.fmiVersion).startswith("3") else 2


def fmi2_callbacks(messages: list):
    """fmpy's fmi2CallbackFunctions for fmi2Instantiate whose logger appends each message of
    the FMU, as (status, category, text) with the printf-style arguments formatted (fmpy's
    logger proxy), to ``messages``; memory from calloc/free.  Keep the returned structure
    as long as the instance lives (it holds the C callbacks).  FMUSession's instances use it,
    and so can a test driving an FMU2Slave of its own."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    def logger(component, instance, status, category, message):
        messages.append((status, (category or b"").decode(), (message or b"").decode()))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))     # formats the FMU's printf-style messages
    cb.python_logger = logger     # kept with the structure (the C proxy now holds the logger's pointer)
    return cb


class FMUSession:
    """One extracted TruckCab FMU (FMI 2.0 or 3.0) and one reusable instance.

    >>> with FMUSession() as s:
    ...     res = s.run(z, v, dt=0.001, params={"k5": 1.2e5})
    """

    def __init__(self, fmu: Optional[Path] = None, rebuild: str = "auto", instance_name: str = "truckcab"):
        from fmpy import extract, read_model_description

        self._dir = None
        self.fmu = None
        try:
            with interrupts.deferred():      # the extraction folder must never be left behind
                self.path = ensure_fmu(fmu, rebuild)
                try:
                    self.md = read_model_description(str(self.path))
                except Exception as exc:
                    raise FMUError(f"FMU {self.path}: cannot read its model description: {exc}") from None
                self.vars = {v.name: v for v in self.md.modelVariables}
                self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
                from harness.output import clean_temp_leftovers
                clean_temp_leftovers()               # what dead runs left (by owner pid)
                self._dir = tempfile.mkdtemp(prefix=f"truckcab_fmu_{os.getpid()}_")
                try:
                    extract(str(self.path), unzipdir=self._dir)
                except OSError as exc:      # a full or read-only TMPDIR: say where
                    raise FMUError(f"cannot extract FMU {self.path} into {self._dir} (TMPDIR): "
                                   f"{exc.strerror or exc}") from None
                self.messages: List[tuple] = []
                if self.md.coSimulation is None:
                    raise FMUError(f"FMU {self.path} is not a co-simulation FMU")
                self.fmi_version = fmi_major(self.md)
                ident = self.md.coSimulation.modelIdentifier
                if self.fmi_version == 3:
                    fmu = _fmu3_slave_class()(guid=self.md.guid, unzipDirectory=self._dir, modelIdentifier=ident,
                                              instanceName=instance_name)
                    fmu.instantiate(logMessage=self._log3)
                else:
                    from fmpy.fmi2 import FMU2Slave
                    self._callbacks = fmi2_callbacks(self.messages)
                    fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir, modelIdentifier=ident,
                                    instanceName=instance_name)
                    fmu.instantiate(callbacks=self._callbacks)
                self.fmu = fmu
                self._fresh = True
        except BaseException:
            self.close()
            raise

    def _log3(self, env, status, category, message):
        """FMI 3.0 log callback (the message is complete text, no printf arguments)."""
        self.messages.append((status, (category or b"").decode(errors="replace"),
                              (message or b"").decode(errors="replace")))

    def call(self, fn, *args):
        """``fn(*args)``: a method of this session's fmpy instance (``self.fmu.setReal``, ...),
        with an error of the FMU raised as FMUError carrying the error messages the FMU
        logged during the call (fmpy's own exception only names the function)."""
        n0 = len(self.messages)
        try:
            return fn(*args)
        except Exception as exc:
            errors = [m for s, _, m in self.messages[n0:] if s >= 3]
            raise FMUError("; ".join(errors) or str(exc)) from None

    def begin(self, start_time: float = 0.0) -> None:
        """Start a run: fmi2Reset (unless the instance is new), fmi2SetupExperiment from
        start_time (s), fmi2EnterInitializationMode.  Start values go in next, then
        fmi2ExitInitializationMode; ``run`` and ``cosim.System.run`` both start here."""
        if not self._fresh:
            self.call(self.fmu.reset)
        self._fresh = False
        self.call(self.fmu.setupExperiment, None, start_time)
        self.call(self.fmu.enterInitializationMode)

    def set(self, names: Sequence[str], values: Sequence) -> None:
        """Set variables of any FMI type by name, one call per type (Real, Integer,
        Boolean, String, Enumeration), each value converted to its variable's type."""
        groups: Dict[str, List[int]] = {}
        for i, n in enumerate(names):
            if n not in self.vars:
                raise BadOption(f"{self.path.name} has no variable {n!r}")
            groups.setdefault(self.vars[n].type, []).append(i)
        f = self.fmu
        fns = {"Real": (f.setReal, float), "Integer": (f.setInteger, int), "Boolean": (f.setBoolean, bool),
               "String": (f.setString, str), "Enumeration": (f.setInteger, int),
               "Float64": (f.setReal, float), "Int32": (f.setInteger, int)}      # FMI 3.0 type names
        for t, idx in groups.items():
            fn, conv = fns[t]
            self.call(fn, [self.vr[names[i]] for i in idx], [conv(values[i]) for i in idx])

    # -- one run -------------------------------------------------------------
    def run(self, z: np.ndarray, v: np.ndarray, dt: float, params: Optional[Mapping[str, float]] = None,
            suspension: str = "conventional", outputs: Sequence[str] = RIDE_OUTPUTS,
            road_front_only: bool = False, actuator: Optional[np.ndarray] = None,
            progress: bool = False, start_time: float = 0.0) -> np.ndarray:
        """Run the FMU over the road inputs.

        z, v: road elevation (m) and rate (m/s) at each communication point,
        shape (n, 4) (or (n, 1) with road_front_only); dt: step, s.
        actuator: optional (n, 2) cab forces, N.  Returns a structured array
        with 'time' (n,) and each output, sampled at the same n points
        (the first row is the initial state, before any step).
        """
        z = np.asarray(z, dtype=float)
        v = np.asarray(v, dtype=float)
        z, v = (z[:, None], v[:, None]) if z.ndim == 1 else (z, v)     # one road signal as (n,)
        if z.shape != v.shape:
            raise ValueError(f"road elevation {z.shape} and rate {v.shape} must have the same shape")
        n, na = z.shape
        ncol = 1 if road_front_only else 4
        if na != ncol:
            raise ValueError(f"road inputs have {na} columns: need {ncol}")
        act = None if actuator is None else np.asarray(actuator, dtype=float)
        c = 1 << 15
        chunks = ((z[k:k + c], v[k:k + c], None if act is None else act[k:k + c]) for k in range(0, n, c))
        return self.run_chunks(chunks, n, dt, params, suspension, outputs, road_front_only, progress, start_time)

    def run_chunks(self, chunks: Iterable, n: int, dt: float, params: Optional[Mapping[str, float]] = None,
                   suspension: str = "conventional", outputs: Sequence[str] = RIDE_OUTPUTS,
                   road_front_only: bool = False, progress: bool = False, start_time: float = 0.0,
                   out: Optional[np.ndarray] = None,
                   on_rows: Optional[Callable[[int], None]] = None) -> np.ndarray:
        """``run`` with the inputs given in pieces: ``chunks`` yields (z, v, actuator or None)
        with n rows in all, so the inputs need not exist at once.  The outputs go into
        ``out`` (a structured array of n rows with a field per output; 'time' filled, first,
        if it has one) or a new array.  on_rows(k) after each piece: rows 0..k-1 of the
        outputs are complete.  Interrupts are acted on between steps."""
        if not (dt > 0 and math.isfinite(dt)):
            raise OutOfRange(f"step = {dt!r} s: must be > 0")
        missing = [o for o in outputs if o not in self.vr]
        if missing:
            have = ", ".join(n for n, var in self.vars.items() if var.causality == "output")
            raise BadFile(f"FMU {self.path} has no output(s) {', '.join(missing)} (is it a TruckCab FMU? "
                          f"its outputs: {have})")
        if params:
            unknown = [k for k in params if k not in self.vr]
            if unknown:
                raise BadOption(f"unknown parameter(s) {', '.join(unknown)}")
        if out is None:
            out = np.empty(n, dtype=[("time", float)] + [(o, float) for o in outputs])
        if "time" in (out.dtype.names or ()):
            for k0 in range(0, n, 1 << 16):
                out["time"][k0:k0 + (1 << 16)] = start_time + dt * np.arange(k0, min(n, k0 + (1 << 16)))
        ncol = 1 if road_front_only else 4
        with interrupts.deferred():
            it = iter(chunks)
            first = next(it)
            f = self.fmu
            self.begin(start_time)
            self.call(f.setString, [self.vr["suspension"]], [suspension])
            self.call(f.setBoolean, [self.vr["road_front_only"]], [bool(road_front_only)])
            if params:
                # structural choices (tm.STRUCTURES, e.g. cab_fore_aft) are String variables
                strings = {k: v for k, v in params.items() if k in tm.STRUCTURES}
                reals = {k: v for k, v in params.items() if k not in tm.STRUCTURES}
                if strings:
                    self.call(f.setString, [self.vr[k] for k in strings], [str(x) for x in strings.values()])
                if reals:
                    self.call(f.setReal, [self.vr[k] for k in reals], [float(x) for x in reals.values()])
            in_vr = [self.vr[k] for k in (ROAD_Z[:ncol] + ROAD_V[:ncol])]
            if first[2] is not None:              # one batch of inputs per step
                in_vr += [self.vr["cab_force_front"], self.vr["cab_force_rear"]]

            def batch(zc, vc, ac):
                cols = [np.asarray(zc, dtype=float), np.asarray(vc, dtype=float)]
                if ac is not None:
                    cols.append(np.asarray(ac, dtype=float).reshape(len(zc), 2))
                return np.ascontiguousarray(np.hstack(cols))

            first_in = batch(*first)
            self.call(f.setReal, in_vr, first_in[0].tolist())
            self.call(f.exitInitializationMode)
            out_vr = [self.vr[o] for o in outputs]
            # progress: True (a line on stderr) or a callable(steps done) (run_many's workers report so)
            bar = _Report(progress) if callable(progress) else \
                Progress(n - 1, "simulating", unit="steps", enabled=progress)
            row = 0                                   # input row of the next step
            try:
                buf = np.empty((1, len(outputs)))
                step_loop(f, in_vr, first_in[:1], out_vr, buf, start_time, dt)   # outputs at t0
                for j, o in enumerate(outputs):
                    out[o][0] = buf[0, j]
                for inputs in itertools.chain([first_in], (batch(*c) for c in it)):
                    rows = min(len(inputs), n - 1 - row)   # the last row's inputs start no step
                    if rows <= 0:
                        break
                    # step_loop's row k sets the inputs of step k and row k + 1 takes its outputs
                    buf = np.empty((rows + 1, len(outputs)))
                    step_loop(f, in_vr, np.vstack((inputs[:rows], inputs[rows - 1:rows])), out_vr, buf,
                              start_time + row * dt, dt,
                              (lambda k, r=row: bar.update(r + k)) if progress else None)
                    for j, o in enumerate(outputs):
                        out[o][row + 1:row + 1 + rows] = buf[1:, j]
                    row += rows
                    interrupts.check()
                    bar.update(row)
                    if on_rows is not None:
                        on_rows(row + 1)
            except FMUError as exc:
                errors = [m for s, _, m in self.messages if s >= 3]
                raise FMUError(errors[-1] if errors else str(exc)) from None
            finally:
                bar.close()
            if row != n - 1:
                raise ValueError(f"the road inputs have {row + 1} rows: need {n}")
            self.call(f.terminate)
        return out

    def close(self):
        with interrupts.deferred():
            try:
                if self.fmu is not None:
                    self.fmu.freeInstance()
                    self.fmu = None
            finally:
                if self._dir:
                    shutil.rmtree(self._dir, ignore_errors=True)
                    self._dir = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _raw(fmu, name: str, *argtypes):
    """The FMU's own C function ``name`` with plain argument types (addresses as integers),
    bypassing fmpy's per-call wrapper: bound here from the FMU's shared library, which fmpy
    loads as the public ``fmu.dll`` (a ctypes.CDLL); nothing of fmpy's private bindings
    (``fmu._functions``) is used."""
    import ctypes
    proto = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, *argtypes)
    return proto((name, fmu.dll))


def step_loop(fmu, in_vr: Sequence[int], inputs: np.ndarray, out_vr: Sequence[int], out: np.ndarray,
              start_time: float, dt: float, progress=None) -> None:
    """The co-simulation loop on an initialized fmpy FMU2Slave (or FMU3Slave: the FMI 3.0
    calls fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64), as lean as ctypes allows.

    inputs: (n, len(in_vr)) values set before each step k = 0..n-2 (row n-1 is not used);
    out: (n, len(out_vr)) filled with the outputs at t0 (row 0) and after each step.
    Per step: fmi2SetReal, fmi2DoStep, fmi2GetReal, called directly on preallocated value
    reference arrays and on the rows of ``inputs``/``out`` themselves (no Python lists,
    no copies).  Raises FMUError naming the call that failed.
    progress: optional callable(steps done), called every 512 steps (every MANY_STEPS on the
    native FMU, whose ``truckcab_step_many`` makes the same three calls per step in C).
    """
    import ctypes
    from ctypes import c_double, c_int, c_size_t, c_void_p
    n = inputs.shape[0]
    inputs = np.ascontiguousarray(inputs, dtype=float)
    if not (out.flags.c_contiguous and out.dtype == np.float64 and out.shape == (n, len(out_vr))):
        raise ValueError("out must be a C-contiguous float64 array of shape (n, len(out_vr))")
    if inputs.shape[1] != len(in_vr):
        raise ValueError(f"inputs have {inputs.shape[1]} columns for {len(in_vr)} value references")
    comp = fmu.component
    many = _step_many(fmu)
    if many is not None:                         # the native FMU: the same calls, looped in C
        _step_loop_many(fmu, many, comp, in_vr, inputs, out_vr, out, start_time, dt, progress)
        return
    vr_in = (ctypes.c_uint * len(in_vr))(*in_vr)
    vr_out = (ctypes.c_uint * len(out_vr))(*out_vr)
    vin, vout = ctypes.addressof(vr_in), ctypes.addressof(vr_out)
    nin, nout = len(in_vr), len(out_vr)
    a_in, a_out = inputs.ctypes.data, out.ctypes.data
    row_in, row_out = inputs.strides[0], out.strides[0]
    if hasattr(fmu, "fmi3DoStep"):              # fmpy's FMU3Slave (FMU2Slave has fmi2DoStep)
        _step_loop3(fmu, comp, vin, nin, a_in, row_in, vout, nout, a_out, row_out, n, start_time, dt, progress)
        return
    set_real = _raw(fmu, "fmi2SetReal", c_void_p, c_size_t, c_void_p)
    get_real = _raw(fmu, "fmi2GetReal", c_void_p, c_size_t, c_void_p)
    do_step = _raw(fmu, "fmi2DoStep", c_double, c_double, c_int)
    if get_real(comp, vout, nout, a_out) > 1:
        raise FMUError("fmi2GetReal failed at the start time")
    for k in range(n - 1):
        # a status above fmi2Warning stops the loop at that call
        if (set_real(comp, vin, nin, a_in + k * row_in) > 1 or do_step(comp, start_time + k * dt, dt, 1) > 1
                or get_real(comp, vout, nout, a_out + (k + 1) * row_out) > 1):
            raise FMUError(f"the FMU failed in the step from t = {start_time + k * dt:.9g} s")
        if progress is not None and k % 512 == 0:
            progress(k + 1)


def _step_many(fmu):
    """The native FMU's ``truckcab_step_many`` (fmu_src/native/fmi_step_many.h), or None: one C
    call that makes a run of fmi2SetReal, fmi2DoStep, fmi2GetReal (or their FMI 3.0 twins) with
    the front's own functions, so the outputs are those of the separate calls bit for bit."""
    import ctypes
    from ctypes import c_double, c_size_t, c_void_p
    try:
        fn = fmu.dll.truckcab_step_many
    except AttributeError:                       # TruckCab.fmu (Python) or any other FMU
        return None
    fn.restype = ctypes.c_int
    fn.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p, c_size_t, c_void_p, c_size_t, c_void_p, c_size_t,
                   c_size_t, c_size_t, c_double, c_double, ctypes.POINTER(c_size_t)]
    return fn


# steps per truckcab_step_many call: progress and interrupts are seen between calls (~3 ms each)
MANY_STEPS = 4096


def _step_loop_many(fmu, many, comp, in_vr, inputs, out_vr, out, start_time, dt, progress):
    """step_loop over ``truckcab_step_many``: the outputs at t0 by one get, then the steps in
    runs of MANY_STEPS (step k from start_time + k dt, as step_loop's)."""
    import ctypes
    n, nin, nout = inputs.shape[0], len(in_vr), len(out_vr)
    vr_in = (ctypes.c_uint * nin)(*in_vr)
    vr_out = (ctypes.c_uint * nout)(*out_vr)
    get = fmu.getReal if hasattr(fmu, "getReal") else fmu.getFloat64
    try:
        out[0] = get(list(out_vr))
    except Exception:
        raise FMUError("the FMU's outputs cannot be read at the start time") from None
    done = ctypes.c_size_t(0)
    row_in, row_out = inputs.strides[0] // 8, out.strides[0] // 8
    for k0 in range(0, n - 1, MANY_STEPS):
        m = min(MANY_STEPS, n - 1 - k0)
        status = many(comp, vr_in, nin, inputs.ctypes.data + k0 * inputs.strides[0], row_in, vr_out, nout,
                      out.ctypes.data + (k0 + 1) * out.strides[0], row_out, k0, m, start_time, dt,
                      ctypes.byref(done))
        if status > 1:
            raise FMUError(f"the FMU failed in the step from t = {start_time + (k0 + done.value) * dt:.9g} s")
        if progress is not None:
            progress(k0 + m)


def _step_loop3(fmu, comp, vin, nin, a_in, row_in, vout, nout, a_out, row_out, n, start_time, dt, progress):
    """step_loop's loop on an FMU3Slave: fmi3SetFloat64/fmi3DoStep/fmi3GetFloat64 with their
    FMI 3.0 arguments (nValues, and the step's out-arguments into preallocated memory)."""
    import ctypes
    from ctypes import c_bool, c_double, c_size_t, c_void_p
    set_f64 = _raw(fmu, "fmi3SetFloat64", c_void_p, c_size_t, c_void_p, c_size_t)
    get_f64 = _raw(fmu, "fmi3GetFloat64", c_void_p, c_size_t, c_void_p, c_size_t)
    do_step = _raw(fmu, "fmi3DoStep", c_double, c_double, c_bool, c_void_p, c_void_p, c_void_p, c_void_p)
    flags, last = (c_bool * 3)(), c_double()
    ev, term, early = (ctypes.addressof(flags) + i * ctypes.sizeof(c_bool) for i in range(3))
    a_last = ctypes.addressof(last)
    if get_f64(comp, vout, nout, a_out, nout) > 1:
        raise FMUError("fmi3GetFloat64 failed at the start time")
    for k in range(n - 1):
        if (set_f64(comp, vin, nin, a_in + k * row_in, nin) > 1
                or do_step(comp, start_time + k * dt, dt, True, ev, term, early, a_last) > 1
                or get_f64(comp, vout, nout, a_out + (k + 1) * row_out, nout) > 1):
            raise FMUError(f"the FMU failed in the step from t = {start_time + k * dt:.9g} s")
        if progress is not None and k % 512 == 0:
            progress(k + 1)


def time_grid(duration: float, step: float) -> np.ndarray:
    return step * np.arange(run_steps(duration, step))


def simulate(road: Road, speed: float, duration: float, step: float = 0.001,
             params: Optional[Mapping[str, float]] = None, suspension: str = "conventional",
             outputs: Sequence[str] = RIDE_OUTPUTS, session: Optional[FMUSession] = None,
             fmu: Optional[Path] = None, progress: bool = False, out: Optional[np.ndarray] = None,
             on_rows: Optional[Callable[[int], None]] = None) -> np.ndarray:
    """Drive the FMU over ``road`` at ``speed`` (m/s) for ``duration`` s.

    Returns a structured array: 'time', the road elevation under each axle
    ('road_z_1'..'road_z_4', m) and the requested outputs (SI units); ``out``: that array
    given (``ride_dtype``: e.g. in memory shared with a helper process), filled in place.
    on_rows(k): called as the loop goes, rows 0..k-1 complete.
    The road is made and fed in chunks: memory is the result plus a bounded amount
    (plus, for a random road, its rate inputs: see ``memory_needed``).
    """
    p = {**(params or {}), "speed": float(speed)}
    tm.check_parameters(p, suspension)
    n = run_steps(duration, step)
    positions = tm.axle_positions({**tm.DEFAULTS, **p})
    dtype = ride_dtype(outputs)
    if out is None:
        out = np.empty(n, dtype=dtype)
    elif out.dtype != dtype or out.shape != (n,):
        raise ValueError(f"out: {out.shape} {out.dtype} given, need ({n},) {dtype}")

    def feed():
        k0 = 0
        for z, v in road.axle_input_chunks(speed, step, n, positions):
            interrupts.check()
            for j, c in enumerate(ROAD_Z):
                out[c][k0:k0 + len(z)] = z[:, j]
            k0 += len(z)
            yield z, v, None

    own = session is None
    s = session or FMUSession(fmu)
    try:
        s.run_chunks(feed(), n, step, params=p, suspension=suspension, outputs=outputs, progress=progress,
                     out=out, on_rows=on_rows)
    finally:
        if own:
            s.close()
    return out


def _run_job(job, report=None):
    """One of run_many's jobs in a worker: its own session of the FMU, ``simulate(**kwargs)``."""
    kwargs, fmu = job
    with FMUSession(fmu, rebuild="never") as s:
        return simulate(session=s, progress=report or False, **kwargs)


def run_many(jobs: Iterable[Dict], fmu: Optional[Path] = None, processes: Optional[int] = None,
             client=None, progress: bool = False, label: str = "FMU runs") -> List[np.ndarray]:
    """Run ``simulate(**job)`` for each job dict, in parallel, order preserved.

    Locally: a pool of ``processes`` separate processes (every pythonfmu instance in a
    process shares one interpreter, so threads would not run in parallel).
    Past one machine: pass a ``dask.distributed.Client``; each job runs in a worker
    process, which must see the FMU at the same path (shared file system) or have
    its own build (``TRUCKCAB_FMU``).
    progress: a progress line (harness.progress) over the steps of all local jobs.
    The workers are harness.pool's.
    """
    path = ensure_fmu(fmu)
    jobs = [(dict(j), path) for j in jobs]
    if client is not None:
        return run_pool(_run_job, jobs, client=client)
    total = sum(run_steps(j["duration"], j.get("step", 0.001)) - 1 for j, _ in jobs)
    return run_pool(_run_job, jobs, processes, progress=progress, label=label, total=total)
