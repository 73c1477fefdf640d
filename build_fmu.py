"""Build dist/TruckCab.fmu: `python build_fmu.py [--dest DIR]`.

1. pythonfmu packs fmu_src/truckcab_fmu.py with the model modules; the
   facade's to_xml writes a complete model description (units, ModelStructure).
2. The FMI bridge (fmu_src/fmi2_bridge.c, the FMI 2 front, with
   fmu_src/bridge_python.c, the FMI-version-independent part) is compiled with the system C
   compiler and becomes the whole binaries/linux64/<id>.so; pythonfmu's own
   linux64 library is not shipped (it corrupts the host's heap at exit and
   needs LD_PRELOAD in non-Python hosts).  The Python environment of this
   build is recorded in resources/python_environment.txt for the bridge.
   Without a C compiler the build stops with a clear message.  win64 keeps
   pythonfmu's own binary.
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
BRIDGE = "fmi2_bridge.c"            # the FMI 2 front (the fmi2* functions)
BRIDGE_PYTHON = ["bridge_python.c", "bridge_python.h"]   # finding/starting Python, shared by the fronts
ENV_RECORD = "python_environment.txt"
CONTROL_FILES = ["cab_control.py", "truckcab_model.py", "fmi_plumbing.py", "iso_weighting.py"]
CONTROL_FACADE = "cab_controller_fmu.py"
DOCS = ["model.md"]
MODEL_IDENTIFIER = "TruckCab"


def default_fmu_path() -> Path:
    env = os.environ.get("TRUCKCAB_FMU")
    return Path(env) if env else HERE / "dist" / f"{MODEL_IDENTIFIER}.fmu"


def source_hash() -> str:
    """Hash of everything that goes into the FMU (sources, bridge, docs, this script)."""
    h = hashlib.sha256()
    files = [SRC / f for f in [FACADE, BRIDGE, *BRIDGE_PYTHON, *MODEL_FILES, ROAD_FACADE, *ROAD_FILES, CONTROL_FACADE,
                               *CONTROL_FILES]]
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


def _compile_bridge(out: Path, identifier: str) -> None:
    """Compile the FMI 2 front and the shared Python part into the FMU's linux64 binary (no libpython link)."""
    import fmpy
    headers = Path(fmpy.__file__).parent / "c-code"
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise SystemExit("build_fmu: no C compiler (cc/gcc) found; it is needed to build the FMU's FMI binary "
                         "(apt-get install gcc)")
    cmd = [cc, "-shared", "-fPIC", "-O2", "-g", "-fvisibility=hidden", "-Wall", "-Wno-format-truncation",
           f"-I{headers}", f'-DMODEL_IDENTIFIER="{identifier}"', str(SRC / BRIDGE), str(SRC / BRIDGE_PYTHON[0]), "-ldl", "-lpthread",
           "-o", str(out)]
    subprocess.run(cmd, check=True)


def python_environment() -> str:
    """resources/python_environment.txt: the interpreter that built the FMU, which the
    bridge starts in a host without Python (TRUCKCAB_PYTHON overrides it)."""
    import site
    import sysconfig
    from harness.hosts import libpython
    try:
        lib = str(libpython())
    except FileNotFoundError:
        lib = ""            # the bridge then says that this Python cannot be embedded
    sites = [p for p in site.getsitepackages() if Path(p).is_dir()]
    lines = ["# Python environment recorded when this FMU was built; read by binaries/linux64/*.so",
             "# in hosts that have no Python of their own.  TRUCKCAB_PYTHON (an executable) and",
             "# TRUCKCAB_LIBPYTHON (its shared library) override it.",
             f"executable={sys.executable}", f"libpython={lib}", f"prefix={sys.prefix}",
             f"version={sysconfig.get_python_version()}"]
    lines += [f"site={p}" for p in sites]
    return "\n".join(lines) + "\n"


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
process, or (Linux) the Python recorded at build time in resources/python_environment.txt, started by the
FMU's own binary; TRUCKCAB_PYTHON names another interpreter (see the project's docs/hosts.md).</p>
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
    """pythonfmu build, then the project's FMI bridge as the whole linux64 binary."""
    from pythonfmu.builder import FmuBuilder
    raw = FmuBuilder.build_FMU(SRC / facade, dest=tmp / f"raw_{identifier}.fmu",
                               project_files=[SRC / f for f in files], documentation_folder=docs,
                               canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    bridge = tmp / f"{identifier}_bridge.so"
    _compile_bridge(bridge, identifier)
    linux = f"binaries/linux64/{identifier}.so"
    with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename.startswith("binaries/linux64/"):
                continue                       # pythonfmu's library: replaced, not shipped
            zout.writestr(item, zin.read(item))
        zout.write(bridge, linux)
        zout.writestr(f"resources/{ENV_RECORD}", python_environment())
        zout.writestr("resources/source_hash.txt", source_hash())


def _install(staged: Path, target: Path) -> None:
    # a unique temporary name: two builds never write into one file (harness.simulate.ensure_fmu
    # also takes a lock so that only one of them builds)
    fd, part = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    os.close(fd)
    try:
        shutil.copyfile(staged, part)
        os.chmod(part, 0o644)
        os.replace(part, target)
    finally:
        if os.path.exists(part):
            os.unlink(part)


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
