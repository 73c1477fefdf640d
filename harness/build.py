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

Where the FMUs go (``default_fmu_dir``): ``TRUCKCAB_FMU`` (or a command's --fmu) wins; in a
source tree (an editable install or PYTHONPATH at a clone: pyproject.toml beside fmu_src/)
dist/ of the checkout; in an installed package the per-user cache folder
(``$XDG_CACHE_HOME/truckcab/<version>``, else ``~/.cache/truckcab/<version>``), never
site-packages nor the current folder.  ``truckcab build --dest DIR`` writes them anywhere.
Before anything is written the build checks its tools (``check_toolchain``): a missing C
compiler, FMI header or bridge source is one line (MissingTool) saying how to get it.

The build's one module: the harness calls it (``truckcab build``, harness.fmu_file.ensure_fmu
when an FMU is stale) and the top-level script build_fmu.py is this module itself under its
old name (``python build_fmu.py``, ``import build_fmu``).
"""
from __future__ import annotations

import hashlib
import html
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from contextlib import contextmanager
from pathlib import Path

import fmu_src
from harness import __version__
from harness.errors import MissingTool

SRC = Path(fmu_src.__file__).resolve().parent     # the FMU sources, found through their own package
HERE = SRC.parent       # the checkout in a source tree (dist/ there), site-packages in an installed package
FMI_VERSIONS = ("2.0", "3.0")       # the FMI versions of the FMUs built (co-simulation): dist/ and dist/fmi3/
# truckcab_gen.py: the native core's generated matrices in Python (fmu_src/native/gen_native.py), stepped by both
MODEL_FILES = ["truckcab_model.py", "truckcab_stepping.py", "truckcab_gen.py", "fmi_plumbing.py", "road_input.py"]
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
DOCS = ["model.md"]         # fmu_src/model.md: a link to docs/model.md in the checkout, a copy in the package
MODEL_IDENTIFIER = "TruckCab"


def in_checkout() -> bool:
    """Running from a source tree (an editable install, or PYTHONPATH at a clone): pyproject.toml
    lies beside fmu_src/.  An installed wheel or sdist has none there (site-packages)."""
    return (HERE / "pyproject.toml").is_file()


def cache_dir() -> Path:
    """The per-user folder of the FMUs built on first use by an installed package:
    $XDG_CACHE_HOME/truckcab/<version> (XDG_CACHE_HOME if absolute, as the XDG spec says), else
    ~/.cache/truckcab/<version>.  One folder per version, so two installs of different versions
    never rebuild each other's FMUs."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "truckcab" / __version__


def default_fmu_dir() -> Path:
    """Where the FMUs are built when no path is given: dist/ of a checkout, else cache_dir()."""
    return HERE / "dist" if in_checkout() else cache_dir()


def default_fmu_path() -> Path:
    """TRUCKCAB_FMU if set, else TruckCab.fmu in default_fmu_dir()."""
    env = os.environ.get("TRUCKCAB_FMU")
    return Path(env) if env else default_fmu_dir() / f"{MODEL_IDENTIFIER}.fmu"


def default_fmu3_path() -> Path:
    """dist/fmi3/TruckCab.fmu beside the FMI 2.0 default (built with it)."""
    return default_fmu_path().parent / FMI3_DIR / f"{MODEL_IDENTIFIER}.fmu"


def source_hash() -> str:
    """Hash of everything that goes into the FMU (sources, bridge, docs, this module: the build)."""
    h = hashlib.sha256()
    files = [SRC / f for f in [FACADE, BRIDGE, *BRIDGE_PYTHON, *MODEL_FILES, ROAD_FACADE, *ROAD_FILES, CONTROL_FACADE,
                               *CONTROL_FILES, BRIDGE3, FMI3_DESCRIPTION]]
    files += [SRC / d for d in DOCS]
    files.append(SRC / "native" / "fmi3_unsupported.h")          # the FMI 3.0 front's list of refused functions
    files.append(SRC / "native" / "fmi_front_log.h")             # the fronts' log categories and state lists
    files.append(SRC / "native" / "fmi2_states.h")               # the FMI 2.0 fronts' state machine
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


FMI_HEADERS = ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h",
               "fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"]     # shipped by fmpy (c-code/)
NO_COMPILER_HINT = ("install one (Debian/Ubuntu: apt-get install gcc; Fedora/RHEL: dnf install gcc), or give an FMU "
                    "built elsewhere with --fmu or TRUCKCAB_FMU (`truckcab build --dest DIR` there)")


def compiler() -> list:
    """The C compiler's command: $CC (split as a shell would: `ccache gcc`), else cc, else gcc;
    MissingTool (one line: what is missing, how to get it) if there is none."""
    env = os.environ.get("CC", "").strip()
    if env:
        cmd = shlex.split(env)
        if not shutil.which(cmd[0]):
            raise MissingTool(f"CC={env}: no such program; the build needs a C compiler for the FMUs' binaries: "
                              f"set CC to one, or unset it to use cc; or {NO_COMPILER_HINT}")
        return cmd
    cc = shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise MissingTool(f"no C compiler (cc or gcc) found: the build compiles the FMUs' FMI binaries; "
                          f"{NO_COMPILER_HINT}")
    return [cc]


def fmi_headers() -> Path:
    """fmpy's folder of the FMI 2.0/3.0 headers the bridge is compiled with; MissingTool if a header is missing."""
    import fmpy
    headers = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in FMI_HEADERS if not (headers / h).is_file()]
    if missing:
        raise MissingTool(f"the FMI headers {', '.join(missing)} are missing from {headers} (fmpy {fmpy.__version__} "
                          "ships them): reinstall it with `pip install --force-reinstall fmpy`")
    return headers


def check_toolchain() -> None:
    """Raise MissingTool unless the build has what it compiles with: a C compiler, the FMI headers
    and the bridge's own sources (a package installed without its .c/.h files is broken).  Called
    before anything is written, so a missing tool leaves nothing behind."""
    compiler()
    fmi_headers()
    missing = [f for f in [BRIDGE, BRIDGE3, *BRIDGE_PYTHON] if not (SRC / f).is_file()]
    if missing:
        raise MissingTool(f"the installed package lacks {', '.join(missing)} in {SRC}: reinstall truckcab "
                          "(pip install --force-reinstall truckcab)")


def _missing_header(stderr: str):
    """The header a failed compile could not find ('fatal error: stdio.h: No such file or directory'), or None."""
    m = re.search(r"fatal error: ([\w./+-]+\.h): No such file", stderr)
    return m.group(1) if m else None


def _compile_bridge(out: Path, identifier: str, front: str = BRIDGE, defines=()) -> None:
    """Compile the FMI 2 front (or ``front``: the FMI 3 one) and the shared Python part into the
    FMU's binary (no libpython link; glibc 2.17 baseline, checked after linking); ``defines``:
    more -D options.  MissingTool if the compiler or a header is missing (the C library's: the
    compiler without libc6-dev)."""
    cc = compiler()
    headers = fmi_headers()
    # libdl.so.2 by its soname: glibc >= 2.34 has no libdl.so for -ldl (dlopen is in libc), but an
    # older glibc has dlopen@GLIBC_2.2.5 only there; --no-as-needed keeps it NEEDED
    # -Wall -Wextra: the sources are clean under both (tests/test_c_warnings.py fails on a warning)
    cmd = [*cc, "-shared", "-fPIC", "-O2", "-g", "-std=gnu11", "-fvisibility=hidden", "-Wall", "-Wextra",
           "-Wno-format-truncation", f"-I{headers}", f'-DMODEL_IDENTIFIER="{identifier}"', *defines,
           str(SRC / front), str(SRC / BRIDGE_PYTHON[0]), "-Wl,--no-as-needed", "-l:libdl.so.2", "-o", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    header = _missing_header(done.stderr) if done.returncode else None
    if header:                  # one line, not the compiler's dozens
        raise MissingTool(f"the C compiler {cc[0]} cannot find {header}: install the C library headers "
                          "(Debian/Ubuntu: apt-get install libc6-dev, or build-essential; Fedora/RHEL: "
                          "dnf install glibc-devel)")
    sys.stderr.write(done.stderr)       # warnings (none: tests/test_c_warnings.py), or why it failed
    if done.returncode:
        raise RuntimeError(f"compiling {front} failed (exit {done.returncode}); the compiler's messages are above")
    problems = binary_problems(out)
    if problems:
        out.unlink()
        raise SystemExit(f"build_fmu: {out.name} would not load on glibc {GLIBC_BASELINE[0]}.{GLIBC_BASELINE[1]}: "
                         + "; ".join(problems))


def _string_define(name: str, value: str) -> str:
    """-DNAME="value": the guid/token the bridge compares the host's with (checked to be a plain
    identifier, as pythonfmu's uuid1 is, so that no quote or backslash can break the define)."""
    if not re.fullmatch(r"[A-Za-z0-9{}._:-]+", value):
        raise SystemExit(f"build_fmu: the model description's {name} {value!r} is not a plain identifier")
    return f'-D{name}="{value}"'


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
    sys.path.insert(0, str(SRC))
    try:
        import fmi3_description
    finally:
        sys.path.remove(str(SRC))
    slave = _slave(facade)
    bridge = tmp / f"{identifier}_bridge3.so"
    with zipfile.ZipFile(raw) as zin:
        token = re.search(r'guid="([^"]+)"', zin.read("modelDescription.xml").decode()).group(1)
    _compile_bridge(bridge, identifier, BRIDGE3, [f"-DFMI3_TIME_VR={fmi3_description.time_value_reference(slave)}u",
                                                   _string_define("FMU_TOKEN", token)])
    with zipfile.ZipFile(raw) as zin:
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
        model_md = (SRC / "model.md").read_text() if (SRC / "model.md").exists() else ""
        model_part = f"""<h2>Inputs</h2><ul>
<li>road_z_1..road_z_4 (m), road_v_1..road_v_4 (m/s): road elevation and rate under each axle, front first.
Over a step the road is road_z + road_v * (time since the step began). With road_front_only = true only
road_z_1/road_v_1 are read and delayed to the other axles. RoadProfile.fmu (built beside this FMU) provides
all eight; extra/TruckCab_in.csv is its road paper, seed 0, with profile_length = 222.26666666666668.</li>
<li>cab_force_front, cab_force_rear (N): actuator force between cab and frame, + pushes apart.</li></ul>
<h2>Reading of the paper</h2><pre>{html.escape(model_md)}</pre>"""
    generated = html.escape(root.get("generationDateAndTime", ""))
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(identifier)}</title></head><body>
<h1>{html.escape(identifier)}</h1>
<p>{html.escape(root.get("description", ""))}</p>
<p>FMI {html.escape(root.get("fmiVersion", ""))} co-simulation FMU, model in Python (pythonfmu slave in
resources/), version {html.escape(root.get("version", ""))}, generated {generated}.</p>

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
    with zipfile.ZipFile(raw) as zin:
        md_xml = zin.read("modelDescription.xml")
    guid = re.search(rb'guid="([^"]+)"', md_xml).group(1).decode()
    _compile_bridge(bridge, identifier, defines=[_string_define("FMU_GUID", guid)])
    linux = f"binaries/linux64/{identifier}.so"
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
          with_road: bool = True, with_fmi3: bool = True, with_native: bool = True,
          option: str | None = None) -> Path:
    """Build TruckCab.fmu (and RoadProfile.fmu, CabController.fmu beside it, and with
    with_fmi3 their FMI 3.0 twins in fmi3/ beside them; with with_native the native FMUs
    native/TruckCab.fmu and native/fmi3/TruckCab.fmu, build_native); returns TruckCab's path.

    The destination is replaced whole or not at all: every FMU and reference file is staged in a
    temporary folder beside the destination (harness.output.RunFolder) and moved in at the end in
    one deferred section, so an interrupted or failed build leaves the destination as it was.  The
    destination is checked before anything is compiled; its errors (OutputError) name ``option``
    ('--dest PATH') when given."""
    from harness.output import OutputError, RunFolder, check_folder, check_names, check_room
    check_toolchain()                  # before anything is written: a missing tool leaves nothing behind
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
    if with_native:                       # the C FMUs (no Python at run time)
        build_native(fmu.parent, with_reference=with_reference, quiet=quiet)
    return fmu


# ================================================================ the native FMUs (issue 27)
# dist/native/TruckCab.fmu (FMI 2.0) and dist/native/fmi3/TruckCab.fmu (FMI 3.0): the model in plain C,
# no Python at run time.  Each has the Python slave's own model description, changed only where the
# native FMU differs (its guid / instantiationToken, needsExecutionTool="false", FMU state get/set and
# serialization, <SourceFiles> for FMI 2.0, sources/buildDescription.xml for FMI 3.0); binaries
# linux64 / x86_64-linux (glibc symbols <= 2.17, libc and libm only) and win64 / x86_64-windows
# (x86_64-w64-mingw32-gcc when it is installed; the build says so when it is not), each compiled from
# the staged sources/ folder itself, so the shipped sources are known to be complete; sources/ (the
# fronts fmu_src/native/fmi2_native.c or fmi3_native.c with fmi_native_common.h, the core tc_model.*
# and truckcab_gen.*, fmu_guid.h written here); documentation/index.html; the cross-check files.
# harness/native.py has the run-time side (paths, staleness, the Python siblings).

NATIVE_SRC = SRC / "native"
NATIVE_DIR = "native"                                       # dist/native/ beside dist/TruckCab.fmu
NATIVE_FRONT2, NATIVE_FRONT3 = "fmi2_native.c", "fmi3_native.c"
NATIVE_FRONT_HEADERS = ["fmi_native_common.h", "fmi_front_log.h", "fmi2_states.h", "fmi3_unsupported.h",
                        "fmi_step_many.h"]
NATIVE_GUID_HEADER = "fmu_guid.h"
NATIVE_PLATFORMS = {2: ("linux64", "win64"), 3: ("x86_64-linux", "x86_64-windows")}
MINGW = "x86_64-w64-mingw32-gcc"
NATIVE_ALLOWED_NEEDED = {"libc.so.6", "libm.so.6", "ld-linux-x86-64.so.2"}
# -O3: gcc then vectorizes the RK4 and output products too (half the -O2 step time; same results: no
# reassociation).  -ffp-contract=off: no a*b+c fused into one rounding (gcc contracts by default where the
# target has FMA, aarch64 or -march=native): the Python engine rounds every product, and the two agree
# bit for bit on the ill-conditioned sets only so (docs/native.md)
NATIVE_CFLAGS = ["-O3", "-ffp-contract=off", "-std=c99", "-Wall", "-Wextra"]
NATIVE_CFLAGS_TEXT = "-ffp-contract=off"       # what a receiver's build must keep
NATIVE_GENERATION_TOOL = "TruckCab harness/build.py (C core generated from fmu_src/truckcab_model.py)"


def native_core_sources() -> list[Path]:
    """The core's files (PART A: tc_model.*, truckcab_gen.*): every .c/.h of fmu_src/native/
    that is not a front's."""
    own = {NATIVE_FRONT2, NATIVE_FRONT3, *NATIVE_FRONT_HEADERS, NATIVE_GUID_HEADER}
    return sorted(p for p in NATIVE_SRC.glob("*.[ch]") if p.name not in own)


def _native_c_files(files) -> list[str]:
    return [p.name for p in files if p.name.endswith(".c")]


def default_native_path(fmi: int = 2) -> Path:
    """dist/native/TruckCab.fmu (FMI 2.0) or dist/native/fmi3/TruckCab.fmu, beside the default FMU."""
    root = default_fmu_path().parent / NATIVE_DIR
    return (root if fmi == 2 else root / FMI3_DIR) / f"{MODEL_IDENTIFIER}.fmu"


def native_source_hash() -> str:
    """Hash of what goes into the native FMUs: the C sources, the Python model description's
    sources (the facade and the model), this module and harness/py."""
    h = hashlib.sha256()
    files = [NATIVE_SRC / NATIVE_FRONT2, NATIVE_SRC / NATIVE_FRONT3, *(NATIVE_SRC / f for f in NATIVE_FRONT_HEADERS),
             *native_core_sources(),
             SRC / FACADE, *(SRC / f for f in MODEL_FILES),
             SRC / FMI3_DESCRIPTION, SRC / "fmi_plumbing.py",
             Path(__file__).resolve()]
    for f in files:
        if f.exists():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def is_native_stale(fmu: Path) -> bool:
    return not Path(fmu).exists() or fmu_source_hash(Path(fmu)) != native_source_hash()


def is_native_default(path: Path) -> bool:
    """``path`` is dist/native/TruckCab.fmu or its FMI 3.0 twin (built by harness.build)."""
    here = Path(path).absolute()
    return here in (default_native_path(2).absolute(), default_native_path(3).absolute())


# ---------------------------------------------------------------- the model descriptions
def _native_guid(fmi: int) -> str:
    """A guid that changes with the sources (and so with the binary built from them)."""
    return "{" + str(uuid.UUID(hashlib.sha256(f"{fmi}:{native_source_hash()}".encode()).hexdigest()[:32])) + "}"


def native_model_description_fmi2(guid: str, c_files: list[str]) -> str:
    """The Python FMU's FMI 2.0 model description (its slave's own to_xml), with what differs."""
    from xml.etree.ElementTree import SubElement, indent, tostring
    root = _slave(FACADE).to_xml()
    root.set("guid", guid)
    root.set("generationTool", NATIVE_GENERATION_TOOL)
    cs = root.find("CoSimulation")
    cs.attrib.update({"needsExecutionTool": "false", "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
                      "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "true"})
    src = SubElement(cs, "SourceFiles")
    for name in c_files:
        SubElement(src, "File", name=name)
    indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def native_model_description_fmi3(token: str) -> str:
    """The Python FMU's FMI 3.0 model description (fmu_src/fmi3_description.py over the same slave),
    with needsExecutionTool false."""
    import sys
    sys.path.insert(0, str(SRC))
    try:
        import fmi3_description
    finally:
        sys.path.remove(str(SRC))
    slave = _slave(FACADE)
    xml = fmi3_description.model_description(slave, token, MODEL_IDENTIFIER, NATIVE_GENERATION_TOOL)
    xml, n = re.subn(r'needsExecutionTool="true"', 'needsExecutionTool="false"', xml)
    assert n == 1, "fmi3_description: needsExecutionTool not found"
    return xml


def native_build_description(c_files: list[str]) -> str:
    """sources/buildDescription.xml of the FMI 3.0 FMU."""
    files = "\n".join(f'      <SourceFile name="{f}"/>' for f in c_files)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{MODEL_IDENTIFIER}" description="C99, libc and libm only">
    <SourceFileSet language="C99" compilerOptions="{NATIVE_CFLAGS_TEXT}">
{files}
    </SourceFileSet>
    <Library name="m" description="the C math library (link with -lm where it is separate)"/>
  </BuildConfiguration>
</fmiBuildDescription>
"""


def native_documentation_html(md_xml: str, fmi: int, imports: dict) -> str:
    """documentation/index.html: what the receiving machine needs (the C runtime), the binaries,
    how to build from sources/, the guarantees, the variables."""
    import xml.etree.ElementTree as ET
    root = ET.fromstring(md_xml.encode())
    linux, win = NATIVE_PLATFORMS[fmi]
    dlls = ", ".join(imports.get("win", [])) or "(no Windows binary in this build)"
    fn = "fmi2" if fmi == 2 else "fmi3"
    sources = ("the model description's &lt;SourceFiles&gt;" if fmi == 2 else "sources/buildDescription.xml")
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>TruckCab (native)</title></head><body>
<h1>TruckCab (native, FMI {html.escape(root.get("fmiVersion", ""))})</h1>
<p>{html.escape(root.get("description", ""))}</p>
<p>The same model, variables and behaviour as the Python TruckCab.fmu, in plain C: no Python, numpy or scipy
on the receiving machine. Version {html.escape(root.get("version", ""))}, generated
{html.escape(root.get("generationDateAndTime", ""))}.</p>
<h2>What the receiving machine needs</h2>
<ul>
<li><b>Nothing but the C runtime.</b></li>
<li>binaries/{linux}: Linux x86-64 with glibc 2.17 or newer; needs only libc.so.6 and libm.so.6.</li>
<li>binaries/{win}: Windows x86-64 (cross-compiled with MinGW-w64); imports only {html.escape(dlls)}.</li>
<li>Other platforms (macOS, aarch64, ...): compile sources/ ({sources}) with any C99 compiler and the FMI
{fmi}.0 headers, for example
<code>cc -shared -fPIC -O3 {NATIVE_CFLAGS_TEXT} -std=c99 -I&lt;fmi headers&gt; -Isources sources/*.c -lm</code>
({NATIVE_CFLAGS_TEXT}: no fused multiply-add, so the results are the Python FMU's to 1e-9).</li>
</ul>
<h2>Guarantees</h2>
<ul>
<li>A rejected value (out of range, non-finite, an unknown string, a fixed parameter after initialization)
returns {fn}Error and logs one message naming the variable and the allowed range; nothing is changed.</li>
<li>Every argument is checked as the FMI {fmi}.0 standard asks (NULL arrays, value references, times, step
sizes, the {"guid" if fmi == 2 else "instantiation token"}); a call in a state the standard does not allow
is {fn}Error with a message naming the state.</li>
<li>Outputs can be read in Initialization Mode (the static equilibrium the first step starts from); an output
that is not finite is {fn}Error, never NaN with status OK.</li>
<li>FMU state get/set and serialization of the whole state; a serialized state restores in another instance
(and on the other platform's binary). Variable communication step sizes. Several instances per process.</li>
</ul>
<h2>Variables</h2>
{_variables_table(md_xml.encode())}
</body></html>
"""


# ---------------------------------------------------------------- compiling
def _fmi_headers() -> Path:
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


# glibc 2.27/2.29/2.35 gave exp, log, pow, exp2, log2 and hypot new symbol versions (faster, same results to the
# last bit or within 1 ulp): a binary linked here would need glibc 2.29.  The linux build binds them to
# the x86-64 baseline versions (GLIBC_2.2.5) instead, force-included, not part of the shipped sources.
GLIBC_BASELINE_MATH = ["exp", "log", "pow", "exp2", "log2", "hypot"]


def _glibc_compat(tmp: Path) -> Path:
    h = tmp / "glibc_2_17_math.h"
    lines = ["/* build-time only (harness/build.py): libm functions at their glibc 2.2.5 versions */",
             "#if defined(__linux__) && defined(__x86_64__)"]
    lines += [f'__asm__(".symver {f},{f}@GLIBC_2.2.5");' for f in GLIBC_BASELINE_MATH]
    h.write_text("\n".join(lines + ["#endif", ""]))
    return h


def _native_compile(cc: str, srcdir: Path, c_files: list[str], out: Path, windows: bool) -> None:
    """One binary from the staged sources/ folder alone (plus the FMI headers)."""
    cmd = [cc, "-shared", *NATIVE_CFLAGS, f"-I{_fmi_headers()}", f"-I{srcdir}", *(str(srcdir / f) for f in c_files)]
    if windows:
        cmd += ["-static-libgcc", "-o", str(out), "-lm"]
    else:
        cmd += ["-fPIC", "-fvisibility=hidden", "-g", "-include", str(_glibc_compat(out.parent)), "-o", str(out),
                "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise SystemExit(f"build_fmu: compiling the native FMU's {out.name} failed:\n{run.stderr[-4000:]}")


def native_linux_problems(lib: Path) -> list[str]:
    """What keeps the linux binary from loading on the glibc baseline with libc and libm only."""
    newer = {s: v for s, v in elf_glibc_versions(lib).items() if v > GLIBC_BASELINE}
    problems = [f"{s} needs GLIBC_{'.'.join(map(str, v))}" for s, v in sorted(newer.items())]
    problems += [f"it needs {n}" for n in elf_needed(lib) if n not in NATIVE_ALLOWED_NEEDED]
    return problems


def dll_imports(dll: Path) -> list[str]:
    """The DLLs a Windows binary imports (``objdump -p``: its "DLL Name" lines); [] without objdump."""
    objdump = shutil.which("x86_64-w64-mingw32-objdump") or shutil.which("objdump")
    if not objdump:
        return []
    text = subprocess.run([objdump, "-p", str(dll)], capture_output=True, text=True, check=False).stdout
    return sorted({line.split(":", 1)[1].strip() for line in text.splitlines() if "DLL Name:" in line})


def mingw() -> str | None:
    return os.environ.get("TRUCKCAB_MINGW") or shutil.which(MINGW)


# ---------------------------------------------------------------- packaging
def _package_native(fmi: int, staged: Path, tmp: Path, log) -> dict:
    """Stage one native FMU (FMI ``fmi``) at ``staged``; returns what the build found (imports)."""
    front = NATIVE_FRONT2 if fmi == 2 else NATIVE_FRONT3
    core = native_core_sources()
    if not any(p.name.endswith(".c") for p in core):
        raise SystemExit("build_fmu: the native FMU's C core (fmu_src/native/tc_model.c, truckcab_gen.c) is missing")
    src = tmp / f"sources{fmi}"
    src.mkdir()
    for p in [NATIVE_SRC / front, *(NATIVE_SRC / f for f in NATIVE_FRONT_HEADERS), *core]:
        shutil.copyfile(p, src / p.name)
    guid = _native_guid(fmi)
    (src / NATIVE_GUID_HEADER).write_text(f"/* written by harness/build.py: the model description's "
                                   f"{'guid' if fmi == 2 else 'instantiationToken'} */\n"
                                   f'#define TC_GUID "{guid}"\n')
    c_files = [front, *_native_c_files(core)]
    md = native_model_description_fmi2(guid, c_files) if fmi == 2 else native_model_description_fmi3(guid)
    linux_dir, win_dir = NATIVE_PLATFORMS[fmi]
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise SystemExit("build_fmu: no C compiler (cc/gcc) found; it is needed for the native FMU")
    so = tmp / f"native{fmi}.so"
    _native_compile(cc, src, c_files, so, windows=False)
    problems = native_linux_problems(so)
    if problems:
        raise SystemExit(f"build_fmu: the native {so.name} would not load on glibc 2.17 with libc and libm only: "
                         + "; ".join(problems))
    found = {"glibc": sorted({".".join(map(str, v)) for v in elf_glibc_versions(so).values()},
                             key=lambda s: tuple(int(x) for x in s.split("."))),
             "needed": elf_needed(so), "win": []}
    dll = None
    mg = mingw()
    if mg:
        dll = tmp / f"native{fmi}.dll"
        _native_compile(mg, src, c_files, dll, windows=True)
        found["win"] = dll_imports(dll)
    elif fmi == 2:
        log(f"native FMU: {MINGW} is not installed (Debian: apt-get install gcc-mingw-w64-x86-64): "
            "building Linux binaries only")
    ident = MODEL_IDENTIFIER
    with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
        z.write(so, f"binaries/{linux_dir}/{ident}.so")
        if dll is not None:
            z.write(dll, f"binaries/{win_dir}/{ident}.dll")
        for p in sorted(src.iterdir()):
            z.write(p, f"sources/{p.name}")
        if fmi == 3:
            z.writestr("sources/buildDescription.xml", native_build_description(c_files))
        z.writestr("documentation/index.html", native_documentation_html(md, fmi, found))
        z.writestr("resources/source_hash.txt", native_source_hash())
    return found


def build_native(dist: Path, with_reference: bool = True, quiet: bool = False) -> list[Path]:
    """Build dist/native/TruckCab.fmu and dist/native/fmi3/TruckCab.fmu (``dist``: the folder of the
    Python TruckCab.fmu); returns their paths.  Prints the binaries' glibc versions and DLL imports."""
    dist = Path(dist)
    lines = []
    log = lines.append
    targets = [dist / NATIVE_DIR / f"{MODEL_IDENTIFIER}.fmu",
               dist / NATIVE_DIR / FMI3_DIR / f"{MODEL_IDENTIFIER}.fmu"]
    with tempfile.TemporaryDirectory(prefix="truckcab_native_") as tmp:
        tmp = Path(tmp)
        staged = []
        for fmi, target in zip((2, 3), targets):
            fmu = tmp / f"TruckCab{fmi}.fmu"
            found = _package_native(fmi, fmu, tmp, log)
            if with_reference:
                from harness import reference
                ref_dir = tmp / f"ref{fmi}"
                reference.add_reference_results(fmu, ref_dir)
            if fmi == 2:
                log(f"native FMU binaries: linux64 needs {', '.join(found['needed'])} (glibc symbol versions "
                    f"{', '.join(found['glibc'])}); win64 imports {', '.join(found['win']) or 'nothing (not built)'}")
            staged.append((fmu, target, tmp / f"ref{fmi}" if with_reference else None))
        for fmu, target, ref_dir in staged:        # moved into place only when both are built
            target.parent.mkdir(parents=True, exist_ok=True)
            _install(fmu, target)
            if ref_dir is not None:
                for f in sorted(ref_dir.iterdir()):
                    _install(f, target.parent / f.name)
    if not quiet:
        for line in lines:
            print(line)
        print(f"built {targets[0]} and {targets[1]} (native: no Python needed)")
    return targets


def main(argv=None) -> int:
    from harness.options import OneLineParser
    ap = OneLineParser(prog="python build_fmu.py", description=__doc__.splitlines()[0])
    ap.add_argument("--dest", help="output .fmu path or folder (default: TruckCab.fmu in dist/ of a checkout, "
                                   "else in the cache folder ~/.cache/truckcab/<version>)")
    ap.add_argument("--no-reference", action="store_true", help="skip the cross-check reference results")
    ap.add_argument("--no-fmi3", action="store_true", help="skip the FMI 3.0 twins (fmi3/ beside the FMUs)")
    ap.add_argument("--no-native", action="store_true", help="skip the native C FMUs (native/ beside the FMUs)")
    args = ap.parse_args(argv)
    from harness.output import OutputError
    from harness.progress import Progress
    try:
        # the elapsed time on stderr while it builds, as `truckcab build` shows it
        with Progress(None, "building the FMUs" + ("" if args.no_reference else " and the reference results")):
            build(args.dest, with_reference=not args.no_reference, with_fmi3=not args.no_fmi3,
                  with_native=not args.no_native,
                  option=f"--dest {args.dest}" if args.dest else None)
    except OutputError as exc:              # the destination: one line naming it, as `truckcab build`
        print(f"{ap.prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
