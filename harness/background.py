"""A helper process beside a command's main work, to use a second core.

``truckcab ride`` spends most of its wall time outside the FMU loop on Python imports
(scipy.signal, matplotlib: about 1.5 s of CPU) and on the end of the run (metrics,
figures, the CSV file).  The FMU loop itself runs on one core.  ``Helper`` forks a
process before the loop that imports those modules (and draws one tiny figure, so
the font cache is loaded) while the loop runs; after the loop, ``submit`` hands it
the result and a module-level function, which it runs while the main process writes
the CSV file.  Tasks queue and run in the order submitted; an array made by
``shared_array`` before the helper starts is the same memory in both processes, so a task
can be handed rows the loop has written so far (the ride's first-20-s figure is drawn while
the loop still runs) and the result is passed without a copy.

    out = shared_array(n, dtype)            # before the helper forks
    helper = Helper(["scipy.signal", "matplotlib.pyplot"])
    ...                                    # the FMU loop fills out
    job = helper.submit(module_function, out, ...)
    ...                                    # other work
    value = job.result()                   # the function's return value, or its exception
    helper.close()

Where fork is not available or there is one core, ``submit`` runs the function at once in
this process (same results, no parallelism).  A SIGINT or SIGTERM sent to the helper is
passed on to the parent (which acts on it and ends the helper), but only to the pid recorded
at the fork and only while that is still its parent; an orphaned helper ends itself instead.
The helper leaves when the parent closes its end of the pipe; ``close`` ends it and waits for
it.  A parent killed outright (SIGKILL, the OOM killer) takes the helper with it: SIGKILL on
the parent's death (harness.lifetime), and end of file on the pipe, whose parent end the
helper closes.  Make a Helper in the thread that outlives it (see harness.lifetime).
"""
from __future__ import annotations

import importlib
import itertools
import os
import signal
import sys
import traceback
import weakref
from collections import deque
from typing import Callable, Optional, Sequence

import numpy as np

from harness import lifetime

ENABLED = True          # False: every Helper works in this process (tests that look inside a run)


def _warm_matplotlib() -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = plt.figure(figsize=(1, 1))
    fig.text(0.5, 0.5, "0.1 m/s$^2$")
    fig.canvas.draw()               # loads the font cache and the mathtext parser
    plt.close(fig)


_parent = 0             # in the helper: the pid of the process that forked it


def _forward(signum, frame) -> None:
    # a signal sent to the helper alone interrupts the command: the parent acts on it (a
    # terminal's Ctrl-C reaches both; the parent then counts one interrupt) and ends the helper.
    # Never to anyone else: an orphan's getppid() is PID 1 or a subreaper, so it leaves instead
    if not lifetime.signal_parent(_parent, signum):
        os._exit(128 + signum)


def _serve(conn, preload: Sequence[str], parent: int, parent_end=None) -> None:
    global _parent
    _parent = parent
    lifetime.die_with_parent(parent, signal.SIGKILL)    # nothing here to clean: SIGKILL, at once
    if parent_end is not None:
        parent_end.close()          # the parent's death is then end of file on conn
    signal.signal(signal.SIGINT, _forward)
    signal.signal(signal.SIGTERM, _forward)
    try:
        for name in preload:
            if name == "matplotlib.pyplot":
                _warm_matplotlib()
            else:
                importlib.import_module(name)
    except Exception:                # the task will import again and report the problem
        pass
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        fn, args, kwargs = task
        try:
            reply = ("ok", fn(*_from_refs(args), **kwargs))
        except BaseException as exc:          # returned to the parent, raised there
            reply = ("error", exc, traceback.format_exc())
        try:
            conn.send(reply)
        except Exception as exc:              # e.g. an unpicklable result
            conn.send(("error", RuntimeError(f"the helper's result cannot be sent: {exc}"), ""))


class _Done:
    def __init__(self, value=None, error: Optional[BaseException] = None):
        self._value, self._error = value, error

    def result(self):
        if self._error is not None:
            raise self._error
        return self._value


def _run_here(fn, args, kwargs) -> _Done:
    try:
        return _Done(fn(*args, **kwargs))
    except Exception as exc:
        return _Done(error=exc)


class _Pending:
    def __init__(self, helper: "Helper", fn, args, kwargs):
        self._helper, self._task = helper, (fn, args, kwargs)
        self._done: Optional[_Done] = None

    def result(self):
        if self._done is None:
            self._helper._receive_until(self)
        return self._done.result()


# ---------------------------------------------------------------------------
# arrays shared with the helper
# ---------------------------------------------------------------------------

# key -> array in shared memory (weak: the memory goes with the last use of the array)
_SHARED: "weakref.WeakValueDictionary" = weakref.WeakValueDictionary()
_next_key = itertools.count()


class _SharedRef:
    """Stands for a shared array in a task sent to the helper (which has the same mapping)."""

    def __init__(self, key: int):
        self.key = key


def shared_array(shape, dtype) -> np.ndarray:
    """An uninitialized array in anonymous shared memory (MAP_SHARED).  Made before a
    ``Helper`` starts, it is the same memory in the helper: rows the parent writes later are
    seen there, and ``submit`` passes the array by reference (no copy through the pipe)."""
    import mmap
    dtype = np.dtype(dtype)
    count = int(np.prod(shape))
    buf = mmap.mmap(-1, max(1, count * dtype.itemsize))
    arr = np.frombuffer(buf, dtype=dtype, count=count).reshape(shape)
    _SHARED[next(_next_key)] = arr
    return arr


def _to_refs(args):
    keys = {id(a): k for k, a in list(_SHARED.items())}
    return tuple(_SharedRef(keys[id(a)]) if isinstance(a, np.ndarray) and id(a) in keys else a for a in args)


def _from_refs(args):
    return tuple(_SHARED[a.key] if isinstance(a, _SharedRef) else a for a in args)


class Helper:
    """One forked helper process (see the module docstring).  enabled=False: no process,
    ``submit`` runs in this process."""

    def __init__(self, preload: Sequence[str] = (), enabled: Optional[bool] = None):
        self._proc = self._conn = None
        self._queue: deque = deque()             # submitted, reply not yet received, in order
        enabled = ENABLED if enabled is None else enabled
        if not enabled or not hasattr(os, "fork") or (os.cpu_count() or 1) < 2:
            return
        import multiprocessing as mp
        try:
            ctx = mp.get_context("fork")
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(child, tuple(preload), os.getpid(), parent),
                               name="truckcab-helper", daemon=True)
            sys.stderr.flush()
            sys.stdout.flush()
            proc.start()
            child.close()
        except (OSError, ValueError):          # no fork here: work in this process
            return
        self._proc, self._conn = proc, parent

    def submit(self, fn: Callable, *args, **kwargs):
        """Run ``fn(*args, **kwargs)`` in the helper (fn: a module-level function; args
        picklable or arrays from ``shared_array``).  Tasks run in the order submitted.
        Returns an object whose ``result()`` gives the value or raises."""
        if self._proc is None:
            return _run_here(fn, args, kwargs)
        try:
            self._conn.send((fn, _to_refs(args), kwargs))
        except (OSError, EOFError):
            self._fail()
            return _run_here(fn, args, kwargs)
        pending = _Pending(self, fn, args, kwargs)
        self._queue.append(pending)
        return pending

    def _receive_until(self, wanted: _Pending) -> None:
        while wanted._done is None:
            if self._proc is None:             # closed with tasks unanswered: they run here
                self._fail()
                continue
            head = self._queue[0]
            try:
                reply = self._conn.recv()
            except (EOFError, OSError):        # the helper died: do its tasks here
                self._fail()
                continue
            self._queue.popleft()
            head._done = _Done(reply[1]) if reply[0] == "ok" else _Done(error=reply[1])

    def _fail(self) -> None:
        """The helper cannot be reached: end it and run what it had not answered here."""
        queue, self._queue = self._queue, deque()
        if self._proc is not None:
            self.close()
        for pending in queue:
            pending._done = _run_here(*pending._task)

    def close(self) -> None:
        """End the helper and wait for it."""
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        if conn is not None:
            try:
                conn.send(None)
            except (OSError, EOFError, ValueError):
                pass
            conn.close()
        if proc is not None:
            proc.join(timeout=2.0)
            if proc.is_alive():
                proc.kill()                   # SIGKILL: its SIGTERM handler forwards, it does not end
                proc.join()

    def __enter__(self) -> "Helper":
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is not None and self._proc is not None:
            self._proc.kill()                 # interrupted or failed: do not wait for its task
        self.close()
