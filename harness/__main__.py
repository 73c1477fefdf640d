"""`python -m harness`: the `truckcab` command line itself, for an environment whose scripts folder
is not on PATH (``python -m harness --version``, ``python -m harness ride``)."""
import sys

from harness.cli import main

if __name__ == "__main__":
    sys.exit(main())
