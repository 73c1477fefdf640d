"""Road spectra, synthesis and events."""
import math

import numpy as np
import pytest
import scipy.signal

from fmu_src import truckcab_model as tm
from harness import road as rd

SPEED = 80 / 3.6
POS = tm.axle_positions(tm.DEFAULTS)


def test_paper_psd_two_slopes():
    n0 = 1 / (2 * math.pi)
    assert rd.paper_psd(n0) == pytest.approx(100e-6)
    assert rd.paper_psd(n0 / 2) == pytest.approx(100e-6 * 2 ** 2.0)
    assert rd.paper_psd(n0 * 2) == pytest.approx(100e-6 * 2 ** -1.5)


def test_iso8608_class_means():
    # ISO 8608 geometric means of Gd(n0 = 0.1 c/m), 1e-6 m^3 (limits at half and double)
    table = {"A": 16, "B": 64, "C": 256, "D": 1024, "E": 4096, "F": 16384, "G": 65536, "H": 262144}
    for cls, g in table.items():
        assert rd.iso8608_psd(0.1, cls) == pytest.approx(g * 1e-6)
        assert rd.iso8608_psd(0.2, cls) == pytest.approx(g * 1e-6 / 4)     # waviness 2
    with pytest.raises(rd.RoadError, match="road class 'Q' is unknown"):
        rd.iso8608_psd(0.1, "Q")


def test_temporal_psd_keeps_variance():
    n = np.linspace(0.01, 2.0, 200001)
    f = n * SPEED
    spatial = np.trapezoid(rd.paper_psd(n), n)
    temporal = np.trapezoid(rd.temporal_psd(rd.paper_psd, f, SPEED), f)
    assert temporal == pytest.approx(spatial, rel=1e-9)


def _band_power(f, p, lo, hi):
    m = (f >= lo) & (f < hi)
    return np.trapezoid(p[m], f[m])


@pytest.mark.parametrize("spec", ["paper", "iso8608:B", "iso8608:D"])
def test_synthesized_profile_psd_matches_target_per_band(spec):
    """Welch PSD of the synthesized front-axle road vs the target, one-third-octave bands 0.3-30 Hz."""
    dt, T = 0.002, 600.0
    t = np.arange(int(T / dt)) * dt
    road = rd.road_from_spec(spec, SPEED, seed=7)
    z, _ = road.axle_inputs(SPEED, t, POS)
    f, p = scipy.signal.welch(z[:, 0], fs=1 / dt, nperseg=2 ** 15)
    target = rd.temporal_psd(road.psd, f[1:], SPEED)
    centres = 10 ** (np.arange(-5, 15) / 10)          # 0.32 .. 25 Hz
    for fc in centres:
        lo, hi = fc * 2 ** (-1 / 6), fc * 2 ** (1 / 6)
        got = _band_power(f, p, lo, hi)
        want = _band_power(f[1:], target, lo, hi)
        assert got == pytest.approx(want, rel=0.10), fc


def test_synthesis_is_reproducible_and_seeded():
    t = np.arange(0, 20, 0.002)
    a, _ = rd.road_from_spec("paper", SPEED, seed=3).axle_inputs(SPEED, t, POS)
    b, _ = rd.road_from_spec("paper", SPEED, seed=3).axle_inputs(SPEED, t, POS)
    c, _ = rd.road_from_spec("paper", SPEED, seed=4).axle_inputs(SPEED, t, POS)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_axles_see_the_same_profile_delayed():
    dt = 0.002
    t = np.arange(0, 30, dt)
    road = rd.road_from_spec("paper", SPEED, seed=1)
    z, v = road.axle_inputs(SPEED, t, POS)
    for j, d in enumerate(POS):
        # the same series evaluated at x - d_j (independent direct sum of cosines)
        x = SPEED * t[:400] - d
        assert np.allclose(z[:400, j], road.elevation(x), rtol=0, atol=1e-12)
        assert np.allclose(v[:400, j], SPEED * road.slope(x), rtol=0, atol=1e-10)
    # rate is the time derivative of the elevation (spectral derivative: the record is periodic)
    f = np.fft.rfftfreq(t.size, dt)
    dz = np.fft.irfft(2j * np.pi * f * np.fft.rfft(z[:, 2]), n=t.size)
    assert np.max(np.abs(dz - v[:, 2])) < 1e-9 * np.abs(v[:, 2]).max()
    # a delay of a whole number of samples is an exact shift of the series
    speed = 25.0
    pos = [0.0, 3.65, 12.75, 13.9]
    dt2 = 0.05 / speed
    t2 = np.arange(0, 20, dt2)
    z2, _ = rd.road_from_spec("paper", speed, seed=2).axle_inputs(speed, t2, pos)
    m = int(round(12.75 / 0.05))
    assert np.allclose(z2[m:, 2], z2[:-m, 0], atol=1e-12)


def test_bump_pothole_step_sweep():
    b = rd.road_from_spec("bump:height=0.05,length=0.5,at=20", SPEED)
    assert b.elevation(np.array([19.9, 20.25, 20.6])) == pytest.approx([0.0, 0.05, 0.0])
    assert b.slope(np.array([20.125]))[0] == pytest.approx(0.05 / 2 * 2 * math.pi / 0.5)
    p = rd.road_from_spec("pothole:depth=0.04,length=0.6,at=10", SPEED)
    assert p.elevation(np.array([10.3]))[0] == pytest.approx(-0.04)
    s = rd.road_from_spec("step:height=0.02,at=5", SPEED)
    assert list(s.elevation(np.array([4.99, 5.0, 9.0]))) == [0.0, 0.02, 0.02]
    sw = rd.road_from_spec("sweep:amplitude=0.005,f0=0.5,f1=20,length=1000", SPEED)
    # instantaneous temporal frequency at the ends: d(phase)/dx * speed / 2 pi
    _, dph0 = sw._phase(np.array([0.0]))
    _, dph1 = sw._phase(np.array([1000.0]))
    assert dph0[0] * SPEED / (2 * math.pi) == pytest.approx(0.5)
    assert dph1[0] * SPEED / (2 * math.pi) == pytest.approx(20.0)


def test_measured_csv_profile(tmp_path):
    x = np.linspace(0, 100, 2001)
    z = 0.01 * np.sin(2 * np.pi * x / 10)
    path = tmp_path / "profile.csv"
    path.write_text("distance_m,elevation_m\n" + "\n".join(f"{a},{b}" for a, b in zip(x, z)))
    r = rd.road_from_spec(f"csv:{path}", SPEED)
    xq = np.linspace(1, 99, 777)
    assert np.allclose(r.elevation(xq), 0.01 * np.sin(2 * np.pi * xq / 10), atol=2e-6)
    assert np.allclose(r.slope(xq), 0.01 * 2 * np.pi / 10 * np.cos(2 * np.pi * xq / 10), atol=1e-4)
    assert r.elevation(np.array([-5.0, 200.0])) == pytest.approx([z[0], z[-1]])


def test_bad_arguments(tmp_path):
    with pytest.raises(rd.RoadError, match=r"speed = -3.0 m/s: must be > 0"):
        rd.road_from_spec("paper", -3.0)
    with pytest.raises(rd.RoadError, match="iso8608:A .. iso8608:H"):
        rd.road_from_spec("iso8608:K", SPEED)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(rd.RoadError, match="is empty"):
        rd.road_from_spec(f"csv:{empty}", SPEED)
    with pytest.raises(rd.UnreadableFile, match="does not exist"):
        rd.road_from_spec(f"csv:{tmp_path / 'nope.csv'}", SPEED)
    back = tmp_path / "back.csv"
    back.write_text("0,0\n2,0.01\n1,0.0\n")
    with pytest.raises(rd.RoadError, match="increase strictly"):
        rd.road_from_spec(f"csv:{back}", SPEED)
    with pytest.raises(rd.RoadError, match="unknown option"):
        rd.road_from_spec("bump:heigth=0.1", SPEED)
    with pytest.raises(rd.RoadError, match="is unknown"):
        rd.road_from_spec("cobbles", SPEED)
    with pytest.raises(rd.RoadError, match="Nyquist"):
        rd.road_from_spec("paper", SPEED).axle_inputs(SPEED, np.arange(0, 10, 0.02), POS)


def test_sparse_idft_equals_numpy_ifft():
    """The road synthesis' batched chirp-z inverse DFT over the occupied bins equals
    np.fft.ifft of the full spectrum (times its length), prime lengths included."""
    from harness.road import sparse_idft
    rng = np.random.default_rng(2)
    for nt, m0, M in [(180001, 7, 3000), (4001, 0, 1500), (1024, 3, 40), (97, 1, 47)]:
        c = rng.normal(size=(2, M)) + 1j * rng.normal(size=(2, M))
        full = np.zeros((2, nt), complex)
        full[:, m0:m0 + M] = c
        want = np.fft.ifft(full, axis=-1) * nt
        assert np.abs(sparse_idft(c, m0, nt) - want).max() <= 1e-12 * np.abs(want).max()
