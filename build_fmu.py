"""Build dist/TruckCab.fmu: `python build_fmu.py [--dest DIR]`.

1. pythonfmu packs fmu_src/truckcab_fmu.py with the model modules; the
   facade's to_xml writes a complete model description (units, ModelStructure).
2. The status shim (fmu_src/status_shim.c) is compiled with the system C
   compiler and becomes binaries/linux64/TruckCab.so; pythonfmu's library is
   kept beside it as TruckCab_pythonfmu.so.  Without a C compiler the build
   stops with a clear message (pythonfmu alone cannot report fmi2Error).
3. The documentation folder and the cross-check reference results
   (extra/TruckCab_in.csv, _ref.csv, _ref.opt) are added.
A hash of the sources is stored in resources/source_hash.txt so that the
harness can tell a stale FMU.
"""
from __future__ import annotations

import argparse
import hashlib
import html
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE / "fmu_src"
MODEL_FILES = ["truckcab_model.py", "fmi_plumbing.py", "road_input.py"]
FACADE = "truckcab_fmu.py"
ROAD_FILES = ["road_profiles.py", "fmi_plumbing.py"]
ROAD_FACADE = "road_fmu.py"
CONTROL_FILES = ["cab_control.py", "truckcab_model.py", "fmi_plumbing.py", "../harness/iso2631.py"]
CONTROL_FACADE = "cab_controller_fmu.py"
SHIM = "status_shim.c"
DOCS = ["model.md"]
MODEL_IDENTIFIER = "TruckCab"
INNER_LIB = f"{MODEL_IDENTIFIER}_pythonfmu.so"


def default_fmu_path() -> Path:
    env = os.environ.get("TRUCKCAB_FMU")
    return Path(env) if env else HERE / "dist" / f"{MODEL_IDENTIFIER}.fmu"


def source_hash() -> str:
    """Hash of everything that goes into the FMU (sources, shim, docs, this script)."""
    h = hashlib.sha256()
    files = [SRC / f for f in [FACADE, SHIM, *MODEL_FILES, ROAD_FACADE, *ROAD_FILES, CONTROL_FACADE, *CONTROL_FILES]]
    files += [HERE / "docs" / d for d in DOCS]
    files.append(Path(__file__).resolve())
    for f in files:
        if f.exists():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def fmu_source_hash(fmu: Path) -> str | None:
    try:
        with zipfile.ZipFile(fmu) as z:
            return z.read("resources/source_hash.txt").decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def is_stale(fmu: Path | None = None) -> bool:
    fmu = Path(fmu or default_fmu_path())
    return not fmu.exists() or fmu_source_hash(fmu) != source_hash()


def _compile_shim(out: Path, inner: str = INNER_LIB) -> None:
    import fmpy
    headers = Path(fmpy.__file__).parent / "c-code"
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise SystemExit("build_fmu: no C compiler (cc/gcc) found; it is needed to build the FMI status shim "
                         "(apt-get install gcc)")
    cmd = [cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-Wall", f"-I{headers}",
           f'-DINNER_LIBRARY="{inner}"', str(SRC / SHIM), "-ldl", "-o", str(out)]
    subprocess.run(cmd, check=True)


def _documentation(dirpath: Path) -> None:
    sys.path.insert(0, str(SRC))
    try:
        import truckcab_model as tm
    finally:
        sys.path.remove(str(SRC))
    rows = "\n".join(
        f"<tr><td>{p.name}</td><td>{p.default:g}</td><td>{html.escape(p.unit)}</td>"
        f"<td>{html.escape(p.range_text())}</td><td>{html.escape(p.description)}</td></tr>" for p in tm.PARAMS)
    outs = "\n".join(f"<tr><td>{n}</td><td>{html.escape(u)}</td><td>{html.escape(d)}</td></tr>"
                     for n, u, d in tm.OUTPUTS)
    model_md = (HERE / "docs" / "model.md").read_text() if (HERE / "docs" / "model.md").exists() else ""
    (dirpath / "index.html").write_text(f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>TruckCab</title></head><body>
<h1>TruckCab: tractor-semitrailer with a suspended cab</h1>
<p>FMI 2.0 co-simulation FMU built with pythonfmu. Needs a Python 3 with numpy and scipy in the host
process (a non-Python host: LD_PRELOAD the interpreter's libpython, see the project's docs/hosts.md).</p>
<h2>Inputs</h2><ul>
<li>road_z_1..road_z_4 (m), road_v_1..road_v_4 (m/s): road elevation and rate under each axle, front first.
Over a step the road is road_z + road_v * (time since the step began). With road_front_only = true only
road_z_1/road_v_1 are read and delayed to the other axles.</li>
<li>cab_force_front, cab_force_rear (N): actuator force between cab and frame, + pushes apart.</li></ul>
<h2>Parameters (SI)</h2><p>suspension = conventional | eic | ecd (String); road_front_only (Boolean);
max_substep (s).</p>
<table border="1"><tr><th>name</th><th>default</th><th>unit</th><th>allowed</th><th>meaning</th></tr>
{rows}</table>
<h2>Outputs</h2><table border="1"><tr><th>name</th><th>unit</th><th>meaning</th></tr>{outs}</table>
<h2>Reading of the paper</h2><pre>{html.escape(model_md)}</pre>
</body></html>
""")


def _package(facade: str, files, identifier: str, staged: Path, tmp: Path, docs: Path | None) -> None:
    """pythonfmu build, then swap in the status shim for the linux64 binary."""
    from pythonfmu.builder import FmuBuilder
    raw = FmuBuilder.build_FMU(SRC / facade, dest=tmp / f"raw_{identifier}.fmu",
                               project_files=[SRC / f for f in files], documentation_folder=docs,
                               canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    inner = f"{identifier}_pythonfmu.so"
    shim = tmp / f"{identifier}_shim.so"
    _compile_shim(shim, inner)
    linux = f"binaries/linux64/{identifier}.so"
    with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            zout.writestr(f"binaries/linux64/{inner}" if item.filename == linux else item, data)
        zout.write(shim, linux)
        zout.writestr("resources/source_hash.txt", source_hash())


def _install(staged: Path, target: Path) -> None:
    part = target.with_suffix(".fmu.part")
    shutil.copyfile(staged, part)
    os.replace(part, target)


def build(dest: Path | str | None = None, with_reference: bool = True, quiet: bool = False,
          with_road: bool = True) -> Path:
    """Build TruckCab.fmu (and RoadProfile.fmu beside it); returns TruckCab's path.
    Each FMU is assembled in a temporary folder and moved into place, so an
    interrupted build never leaves a half-written FMU."""
    fmu = Path(dest) if dest else default_fmu_path()
    if fmu.suffix != ".fmu":
        fmu = fmu / f"{MODEL_IDENTIFIER}.fmu"
    fmu.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="truckcab_build_") as tmp:
        tmp = Path(tmp)
        docs = tmp / "documentation"
        docs.mkdir()
        _documentation(docs)
        staged = tmp / f"{MODEL_IDENTIFIER}.fmu"
        _package(FACADE, MODEL_FILES, MODEL_IDENTIFIER, staged, tmp, docs)
        if with_reference:
            from harness import reference   # needs the FMU itself: built and run here
            reference.add_reference_results(staged, fmu.parent)
        _install(staged, fmu)
        if with_road:
            road = tmp / "RoadProfile.fmu"
            _package(ROAD_FACADE, ROAD_FILES, "RoadProfile", road, tmp, None)
            _install(road, fmu.parent / "RoadProfile.fmu")
            ctrl = tmp / "CabController.fmu"
            _package(CONTROL_FACADE, CONTROL_FILES, "CabController", ctrl, tmp, None)
            _install(ctrl, fmu.parent / "CabController.fmu")
    if not quiet:
        print(f"built {fmu}" + (f", {fmu.parent / 'RoadProfile.fmu'} and {fmu.parent / 'CabController.fmu'}"
                                 if with_road else ""))
    return fmu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dest", help="output .fmu path or folder (default dist/TruckCab.fmu)")
    ap.add_argument("--no-reference", action="store_true", help="skip the cross-check reference results")
    args = ap.parse_args(argv)
    build(args.dest, with_reference=not args.no_reference)
    return 0


if __name__ == "__main__":
    sys.exit(main())
