"""Which FMU file a run uses, and whether it can be used.

``ensure_fmu`` resolves a command's FMU once: the default (``TRUCKCAB_FMU``, else TruckCab.fmu in
dist/ of a checkout or in the per-user cache folder of an installed package: harness.build's
``default_fmu_dir``) is built by harness.build when it is missing or older than its sources,
under a lock beside it so that concurrent runs build it once (a missing compiler is found before
the lock or any folder is made); any FMU is checked to be a
readable FMU archive (``check_fmu_file``) and, where a command needs TruckCab's variables,
to have them (``check_fmu_variables``).  ``FMUError``: the FMU (or its file) failed.
"""
from __future__ import annotations

import fcntl
import os
import sys
import time
import zipfile
from contextlib import contextmanager
from pathlib import Path
from typing import Dict, Optional, Sequence

from harness import build, interrupts, native
from harness.errors import BadFile
from harness.progress import Progress


class FMUError(RuntimeError):
    """The FMU reported an error; the message is the FMU's own log text."""


def check_fmu_file(path: Path) -> Path:
    """Raise FMUError unless ``path`` is a readable FMU archive (a zip with a modelDescription.xml)."""
    path = Path(path)
    if path.is_dir():
        raise FMUError(f"FMU {path} is a folder, not an .fmu file")
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: build it with `truckcab build --dest {path}`")
    from harness.road import regular_file
    try:
        regular_file(path, "FMU")              # a FIFO or a device would block the zip reader
    except ValueError as exc:
        raise FMUError(str(exc)) from None
    try:
        with zipfile.ZipFile(path) as z:
            if "modelDescription.xml" not in z.namelist():
                raise FMUError(f"FMU {path} is not an FMU: the archive has no modelDescription.xml")
    except zipfile.BadZipFile:
        raise FMUError(f"FMU {path} is not an FMU: not a zip archive") from None
    except OSError as exc:
        raise FMUError(f"FMU {path}: cannot read it: {exc.strerror or exc}") from None
    return path


def fmu_option(value, option: str = "--fmu") -> Optional[Path]:
    """The FMU file an option names, checked before any work (a readable regular file, not a
    broken link, a link loop, a FIFO or a folder; a zip with a modelDescription.xml): its Path,
    None for None.  BadFile naming the option and the value (ride, sweep, harness.active.ssp)."""
    if value is None:
        return None
    from harness.errors import BadFile
    from harness.road import regular_file
    try:
        regular_file(value, "FMU")          # a broken link, a loop, a FIFO: said as such
        return check_fmu_file(Path(value))
    except (ValueError, FMUError, OSError) as exc:
        raise BadFile(f"{option} {value}: {exc}") from None


def check_fmu_variables(path: Path, names: Sequence[str], option: str = "--fmu") -> None:
    """Raise FMUError unless the FMU at ``path`` has the variables ``names`` (an FMU of
    another model is named as such, before it is run)."""
    from fmpy import read_model_description
    try:
        md = read_model_description(str(path))
    except Exception as exc:
        raise FMUError(f"{option} {path}: cannot read its model description: {exc}") from None
    have = {v.name for v in md.modelVariables}
    missing = [n for n in names if n not in have]
    if missing:
        raise FMUError(f"{option} {path}: not a TruckCab FMU (model {md.modelName!r} has no "
                       f"{', '.join(missing)}): give TruckCab.fmu (truckcab build)")


@contextmanager
def _build_lock(fmu: Path):
    """Exclusive lock on ``<fmu>.lock`` beside the FMU: one process builds, the others wait
    (polling, so that an interrupt is still acted on) and then use its build."""
    try:
        fmu.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadFile(f"cannot make the FMU folder {fmu.parent} ({exc.strerror or exc}): set XDG_CACHE_HOME to a "
                      "folder you may write, or TRUCKCAB_FMU (or --fmu) to a built FMU") from None
    fd = os.open(fmu.with_name(fmu.name + ".lock"), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                interrupts.check()
                time.sleep(0.05)
        yield
    finally:
        os.close(fd)          # releases the lock


def ensure_fmu(path: Optional[Path] = None, rebuild: str = "auto", quiet: bool = True) -> Path:
    """Path of a built FMU.  rebuild: 'auto' builds when missing or when the
    sources changed since it was built, 'never' only checks, 'always' builds.
    Builds take a lock beside the FMU, so concurrent runs build it once.  A command
    resolves its FMU once: a later call for the same, unchanged file returns at once."""
    path = Path(path) if path else build.default_fmu_path()
    state = _file_state(path)
    if rebuild != "always" and state is not None and _RESOLVED.get(str(path.absolute())) == state:
        return path
    here = path.absolute()          # dist/fmi3/TruckCab.fmu is built with dist/TruckCab.fmu: one build, one lock
    # so are the native FMUs (dist/native/TruckCab.fmu, dist/native/fmi3/), with their own source hash
    is_native = native.is_native_default(path)
    stale = native.is_native_stale if is_native else build.is_stale
    default = is_native or here in (build.default_fmu_path().absolute(), build.default_fmu3_path().absolute())
    target = build.default_fmu_path() if is_native or here == build.default_fmu3_path().absolute() else path
    if rebuild == "always" or (rebuild == "auto" and default and stale(path)):
        build.check_toolchain()            # a missing compiler: one line, and no folder, lock or file made
        with _build_lock(target):
            if rebuild == "always" or stale(path):     # another process may have built it
                with Progress(None, f"building {target} (sources changed or first run, about 10 s)"):
                    build.build(target, quiet=quiet)
    elif not path.exists():
        raise FileNotFoundError(f"{path} does not exist: build it with `truckcab build --dest {path}`")
    elif default and stale(path):
        print(f"warning: {path} is older than its sources; rebuild with `truckcab build`", file=sys.stderr)
    check_fmu_file(path)
    _RESOLVED[str(path.absolute())] = _file_state(path)
    return path


_RESOLVED: Dict[str, tuple] = {}       # FMU path -> its file's state when ensure_fmu last checked it


def _file_state(path: Path):
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_size, st.st_mtime_ns)
