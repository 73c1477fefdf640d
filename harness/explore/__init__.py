"""`truckcab explore`: a live design page for the cab suspension (a local web server).

compute.py   what the page shows, as plain functions over the core (no web library)
modeshapes.py  the mode shapes drawn as the deformed truck (also `truckcab modes --plot`)
app.py       the Dash page (layout and callbacks)

Dash is an optional extra (``pip install -e ".[explore]"``); this module imports it only
inside ``serve``, so the rest of the project works without it.
"""
from __future__ import annotations

import contextlib
import io
import logging
import signal

from harness import interrupts
from harness.errors import UserError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8050


class ExploreError(UserError, ValueError):
    """A user's mistake the page cannot start with (dash not installed, --host/--port cannot be
    bound): one line for the command line (it prints 'truckcab explore: error: ...', exit 2)."""


def make_server(host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, reading: str = "stated"):
    """The page's WSGI server bound to (host, port) (port 0: any free port), not yet serving;
    ExploreError if dash is missing or the address cannot be bound."""
    try:
        from harness.explore.app import make_app
    except ImportError as exc:
        raise ExploreError(f"the explore page needs {exc.name or 'dash'}: pip install -e \".[explore]\"") from None
    from werkzeug.serving import make_server as _make_server
    app = make_app(reading)
    logging.getLogger("werkzeug").setLevel(logging.WARNING)     # no line per request
    said = io.StringIO()
    try:
        with contextlib.redirect_stderr(said):     # werkzeug prints its own lines, then exits
            return _make_server(host, port, app.server, threaded=True)
    except (OSError, SystemExit) as exc:
        why = getattr(exc, "strerror", None) or (said.getvalue().strip().splitlines() or ["cannot bind"])[0]
        raise ExploreError(f"--host {host} --port {port}: cannot listen there ({why.rstrip('.')}); "
                           "choose another --port (--port 0: any free one) or --host") from None


def warm(reading: str) -> None:
    """Before serving: the heap frozen, then the worker that computes the trade-off planes (a
    forked process at low priority, so a Pareto front never holds this process's interpreter
    against a request) started and asked for the default road's planes.

    Why the freeze: the page's imports (Dash, Flask, plotly, numpy, scipy) leave ~74 000
    objects that every full (generation 2) collection walks; one such collection, once in a
    run of 50 updates, took 55-110 ms inside an update (measured with gc.callbacks).
    gc.freeze() after a gc.collect() moves them out of the collector's sight; done before the
    fork, the worker shares those pages instead of copying them."""
    import gc
    from harness import errors
    from harness.explore import compute as c
    # resolved now, not when Ctrl-C unwinds through the command line's `except errors.USER_ERRORS`
    # (its first use imports fmu_src.cab_control and scipy.signal: > 1.5 s at load 8, measured)
    _ = errors.USER_ERRORS
    gc.collect()
    gc.freeze()
    c.start_front_worker()
    for sus in ("conventional", "ecd", "eic"):        # the latest asked goes next: conventional, eic, ecd
        c.plane_if_ready(sus, "paper", reading, 80.0)


STOP_DEADLINE = 1.5       # s from SIGINT/SIGTERM to the process's end, whatever is still running


def _stopper():
    """The server's SIGINT/SIGTERM handler: the first signal raises Interrupted in the main
    thread (serve_forever returns, the plane worker is killed, the server closed) and starts a
    deadline: STOP_DEADLINE s later the process leaves with os._exit, whatever a thread still
    does (a ride in the FMU, a request in a long update).  A second signal leaves at once.
    Why a deadline: the clean path waits on threads and a worker process that a loaded machine
    may hold for many seconds; the promise is that the server ends within 2 s, always."""
    import os
    import threading
    fired = []

    def leave(signum):
        try:
            if not handler.said:           # the command line has not said it yet
                os.write(2, b"truckcab: interrupted\n")
        finally:
            os._exit(128 + signum)

    def handler(signum, frame):
        if fired:
            leave(signum)
        fired.append(signum)
        timer = threading.Timer(STOP_DEADLINE, leave, (signum,))
        timer.daemon = True
        timer.start()
        raise interrupts.Interrupted(signum)
    handler.said = False          # set once the cleanup is done: the command line prints the line next
    return handler


def cli(args) -> int:
    server = make_server(args.host, args.port, args.reading)
    # from here on Ctrl-C stops the server (also while warm() forks the plane worker, and while
    # the ride thread sits in an interrupts.deferred() section)
    handler = _stopper()
    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        host, port = server.server_address[:2]
        shown = f"[{host}]" if ":" in host else host
        print(f"truckcab explore: http://{shown}:{port}/  (reading {args.reading}; Ctrl-C stops)", flush=True)
        warm(args.reading)
        server.serve_forever()
    finally:
        from harness.explore import compute as c
        c.stop_front_worker()           # first: it is what a loaded machine makes slow to end
        server.server_close()
        for sig, h in previous.items():
            signal.signal(sig, h)
        handler.said = True
    return 0
