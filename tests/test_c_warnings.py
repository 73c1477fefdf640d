"""The project's C is clean under -Wall -Wextra: a warning fails here.

The FMU binaries' sources (fmu_src/fmi2_bridge.c, fmi3_bridge.c, bridge_python.c) and the C test
hosts (tests/c_host/*.c) are compiled with -Wall -Wextra -Werror, first -fsyntax-only (what the
front end sees) and then for real into a temporary folder at the optimization level they are built
with (some warnings, e.g. -Wmaybe-uninitialized, come only from the optimizer).  harness/build.py builds
the bridges with -Wall -Wextra but without -Werror, so that a newer compiler's new warning does not
stop a user's build; this test is where a warning fails.  Where the MinGW-w64 cross compiler is
installed the two FMI fronts are checked with it too (bridge_python.c and the hosts are POSIX only:
dlopen, posix_spawn)."""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "fmu_src"
C_HOSTS = Path(__file__).resolve().parent / "c_host"
WARNINGS = ["-Wall", "-Wextra", "-Werror"]
# the defines harness/build.py's _compile_bridge passes (FMI3_TIME_VR, FMU_TOKEN, FMU_GUID: the fronts need them; the
# values are the build's per FMU, but any unsigned constant and plain string compile the same)
DEFINES = ['-DMODEL_IDENTIFIER="TruckCab"', "-DFMI3_TIME_VR=109u", '-DFMU_GUID="g"', '-DFMU_TOKEN="t"']
# as harness/build.py compiles the bridges (and the build_c_host fixture the hosts), without the output
BRIDGE_FLAGS = ["-O2", "-g", "-std=gnu11", "-fPIC", "-fvisibility=hidden", "-Wno-format-truncation"]
HOST_FLAGS = ["-O1", "-g"]
BRIDGES = ["fmi2_bridge.c", "fmi3_bridge.c", "bridge_python.c"]
HOSTS = sorted(p.name for p in C_HOSTS.glob("*.c"))
FRONTS = ["fmi2_bridge.c", "fmi3_bridge.c"]


def _cc():
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        pytest.skip("no C compiler (cc/gcc)")
    return cc


def _headers() -> Path:
    """The FMI 2.0 and 3.0 standard headers, shipped with FMPy (as harness/build.py uses them)."""
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


def _assert_clean(cmd, source):
    r = subprocess.run(cmd, check=False, capture_output=True, text=True)
    out = (r.stdout + r.stderr).strip()
    assert r.returncode == 0 and "warning" not in out, f"{source} is not clean under {' '.join(WARNINGS)}:\n{out}"


def test_the_sources_are_all_here():
    """The lists below cover every C file of the FMU and of the hosts (a new one is checked too)."""
    assert sorted(p.name for p in SRC.glob("*.c")) == sorted(BRIDGES)
    assert {"fmi_host.c", "fmi3_host.c", "fmi2_states.c"} <= set(HOSTS)


@pytest.mark.parametrize("source", BRIDGES)
def test_bridge_has_no_warnings(source, tmp_path):
    cc, inc = _cc(), f"-I{_headers()}"
    _assert_clean([cc, "-fsyntax-only", *WARNINGS, *BRIDGE_FLAGS, inc, *DEFINES, str(SRC / source)], source)
    _assert_clean([cc, "-c", *WARNINGS, *BRIDGE_FLAGS, inc, *DEFINES, str(SRC / source),
                   "-o", str(tmp_path / "out.o")], source)


@pytest.mark.parametrize("source", HOSTS)
def test_c_host_has_no_warnings(source, tmp_path):
    cc, inc = _cc(), f"-I{_headers()}"
    _assert_clean([cc, "-fsyntax-only", *WARNINGS, *HOST_FLAGS, inc, str(C_HOSTS / source)], source)
    _assert_clean([cc, "-c", *WARNINGS, *HOST_FLAGS, inc, str(C_HOSTS / source), "-o", str(tmp_path / "out.o")],
                  source)


@pytest.mark.parametrize("source", FRONTS)
def test_front_has_no_warnings_under_mingw(source):
    mingw = shutil.which("x86_64-w64-mingw32-gcc")
    if not mingw:
        pytest.skip("the MinGW-w64 cross compiler (x86_64-w64-mingw32-gcc) is not installed")
    _assert_clean([mingw, "-fsyntax-only", *WARNINGS, "-std=gnu11", f"-I{_headers()}", *DEFINES, str(SRC / source)],
                  source)


def test_a_warning_fails_here(tmp_path):
    """The check itself can fail: an unused parameter (-Wextra) is caught."""
    bad = tmp_path / "bad.c"
    bad.write_text("int f(int unused_parameter) { return 0; }\n")
    with pytest.raises(AssertionError, match="unused_parameter"):
        _assert_clean([_cc(), "-fsyntax-only", *WARNINGS, str(bad)], "bad.c")
