"""Class 4 of issue 11: SIGINT/SIGTERM during stepping, writing or plotting.

The real CLI runs in a child process.  A signal is delivered at a chosen moment (a hook in the
child sends it to itself from inside the FMU stepping loop, the CSV writer or the plotting),
or from outside while the FMU steps.  Every time: the one line "truckcab: interrupted", exit
130 (SIGINT) or 143 (SIGTERM), nothing on stdout, the output folder byte-identical to before
(the previous run's files and a file of the user's), nothing new beside it, and nothing left
in the temporary directory (the FMU's extraction folder included)."""
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

HOOK = r'''
import os, signal, sys
sig, moment, argv = getattr(signal, sys.argv[1]), sys.argv[2], sys.argv[3:]

def fire():
    os.kill(os.getpid(), sig)

def hook(owner, name, when=1):
    real = getattr(owner, name)
    calls = [0]
    def wrapper(*a, **k):
        calls[0] += 1
        if calls[0] == when:
            fire()
        return real(*a, **k)
    setattr(owner, name, wrapper)

if moment == "stepping":
    # the harness steps through the FMU's own C functions (harness.simulate._raw)
    import harness.simulate
    real_raw = harness.simulate._raw
    def counted_raw(fmu, name, *argtypes):
        fn = real_raw(fmu, name, *argtypes)
        if name != "fmi2DoStep":
            return fn
        calls = [0]
        def do_step(*a):
            calls[0] += 1
            if calls[0] == 1500:
                fire()
            return fn(*a)
        return do_step
    harness.simulate._raw = counted_raw
elif moment == "road":
    import harness.road
    hook(harness.road.Bump, "elevation", when=1)
elif moment == "writing":
    import numpy
    hook(numpy, "savetxt")
elif moment == "plotting":
    import harness.plots
    hook(harness.plots, "psd_with_boundaries")
elif moment == "json":
    import harness.output
    hook(harness.output, "atomic_write_text")
elif moment == "commit":
    import harness.output
    hook(harness.output.RunFolder, "commit")
from harness.cli import main
sys.exit(main(argv))
'''


def _env(tmp):
    home = tmp.parent / "home"          # matplotlib keeps its cache there, not in TMPDIR
    home.mkdir(exist_ok=True)
    tmp.mkdir(exist_ok=True)
    return {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "TMPDIR": str(tmp), "HOME": str(home)}


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def template(tmp_path_factory, fmu_path):
    """An output folder holding a previous run's files (made once) and a file of the user's."""
    base = tmp_path_factory.mktemp("signals")
    argv = ["ride", "--road", "bump:height=0.03,length=0.5,at=20", "--duration", "3", "--out", "out",
            "--fmu", str(fmu_path)]
    first = subprocess.run([sys.executable, "-m", "harness.cli", *argv], cwd=base, env=_env(base / "tmp0"),
                           capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    (base / "out" / "notes.txt").write_text("mine")
    return base / "out"


@pytest.fixture
def prepared(tmp_path, template, fmu_path):
    work, tmp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    shutil.copytree(template, work / "out")
    ride = ["ride", "--road", "bump:height=0.05,length=0.6,at=10", "--duration", "4", "--out", "out",
            "--fmu", str(fmu_path)]
    return work, tmp, ride


def _check_untouched(run, expect, work, tmp, before):
    assert run.returncode == expect, (run.returncode, run.stderr)
    assert run.stderr == "truckcab: interrupted\n"
    assert run.stdout == ""
    assert _snapshot(work / "out") == before
    assert sorted(p.name for p in work.iterdir()) == ["out"]       # no temporary run folder beside it
    assert list(tmp.iterdir()) == []                                # no FMU extraction folder


MOMENTS = [(m, "SIGINT", 130) for m in ("road", "stepping", "writing", "plotting", "json", "commit")] + \
    [(m, "SIGTERM", 143) for m in ("stepping", "writing")]


@pytest.mark.parametrize("moment, sig, expect", MOMENTS)
def test_signal_at_each_moment_leaves_everything_as_before(prepared, moment, sig, expect):
    work, tmp, ride = prepared
    before = _snapshot(work / "out")
    run = subprocess.run([sys.executable, "-c", HOOK, sig, moment, *ride], cwd=work, env=_env(tmp),
                         capture_output=True, text=True, timeout=300)
    _check_untouched(run, expect, work, tmp, before)


@pytest.mark.parametrize("sig, expect", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_from_outside_while_the_fmu_steps(prepared, sig, expect):
    """The signal arrives at an arbitrary instant of the stepping (often inside the FMU's own
    Python code, called from its C library): still one line, the right code, nothing left."""
    work, tmp, ride = prepared
    ride = [a if a != "4" else "120" for a in ride]                # long enough to be caught stepping
    before = _snapshot(work / "out")
    child = subprocess.Popen([sys.executable, "-m", "harness.cli", *ride], cwd=work, env=_env(tmp),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(1200):                                       # the FMU is extracted: it steps soon
            if any(tmp.iterdir()) or child.poll() is not None:
                break
            time.sleep(0.05)
        time.sleep(1.0)
        child.send_signal(sig)
        out, err = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
    _check_untouched(subprocess.CompletedProcess(child.args, child.returncode, out, err), expect, work, tmp,
                     before)
