"""Build dist/TruckCab.fmu: `python build_fmu.py [--dest DIR]`.

The top-level script and import path of the build.  The build itself is
harness/build.py; ``import build_fmu`` gives that module itself (not a copy), so
``build_fmu.build``, ``build_fmu.default_fmu_path``, ... are harness.build's, and a name
set on it (a test's stand-in for ``build``) is set for the harness too.
"""
import sys

from harness import build

if __name__ == "__main__":
    sys.exit(build.main())

sys.modules[__name__] = build
