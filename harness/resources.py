"""What a run needs from the machine: CPUs, memory, and the size checks made before a run.

A run's memory is estimated from its rows and outputs (``memory_needed``) and compared with
what this process may still use (``available_memory``: MemAvailable, the cgroup's limit,
RLIMIT_AS) before anything is computed, so a run that would not fit is refused with one line
naming the options to change (``check_run_size``, ``check_inputs_memory``).  ``usable_cpus``
and ``max_workers`` bound the worker processes of a pool or a sweep.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Optional

from harness.errors import OutOfRange

RIDE_OUTPUT_COUNT = 4       # len(harness.simulate.RIDE_OUTPUTS): seat az/ax, front/rear mount deflection


# memory of a run, per communication step (bytes): the result (time and 4 road columns, 40)
# plus 8 per output; a random road's elevation and rate under 4 axles (64), its half
# spectrum (8) and the inverse FFT's work space, up to 152 for a record length with a large
# prime factor (numpy's pocketfft then uses Bluestein's algorithm; 24 for a smooth length)
BYTES_PER_STEP_FIXED = 40 + 64 + 8 + 152
BYTES_PER_OUTPUT = 8
BASE_BYTES = 300e6          # interpreter, numpy/scipy/matplotlib, the FMU's own copy of them


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def max_workers() -> int:
    """Worker processes the machine can hold: four per usable CPU, and no more than
    available memory over one worker's base memory (interpreter, numpy, the FMU)."""
    by_memory = available_memory() / BASE_BYTES
    return max(1, int(min(4 * usable_cpus(), by_memory if math.isfinite(by_memory) else 1e9)))


def run_steps(duration: float, step: float) -> int:
    """Number of rows (communication points, the initial one included) of a run."""
    if not (duration > 0 and math.isfinite(duration)):
        raise OutOfRange(f"duration = {duration!r} s: must be > 0")
    if not (step > 0 and step < duration):
        raise OutOfRange(f"step = {step!r} s: must be > 0 and shorter than the duration {duration} s")
    return int(round(duration / step)) + 1


def memory_needed(rows: int, n_outputs: int = RIDE_OUTPUT_COUNT) -> float:
    """Estimated peak memory (bytes) of a run with ``rows`` points and ``n_outputs`` outputs."""
    return BASE_BYTES + rows * (BYTES_PER_STEP_FIXED + BYTES_PER_OUTPUT * n_outputs)


def cgroup_memory_left(proc: str = "/proc/self/cgroup", fs: str = "/sys/fs/cgroup") -> float:
    """Memory the process's cgroup and its ancestors still allow, bytes: the least over them
    of limit - usage (cgroup v2: memory.max - memory.current; v1: memory.limit_in_bytes -
    memory.usage_in_bytes); inf without a limit."""
    left = math.inf
    try:
        with open(proc) as fh:
            entries = [line.rstrip("\n").split(":", 2) for line in fh]
    except OSError:
        return left
    for _, controllers, rel in (e for e in entries if len(e) == 3):
        if controllers == "":
            root, files = Path(fs), ("memory.max", "memory.current")
        elif "memory" in controllers.split(","):
            root, files = Path(fs) / "memory", ("memory.limit_in_bytes", "memory.usage_in_bytes")
        else:
            continue
        here = root / rel.lstrip("/")
        if not here.is_dir():
            here = root                  # a container sees its own group as the root
        while True:
            try:
                limit = (here / files[0]).read_text().strip()
                if limit != "max" and float(limit) < 2 ** 60:
                    used = float((here / files[1]).read_text().strip() or 0)
                    left = min(left, float(limit) - used)
            except (OSError, ValueError):
                pass
            if here == root or root not in here.parents:
                break
            here = here.parent
    return max(left, 0.0)


def available_memory() -> float:
    """Memory this process may still use, bytes: MemAvailable, capped by the cgroup's
    memory.max (what the container allows) and by RLIMIT_AS."""
    avail = cgroup_memory_left()
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = min(avail, float(line.split()[1]) * 1024)
    except OSError:
        pass
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            avail = min(avail, float(soft))
    except (ImportError, ValueError, OSError):
        pass
    return avail


def check_inputs_memory(need: float, what: str) -> None:
    """Refuse (OutOfRange, a ValueError) an input that would not fit in memory (what: the option and value)."""
    have = available_memory()
    if BASE_BYTES + need > 0.9 * have:
        raise OutOfRange(f"{what} needs about {(BASE_BYTES + need) / 1e9:.3g} GB of memory to read, "
                         f"{have / 1e9:.3g} GB are available: use a shorter or coarser profile")


def check_run_size(duration: float, step: float, n_outputs: int = RIDE_OUTPUT_COUNT,
                   extra_bytes: float = 0.0, records: int = 1, processes: int = 1,
                   duration_option: str = "--duration", step_option: Optional[str] = "--step") -> int:
    """Refuse (OutOfRange, a ValueError; one line) a run whose memory estimate (plus ``extra_bytes``, the
    inputs held during the run, e.g. a CSV profile) does not fit; returns its rows.

    records: how many such records are held at once (parallel runs, results kept); processes: how
    many processes hold them (each has its BASE_BYTES).  The message names ``duration_option`` and
    ``step_option``; ``step_option`` None: the command has a fixed step, and only the duration is
    named."""
    steps_text = f"{duration_option} {duration:g} s" + (f" at {step_option} {step:g} s" if step_option else "")
    if not (duration > 0 and math.isfinite(duration)):
        raise OutOfRange(f"{duration_option} {duration!r}: must be > 0")
    if not (step > 0 and step < duration):
        raise OutOfRange(f"{step_option or 'step'} {step!r}: must be > 0 and shorter than {duration_option} "
                         f"{duration:g}")
    steps = duration / step + 1              # a float: 1e-300 s steps do not make an int of 300 digits
    per = BYTES_PER_STEP_FIXED + BYTES_PER_OUTPUT * n_outputs
    base = BASE_BYTES * max(1, processes)
    need, have = base + steps * per * max(1, records) + extra_bytes, available_memory()
    if need > 0.9 * have:
        fit = max(0.0, (0.9 * have - base - extra_bytes) / (per * max(1, records)))
        fix = (f"shorten {duration_option} or use a larger {step_option} (at most {fit:.3g} steps, e.g. "
               f"{duration_option} {fit * step:.3g} at this step, or {step_option} {duration / max(fit, 1):.3g} "
               "at this duration)" if step_option else
               f"shorten {duration_option} (at most {fit * step:.3g} s)")
        held = f" per run, {records} runs' records held at once," if records > 1 else ""
        raise OutOfRange(f"{steps_text} is {steps:.3g} steps{held} and needs about {need / 1e9:.3g} GB of memory, "
                         f"{have / 1e9:.3g} GB are available: {fix}")
    return int(round(duration / step)) + 1
