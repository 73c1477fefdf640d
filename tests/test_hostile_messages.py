"""Class 6 of issue 11: every bad option is refused before any work, by name and allowed
range: exit 2, exactly one line on stderr, nothing on stdout, no warnings."""
import subprocess
import sys
from pathlib import Path

import pytest

from harness.cli import main

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    (["ride", "--seed=-1"], "--seed -1: must be an integer >= 0"),
    (["ride", "--seed", "1.5"], "--seed 1.5: not an integer"),
    (["ride", "--settle", "nan"], "--settle nan: must be a number >= 0"),
    (["ride", "--settle", "-1"], "--settle -1: must be a number >= 0"),
    (["ride", "--duration", "0"], "--duration 0: must be a number > 0"),
    (["ride", "--duration", "inf"], "--duration inf: must be a number > 0"),
    (["ride", "--step", "0"], "--step 0: must be a number > 0"),
    (["ride", "--step", "-0.001"], "--step -0.001: must be a number > 0"),
    (["ride", "--speed-kmh", "nan"], "--speed-kmh nan: must be a number >= 1.8 and <= 180"),
    (["ride", "--speed-kmh", "1000"], "--speed-kmh 1000: must be a number >= 1.8 and <= 180"),
    (["ride", "--set", "k5=nan"], "k5 = nan N/m is out of range"),
    (["ride", "--set", "speed=10"], "--speed-kmh, not --set speed"),
    (["ride", "--suspension", "airbag"], "--suspension invalid choice: 'airbag'"),
    (["ride", "--duration", "5", "--settle", "5"], "--settle 5: must be shorter than --duration 5"),
    (["analyze", "--seed", "x"], "--seed x: not an integer"),
    (["tradeoff", "--ratios", "inf"], "--ratios 'inf': stiffness ratios k_s/k must be > 0"),
    (["tradeoff", "--ratios", "2,nan"], "--ratios '2,nan'"),
    (["tradeoff", "--ratios", "-2"], "--ratios '-2'"),
    (["tradeoff", "--zeta", "0:0.8:8"], "--zeta '0:0.8:8': damping ratios lo < hi, each > 0"),
    (["tradeoff", "--zeta", "0.1:0.8:1"], "count 2..1000"),
    (["tradeoff", "--zeta", "0.1:inf:5"], "--zeta '0.1:inf:5'"),
    (["tradeoff", "--road-psd", "bump"], "--road-psd 'bump': use paper or iso8608:A..H"),
    (["optimize", "--rho", "-1"], "--rho -1: must be a number >= 0"),
    (["optimize", "--rho", "nan"], "--rho nan: must be a number >= 0"),
    (["optimize", "--set", "k5=1e9"], "--set k5=1e+09: a start point of the search must lie in its box"),
    (["nonlinear", "--duration", "5"], "--duration 5: must be a number > 10"),
    (["nonlinear", "--step", "0.1"], "--step 0.1: must be a number > 0 and <= 0.0125"),
]


@pytest.mark.parametrize("argv, words", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_option_one_line_exit_2_nothing_on_stdout(capsys, argv, words):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith("truckcab ") and ": error: " in err
    assert words in err, err


def test_duration_zero_does_not_blame_settle(capsys):
    for argv in (["ride", "--duration", "0"], ["ride", "--duration", "3"], ["ride", "--duration", "0.5", "--step", "0.1"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "--duration" in err and "--settle " not in err.split("give")[0], err


@pytest.mark.parametrize("argv", [["tradeoff", "--ratios", "inf"], ["ride", "--settle", "nan"],
                                  ["optimize", "--rho", "inf"], ["ride", "--road", "bump:at=nan"]])
def test_no_warnings_on_stderr_in_a_fresh_process(tmp_path, argv):
    """In a subprocess with every warning shown (-W always): still exactly the one error line."""
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "TMPDIR": str(tmp_path), "HOME": str(tmp_path)}
    run = subprocess.run([sys.executable, "-W", "always", "-m", "harness.cli", *argv], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stdout == ""
    assert run.stderr.count("\n") == 1 and "Warning" not in run.stderr, run.stderr
    assert not list(tmp_path.iterdir())                    # no output folder, nothing in TMPDIR
