"""Class 1 of issue 11: bounded work.

Memory does not grow with the duration beyond the output arrays: the road is made and fed in
chunks, the ISO weighting filters run in chunks at their >= 4 kHz internal rate, Welch and
MTVV in pieces.  What would not fit is refused up front with one line (how much, what to change).
Peak memory is measured with resource.getrusage in a child process."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from harness import iso2631 as iso
from harness import resources
from harness import simulate as sim
from harness.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _child(code: str, tmp_path, timeout=300):
    """Run python code in a fresh process; returns (its stdout, its peak RSS in MB)."""
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "TMPDIR": str(tmp_path), "HOME": str(tmp_path)}
    wrapper = textwrap.dedent(f"""
        import resource, subprocess, sys
        run = subprocess.run([sys.executable, "-c", {code!r}], capture_output=True, text=True)
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        sys.stdout.write(run.stdout)
        sys.stderr.write(run.stderr)
        print("PEAK_MB", peak)
        sys.exit(run.returncode)
    """)
    run = subprocess.run([sys.executable, "-c", wrapper], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=timeout)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    return "\n".join(lines[:-1]), float(lines[-1].split()[1])


@pytest.mark.slow
def test_a_long_ride_stays_within_a_few_hundred_mb(tmp_path, fmu_path):
    """20000 s of road at a 1 s step: the old code weighted all of it at 4 kHz in one piece
    (8e7 samples; measured 3.9 GB peak for 40000 s, so ~2 GB here plus the second weighting);
    now the whole `truckcab ride` peaks at a few hundred MB, within its own estimate."""
    duration, step = 2e4, 1.0
    spec = f"sweep:amplitude=0.05,f0=0.01,f1=0.1,length={80 / 3.6 * duration:.0f}"
    code = (f"import sys; from harness.cli import main; sys.exit(main(['ride', '--road', '{spec}', "
            f"'--duration', '{duration}', '--step', '{step}', '--json', '--out', 'o', '--fmu', '{fmu_path}']))")
    out, peak = _child(code, tmp_path)
    doc = json.loads(out)
    assert doc["metrics"]["defl_front_rms"] > 0 and doc["inputs"]["duration"] == duration
    rows = int(duration / step) + 1
    assert np.loadtxt(tmp_path / "o" / "ride.csv", delimiter=",", skiprows=1).shape == (rows, 9)
    old_need_mb = duration * iso.MIN_FILTER_RATE * 8 * 3 / 1e6       # >= 3 arrays at 4 kHz at once
    assert old_need_mb > 1900
    assert peak < 450, peak
    assert peak * 1e6 < sim.memory_needed(rows)


@pytest.mark.slow
def test_random_road_beyond_17000_s_uses_the_fft_and_bounded_memory(tmp_path):
    """np.allclose(diff(t), dt, atol=1e-12) turned False beyond ~17000 s and sent the road to the
    O(n x 256) cosine sum (13 GB here).  The grid check is now relative to the step."""
    code = textwrap.dedent("""
        import numpy as np
        from fmu_src import truckcab_model as tm
        from harness.road import _cos_sum
        from harness.road import road_from_spec
        v, dt, n = 80 / 3.6, 0.012, 1_666_668          # 20000 s
        road = road_from_spec("paper", v, seed=3)
        pos = tm.axle_positions(tm.DEFAULTS)
        t = dt * np.arange(n)
        z, zr = road.axle_inputs(v, t, pos)
        # the exact sum of cosines at a few instants, front and last axle
        nn, a, p = road.components(road._length)
        for k in (0, 777, n // 2, n - 1):
            for j in (0, 3):
                x = np.array([v * t[k] - pos[j]])
                assert abs(_cos_sum(x, nn, a, p, False)[0] - z[k, j]) < 1e-9
                assert abs(v * _cos_sum(x, nn, a, p, True)[0] - zr[k, j]) < 1e-7
        print(float(np.std(z[:, 0])))
    """)
    out, peak = _child(code, tmp_path)
    assert 0.001 < float(out) < 0.1                    # an rms road elevation of mm to cm
    # outputs 2 x 1.67e6 x 4 x 8 B = 107 MB; the old fallback's first chunk alone was 13.6 GB
    assert peak < 600, peak


@pytest.mark.parametrize("fs, n", [(1000.0, 300_001), (100.0, 70_000), (5.0, 2_000), (4000.0, 10_000)])
def test_chunked_weighting_equals_the_one_piece_filter(fs, n):
    a = np.random.default_rng(int(fs)).normal(size=n)
    up = max(1, int(np.ceil(iso.MIN_FILTER_RATE / fs)))
    sos = iso.weighting_sos("Wk", fs * up)
    ref = scipy.signal.sosfilt(sos, scipy.signal.resample_poly(a, up, 1))[::up] if up > 1 else \
        scipy.signal.sosfilt(sos, a)
    assert np.max(np.abs(iso.weight_signal(a, fs, "Wk") - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_chunked_welch_and_mtvv_equal_scipy_and_the_running_rms():
    a = np.random.default_rng(5).normal(size=3_000_123)
    f, p = scipy.signal.welch(a, fs=1000.0, nperseg=10000, detrend="constant")
    f2, p2 = iso.acceleration_psd(a, 1000.0, resolution=0.1)          # 599 segments: several groups
    assert np.array_equal(f, f2) and np.allclose(p2, p, rtol=1e-12, atol=0)
    b = a[:200_000] * np.linspace(0, 3, 200_000)
    assert iso.mtvv(b, 1000.0) == pytest.approx(iso.running_rms(b, 1000.0)[999:].max(), rel=1e-12)


@pytest.mark.parametrize("argv, fake_gb", [
    (["--duration", "1e6"], None),                                     # 1e9 steps: ~300 GB
    (["--duration", "10", "--step", "1e-7"], 20.0),                    # 1e8 steps: ~30 GB
    (["--duration", "20000"], 2.0),                                    # fits 24 GB, not 2 GB
])
def test_runs_that_would_not_fit_are_refused_up_front(capsys, monkeypatch, tmp_path, argv, fake_gb):
    if fake_gb is not None:
        monkeypatch.setattr(resources, "available_memory", lambda: fake_gb * 1e9)
    code = main(["ride", *argv, "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "GB of memory" in err and "shorten --duration or use a larger --step" in err
    need = float(err.split("needs about ")[1].split()[0])
    assert need * 1e9 == pytest.approx(sim.memory_needed(sim.run_steps(*map(float, (
        dict(zip(argv[::2], argv[1::2])).get("--duration"), dict(zip(argv[::2], argv[1::2])).get("--step", "0.001"))))),
        rel=1e-2)
    assert not (tmp_path / "o").exists()


def test_the_estimate_scales_with_the_steps():
    assert sim.memory_needed(2_000_001) - sim.memory_needed(1_000_001) == pytest.approx(
        1e6 * (sim.BYTES_PER_STEP_FIXED + 4 * sim.BYTES_PER_OUTPUT))


# ---------------------------------------------------------------------------
# issue 17, class 5: special files, sizes before content, every input in the estimate, counts
# ---------------------------------------------------------------------------


@pytest.fixture
def fifo(tmp_path):
    import os
    p = tmp_path / "pipe"
    os.mkfifo(p)
    return p


def test_a_fifo_or_a_device_is_refused_without_being_opened(capsys, tmp_path, fifo):
    from harness.sweep.study import StudyError, load_study
    assert main(["ride", "--road", f"csv:{fifo}", "--duration", "3"]) == 2
    assert f"--road csv:{fifo}: road CSV {fifo} is a FIFO: give a regular file" in capsys.readouterr().err
    assert main(["ride", "--road", "csv:/dev/zero", "--duration", "3"]) == 2
    assert "road CSV /dev/zero is a device" in capsys.readouterr().err
    with pytest.raises(StudyError, match="is a FIFO"):
        load_study(fifo)
    study = tmp_path / "s.toml"
    study.write_text(f'name = "f"\nmethod = "time"\nduration = 3.0\nroads = ["csv:{fifo}"]\n')
    with pytest.raises(StudyError, match="roads.*is a FIFO"):
        load_study(study)
    assert main(["ride", "--road", "bump:at=10", "--duration", "3", "--fmu", str(fifo)]) == 2
    assert f"FMU {fifo} is a FIFO" in capsys.readouterr().err


def test_a_csv_profile_counts_in_the_memory_estimate_before_it_is_read(capsys, tmp_path, monkeypatch):
    from harness.road import CSV_BLOCK_BYTES, CSV_BYTES_PER_ROW, spec_input_bytes
    p = tmp_path / "long.csv"
    p.write_text("".join(f"{k * 0.01:.2f},{0.001 * (k % 7)}\n" for k in range(20000)))
    assert spec_input_bytes(f"csv:{p}") == 20000 * CSV_BYTES_PER_ROW + CSV_BLOCK_BYTES
    read = []
    import harness.road
    monkeypatch.setattr(harness.road.MeasuredRoad, "from_csv", classmethod(lambda cls, path: read.append(path)))
    monkeypatch.setattr(resources, "available_memory", lambda: sim.BASE_BYTES + 1e6)   # 1 MB beyond the base
    assert main(["ride", "--road", f"csv:{p}", "--duration", "3"]) == 2
    err = capsys.readouterr().err
    assert f"--road csv:{p} needs about" in err and "GB of memory to read" in err and not read


def test_the_cgroup_limit_is_the_memory_available(tmp_path):
    proc = tmp_path / "cgroup"
    fs = tmp_path / "fs"
    (fs / "box" / "run").mkdir(parents=True)
    proc.write_text("0::/box/run\n")
    (fs / "box" / "memory.max").write_text(str(350 << 20))        # the container's limit, one level up
    (fs / "box" / "memory.current").write_text(str(100 << 20))
    (fs / "box" / "run" / "memory.max").write_text("max")
    (fs / "box" / "run" / "memory.current").write_text(str(90 << 20))
    assert sim.cgroup_memory_left(str(proc), str(fs)) == 250 << 20
    v1 = tmp_path / "cgroup1"
    v1.write_text("4:memory:/docker/abc\n1:cpu:/\n")
    (fs / "memory" / "docker" / "abc").mkdir(parents=True)
    (fs / "memory" / "docker" / "abc" / "memory.limit_in_bytes").write_text(str(1 << 30))
    (fs / "memory" / "docker" / "abc" / "memory.usage_in_bytes").write_text(str(1 << 28))
    assert sim.cgroup_memory_left(str(v1), str(fs)) == (1 << 30) - (1 << 28)
    assert sim.cgroup_memory_left(str(tmp_path / "none"), str(fs)) == float("inf")


def test_a_run_that_does_not_fit_the_cgroup_is_refused_up_front(capsys, monkeypatch):
    monkeypatch.setattr(resources, "cgroup_memory_left", lambda: 350e6)
    assert main(["ride", "--road", "bump:at=10", "--duration", "3000", "--step", "0.001"]) == 2
    err = capsys.readouterr().err
    assert "GB of memory" in err and "0.35 GB are available" in err


@pytest.mark.parametrize("extra, words", [
    ('seeds = { range = [0, 2000000] }\nmethod = "time"\nduration = 3.0\n', "2000000 seeds: at most 100000"),
    ('method = "frequency"\n[parameters]\nk5 = { grid = [1e4, 1e5, 1000000000] }\n', "count = 1000000000"),
    ('method = "frequency"\n[parameters]\nk5 = { grid = [1e4, 1e5, 1000] }\nk6 = { grid = [1e4, 1e5, 1000] }\n',
     "the study has 1000000 cases"),
    ('method = "frequency"\n[sample]\nn = 100000000\nbounds = { k5 = [1e4, 1e5] }\n', "sample.n"),
])
def test_case_counts_are_refused_before_any_case_is_built(tmp_path, extra, words):
    import time
    from harness.sweep.study import StudyError, load_study
    p = tmp_path / "s.toml"
    p.write_text('name = "n"\n' + extra)
    t0 = time.perf_counter()
    with pytest.raises(StudyError, match=words):
        load_study(p)
    assert time.perf_counter() - t0 < 5.0


def test_workers_are_bounded_by_the_machine(capsys, tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('name = "w"\nmethod = "frequency"\n')
    top = sim.max_workers()
    assert 1 <= top <= 4 * sim.usable_cpus()
    for n in ("10000", "0", str(top + 1)):
        assert main(["sweep", str(p), "--workers", n]) == 2
        err = capsys.readouterr().err
        assert f"--workers {n}: must be >= 1 and <= {top}" in err and err.count("\n") == 1, err
