"""Worker processes for many FMU runs: a local process pool, or a dask.distributed client.

Every pythonfmu instance in a process shares one interpreter, so parallel FMU runs need
processes, not threads.  ``run_pool`` runs a module-level function over a list of
arguments in ``spawn``ed workers, order preserved, with one progress line over the steps
of all of them (a shared counter each worker adds to).  A worker acts on the pool's
terminate (SIGTERM) between steps during a task, so the task's own clean-up runs (an FMU
session removes its extraction folder), and just leaves when idle; when its parent dies
(harness.lifetime.die_with_parent: SIGTERM) it removes its temporary folders and leaves at
once; SIGINT is left to the parent.

What runs in the workers is the caller's: harness.simulate.run_many passes its
``simulate`` job.
"""
from __future__ import annotations

import os
from typing import Callable, List, Optional, Sequence

from harness import interrupts, lifetime
from harness.lifetime import die_with_parent, parent_alive  # noqa: F401 (also API here)
from harness.progress import Progress
from harness.resources import usable_cpus

_in_job = False        # a pool worker is running a task (else it waits for one)


_steps_done = None      # a pool worker's shared step counter (run_pool's progress)


def _worker_init(parent: Optional[int] = None, counter=None):
    """Pool workers: SIGTERM from the pool's terminate (an error, an interrupt) during a task
    is acted on between steps, so the task's FMU extraction folder is removed; SIGTERM on the
    parent's death (die_with_parent) ends the worker at once, removing its temporary folders
    first (no one waits for its result); an idle worker just leaves (the pool terminates its
    idle workers at every normal end, too); SIGINT is left to the parent.  counter: the shared
    step count of run_pool's progress."""
    import signal
    global _steps_done
    if parent is not None:
        die_with_parent(parent)        # (run_pool's workers did so already: lifetime.start_worker)
    from harness.lifetime import remove_temp_of   # imported now, not inside the signal handler
    _steps_done = counter
    interrupts.install()
    deferring = signal.getsignal(signal.SIGTERM)     # interrupts' handler, installed just above
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def on_term(signum, frame):
        if parent is not None and not parent_alive(parent):
            remove_temp_of(os.getpid())
            os._exit(128 + signum)
        if _in_job:
            deferring(signum, frame)
        else:
            os._exit(128 + signum)
    signal.signal(signal.SIGTERM, on_term)
    if parent is not None and not parent_alive(parent):    # died while the handler was not yet set
        on_term(signal.SIGTERM, None)


def _task(task):
    """One task in a worker: ``fn(arg, report)``, report a callable(steps done) adding to
    the pool's shared counter (None without one, e.g. in a dask worker)."""
    global _in_job
    fn, arg = task
    _in_job = True
    try:
        report = None
        if _steps_done is not None:
            last = [0]

            def report(done):
                with _steps_done.get_lock():
                    _steps_done.value += done - last[0]
                last[0] = done
        return fn(arg, report)
    except interrupts.Interrupted as exc:     # cleaned up above; leave without a traceback
        os._exit(exc.exit_status)
    finally:
        _in_job = False


def run_pool(fn: Callable, args: Sequence, processes: Optional[int] = None, client=None,
             progress: bool = False, label: str = "FMU runs", total: Optional[int] = None) -> List:
    """``[fn(arg, report) for arg in args]``, each call in a worker process, order preserved.

    fn: a module-level function (the workers import it by name); report: None or a
    callable(steps done so far), which fn calls as it goes for the progress line.
    Locally: a ``spawn`` pool of ``processes`` workers (default: one per task, at most one
    per usable CPU).  With a ``dask.distributed.Client``: each call runs in one of its
    workers (no progress line).  total: the steps of all tasks (the progress line's end).
    """
    tasks = [(fn, a) for a in args]
    if client is not None:
        futures = client.map(_task, tasks, pure=False)
        return client.gather(futures)
    import multiprocessing as mp
    ctx = mp.get_context("spawn")
    counter = ctx.Value("q", 0)
    processes = processes or min(len(tasks), usable_cpus()) or 1
    with Progress(total, label, unit="steps", enabled=progress) as bar, \
            ctx.Pool(processes, initializer=lifetime.start_worker,
                     initargs=(os.getpid(), __name__, "_worker_init", counter)) as pool:
        pending = pool.map_async(_task, tasks)
        while not pending.ready():
            pending.wait(0.2)
            bar.update(counter.value)
        results = pending.get()
        bar.update(counter.value)
        # a normal end lets the workers take the pool's end-of-work marker and leave; the
        # with's terminate (SIGTERM to every worker) is then only for errors and interrupts:
        # an idle worker killed inside the task queue's read holds its lock for good, and a
        # sibling waiting on that lock hung the pool's join (seen once, in a fresh-clone CI run)
        pool.close()
        pool.join()
        return results
