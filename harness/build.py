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
3. documentation/index.html (what the receiving machine needs, how the
   interpreter is found, the variables from the model description, the
   guarantees) and the cross-check reference results (extra/TruckCab_in.csv,
   _ref.csv, _ref.opt) are added.
4. The FMI 3.0 twin of each FMU goes to dist/fmi3/ (same name): the same
   resources/ (Python slave and model code) and value references, the model
   description written by fmu_src/fmi3_description.py from the slave's own
   variables, and binaries/x86_64-linux/<id>.so compiled from
   fmu_src/fmi3_bridge.c (the FMI 3.0 front of the same bridge); its own
   cross-check files (dist/fmi3/TruckCab_in.csv, _ref.csv, _ref.opt) are made
   by FMPy from the FMI 3.0 FMU.  No Windows binary in the FMI 3.0 FMUs.
A hash of the sources is stored in resources/source_hash.txt so that the
harness can tell a stale FMU.

The build's one module: the harness calls it (``truckcab build``, harness.fmu_file.ensure_fmu
when an FMU is stale) and the top-level script build_fmu.py is this module itself under its
old name (``python build_fmu.py``, ``import build_fmu``).
"""
from __future__ import annotations

import hashlib
import html
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from contextlib import contextmanager
from pathlib import Path

import fmu_src

SRC = Path(fmu_src.__file__).resolve().parent     # the FMU sources, found through their own package
HERE = SRC.parent       # the checkout (an editable install): dist/ (the default FMU) and docs/
MODEL_FILES = ["truckcab_model.py", "truckcab_stepping.py", "fmi_plumbing.py", "road_input.py"]
FACADE = "truckcab_fmu.py"
ROAD_FILES = ["road_profiles.py", "fmi_plumbing.py"]
ROAD_FACADE = "road_fmu.py"
BRIDGE = "fmi2_bridge.c"            # the FMI 2 front (the fmi2* functions)
BRIDGE_PYTHON = ["bridge_python.c", "bridge_python.h"]   # finding/starting Python, shared by the fronts
BRIDGE3 = "fmi3_bridge.c"           # the FMI 3 front (the fmi3* functions)
FMI3_DESCRIPTION = "fmi3_description.py"
FMI3_DIR = "fmi3"                      # dist/fmi3/: the FMI 3.0 twins
FMI3_PLATFORM = "x86_64-linux"
ENV_RECORD = "python_environment.txt"
CONTROL_FILES = ["cab_control.py", "truckcab_model.py", "fmi_plumbing.py", "iso_weighting.py"]
CONTROL_FACADE = "cab_controller_fmu.py"
DOCS = ["model.md"]
MODEL_IDENTIFIER = "TruckCab"


def default_fmu_path() -> Path:
    env = os.environ.get("TRUCKCAB_FMU")
    return Path(env) if env else HERE / "dist" / f"{MODEL_IDENTIFIER}.fmu"


def default_fmu3_path() -> Path:
    """dist/fmi3/TruckCab.fmu beside the FMI 2.0 default (built with it)."""
    return default_fmu_path().parent / FMI3_DIR / f"{MODEL_IDENTIFIER}.fmu"


def source_hash() -> str:
    """Hash of everything that goes into the FMU (sources, bridge, docs, this module: the build)."""
    h = hashlib.sha256()
    files = [SRC / f for f in [FACADE, BRIDGE, *BRIDGE_PYTHON, *MODEL_FILES, ROAD_FACADE, *ROAD_FILES, CONTROL_FACADE,
                               *CONTROL_FILES, BRIDGE3, FMI3_DESCRIPTION]]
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


GLIBC_BASELINE = (2, 17)       # manylinux2014: RHEL/CentOS 7, Ubuntu 14.04, Debian 8, SLES 12 and newer
ALLOWED_NEEDED = {"libc.so.6", "libdl.so.2", "ld-linux-x86-64.so.2", "ld-linux-aarch64.so.1"}


def _compile_bridge(out: Path, identifier: str, front: str = BRIDGE, defines=()) -> None:
    """Compile the FMI 2 front (or ``front``: the FMI 3 one) and the shared Python part into the
    FMU's binary (no libpython link; glibc 2.17 baseline, checked after linking); ``defines``:
    more -D options."""
    import fmpy
    headers = Path(fmpy.__file__).parent / "c-code"
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise SystemExit("build_fmu: no C compiler (cc/gcc) found; it is needed to build the FMU's FMI binary "
                         "(apt-get install gcc)")
    # libdl.so.2 by its soname: glibc >= 2.34 has no libdl.so for -ldl (dlopen is in libc), but an
    # older glibc has dlopen@GLIBC_2.2.5 only there; --no-as-needed keeps it NEEDED
    # -Wall -Wextra: the sources are clean under both (tests/test_c_warnings.py fails on a warning)
    cmd = [cc, "-shared", "-fPIC", "-O2", "-g", "-std=gnu11", "-fvisibility=hidden", "-Wall", "-Wextra",
           "-Wno-format-truncation", f"-I{headers}", f'-DMODEL_IDENTIFIER="{identifier}"', *defines,
           str(SRC / front), str(SRC / BRIDGE_PYTHON[0]), "-Wl,--no-as-needed", "-l:libdl.so.2", "-o", str(out)]
    subprocess.run(cmd, check=True)
    problems = binary_problems(out)
    if problems:
        out.unlink()
        raise SystemExit(f"build_fmu: {out.name} would not load on glibc {GLIBC_BASELINE[0]}.{GLIBC_BASELINE[1]}: "
                         + "; ".join(problems))


def elf_glibc_versions(lib: Path) -> dict:
    """{symbol: (major, minor[, patch])} of the GLIBC-versioned dynamic symbols lib references
    or defines (`objdump -T`); {} without objdump (binutils)."""
    objdump = shutil.which("objdump")
    if not objdump:
        return {}
    text = subprocess.run([objdump, "-T", str(lib)], capture_output=True, text=True, check=True).stdout
    out = {}
    for line in text.splitlines():
        parts = line.split()
        for i, p in enumerate(parts):
            ver = p.strip("()")
            if ver.startswith("GLIBC_") and ver[6:7].isdigit() and i + 1 < len(parts):
                out[parts[-1]] = tuple(int(x) for x in ver[6:].split("."))
    return out


def elf_needed(lib: Path) -> list:
    """The NEEDED shared libraries of lib (`readelf -d`); [] without readelf."""
    readelf = shutil.which("readelf")
    if not readelf:
        return []
    text = subprocess.run([readelf, "-d", str(lib)], capture_output=True, text=True, check=True).stdout
    return [line.split("[", 1)[1].rstrip("]") for line in text.splitlines() if "(NEEDED)" in line]


def binary_problems(lib: Path) -> list:
    """What keeps lib from loading on the glibc baseline: newer symbol versions, other libraries."""
    newer = {s: v for s, v in elf_glibc_versions(lib).items() if v > GLIBC_BASELINE}
    problems = [f"{s} needs GLIBC_{'.'.join(map(str, v))}" for s, v in sorted(newer.items())]
    problems += [f"it needs {n}" for n in elf_needed(lib) if n not in ALLOWED_NEEDED]
    return problems


def required_modules(files) -> list:
    """The top-level modules the FMU's Python files import that neither the standard
    library, the FMU itself nor pythonfmu (packed into resources/) provide: what the
    receiving machine's interpreter must have (numpy, scipy)."""
    import ast
    own = {Path(f).stem for f in files} | {"pythonfmu"}
    std = set(getattr(sys, "stdlib_module_names", ())) | set(sys.builtin_module_names) | {"__future__"}
    found = set()
    for f in files:
        for node in ast.walk(ast.parse(Path(f).read_text())):
            if isinstance(node, ast.Import):
                found.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return sorted(found - own - std)


def _slave(facade: str):
    """An instance of the facade's slave class, imported from fmu_src/ as the FMU imports it."""
    import importlib
    import inspect
    sys.path.insert(0, str(SRC))
    try:
        mod = importlib.import_module(Path(facade).stem)
        from fmi_plumbing import GuardedSlave
    finally:
        sys.path.remove(str(SRC))
    cls = [c for c in vars(mod).values() if inspect.isclass(c) and issubclass(c, GuardedSlave)
           and c.__module__ == mod.__name__]
    return cls[0](instance_name="build", resources=None)


def _package_fmi3(raw: Path, facade: str, identifier: str, staged: Path, tmp: Path) -> None:
    """The FMI 3.0 twin of a built FMI 2.0 FMU: its resources, an FMI 3.0 model description from
    the same slave, the FMI 3.0 front of the bridge, documentation/index.html from its own model
    description."""
    import re
    sys.path.insert(0, str(SRC))
    try:
        import fmi3_description
    finally:
        sys.path.remove(str(SRC))
    slave = _slave(facade)
    bridge = tmp / f"{identifier}_bridge3.so"
    _compile_bridge(bridge, identifier, BRIDGE3, [f"-DFMI3_TIME_VR={fmi3_description.time_value_reference(slave)}u"])
    with zipfile.ZipFile(raw) as zin:
        md2 = zin.read("modelDescription.xml").decode()
        token = re.search(r'guid="([^"]+)"', md2).group(1)
        xml = fmi3_description.model_description(slave, token, identifier)
        with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as zout:
            zout.writestr("modelDescription.xml", xml)
            for item in zin.infolist():
                if item.filename.startswith("resources/") and not item.is_dir():
                    zout.writestr(item.filename, zin.read(item))
            requires = [m for m in _record_value(zin.read(f"resources/{ENV_RECORD}").decode(), "requires").split(",")
                        if m]
            zout.writestr("documentation/index.html", documentation_html(identifier, xml.encode(), requires))
            zout.write(bridge, f"binaries/{FMI3_PLATFORM}/{identifier}.so")


def python_environment(requires=("numpy", "scipy")) -> str:
    """resources/python_environment.txt: the interpreter that built the FMU, which the
    bridge starts in a host without Python, and the modules the model needs."""
    import site
    import sysconfig
    from harness.hosts import libpython
    try:
        lib = str(libpython())
    except FileNotFoundError:
        lib = ""            # the bridge then says that this Python cannot be embedded
    sites = [p for p in site.getsitepackages() if Path(p).is_dir()]
    lines = ["# Python environment recorded when this FMU was built; read by binaries/linux64/*.so",
             "# in hosts that have no Python of their own.  The bridge tries TRUCKCAB_PYTHON (an",
             "# executable), then this interpreter, then python3 on PATH; each must import `requires`.",
             f"executable={sys.executable}", f"libpython={lib}", f"prefix={sys.prefix}",
             f"version={sysconfig.get_python_version()}", f"requires={','.join(requires)}"]
    lines += [f"site={p}" for p in sites]
    return "\n".join(lines) + "\n"


def _record_value(text: str, key: str) -> str:
    """The value of ``key=`` in resources/python_environment.txt ('' if absent)."""
    for line in text.splitlines():
        k, sep, v = line.partition("=")
        if sep and k.strip() == key:
            return v.strip()
    return ""


def _variables_table(md_xml: bytes) -> str:
    """One HTML row per variable of the model description (FMI 2.0 ScalarVariable, or FMI 3.0's
    typed elements under ModelVariables)."""
    import xml.etree.ElementTree as ET
    root = ET.fromstring(md_xml)
    rows = []
    fmi3 = root.get("fmiVersion", "").startswith("3")
    variables = list(root.find("ModelVariables")) if fmi3 else list(root.iter("ScalarVariable"))
    for sv in variables:
        typ = sv if fmi3 else next(iter(sv))
        bounded = "min" in typ.attrib or "max" in typ.attrib
        rng = " .. ".join(typ.get(k, "") for k in ("min", "max")) if bounded else ""
        cells = [sv.get("name"), sv.get("causality", "local"), sv.get("variability", "continuous"), typ.tag,
                 typ.get("start", ""), typ.get("unit", ""), rng, sv.get("description", "")]
        rows.append("<tr>" + "".join(f"<td>{html.escape(c or '')}</td>" for c in cells) + "</tr>")
    return ("<table border=\"1\"><tr><th>name</th><th>causality</th><th>variability</th><th>type</th><th>start</th>"
            "<th>unit</th><th>min .. max</th><th>description</th></tr>\n" + "\n".join(rows) + "\n</table>")


def documentation_html(identifier: str, md_xml: bytes, requires) -> str:
    """documentation/index.html (FMI's place for it, shown by GUI tools): what the
    receiving machine needs, how the FMU finds its Python, the variables (from the
    model description), the guarantees."""
    import platform
    import xml.etree.ElementTree as ET
    root = ET.fromstring(md_xml)
    pkgs = " and ".join(requires) if requires else "no packages beyond the standard library"
    built_with = platform.python_version()
    v3 = root.get("fmiVersion", "").startswith("3")
    fmi, binaries = ("fmi3", "binaries/x86_64-linux") if v3 else ("fmi2", "binaries/linux64")
    instantiate = "fmi3InstantiateCoSimulation" if v3 else "fmi2Instantiate"
    windows = ("<li>No Windows binary.</li>" if v3 else
               "<li>Windows (binaries/win64) is pythonfmu's own binary, untested, without the guarantees below.</li>")
    model_part = ""
    if identifier == MODEL_IDENTIFIER:
        model_md = (HERE / "docs" / "model.md").read_text() if (HERE / "docs" / "model.md").exists() else ""
        model_part = f"""<h2>Inputs</h2><ul>
<li>road_z_1..road_z_4 (m), road_v_1..road_v_4 (m/s): road elevation and rate under each axle, front first.
Over a step the road is road_z + road_v * (time since the step began). With road_front_only = true only
road_z_1/road_v_1 are read and delayed to the other axles. RoadProfile.fmu (built beside this FMU) provides
all eight; extra/TruckCab_in.csv is its road paper, seed 0, with profile_length = 222.26666666666668.</li>
<li>cab_force_front, cab_force_rear (N): actuator force between cab and frame, + pushes apart.</li></ul>
<h2>Reading of the paper</h2><pre>{html.escape(model_md)}</pre>"""
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(identifier)}</title></head><body>
<h1>{html.escape(identifier)}</h1>
<p>{html.escape(root.get("description", ""))}</p>
<p>FMI {html.escape(root.get("fmiVersion", ""))} co-simulation FMU, model in Python (pythonfmu slave in
resources/), version {html.escape(root.get("version", ""))},
generated {html.escape(root.get("generationDateAndTime", ""))}.</p>

<h2>What the receiving machine needs</h2>
<ul>
<li><b>Linux x86-64 with glibc 2.17 or newer</b> ({binaries}: RHEL/CentOS/Rocky/Alma 7, 8, 9, Ubuntu 14.04
and newer, Debian 8 and newer, SLES 12 and 15). The binary needs only libc.so.6 and libdl.so.2, both part of glibc.</li>
<li><b>CPython 3.8 or newer with {html.escape(pkgs)}</b>, built with a shared libpython (python.org and pyenv
with --enable-shared builds, a distribution's python3 with its libpython3.X package, or a venv of one).
The binary accepts any 3.8 or newer. This FMU was built with Python {built_with}; the project's tests
ran it with CPython 3.8.18, 3.10.13, 3.11.7, 3.12.1 and 3.13.0 (numpy and scipy from PyPI).</li>
<li>Nothing to set up in the host: no LD_PRELOAD, PYTHONPATH or PATH change.</li>
{windows}
</ul>

<h2>How the Python interpreter is found</h2>
<p>In a Python host (FMPy, libcosimpy, ecospy, PyFMI) the host's own interpreter runs the model; it needs
{html.escape(pkgs)}. In any other host the FMU's binary starts an isolated interpreter (UTF-8 mode; the
host's PYTHON* variables are ignored) from the first of these that runs, is 3.8 or newer, has a shared
libpython and finds {html.escape(pkgs)} (each is checked in a short subprocess before it is used):</p>
<ol>
<li><code>TRUCKCAB_PYTHON</code>: a python executable (a venv's python works);</li>
<li>the interpreter recorded when the FMU was built (resources/python_environment.txt);</li>
<li><code>python3</code> on the host's PATH.</li>
</ol>
<p><code>TRUCKCAB_LIBPYTHON</code> names the shared library of the interpreter TRUCKCAB_PYTHON names, for one whose
library is not where it says; set alone it is refused with a message. When TRUCKCAB_PYTHON is set but not
usable, the FMU uses the next candidate and logs a Warning saying why. When none fits, {instantiate}
returns NULL and logs one message listing every candidate tried, why each was rejected (a missing package
with the pip command for that interpreter) and the fix.</p>

<h2>Guarantees</h2>
<ul>
<li>A rejected value (out of range, non-finite, an unknown string, a fixed parameter after initialization)
returns {fmi}Error and logs one message naming the variable and the allowed range; nothing is changed and the
instance stays usable. A Python exception in the model is {fmi}Error with its text, never {fmi}Fatal.
Warning and Error messages reach the logger whether or not debug logging is on.</li>
<li>Any unzip folder works: spaces, %, non-ASCII (UTF-8) characters, long paths; the resource location
may be percent-encoded (as FMI asks) or not.</li>
<li>Several instances per process are independent (they share one interpreter); host threads may call in.</li>
<li>FMU state get/set and serialization capture the whole state; a round trip continues bit-identically.</li>
<li>Variable communication step sizes are supported.</li>
<li>Nothing of the FMU runs at process exit; the interpreter is never finalized.</li>
</ul>
{model_part}
<h2>Variables</h2>
{_variables_table(md_xml)}
</body></html>
"""


def _package(facade: str, files, identifier: str, staged: Path, tmp: Path, fmi3: Path | None = None) -> None:
    """pythonfmu build, then the project's FMI bridge as the whole linux64 binary and
    documentation/index.html from the model description; with ``fmi3`` also the FMI 3.0
    twin there."""
    from pythonfmu.builder import FmuBuilder
    raw = FmuBuilder.build_FMU(SRC / facade, dest=tmp / f"raw_{identifier}.fmu",
                               project_files=[SRC / f for f in files],
                               canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    requires = required_modules([SRC / facade, *(SRC / f for f in files)])
    bridge = tmp / f"{identifier}_bridge.so"
    _compile_bridge(bridge, identifier)
    linux = f"binaries/linux64/{identifier}.so"
    with zipfile.ZipFile(raw) as zin:
        md_xml = zin.read("modelDescription.xml")
    with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename.startswith(("binaries/linux64/", "documentation/")):
                continue                       # pythonfmu's library: replaced, not shipped
            zout.writestr(item, zin.read(item))
        zout.write(bridge, linux)
        zout.writestr(f"resources/{ENV_RECORD}", python_environment(requires))
        zout.writestr("documentation/index.html", documentation_html(identifier, md_xml, requires))
        zout.writestr("resources/source_hash.txt", source_hash())
    if fmi3 is not None:
        _package_fmi3(staged, facade, identifier, fmi3, tmp)


def _install(staged: Path, target: Path) -> None:
    """One built FMU into the staging folder of the destination (harness.output.RunFolder: the
    whole destination is replaced at the end of ``build``, under the interrupts module's
    deferred section), readable by all."""
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(staged, target)
    os.chmod(target, 0o644)


REFERENCE_FILES = ("TruckCab_in.csv", "TruckCab_ref.csv", "TruckCab_ref.opt")
BUILD_BYTES = 50e6          # the six FMUs and the reference files, with room to spare (about 15 MB)


@contextmanager
def _compiler_temp(folder: Path):
    """TMPDIR of the compiler runs: ``folder`` (removed with the build's temporary folder), so an
    interrupted compile leaves none of its temporary files in the system's TMPDIR."""
    old = os.environ.get("TMPDIR")
    os.environ["TMPDIR"] = str(folder)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = old


def build(dest: Path | str | None = None, with_reference: bool = True, quiet: bool = False,
          with_road: bool = True, with_fmi3: bool = True, option: str | None = None) -> Path:
    """Build TruckCab.fmu (and RoadProfile.fmu, CabController.fmu beside it, and with
    with_fmi3 their FMI 3.0 twins in fmi3/ beside them); returns TruckCab's path.

    The destination is replaced whole or not at all: every FMU and reference file is staged in a
    temporary folder beside the destination (harness.output.RunFolder) and moved in at the end in
    one deferred section, so an interrupted or failed build leaves the destination as it was.  The
    destination is checked before anything is compiled; its errors (OutputError) name ``option``
    ('--dest PATH') when given."""
    from harness.output import OutputError, RunFolder, check_folder, check_names, check_room
    fmu = Path(dest) if dest else default_fmu_path()
    if fmu.suffix != ".fmu":
        fmu = fmu / f"{MODEL_IDENTIFIER}.fmu"
    names = [fmu.name] + (["RoadProfile.fmu", "CabController.fmu"] if with_road else []) + \
        (list(REFERENCE_FILES) if with_reference else [])
    try:
        check_folder(fmu.parent)
        check_room(fmu.parent, BUILD_BYTES, "free some space or choose another --dest")
        check_names(fmu.parent, names, [FMI3_DIR] if with_fmi3 else [])
        folder = RunFolder(fmu.parent, names, [FMI3_DIR] if with_fmi3 else [])
    except OutputError as exc:
        raise exc.named(option) from None
    folder.option = option
    with folder, tempfile.TemporaryDirectory(prefix=f"truckcab_build_{os.getpid()}_") as tmp:
        tmp = Path(tmp)
        (tmp / "cc").mkdir()
        staged = tmp / f"{MODEL_IDENTIFIER}.fmu"
        (tmp / FMI3_DIR).mkdir()
        out, out3 = folder.tmp, folder.tmp / FMI3_DIR

        def twin(name):
            return tmp / FMI3_DIR / name if with_fmi3 else None
        with _compiler_temp(tmp / "cc"):
            _package(FACADE, MODEL_FILES, MODEL_IDENTIFIER, staged, tmp, twin(staged.name))
            if with_reference:
                from harness import interrupts, reference   # needs the FMU itself: built and run here
                # FMPy runs the FMU's Python in this process: a signal waits for the end of the replay
                # (a second or two) rather than land inside the model as an FMU error
                with interrupts.deferred():
                    reference.add_reference_results(staged, out)
                    if with_fmi3:                   # FMPy runs the FMI 3.0 FMU for its own files
                        reference.add_reference_results(twin(staged.name), out3)
            _install(staged, out / fmu.name)
            if with_fmi3:
                _install(twin(staged.name), out3 / fmu.name)
            if with_road:
                for facade, files, identifier in ((ROAD_FACADE, ROAD_FILES, "RoadProfile"),
                                                  (CONTROL_FACADE, CONTROL_FILES, "CabController")):
                    built = tmp / f"{identifier}.fmu"
                    _package(facade, files, identifier, built, tmp, twin(built.name))
                    _install(built, out / built.name)
                    if with_fmi3:
                        _install(twin(built.name), out3 / built.name)
        folder.commit()               # every file at once, or none (a signal waits for the end of the move)
    if not quiet:
        print(f"built {fmu}" + (f", {fmu.parent / 'RoadProfile.fmu'} and {fmu.parent / 'CabController.fmu'}"
                                 if with_road else "") + (f"; FMI 3.0: {fmu.parent / FMI3_DIR}/" if with_fmi3 else ""))
    return fmu


def main(argv=None) -> int:
    from harness.options import OneLineParser
    ap = OneLineParser(prog="python build_fmu.py", description=__doc__.splitlines()[0])
    ap.add_argument("--dest", help="output .fmu path or folder (default dist/TruckCab.fmu)")
    ap.add_argument("--no-reference", action="store_true", help="skip the cross-check reference results")
    ap.add_argument("--no-fmi3", action="store_true", help="skip the FMI 3.0 twins (fmi3/ beside the FMUs)")
    args = ap.parse_args(argv)
    from harness.output import OutputError
    try:
        build(args.dest, with_reference=not args.no_reference, with_fmi3=not args.no_fmi3,
              option=f"--dest {args.dest}" if args.dest else None)
    except OutputError as exc:              # the destination: one line naming it, as `truckcab build`
        print(f"{ap.prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
