"""The native TruckCab.fmu: the same model in plain C, no Python at run time (issue 27).

``build_native(dist)`` writes ``dist/native/TruckCab.fmu`` (FMI 2.0 co-simulation) and
``dist/native/fmi3/TruckCab.fmu`` (FMI 3.0), each with

* the model description of the Python FMU's own slave (fmu_src/truckcab_fmu.py: names, value
  references, causality, variability, units, min/max, start values, descriptions, the model
  structure), changed only where the native FMU differs: its guid / instantiationToken,
  ``needsExecutionTool="false"``, FMU state get/set and serialization, ``<SourceFiles>``
  (FMI 2.0) or ``sources/buildDescription.xml`` (FMI 3.0);
* binaries: linux64 / x86_64-linux compiled with the system C compiler (glibc symbols <= 2.17,
  libc and libm only: checked with harness.build's ELF helpers) and win64 / x86_64-windows
  cross-compiled with x86_64-w64-mingw32-gcc when it is installed (the build says so when it is
  not, and ships Linux only); each binary is compiled from the staged sources/ folder itself, so
  the shipped sources are known to be complete;
* sources/: the fronts (fmu_src/native/fmi2_native.c or fmi3_native.c, fmi_native_common.h), the
  core (tc_model.*, truckcab_gen.*: PART A of issue 27) and fmu_guid.h (the guid, written here);
* documentation/index.html (what the receiving machine needs: nothing but the C runtime) and the
  cross-check files (extra/TruckCab_in.csv, _ref.csv, _ref.opt, by harness.reference) unless
  ``with_reference`` is false; resources/source_hash.txt for the staleness check.

Each FMU is staged in a temporary folder and moved into place whole (harness.build._install).
Build time only: nothing here runs inside the FMU.
"""
from __future__ import annotations

import hashlib
import html
import os
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path

from harness import build

NATIVE_SRC = build.SRC / "native"
NATIVE_DIR = "native"                                       # dist/native/ beside dist/TruckCab.fmu
FRONT2, FRONT3 = "fmi2_native.c", "fmi3_native.c"
FRONT_HEADERS = ["fmi_native_common.h"]
GUID_HEADER = "fmu_guid.h"
PLATFORMS = {2: ("linux64", "win64"), 3: ("x86_64-linux", "x86_64-windows")}
MINGW = "x86_64-w64-mingw32-gcc"
ALLOWED_NEEDED = {"libc.so.6", "libm.so.6", "ld-linux-x86-64.so.2"}
CFLAGS = ["-O2", "-std=c99", "-Wall", "-Wextra"]
GENERATION_TOOL = "TruckCab harness/native.py (C core generated from fmu_src/truckcab_model.py)"


def core_sources() -> list[Path]:
    """The core's files (PART A: tc_model.*, truckcab_gen.*): every .c/.h of fmu_src/native/
    that is not a front's."""
    own = {FRONT2, FRONT3, *FRONT_HEADERS, GUID_HEADER}
    return sorted(p for p in NATIVE_SRC.glob("*.[ch]") if p.name not in own)


def _c_files(files) -> list[str]:
    return [p.name for p in files if p.name.endswith(".c")]


def default_native_path(fmi: int = 2) -> Path:
    """dist/native/TruckCab.fmu (FMI 2.0) or dist/native/fmi3/TruckCab.fmu, beside the default FMU."""
    root = build.default_fmu_path().parent / NATIVE_DIR
    return (root if fmi == 2 else root / build.FMI3_DIR) / f"{build.MODEL_IDENTIFIER}.fmu"


def native_source_hash() -> str:
    """Hash of what goes into the native FMUs: the C sources, the Python model description's
    sources (the facade and the model), this module and harness/build.py."""
    h = hashlib.sha256()
    files = [NATIVE_SRC / FRONT2, NATIVE_SRC / FRONT3, *(NATIVE_SRC / f for f in FRONT_HEADERS), *core_sources(),
             build.SRC / build.FACADE, *(build.SRC / f for f in build.MODEL_FILES),
             build.SRC / build.FMI3_DESCRIPTION, build.SRC / "fmi_plumbing.py",
             Path(__file__).resolve(), Path(build.__file__).resolve()]
    for f in files:
        if f.exists():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def is_native_stale(fmu: Path) -> bool:
    return not Path(fmu).exists() or build.fmu_source_hash(Path(fmu)) != native_source_hash()


def is_native_default(path: Path) -> bool:
    """``path`` is dist/native/TruckCab.fmu or its FMI 3.0 twin (built by harness.build)."""
    here = Path(path).absolute()
    return here in (default_native_path(2).absolute(), default_native_path(3).absolute())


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


# ---------------------------------------------------------------- the model descriptions
def _guid(fmi: int) -> str:
    """A guid that changes with the sources (and so with the binary built from them)."""
    return "{" + str(uuid.UUID(hashlib.sha256(f"{fmi}:{native_source_hash()}".encode()).hexdigest()[:32])) + "}"


def model_description_fmi2(guid: str, c_files: list[str]) -> str:
    """The Python FMU's FMI 2.0 model description (its slave's own to_xml), with what differs."""
    from xml.etree.ElementTree import SubElement, indent, tostring
    root = build._slave(build.FACADE).to_xml()
    root.set("guid", guid)
    root.set("generationTool", GENERATION_TOOL)
    cs = root.find("CoSimulation")
    cs.attrib.update({"needsExecutionTool": "false", "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
                      "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "true"})
    src = SubElement(cs, "SourceFiles")
    for name in c_files:
        SubElement(src, "File", name=name)
    indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def model_description_fmi3(token: str) -> str:
    """The Python FMU's FMI 3.0 model description (fmu_src/fmi3_description.py over the same slave),
    with needsExecutionTool false."""
    import sys
    sys.path.insert(0, str(build.SRC))
    try:
        import fmi3_description
    finally:
        sys.path.remove(str(build.SRC))
    slave = build._slave(build.FACADE)
    xml = fmi3_description.model_description(slave, token, build.MODEL_IDENTIFIER, GENERATION_TOOL)
    xml, n = re.subn(r'needsExecutionTool="true"', 'needsExecutionTool="false"', xml)
    assert n == 1, "fmi3_description: needsExecutionTool not found"
    return xml


def build_description(c_files: list[str]) -> str:
    """sources/buildDescription.xml of the FMI 3.0 FMU."""
    files = "\n".join(f'      <SourceFile name="{f}"/>' for f in c_files)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{build.MODEL_IDENTIFIER}" description="C99, libc and libm only">
    <SourceFileSet language="C99">
{files}
    </SourceFileSet>
    <Library name="m" description="the C math library (link with -lm where it is separate)"/>
  </BuildConfiguration>
</fmiBuildDescription>
"""


def documentation_html(md_xml: str, fmi: int, imports: dict) -> str:
    """documentation/index.html: what the receiving machine needs (the C runtime), the binaries,
    how to build from sources/, the guarantees, the variables."""
    import xml.etree.ElementTree as ET
    root = ET.fromstring(md_xml.encode())
    linux, win = PLATFORMS[fmi]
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
{fmi}.0 headers, for example <code>cc -shared -fPIC -O2 -std=c99 -I&lt;fmi headers&gt; -Isources sources/*.c -lm</code>.</li>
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
{build._variables_table(md_xml.encode())}
</body></html>
"""


# ---------------------------------------------------------------- compiling
def _headers() -> Path:
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


# glibc 2.27/2.29/2.35 gave exp, log, pow, exp2, log2 and hypot new symbol versions (faster, same results to the
# last bit or within 1 ulp): a binary linked here would need glibc 2.29.  The linux build binds them to
# the x86-64 baseline versions (GLIBC_2.2.5) instead, force-included, not part of the shipped sources.
GLIBC_BASELINE_MATH = ["exp", "log", "pow", "exp2", "log2", "hypot"]


def _glibc_compat(tmp: Path) -> Path:
    h = tmp / "glibc_2_17_math.h"
    lines = ["/* build-time only (harness/native.py): libm functions at their glibc 2.2.5 versions */",
             "#if defined(__linux__) && defined(__x86_64__)"]
    lines += [f'__asm__(".symver {f},{f}@GLIBC_2.2.5");' for f in GLIBC_BASELINE_MATH]
    h.write_text("\n".join(lines + ["#endif", ""]))
    return h


def _compile(cc: str, srcdir: Path, c_files: list[str], out: Path, windows: bool) -> None:
    """One binary from the staged sources/ folder alone (plus the FMI headers)."""
    cmd = [cc, "-shared", *CFLAGS, f"-I{_headers()}", f"-I{srcdir}", *(str(srcdir / f) for f in c_files)]
    if windows:
        cmd += ["-static-libgcc", "-o", str(out), "-lm"]
    else:
        cmd += ["-fPIC", "-fvisibility=hidden", "-g", "-include", str(_glibc_compat(out.parent)), "-o", str(out),
                "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise SystemExit(f"build_fmu: compiling the native FMU's {out.name} failed:\n{run.stderr[-4000:]}")


def linux_problems(lib: Path) -> list[str]:
    """What keeps the linux binary from loading on the glibc baseline with libc and libm only."""
    newer = {s: v for s, v in build.elf_glibc_versions(lib).items() if v > build.GLIBC_BASELINE}
    problems = [f"{s} needs GLIBC_{'.'.join(map(str, v))}" for s, v in sorted(newer.items())]
    problems += [f"it needs {n}" for n in build.elf_needed(lib) if n not in ALLOWED_NEEDED]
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
def _package(fmi: int, staged: Path, tmp: Path, log) -> dict:
    """Stage one native FMU (FMI ``fmi``) at ``staged``; returns what the build found (imports)."""
    front = FRONT2 if fmi == 2 else FRONT3
    core = core_sources()
    if not any(p.name.endswith(".c") for p in core):
        raise SystemExit("build_fmu: the native FMU's C core (fmu_src/native/tc_model.c, truckcab_gen.c) is missing")
    src = tmp / f"sources{fmi}"
    src.mkdir()
    for p in [NATIVE_SRC / front, *(NATIVE_SRC / f for f in FRONT_HEADERS), *core]:
        shutil.copyfile(p, src / p.name)
    guid = _guid(fmi)
    (src / GUID_HEADER).write_text(f"/* written by harness/native.py: the model description's "
                                   f"{'guid' if fmi == 2 else 'instantiationToken'} */\n"
                                   f'#define TC_GUID "{guid}"\n')
    c_files = [front, *_c_files(core)]
    md = model_description_fmi2(guid, c_files) if fmi == 2 else model_description_fmi3(guid)
    linux_dir, win_dir = PLATFORMS[fmi]
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise SystemExit("build_fmu: no C compiler (cc/gcc) found; it is needed for the native FMU")
    so = tmp / f"native{fmi}.so"
    _compile(cc, src, c_files, so, windows=False)
    problems = linux_problems(so)
    if problems:
        raise SystemExit(f"build_fmu: the native {so.name} would not load on glibc 2.17 with libc and libm only: "
                         + "; ".join(problems))
    found = {"glibc": sorted({".".join(map(str, v)) for v in build.elf_glibc_versions(so).values()},
                             key=lambda s: tuple(int(x) for x in s.split("."))),
             "needed": build.elf_needed(so), "win": []}
    dll = None
    mg = mingw()
    if mg:
        dll = tmp / f"native{fmi}.dll"
        _compile(mg, src, c_files, dll, windows=True)
        found["win"] = dll_imports(dll)
    elif fmi == 2:
        log(f"native FMU: {MINGW} is not installed (Debian: apt-get install gcc-mingw-w64-x86-64): "
            "building Linux binaries only")
    ident = build.MODEL_IDENTIFIER
    with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
        z.write(so, f"binaries/{linux_dir}/{ident}.so")
        if dll is not None:
            z.write(dll, f"binaries/{win_dir}/{ident}.dll")
        for p in sorted(src.iterdir()):
            z.write(p, f"sources/{p.name}")
        if fmi == 3:
            z.writestr("sources/buildDescription.xml", build_description(c_files))
        z.writestr("documentation/index.html", documentation_html(md, fmi, found))
        z.writestr("resources/source_hash.txt", native_source_hash())
    return found


def build_native(dist: Path, with_reference: bool = True, quiet: bool = False) -> list[Path]:
    """Build dist/native/TruckCab.fmu and dist/native/fmi3/TruckCab.fmu (``dist``: the folder of the
    Python TruckCab.fmu); returns their paths.  Prints the binaries' glibc versions and DLL imports."""
    dist = Path(dist)
    lines = []
    log = lines.append
    targets = [dist / NATIVE_DIR / f"{build.MODEL_IDENTIFIER}.fmu",
               dist / NATIVE_DIR / build.FMI3_DIR / f"{build.MODEL_IDENTIFIER}.fmu"]
    with tempfile.TemporaryDirectory(prefix="truckcab_native_") as tmp:
        tmp = Path(tmp)
        staged = []
        for fmi, target in zip((2, 3), targets):
            fmu = tmp / f"TruckCab{fmi}.fmu"
            found = _package(fmi, fmu, tmp, log)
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
            build._install(fmu, target)
            if ref_dir is not None:
                for f in sorted(ref_dir.iterdir()):
                    build._install(f, target.parent / f.name)
    if not quiet:
        for line in lines:
            print(line)
        print(f"built {targets[0]} and {targets[1]} (native: no Python needed)")
    return targets
