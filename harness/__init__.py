"""TruckCab's harness: the ``truckcab`` command line and the functions behind it (see harness/cli.py)."""
__version__ = "0.1.0"     # the package's version, the one place (pyproject.toml reads it: dynamic version)

import sys as _sys

if _sys.argv[:1] == ["-m"] or _sys.argv[0].endswith("truckcab"):
    # `python -m harness....` or the `truckcab` script is starting: until the command line installs
    # its own handler (harness/interrupts.py), SIGINT/SIGTERM is one line and exit 128 + signal
    # rather than a KeyboardInterrupt traceback from the middle of an import
    import os as _os
    import signal as _signal

    def _leave(signum, frame):
        _os.write(2, b"truckcab: interrupted\n")
        _os._exit(128 + signum)

    for _s in (_signal.SIGINT, _signal.SIGTERM):
        _signal.signal(_s, _leave)
