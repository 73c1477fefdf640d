"""The environment that pythonfmu's own FMU binary needed in hosts that are not Python.

**No longer needed for the project's FMUs on Linux.**  Their linux64 binary
(fmu_src/fmi2_bridge.c) loads the libpython recorded at build time and starts
the interpreter itself, so a C or C++ host (ecos, proxyfmu, libcosim's cosim
CLI, fmusim, OpenModelica, ...) needs nothing prepared (docs/hosts.md).

Kept, and still working, for FMUs built with pythonfmu's own binary (and for
scripts that used it): such a host had to be started with

* ``LD_PRELOAD`` = this interpreter's shared libpython;
* the interpreter's environment active: its ``bin`` folder first on ``PATH``
  and ``PYTHONPATH`` naming its site-packages.

``host_environment()`` returns exactly that environment; ``python -m
harness.hosts`` prints it as shell ``export`` lines.  ``libpython()`` is also
what build_fmu.py records for the bridge.
"""
from __future__ import annotations

import os
import site
import sys
import sysconfig
from pathlib import Path
from typing import Dict, Mapping, Optional


def libpython() -> Path:
    """The shared libpython of the running interpreter (from sysconfig)."""
    names = [sysconfig.get_config_var(k) for k in ("INSTSONAME", "LDLIBRARY")]
    dirs = [sysconfig.get_config_var(k) for k in ("LIBDIR", "LIBPL")] + [str(Path(sys.base_prefix) / "lib")]
    for d in filter(None, dirs):
        for n in filter(None, names):
            p = Path(d) / n
            if p.exists() and p.suffix != ".a":
                return p
    raise FileNotFoundError(
        "this Python has no shared libpython (built without --enable-shared): a non-Python FMI host "
        "cannot embed it; use a Python built with a shared library (python.org, Debian, pyenv with "
        "PYTHON_CONFIGURE_OPTS=--enable-shared)")


def host_environment(base: Optional[Mapping[str, str]] = None) -> Dict[str, str]:
    """Environment for a non-Python host process that loads TruckCab.fmu."""
    env = dict(os.environ if base is None else base)
    preload = str(libpython())
    old = env.get("LD_PRELOAD", "")
    env["LD_PRELOAD"] = preload if not old else (old if preload in old.split(":") else f"{preload}:{old}")
    bindir = str(Path(sys.executable).parent)
    env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
    paths = [p for p in site.getsitepackages() + [site.getusersitepackages()] if Path(p).exists()]
    paths += [p for p in sys.path if p and Path(p).is_dir() and p not in paths and "site-packages" in p]
    old_pp = env.get("PYTHONPATH")
    env["PYTHONPATH"] = os.pathsep.join(paths + ([old_pp] if old_pp else []))
    if sys.prefix != sys.base_prefix:
        env["VIRTUAL_ENV"] = sys.prefix
    return env


def main() -> int:
    env = host_environment({})
    print(f'export LD_PRELOAD="{env["LD_PRELOAD"]}"')
    print(f'export PATH="{Path(sys.executable).parent}:$PATH"')
    print(f'export PYTHONPATH="{env["PYTHONPATH"]}"')
    if "VIRTUAL_ENV" in env:
        print(f'export VIRTUAL_ENV="{env["VIRTUAL_ENV"]}"')
    return 0


if __name__ == "__main__":
    sys.exit(main())
