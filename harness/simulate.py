"""Drive dist/TruckCab.fmu with fmpy.

``FMUSession`` extracts the FMU once and keeps one instance, reset between
runs (fmi2Reset), so sweeps pay the load cost once.  The stepping loop
(``step_loop``) calls the FMU's fmi2SetReal/fmi2DoStep/fmi2GetReal through
fmpy's FMU2Slave bindings on preallocated arrays: every communication step sets all
eight road inputs (elevation and rate) and reads the requested outputs, so
nothing is coarsened or interpolated behind the user's back (fmpy's
simulate_fmu without output_interval would cap a run at 1000 steps).

All pythonfmu instances in one process share one interpreter: run parallel
work in processes (``run_many``), not threads.
"""
from __future__ import annotations

import math
import os
import shutil
import sys
import time
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterable, List, Mapping, Optional, Sequence

import numpy as np

import build_fmu
from fmu_src import truckcab_model as tm
from harness.road import Road

RIDE_OUTPUTS = ("seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear")
ROAD_Z = [f"road_z_{i}" for i in range(1, 5)]
ROAD_V = [f"road_v_{i}" for i in range(1, 5)]


class FMUError(RuntimeError):
    """The FMU reported an error; the message is the FMU's own log text."""


def ensure_fmu(path: Optional[Path] = None, rebuild: str = "auto", quiet: bool = True) -> Path:
    """Path of a built FMU.  rebuild: 'auto' builds when missing or when the
    sources changed since it was built, 'never' only checks, 'always' builds."""
    path = Path(path) if path else build_fmu.default_fmu_path()
    default = path == build_fmu.default_fmu_path()
    if rebuild == "always" or (rebuild == "auto" and default and build_fmu.is_stale(path)):
        build_fmu.build(path, quiet=quiet)
    elif not path.exists():
        raise FileNotFoundError(f"{path} does not exist: build it with `python build_fmu.py`")
    elif default and build_fmu.is_stale(path):
        print(f"warning: {path} is older than its sources; rebuild with `python build_fmu.py`", file=sys.stderr)
    return path


@dataclass
class Progress:
    """A terminal progress bar on stderr, shown only for runs expected to take
    longer than ``min_seconds``."""

    total: int
    label: str = "simulating"
    min_seconds: float = 2.0
    enabled: bool = True
    _t0: float = field(default_factory=time.perf_counter)
    _shown: bool = False
    _last: float = 0.0

    def update(self, done: int) -> None:
        if not self.enabled or done == 0:
            return
        now = time.perf_counter()
        elapsed = now - self._t0
        if not self._shown and (elapsed < 0.5 or elapsed * self.total / done < self.min_seconds):
            return
        if now - self._last < 0.2 and done < self.total:
            return
        self._shown, self._last = True, now
        frac = done / self.total
        bar = "#" * int(30 * frac)
        eta = elapsed * (1 - frac) / frac
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  {eta:5.1f} s left ")
        sys.stderr.flush()

    def close(self) -> None:
        if self._shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


class FMUSession:
    """One extracted TruckCab FMU and one reusable instance.

    >>> with FMUSession() as s:
    ...     res = s.run(z, v, dt=0.001, params={"k5": 1.2e5})
    """

    def __init__(self, fmu: Optional[Path] = None, rebuild: str = "auto", instance_name: str = "truckcab"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.path = ensure_fmu(fmu, rebuild)
        self.md = read_model_description(str(self.path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self._dir = extract(str(self.path))
        self.messages: List[tuple] = []
        self._callbacks = self._make_callbacks()
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.fmu.instantiate(callbacks=self._callbacks)
        self._fresh = True

    def _make_callbacks(self):
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        def logger(component, instance, status, category, message):
            self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))     # formats the FMU's printf-style messages
        self._logger_ref = logger
        return cb

    def _call(self, fn, *args):
        n0 = len(self.messages)
        try:
            return fn(*args)
        except Exception as exc:
            errors = [m for s, _, m in self.messages[n0:] if s >= 3]
            raise FMUError("; ".join(errors) or str(exc)) from None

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
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"step = {dt!r} s: must be > 0")
        missing = [o for o in outputs if o not in self.vr]
        if missing:
            raise ValueError(f"unknown output(s) {', '.join(missing)}: the FMU has "
                             f"{', '.join(n for n, var in self.vars.items() if var.causality == 'output')}")
        n, na = z.shape
        ncol = 1 if road_front_only else 4
        if na != ncol:
            raise ValueError(f"road inputs have {na} columns: need {ncol}")
        f = self.fmu
        if not self._fresh:
            self._call(f.reset)
        self._fresh = False
        self._call(f.setupExperiment, None, start_time)
        self._call(f.enterInitializationMode)
        self._call(f.setString, [self.vr["suspension"]], [suspension])
        self._call(f.setBoolean, [self.vr["road_front_only"]], [bool(road_front_only)])
        if params:
            unknown = [k for k in params if k not in self.vr]
            if unknown:
                raise ValueError(f"unknown parameter(s) {', '.join(unknown)}")
            self._call(f.setReal, [self.vr[k] for k in params], [float(x) for x in params.values()])
        in_vr = [self.vr[k] for k in (ROAD_Z[:ncol] + ROAD_V[:ncol])]
        inputs = [z, v]
        if actuator is not None:                 # one batch of inputs per step
            in_vr += [self.vr["cab_force_front"], self.vr["cab_force_rear"]]
            inputs.append(np.asarray(actuator, dtype=float).reshape(n, 2))
        inputs = np.ascontiguousarray(np.hstack(inputs))
        self._call(f.setReal, in_vr, inputs[0].tolist())
        self._call(f.exitInitializationMode)

        out_vr = [self.vr[o] for o in outputs]
        data = np.empty((n, len(outputs)))
        bar = Progress(n - 1, enabled=progress)
        try:
            step_loop(f, in_vr, inputs, out_vr, data, start_time, dt, bar.update if progress else None)
        except FMUError as exc:
            errors = [m for s, _, m in self.messages if s >= 3]
            raise FMUError(errors[-1] if errors else str(exc)) from None
        finally:
            bar.close()
        self._call(f.terminate)
        res = np.empty(n, dtype=[("time", float)] + [(o, float) for o in outputs])
        res["time"] = start_time + dt * np.arange(n)
        for i, o in enumerate(outputs):
            res[o] = data[:, i]
        return res

    def close(self):
        try:
            self.fmu.freeInstance()
        finally:
            shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _raw(fmu, name: str, *argtypes):
    """The FMU's own C function ``name`` with plain argument types (addresses as integers),
    bypassing fmpy's per-call wrapper."""
    import ctypes
    fn = fmu._functions[name]          # fmpy's ctypes binding of the FMU's symbol
    proto = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, *argtypes)
    return proto(ctypes.cast(fn, ctypes.c_void_p).value)


def step_loop(fmu, in_vr: Sequence[int], inputs: np.ndarray, out_vr: Sequence[int], out: np.ndarray,
              start_time: float, dt: float, progress=None) -> None:
    """The co-simulation loop on an initialized fmpy FMU2Slave, as lean as ctypes allows.

    inputs: (n, len(in_vr)) values set before each step k = 0..n-2 (row n-1 is not used);
    out: (n, len(out_vr)) filled with the outputs at t0 (row 0) and after each step.
    Per step: fmi2SetReal, fmi2DoStep, fmi2GetReal, called directly on preallocated value
    reference arrays and on the rows of ``inputs``/``out`` themselves (no Python lists,
    no copies).  Raises FMUError naming the call that failed.
    progress: optional callable(steps done), called every 512 steps.
    """
    import ctypes
    from ctypes import c_double, c_int, c_size_t, c_void_p
    n = inputs.shape[0]
    inputs = np.ascontiguousarray(inputs, dtype=float)
    if not (out.flags.c_contiguous and out.dtype == np.float64 and out.shape == (n, len(out_vr))):
        raise ValueError("out must be a C-contiguous float64 array of shape (n, len(out_vr))")
    if inputs.shape[1] != len(in_vr):
        raise ValueError(f"inputs have {inputs.shape[1]} columns for {len(in_vr)} value references")
    set_real = _raw(fmu, "fmi2SetReal", c_void_p, c_size_t, c_void_p)
    get_real = _raw(fmu, "fmi2GetReal", c_void_p, c_size_t, c_void_p)
    do_step = _raw(fmu, "fmi2DoStep", c_double, c_double, c_int)
    comp = fmu.component
    vr_in = (ctypes.c_uint * len(in_vr))(*in_vr)
    vr_out = (ctypes.c_uint * len(out_vr))(*out_vr)
    vin, vout = ctypes.addressof(vr_in), ctypes.addressof(vr_out)
    nin, nout = len(in_vr), len(out_vr)
    a_in, a_out = inputs.ctypes.data, out.ctypes.data
    row_in, row_out = inputs.strides[0], out.strides[0]
    if get_real(comp, vout, nout, a_out) > 1:
        raise FMUError("fmi2GetReal failed at the start time")
    for k in range(n - 1):
        # a status above fmi2Warning stops the loop at that call
        if (set_real(comp, vin, nin, a_in + k * row_in) > 1 or do_step(comp, start_time + k * dt, dt, 1) > 1
                or get_real(comp, vout, nout, a_out + (k + 1) * row_out) > 1):
            raise FMUError(f"the FMU failed in the step from t = {start_time + k * dt:.9g} s")
        if progress is not None and k % 512 == 0:
            progress(k + 1)


def time_grid(duration: float, step: float) -> np.ndarray:
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration = {duration!r} s: must be > 0")
    if not (step > 0 and step < duration):
        raise ValueError(f"step = {step!r} s: must be > 0 and shorter than the duration {duration} s")
    n = int(round(duration / step))
    return step * np.arange(n + 1)


def simulate(road: Road, speed: float, duration: float, step: float = 0.001,
             params: Optional[Mapping[str, float]] = None, suspension: str = "conventional",
             outputs: Sequence[str] = RIDE_OUTPUTS, session: Optional[FMUSession] = None,
             fmu: Optional[Path] = None, progress: bool = False) -> np.ndarray:
    """Drive the FMU over ``road`` at ``speed`` (m/s) for ``duration`` s.

    Returns a structured array: 'time', the road elevation under each axle
    ('road_z_1'..'road_z_4', m) and the requested outputs (SI units).
    """
    p = {**(params or {}), "speed": float(speed)}
    tm.check_parameters(p, suspension)
    t = time_grid(duration, step)
    positions = tm.axle_positions({**tm.DEFAULTS, **p})
    z, v = road.axle_inputs(speed, t, positions)
    own = session is None
    s = session or FMUSession(fmu)
    try:
        res = s.run(z, v, step, params=p, suspension=suspension, outputs=outputs, progress=progress)
    finally:
        if own:
            s.close()
    out = np.empty(t.size, dtype=[("time", float)] + [(c, float) for c in ROAD_Z] +
                   [(o, float) for o in outputs])
    out["time"] = res["time"]
    for j, c in enumerate(ROAD_Z):
        out[c] = z[:, j]
    for o in outputs:
        out[o] = res[o]
    return out


def _worker(job):
    kwargs, fmu = job
    with FMUSession(fmu, rebuild="never") as s:
        return simulate(session=s, **kwargs)


def run_many(jobs: Iterable[Dict], fmu: Optional[Path] = None, processes: Optional[int] = None,
             client=None) -> List[np.ndarray]:
    """Run ``simulate(**job)`` for each job dict, in parallel, order preserved.

    Locally: a pool of ``processes`` separate processes (every pythonfmu instance in a
    process shares one interpreter, so threads would not run in parallel).
    Past one machine: pass a ``dask.distributed.Client``; each job runs in a worker
    process, which must see the FMU at the same path (shared file system) or have
    its own build (``TRUCKCAB_FMU``).
    """
    path = ensure_fmu(fmu)
    jobs = [(dict(j), path) for j in jobs]
    if client is not None:
        futures = client.map(_worker, jobs, pure=False)
        return client.gather(futures)
    import multiprocessing as mp
    ctx = mp.get_context("spawn")
    with ctx.Pool(processes or os.cpu_count()) as pool:
        return pool.map(_worker, jobs)
