"""The package as users install it (issue 28).

Fast: the rules in this checkout's code -- where the FMUs go (dist/ of a checkout, else
$XDG_CACHE_HOME/truckcab/<version> or ~/.cache/truckcab/<version>; TRUCKCAB_FMU wins), a
missing compiler, C header or FMI header as one line (exit 2, nothing written), the extras and
the one line naming the `pip install` of a missing one, `truckcab --version`, the package data.

Slow (one module fixture, about 5 min on the shared 2-core machine): the sdist and the wheel
made by `python -m build` from a copy of the checkout, the wheel installed into a plain venv
(no system site-packages) outside the checkout; with cwd elsewhere and no PYTHONPATH it runs
--version, two first rides at once (site-packages read-only, run as `nobody` when the tests run
as root, who ignores permission bits), analyze, FMPy on the built FMU, every core command, and
the one line of sweep and explore without their extras.
"""
from __future__ import annotations

import fnmatch
import importlib.util
import json
import os
import shutil
import stat
import subprocess
import sys
import tarfile
import tempfile
import time
import zipfile
from pathlib import Path
from types import SimpleNamespace

import pytest

import harness
from harness import build, cli
from harness.errors import EXIT_USER, MissingTool

ROOT = Path(__file__).resolve().parent.parent

try:
    import tomllib
except ImportError:                     # Python < 3.11
    import tomli as tomllib


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


# ---------------------------------------------------------------------------
# fast: the rules
# ---------------------------------------------------------------------------


def test_cache_dir_follows_xdg_cache_home(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert build.cache_dir() == tmp_path / "xdg" / "truckcab" / harness.__version__
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")          # not absolute: ignored (the XDG spec)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert build.cache_dir() == tmp_path / "home" / ".cache" / "truckcab" / harness.__version__
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert build.cache_dir() == tmp_path / "home" / ".cache" / "truckcab" / harness.__version__


def test_checkout_keeps_dist_an_installed_package_the_cache_and_truckcab_fmu_wins(monkeypatch, tmp_path):
    monkeypatch.delenv("TRUCKCAB_FMU", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert build.in_checkout()                  # these tests run from the checkout: pyproject.toml beside fmu_src/
    assert build.default_fmu_path() == ROOT / "dist" / "TruckCab.fmu"
    site = tmp_path / "site-packages"          # an installed package: no pyproject.toml beside fmu_src/
    (site / "fmu_src").mkdir(parents=True)
    monkeypatch.setattr(build, "HERE", site)
    assert not build.in_checkout()
    assert build.default_fmu_path() == tmp_path / "xdg" / "truckcab" / harness.__version__ / "TruckCab.fmu"
    assert build.default_fmu3_path() == tmp_path / "xdg" / "truckcab" / harness.__version__ / "fmi3" / "TruckCab.fmu"
    monkeypatch.setenv("TRUCKCAB_FMU", str(tmp_path / "mine.fmu"))
    assert build.default_fmu_path() == tmp_path / "mine.fmu"


def test_version_prints_the_package_and_fmi_versions(capsys, monkeypatch, tmp_path):
    monkeypatch.delenv("TRUCKCAB_FMU", raising=False)
    assert cli.main(["--version"]) == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith(f"truckcab {harness.__version__} ")
    assert "FMI 2.0 and 3.0 co-simulation FMUs" in out and out.endswith(str(ROOT / "dist"))
    assert len(out.splitlines()) == 1
    # the version's one place: pyproject.toml reads harness.__version__
    meta = _pyproject()
    assert "version" in meta["project"]["dynamic"] and "version" not in meta["project"]
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "harness.__version__"}


def test_python_m_harness_is_the_command_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("TRUCKCAB_FMU", None)
    r = subprocess.run([sys.executable, "-m", "harness", "--version"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"truckcab {harness.__version__} ") and "FMI 2.0 and 3.0" in r.stdout


def _one_line_error(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"truckcab {command}: error: ") and "Traceback" not in err
    return lines[0]


def test_no_compiler_is_one_line_and_writes_nothing(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    out = tmp_path / "out"
    assert cli.main(["build", "--dest", str(out)]) == EXIT_USER
    line = _one_line_error(capsys.readouterr().err, "build")
    assert f"CC={tmp_path / 'no-such-cc'}: no such program" in line and "apt-get install gcc" in line
    assert not out.exists()
    # no $CC and neither cc nor gcc on PATH (an empty folder)
    monkeypatch.delenv("CC")
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(MissingTool, match=r"no C compiler \(cc or gcc\) found.*apt-get install gcc.*--fmu or "
                                          "TRUCKCAB_FMU"):
        build.check_toolchain()


def test_no_c_library_headers_is_one_line(monkeypatch, tmp_path):
    """A real compiler that finds no system header (-nostdinc: as gcc without libc6-dev)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if not cc:
        pytest.skip("no C compiler")
    monkeypatch.setenv("CC", f"{cc} -nostdinc")
    lib = tmp_path / "x.so"
    with pytest.raises(MissingTool) as exc:
        build._compile_bridge(lib, "TruckCab")
    msg = str(exc.value)
    assert "cannot find limits.h" in msg and "apt-get install libc6-dev" in msg and "\n" not in msg
    assert not lib.exists()


def test_missing_fmi_header_names_it(monkeypatch, tmp_path):
    import fmpy
    fake = tmp_path / "fmpy"
    (fake / "c-code").mkdir(parents=True)
    (fake / "c-code" / "fmi2Functions.h").write_text("")
    monkeypatch.setattr(fmpy, "__file__", str(fake / "__init__.py"))
    with pytest.raises(MissingTool) as exc:
        build.check_toolchain()
    msg = str(exc.value)
    assert "fmi2FunctionTypes.h" in msg and "fmi3Functions.h" in msg and "fmi2Functions.h," not in msg
    assert "pip install --force-reinstall fmpy" in msg


@pytest.mark.parametrize("command, module, extra", [("sweep", "pyarrow", "studies"), ("explore", "dash", "explore")])
def test_missing_extra_names_its_pip_install(monkeypatch, capsys, tmp_path, command, module, extra):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == module else real(name, *a))
    argv = [command, str(tmp_path / "study.toml")] if command == "sweep" else [command]
    assert cli.main(argv) == EXIT_USER
    line = _one_line_error(capsys.readouterr().err, command)
    assert line.endswith(f'{module} not installed: `truckcab {command}` needs the [{extra}] extra: '
                         f'pip install -e "{ROOT}[{extra}]"')
    monkeypatch.setattr(build, "in_checkout", lambda: False)     # an installed package: the extra by name
    assert cli.main(argv) == EXIT_USER
    assert _one_line_error(capsys.readouterr().err, command).endswith(f'pip install "truckcab[{extra}]"')


def _names(reqs) -> set:
    """The distribution names (and their extras, e.g. dask[distributed] -> dask, distributed) of requirements."""
    out = set()
    for r in reqs:
        name = r.split(";")[0].split(">")[0].split("<")[0].split("=")[0].strip()
        base, _, extras = name.partition("[")
        out.add(base.lower())
        out.update(e.strip().lower() for e in extras.rstrip("]").split(",") if e.strip() and base != "truckcab")
    return out


def test_extras_match_what_the_commands_check():
    proj = _pyproject()["project"]
    opt = proj["optional-dependencies"]
    core = _names(proj["dependencies"])
    assert not core & {"dask", "distributed", "pyarrow", "dash"}          # the core install leaves them out
    for command, (extra, modules) in cli.EXTRAS.items():
        assert set(modules) <= _names(opt[extra]), (command, extra)
    assert opt["all"] == ["truckcab[studies,explore]"]
    assert opt["distributed"] == ["truckcab[studies]"] and "explore" in opt and "hosts" in opt    # the old names
    assert "truckcab[studies,explore,hosts,examples]" in opt["test"] and {"pytest", "build"} <= _names(opt["test"])
    # the notebook's `jupyter execute` (examples/README.md): nbclient brings the `jupyter execute` command
    assert {"nbclient", "nbformat", "ipykernel"} <= _names(opt["examples"])


def test_package_data_holds_the_c_sources_and_headers():
    globs = _pyproject()["tool"]["setuptools"]["package-data"]["fmu_src"]
    src = ROOT / "fmu_src"
    files = [p.relative_to(src).as_posix() for p in src.rglob("*") if p.suffix in (".c", ".h")]
    assert {"bridge_python.h", "bridge_python.c", "fmi2_bridge.c", "fmi3_bridge.c"} <= set(files)
    for f in files + ["model.md"]:
        assert any(fnmatch.fnmatch(f, g) for g in globs), f
    assert "native/*.c" in globs and "native/*.h" in globs
    assert (src / "model.md").read_text() == (ROOT / "docs" / "model.md").read_text()


# ---------------------------------------------------------------------------
# slow: the wheel in a fresh venv, outside the checkout
# ---------------------------------------------------------------------------

_SKIP = ("truckcab_out", "dist", "build", "*.egg-info", "__pycache__", ".git", ".pytest_cache", ".ruff_cache")


def _run(cmd, timeout=900, **kw):
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)
    assert r.returncode == 0, f"{cmd}: exit {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def _du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file() and not f.is_symlink())


def _files(path: Path) -> set:
    return {str(p.relative_to(path)) for p in path.rglob("*")}


@pytest.fixture(scope="module")
def installed():
    """The sdist and wheel of a copy of this checkout, the wheel in a plain venv; in a folder every
    user can read (pytest's tmp_path is private to root), removed afterwards."""
    if importlib.util.find_spec("build") is None:
        pytest.skip("the `build` package (the test extra) is not installed")
    root = Path(tempfile.mkdtemp(prefix="truckcab_pkg_"))
    root.chmod(0o755)
    try:
        src = root / "src"
        shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(*_SKIP))
        t0 = time.monotonic()
        _run(["nice", "-n", "10", sys.executable, "-m", "build", "--outdir", root / "wheels", src])
        build_s = time.monotonic() - t0
        wheel, = (root / "wheels").glob("truckcab-*.whl")
        sdist, = (root / "wheels").glob("truckcab-*.tar.gz")
        venv = root / "venv"
        _run([sys.executable, "-m", "venv", venv])
        t0 = time.monotonic()
        _run(["nice", "-n", "10", venv / "bin" / "python", "-m", "pip", "install", "-q", wheel])
        install_s = time.monotonic() - t0
        site, = (venv / "lib").glob("python3*/site-packages")
        print(f"\n[packaging] build {build_s:.0f} s; core install {install_s:.0f} s, {_du(venv) / 2**20:.0f} MB")
        yield SimpleNamespace(root=root, venv=venv, bin=venv / "bin", site=site, wheel=wheel, sdist=sdist)
    finally:
        for d, _, _ in os.walk(root):                  # read-only folders back to writable, then removed
            os.chmod(d, stat.S_IRWXU | stat.S_IRGRP | stat.S_IXGRP | stat.S_IROTH | stat.S_IXOTH)
        shutil.rmtree(root, ignore_errors=True)


_RO_MOUNT = 'mount --bind "$1" "$1" && mount -o remount,ro,bind "$1" "$1" && shift && exec "$@"'


def _read_only_runner(inst):
    """(prefix, uid): a command prefix under which site-packages cannot be written, and the uid the
    command runs as.  Not root: the permission bits (site-packages is chmod a-w) are enough.  Root
    ignores them, so: a private mount namespace with site-packages bound read-only (the kernel refuses
    root's writes there too), else the user nobody when it can run the venv's Python (here the
    interpreter may live under /root, closed to others), else root with the bits alone (the file
    lists before and after still show that nothing was written)."""
    if os.geteuid() != 0:
        return [], os.geteuid()
    mount = ["unshare", "--mount", "sh", "-c", _RO_MOUNT, "sh", str(inst.site)]
    probe = [*mount, "sh", "-c", f"! touch {inst.site}/.probe 2>/dev/null"]
    if shutil.which("unshare") and subprocess.run(probe, capture_output=True).returncode == 0:
        return mount, 0
    if shutil.which("runuser"):
        import pwd
        try:
            nobody = ["runuser", "-u", "nobody", "--"]
            if subprocess.run([*nobody, str(inst.bin / "python"), "-c", "pass"], capture_output=True).returncode == 0:
                return nobody, pwd.getpwnam("nobody").pw_uid
        except KeyError:
            pass
    return [], 0


def _env(inst, home: Path, **more) -> list:
    """`env -i` with PATH (the venv's scripts, then the system's: cc), HOME and nothing of the checkout."""
    env = {"PATH": f"{inst.bin}:/usr/local/bin:/usr/bin:/bin", "HOME": str(home), "LANG": "C.UTF-8", **more}
    return ["env", "-i", *(f"{k}={v}" for k, v in env.items())]


def _user_dir(path: Path, uid: int) -> Path:
    path.mkdir(parents=True)
    os.chown(path, uid, -1)
    return path


@pytest.mark.slow
def test_wheel_and_sdist_contents(installed):
    # pure Python: the FMUs are built on first use (their binaries record the Python that built them)
    assert installed.wheel.name == f"truckcab-{harness.__version__}-py3-none-any.whl"
    with zipfile.ZipFile(installed.wheel) as z:
        names = set(z.namelist())
    for f in ["fmu_src/bridge_python.h", "fmu_src/bridge_python.c", "fmu_src/fmi2_bridge.c", "fmu_src/fmi3_bridge.c",
              "fmu_src/model.md", "fmu_src/truckcab_model.py", "fmu_src/truckcab_gen.py", "harness/__main__.py", "harness/cli.py", "build_fmu.py"]:
        assert f in names, f
    assert not [n for n in names if n.endswith((".so", ".fmu")) or n.startswith(("tests/", "dist/", "docs/"))]
    with tarfile.open(installed.sdist) as t:
        snames = {n.split("/", 1)[1] for n in t.getnames() if "/" in n}
    assert {"pyproject.toml", "MANIFEST.in", "docs/model.md", "fmu_src/bridge_python.h", "fmu_src/model.md"} <= snames


@pytest.mark.slow
def test_fresh_venv_first_rides_at_once_with_site_packages_read_only(installed):
    for d, _, fs in os.walk(installed.site):          # site-packages read-only
        for f in [d, *(os.path.join(d, f) for f in fs)]:
            os.chmod(f, os.stat(f).st_mode & ~0o222)
    user, uid = _read_only_runner(installed)
    print(f"\n[packaging] read-only site-packages by: {user[:2] or 'the permission bits'}")
    home = _user_dir(installed.root / "home", uid)
    cache = home / ".cache" / "truckcab" / harness.__version__
    env = _env(installed, home)
    # the checkout is not importable: harness and fmu_src come from the venv
    r = _run([*env, installed.bin / "python", "-c", "import harness, fmu_src; print(harness.__file__); "
              "print(fmu_src.__file__)"], cwd=home)
    assert all(line.startswith(str(installed.site)) for line in r.stdout.split()), r.stdout
    for cmd in (["truckcab"], ["python", "-m", "harness"]):
        r = _run([*env, *cmd, "--version"], cwd=home)
        assert r.stdout.strip() == (f"truckcab {harness.__version__} (Python {sys.version.split()[0]}); builds FMI "
                                    f"2.0 and 3.0 co-simulation FMUs into {cache}"), r.stdout

    before = _files(installed.site)
    cwds = [_user_dir(installed.root / f"ride{i}", uid) for i in (1, 2)]
    procs = [subprocess.Popen([*user, *env, "truckcab", "ride", "--duration", "20", "--json"], cwd=c,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in cwds]
    outs = [p.communicate(timeout=900) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    built = [err for _, err in outs if f"building {cache / 'TruckCab.fmu'}" in err]
    assert len(built) == 1, [err[-500:] for _, err in outs]        # one process built, the other waited for it
    docs = [json.loads(out) for out, _ in outs]
    assert docs[0]["metrics"] == docs[1]["metrics"]               # the same FMU, road and seed
    assert _files(installed.site) == before                        # nothing written into site-packages
    for c in cwds:
        assert sorted(os.listdir(c)) == ["truckcab_out"]           # the ride's own output only
    for f in ["TruckCab.fmu", "RoadProfile.fmu", "CabController.fmu", "fmi3/TruckCab.fmu"]:
        assert (cache / f).is_file(), f
    assert not list(cache.rglob("*.part"))

    # analyze: the installed package computes what this checkout computes; the 20 s ride is near it
    r = _run([*env, "truckcab", "analyze", "--json", "--out", installed.root / "an"], cwd=home)
    got = json.loads(r.stdout)["metrics"]
    mine = _run([sys.executable, "-m", "harness.cli", "analyze", "--json", "--out", installed.root / "an0"],
                cwd=installed.root, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=300)
    want = json.loads(mine.stdout)["metrics"]
    assert got.keys() == want.keys()
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=1e-9), k
    ride = docs[0]["metrics"]
    for k in ("az_wk_rms", "ax_wd_rms", "defl_front_rms", "defl_rear_rms"):
        assert ride[k] == pytest.approx(got[k], rel=0.25), k        # 20 s of random road vs the stationary value

    # FMPy on the built FMUs: the whole truck rises with a 10 mm road step under every axle
    script = f"""
import json, numpy as np, fmpy
names = [f"road_z_{{i}}" for i in range(1, 5)]
t = np.array([0.0, 0.5, 0.5, 10.0])
sig = np.zeros(4, dtype=[("time", float)] + [(n, float) for n in names])
sig["time"] = t
for n in names:
    sig[n] = [0.0, 0.0, 0.01, 0.01]
out = {{}}
for f in ["{cache / 'TruckCab.fmu'}", "{cache / 'fmi3' / 'TruckCab.fmu'}"]:
    r = fmpy.simulate_fmu(f, stop_time=10.0, step_size=0.002, input=sig, output=["cab_z", "trailer_z", "seat_az"])
    out[f] = {{"cab_z": r["cab_z"].tolist(), "trailer_z": float(r["trailer_z"][-1]), "seat_az": float(r["seat_az"][-1]),
              "fmi": fmpy.read_model_description(f).fmiVersion}}
print(json.dumps(out))
"""
    r = _run([*user, *env, "python", "-c", script], cwd=home)
    res = list(json.loads(r.stdout.splitlines()[-1]).values())      # FMPy's warnings (road_v_* unset) come first
    assert [x["fmi"] for x in res] == ["2.0", "3.0"]
    for x in res:
        assert x["cab_z"][-1] == pytest.approx(0.01, abs=1e-6) and x["trailer_z"] == pytest.approx(0.01, abs=1e-6)
        assert abs(x["seat_az"]) < 1e-3 and max(x["cab_z"]) > 0.0105      # settled, after an overshoot
    assert res[0]["cab_z"] == pytest.approx(res[1]["cab_z"], abs=1e-12)      # FMI 2.0 and 3.0 agree


@pytest.mark.slow
def test_core_install_every_command_and_the_extras_lines(installed):
    home, work = installed.root / "home2", installed.root / "work2"
    home.mkdir()
    work.mkdir()
    env = _env(installed, home)
    out = installed.root / "out"
    for cmd, extra in (["sweep", "study.toml"], "studies"), (["explore"], "explore"):
        r = subprocess.run([*env, "truckcab", *cmd], capture_output=True, text=True, cwd=work, timeout=120)
        assert r.returncode == EXIT_USER, r.stderr
        line = _one_line_error(r.stderr, cmd[0])
        assert line.endswith(f'pip install "truckcab[{extra}]"') and r.stdout == ""
    for cmd in (["tradeoff", "--zeta", "0.2:0.6:3", "--ratios", "5", "--json", "--out", out / "t"],
                ["optimize", "--json"], ["modes", "--json"], ["reproduce", "--quick", "--json", "--out", out / "r"],
                ["nonlinear", "--duration", "11", "--json"]):
        r = _run([*env, "truckcab", "-q", *cmd], cwd=work)
        assert json.loads(r.stdout)["command"] == cmd[0]
    assert os.listdir(work) == []                                   # nothing in the current folder unasked
    assert (home / ".cache" / "truckcab" / harness.__version__ / "TruckCab.fmu").is_file()    # nonlinear's FMU

    # the plain .fmu files for another tool
    dest = installed.root / "fmus"
    _run([*env, "truckcab", "build", "--dest", dest, "--no-reference"], cwd=home)
    for sub, version in [("", "2.0"), ("fmi3/", "3.0")]:
        for name in ("TruckCab.fmu", "RoadProfile.fmu", "CabController.fmu"):
            f = sub + name
            with zipfile.ZipFile(dest / f) as z:
                assert f'fmiVersion="{version}"' in z.read("modelDescription.xml").decode(), f

    # no compiler on PATH (the venv's scripts only): one line, exit 2, no cache folder made
    bare = ["env", "-i", f"PATH={installed.bin}", f"HOME={home}", f"XDG_CACHE_HOME={installed.root / 'cache3'}"]
    r = subprocess.run([*bare, "truckcab", "ride", "--duration", "20"], capture_output=True, text=True, cwd=home,
                       timeout=300)
    assert r.returncode == EXIT_USER
    line = _one_line_error(r.stderr, "ride")
    assert "no C compiler (cc or gcc) found" in line and "apt-get install gcc" in line
    assert not (installed.root / "cache3").exists()
