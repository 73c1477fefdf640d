"""SIGINT/SIGTERM handling for the command line: one flag, checked at safe points.

``install()`` replaces Python's SIGINT handler (which raises KeyboardInterrupt
wherever the interpreter happens to be, including inside the FMU's Python code
called from its C library) and the default SIGTERM action (which kills the
process without any cleanup) by one handler that records the signal.

* Outside a ``deferred()`` section the handler raises ``Interrupted`` at once, so
  plain Python work (frequency-domain sweeps, plotting) stops promptly and the
  ``finally``/``with`` blocks above it clean up.
* Inside ``deferred()`` (FMU calls, the final move of an output folder) it only
  records the signal; ``check()``, called between steps and chunks, raises
  ``Interrupted`` there, and leaving the outermost section raises it too.
* After the first signal, further signals are only recorded, so cleanup is not
  itself interrupted.

The command line turns ``Interrupted`` into the line "interrupted" and exit
status 128 + signal number (130 for SIGINT, 143 for SIGTERM).

Before ``install()`` (while the program imports its modules) and after the command
has returned (its output committed, the process exiting), ``exit_on_signal()``
holds the same promise: nothing is half done then, so the handler writes the
line and leaves at once.
"""
from __future__ import annotations

import os
import signal
import sys
from contextlib import contextmanager
from typing import Optional

_pending: Optional[int] = None    # signal number received, if any
_raised = False                   # Interrupted already raised once: do not raise again
_depth = 0                        # nesting of deferred() sections


class Interrupted(BaseException):
    """The run was interrupted by a signal (``signum``).  A BaseException, like
    KeyboardInterrupt, so that ``except Exception`` clauses do not swallow it."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def _handler(signum, frame):
    global _pending, _raised
    if _pending is None:
        _pending = signum
    if _depth == 0 and not _raised:
        _raised = True
        raise Interrupted(signum)


def exit_on_signal(line: bytes = b"truckcab: interrupted\n") -> None:
    """SIGINT/SIGTERM: flush what was printed, write ``line`` to stderr, exit 128 + signal
    (for the moments when there is nothing to clean: the imports at start, the exit)."""
    def leave(signum, frame):
        try:
            sys.stdout.flush()
        except Exception:          # a flush cut by the signal itself, a closed pipe
            pass
        try:
            os.write(2, line)
        finally:
            os._exit(128 + signum)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, leave)


def install():
    """Handle SIGINT and SIGTERM as described above (main thread only); returns the
    previous handlers for ``restore``."""
    global _pending, _raised
    _pending, _raised = None, False
    return {sig: signal.signal(sig, _handler) for sig in (signal.SIGINT, signal.SIGTERM)}


def restore(previous) -> None:
    """Put back the handlers ``install`` replaced."""
    for sig, handler in (previous or {}).items():
        signal.signal(sig, handler)


def check() -> None:
    """Raise Interrupted if a signal arrived (call between steps, chunks, files)."""
    global _raised
    if _pending is not None and not _raised:
        _raised = True
        raise Interrupted(_pending)


@contextmanager
def deferred():
    """A section that a signal must not cut: the signal is acted on at the next
    ``check()`` inside it or when the outermost section ends."""
    global _depth
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
    if _depth == 0:
        check()
