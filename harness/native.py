"""The native TruckCab.fmu at run time: where it is, whether it is stale, where its Python siblings are.

dist/native/TruckCab.fmu (FMI 2.0) and dist/native/fmi3/TruckCab.fmu (FMI 3.0) are the model in plain
C (fmu_src/native/), built by harness.build (``build_native``, with ``python build_fmu.py`` and
``truckcab build``).  This module is what the harness needs of them besides building: the default
paths, the staleness check (their own source hash), the Python FMUs that go with them
(CabController.fmu, RoadProfile.fmu have no native build), and the build's names under short ones.
"""
from __future__ import annotations

from pathlib import Path

from harness import build
from harness.build import (  # noqa: F401  (re-exported: the harness and the tests use these names)
    MINGW,
    NATIVE_DIR,
    NATIVE_SRC,
    build_native,
    default_native_path,
    dll_imports,
    is_native_default,
    is_native_stale,
    mingw,
    native_source_hash,
)

PLATFORMS = build.NATIVE_PLATFORMS
FRONT2, FRONT3 = build.NATIVE_FRONT2, build.NATIVE_FRONT3
GUID_HEADER = build.NATIVE_GUID_HEADER
core_sources = build.native_core_sources
linux_problems = build.native_linux_problems


def siblings_dir(truck: Path) -> Path:
    """Where TruckCab.fmu's siblings (CabController.fmu, RoadProfile.fmu: Python FMUs, no native
    build) are for ``truck``: beside it, or for a native FMU (dist/native/, dist/native/fmi3/) in
    the Python FMUs' folder of the same FMI version (dist/, dist/fmi3/)."""
    here = Path(truck).parent
    if here.name == NATIVE_DIR:
        return here.parent
    if here.name == build.FMI3_DIR and here.parent.name == NATIVE_DIR:
        return here.parent.parent / build.FMI3_DIR
    return here
