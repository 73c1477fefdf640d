"""The modal frequency response and the frequency-domain quadrature against independent truths:
the batched linear solve at every frequency, the second-order form for a defective A, and a
dense uniform grid with the trapezoid rule (how analyze worked before)."""
import numpy as np
import pytest

from fmu_src import truckcab_model as tm
from harness import frequency as fq
from harness import iso2631 as iso
from harness.road import ISO8608PSD, paper_psd, temporal_psd

F = np.linspace(0.1, 40, 997)


def rel_err(a, b):
    """Largest error of each output relative to that output's largest magnitude."""
    return float((np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)).max())


@pytest.mark.parametrize("suspension", tm.SUSPENSION_TYPES)
def test_modal_sum_equals_batched_solve(suspension):
    m = tm.build_model({"k5": 1.5e5, "c6": 4e3}, suspension)
    md = tm.modal_decomposition(m)
    assert md.ok and md.cond < 1e5
    assert rel_err(tm.frequency_response(m, F, method="modal"), tm.frequency_response(m, F, method="solve")) < 1e-8


def second_order_response(m, f, names):
    """H of displacement outputs from (K + i w C - w^2 M) q = (Ku + i w Cu) e, conventional mounts."""
    k = np.diag([m.params["k5"], m.params["k6"]])
    c = np.diag([m.params["c5"], m.params["c6"]])
    K = m.K + m.mount_rows.T @ k @ m.mount_rows
    C = m.C + m.mount_rows.T @ c @ m.mount_rows
    tau = tm.axle_delays(m.params)
    rows = np.array([m.Cy[m.output_index(nm), :tm.N_Q] for nm in names])
    out = []
    for fi in f:
        w = 2 * np.pi * fi
        e = np.exp(-1j * w * tau)
        q = np.linalg.solve(K + 1j * w * C - w * w * m.M, (m.Ku + 1j * w * m.Cu) @ e)
        out.append(rows @ q)
    return np.array(out).T


def test_defective_A_falls_back_to_the_solve():
    """A cab held by nonlinear springs only (k5 = k6 = 0, no dampers): its bounce and pitch
    are free in the linear model, a double pole at 0 with one eigenvector each (a Jordan
    block).  The modal sum is not usable; the fall-back gives the second-order form's answer."""
    m = tm.build_model({"k5": 0.0, "k6": 0.0, "c5": 0.0, "c6": 0.0, "kq5": 1e6, "kq6": 1e6})
    md = tm.modal_decomposition(m)
    assert not md.ok and md.cond > tm.MODAL_COND_LIMIT
    assert np.sum(np.abs(md.lam) < 1e-6) == 4
    names = ["tractor_z", "tractor_pitch", "trailer_pitch", "axle_z_2"]   # the cab is disconnected
    H = tm.frequency_response(m, F[::20], names)
    assert np.array_equal(H, tm.frequency_response(m, F[::20], names, method="solve"))
    assert rel_err(H, second_order_response(m, F[::20], names)) < 1e-9
    # analyze takes the same fall-back: a disconnected cab feels nothing, the mounts deflect
    got = fq.analyze({"k5": 0.0, "k6": 0.0, "c5": 0.0, "c6": 0.0, "kq5": 1e6, "kq6": 1e6})
    assert got["az_wk_rms"] == 0.0 and got["defl_front_rms"] > 0.005


def test_zero_damping_modal_sum_is_exact_off_the_poles():
    """No damper anywhere: every pole on the imaginary axis, distinct, so the modes are
    complete and the modal sum agrees with the solve (at frequencies off the poles)."""
    zero = {k: 0.0 for k in ("c1", "c2", "c3", "c4", "ct1", "ct2", "ct3", "ct4", "c5", "c6")}
    m = tm.build_model(zero)
    md = tm.modal_decomposition(m)
    assert np.abs(md.lam.real).max() < 1e-9 * np.abs(md.lam).max()
    assert md.ok
    poles = np.abs(md.lam.imag) / (2 * np.pi)
    f = F[np.min(np.abs(F[:, None] - poles[None]), axis=1) > 0.05]
    H = tm.frequency_response(m, f)
    assert rel_err(H, tm.frequency_response(m, f, method="solve")) < 1e-8
    names = ["cab_z", "trailer_pitch"]
    assert rel_err(tm.frequency_response(m, f, names), second_order_response(m, f, names)) < 1e-8


def dense_trapezoid_metrics(params, suspension, psd, n_per_hz=400):
    """The metrics as analyze computed them before: batched solve on a uniform grid,
    trapezoid rule (metrics_from_spectra)."""
    m = tm.build_model(params, suspension)
    f = np.linspace(0.1, 40, int(39.9 * n_per_hz) + 1)
    names = ["seat_az", "seat_ax", "cab_defl_front", "cab_defl_rear"]
    H = tm.frequency_response(m, f, names, method="solve")
    sq = temporal_psd(psd, f, m.params["speed"])
    return fq.metrics_from_spectra(fq.Spectra(f, {n: np.abs(H[i]) ** 2 * sq for i, n in enumerate(names)}, sq))


@pytest.mark.parametrize("params, suspension, psd", [
    ({}, "conventional", paper_psd),
    ({}, "ecd", paper_psd),
    ({"k5": 2e6, "k6": 2e6, "c5": 500.0, "c6": 500.0}, "conventional", paper_psd),   # sharp cab resonances
    ({"speed": 5.0}, "eic", paper_psd),                                              # long axle delays
    ({"k5": 3e4, "c5": 2e4}, "conventional", ISO8608PSD("D")),
])
def test_analyze_equals_the_dense_grid(params, suspension, psd):
    got = fq.analyze(params, suspension, psd)
    want = dense_trapezoid_metrics(params, suspension, psd)
    for k in fq.METRIC_KEYS:
        assert got[k] == pytest.approx(want[k], rel=2e-6), k


def test_uniform_grid_path_equals_metrics_from_spectra():
    m = tm.build_model({"c5": 7e3})
    want = fq.metrics_from_spectra(fq.output_spectra(m, n_per_hz=80))
    got = fq.analyze({"c5": 7e3}, n_per_hz=80)
    for k in fq.METRIC_KEYS:
        assert got[k] == pytest.approx(want[k], rel=1e-12)


def test_band_weights_reproduce_band_rms_from_psd():
    rng = np.random.default_rng(4)
    f = np.linspace(0.1, 40, 399)
    g = rng.uniform(0, 1, f.size)
    for lo, hi in [(0.1, 40.0), (0.1, 30.0), (0.37, 29.99), (2.0, 2.05), (0.0, 50.0), (5.0, 4.0)]:
        w = fq.band_weights(f, lo, hi)
        assert w @ g == pytest.approx(iso.band_rms_from_psd(f, g, lo, hi) ** 2, rel=1e-12, abs=1e-300)
