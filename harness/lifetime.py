"""How the project's child processes end with the process that started them.

Every process the harness forks or spawns (the ride's helper, the local pool's workers, the
explore page's plane worker) calls ``die_with_parent`` first thing: Linux then sends it a
signal when its parent dies, even by SIGKILL (prctl PR_SET_PDEATHSIG), and a parent that
died before the call is caught by comparing ``os.getppid()`` with the pid recorded before
the fork.  A child passes a signal on only to that recorded pid and only while it is still
its parent (``signal_parent``): an orphan is adopted by PID 1 or a subreaper (a container's
init, a systemd user manager, a CI runner), which it never signals.

PR_SET_PDEATHSIG follows the parent *thread* that started the child: a child started from
a thread that ends before the process gets its signal then.  The harness starts its
children from the thread that lives as long as they are needed (the main thread, or a
pool's own threads).  docs/architecture.md ("How each process ends") lists every process.
"""
from __future__ import annotations

import glob
import os
import re
import shutil
import signal
import tempfile
from typing import Iterable

PR_SET_PDEATHSIG = 1           # <linux/prctl.h>


def set_death_signal(signum: int) -> bool:
    """Ask Linux to send ``signum`` to this process when its parent dies; False where that
    is not available (not Linux), and the callers' other means (end of file on a pipe,
    ``parent_alive``) are the only ones."""
    import ctypes
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def parent_alive(parent: int) -> bool:
    """True while the process that started this one (pid ``parent``, recorded before the
    fork) is still its parent: once it dies this process is adopted (getppid changes)."""
    return os.getppid() == parent


def die_with_parent(parent: int, signum: int = signal.SIGTERM) -> None:
    """Call first thing in a child: ``signum`` when the parent dies, and leave at once
    (exit 128 + signum) if ``parent`` died already, before this call."""
    set_death_signal(signum)
    if not parent_alive(parent):
        os._exit(128 + signum)


def start_worker(parent: int, module: str, name: str, *args) -> None:
    """The initializer of a ``spawn`` pool's workers: ``die_with_parent`` first, then
    ``module.name(parent, *args)``.  Why here: a spawned worker imports its initializer's
    module before running it; this one imports little (no numpy), so a parent killed while
    its workers start leaves none of them starting (measured on this 2-core machine at load
    10: harness.pool's imports took 1.5 s, this module's 13 ms)."""
    die_with_parent(parent)
    import importlib
    getattr(importlib.import_module(module), name)(parent, *args)


def signal_parent(parent: int, signum: int) -> bool:
    """Send ``signum`` to ``parent`` only if it is still this process's parent; False (and
    nothing sent) if it is not, e.g. once this process is an orphan: the caller then ends.
    (A parent's pid is free for reuse only once it has exited, which reparents this process,
    and been reaped: the check and the kill are microseconds apart, far less than that.)"""
    if not parent_alive(parent):
        return False
    try:
        os.kill(parent, signum)
    except OSError:               # it died in between
        return False
    return True


# ---------------------------------------------------------------------------
# what a dead run left: removed by the next run, by owner pid
# ---------------------------------------------------------------------------
# (here, not in harness.output: every command calls clean_temp_leftovers at its start, and a
# pool worker remove_temp_of as it leaves, without importing numpy)

_PID = re.compile(r"(?:\.tmp-|\.old-|\.)(\d+)-[a-z0-9_]{8}(?:\.part)?$")     # mkstemp/mkdtemp: 8 characters


def pid_alive(pid: int) -> bool:
    """True if a process ``pid`` exists (of any user) and has not exited: a zombie (ended, not yet
    reaped; an orphan waits for PID 1 to reap it, which a container's init may do late) is not."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return not os.path.isdir("/proc/self")     # no /proc (not Linux): kill's answer; else it just ended
    return stat[stat.rindex(b")") + 2:][:1] != b"Z"


def _remove(path: str) -> None:
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path, ignore_errors=True)
    else:
        try:
            os.unlink(path)
        except OSError:
            pass


def clean_stale(folder, patterns: Iterable[str], pid_pattern=None) -> int:
    """Remove entries of ``folder`` matching one of the glob ``patterns`` whose owner process
    (the number ``pid_pattern`` finds in the name) is no longer alive; returns how many.
    Entries of live processes, and names without a process id, are left alone."""
    rx = re.compile(pid_pattern) if pid_pattern else _PID
    n = 0
    for pat in patterns:
        for entry in glob.glob(os.path.join(glob.escape(str(folder)), pat)):
            m = rx.search(os.path.basename(entry))
            if m is None:
                continue
            pid = int(m.group(1))
            if pid != os.getpid() and not pid_alive(pid):
                _remove(entry)
                n += 1
    return n


_TEMP_PID = r"^truckcab_(?:fmu|dask|build)_(\d+)_"           # mkdtemp(prefix=f"truckcab_fmu_{pid}_")
_TEMP_FMU_PID = r"-(\d+)\.fmu$"                        # a sweep worker's truckcab-DIGEST-PID.fmu


def _temp_entries(tmp: str):
    """(path, owner pid) of the temporary directory's entries the project names by owner."""
    try:
        names = os.listdir(tmp)                # one pass (TMPDIR may hold thousands of names)
    except OSError:
        return
    for name in names:
        if not name.startswith("truckcab"):
            continue
        m = re.search(_TEMP_PID, name) or (re.search(_TEMP_FMU_PID, name) if name.startswith("truckcab-") else None)
        if m is not None:
            yield os.path.join(tmp, name), int(m.group(1))


def clean_temp_leftovers() -> int:
    """What dead runs left in the temporary directory: FMU extraction folders
    (truckcab_fmu_PID_*), FMU copies of sweep workers (truckcab-DIGEST-PID.fmu), the
    sweeps' dask folders (truckcab_dask_PID_*) and the builds' work folders (truckcab_build_PID_*);
    returns how many were removed.  Every command
    calls it at its start (harness.cli.main), and every FMU session and sweep before it makes its own."""
    n = 0
    for path, pid in list(_temp_entries(tempfile.gettempdir())):
        if pid != os.getpid() and not pid_alive(pid):
            _remove(path)
            n += 1
    return n


def remove_temp_of(pid: int) -> None:
    """Remove the temporary directory's entries of process ``pid`` (the names
    ``clean_temp_leftovers`` knows): a pool worker calls it for itself as it leaves because
    its parent died.  It imports nothing: it runs inside a signal handler."""
    for path, owner in list(_temp_entries(tempfile.gettempdir())):
        if owner == pid:
            _remove(path)
