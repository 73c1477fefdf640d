"""The model's matrices and integrators against independent truths."""

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from fmu_src import truckcab_model as tm

DAMPERS = ["c1", "c2", "c3", "c4", "ct1", "ct2", "ct3", "ct4", "c5", "c6"]
UNDAMPED = {k: 0.0 for k in DAMPERS}
# docs/model.md, "Modes of the baseline" (the check values): undamped natural frequencies of the default conventional mount, Hz
CHECK_HZ = [1.142, 1.326, 1.742, 2.272, 3.594, 8.800, 8.921, 9.180, 9.248]


@pytest.mark.parametrize("suspension", tm.SUSPENSION_TYPES)
def test_mass_matrix_spd_and_stiffness_symmetric(suspension):
    m = tm.build_model(suspension=suspension)
    assert np.allclose(m.M, m.M.T, rtol=0, atol=1e-9 * np.abs(m.M).max())
    assert np.all(np.linalg.eigvalsh(m.M) > 0)
    assert np.allclose(m.K, m.K.T, atol=1e-9 * np.abs(m.K).max())
    assert np.allclose(m.K_total, m.K_total.T, atol=1e-9 * np.abs(m.K).max())
    assert np.all(np.linalg.eigvalsh(m.K_total) > 0)          # statically stable
    assert np.all(np.linalg.eigvals(m.A).real < 0)             # dynamically stable with damping


def test_mass_matrix_from_kinetic_energy_by_hand():
    """Spot entries against hand-derived kinetic energy terms."""
    p = tm.DEFAULTS
    m = tm.build_model()
    i = {c: k for k, c in enumerate(tm.COORDINATES)}
    # trailer pitch: I_s + m_s (b4^2 + h2^2) (heave and fore-aft of its CG about the king pin)
    assert m.M[i["th_s"], i["th_s"]] == pytest.approx(p["I_s"] + p["m_s"] * (p["b4"] ** 2 + p["h2"] ** 2))
    # cab pitch: I_c + m_c h3^2 (its CG swings fore-aft about the mount plane)
    assert m.M[i["th_c"], i["th_c"]] == pytest.approx(p["I_c"] + p["m_c"] * p["h3"] ** 2)
    # tractor heave carries the trailer through the king pin
    assert m.M[i["z_t"], i["z_t"]] == pytest.approx(p["m_t"] + p["m_s"])
    assert m.M[i["z_1"], i["z_1"]] == pytest.approx(p["m1"])


def test_stiffness_matrix_by_hand():
    """Entries of K (conventional mount springs included) derived by hand from the geometry."""
    p = tm.DEFAULTS
    K = tm.build_model().K_total
    i = {c: k for k, c in enumerate(tm.COORDINATES)}
    ks = p["k1"] + p["k2"] + p["k3"] + p["k4"]
    assert K[i["z_t"], i["z_t"]] == pytest.approx(ks + p["k5"] + p["k6"])
    assert K[i["z_c"], i["z_c"]] == pytest.approx(p["k5"] + p["k6"])
    assert K[i["z_c"], i["z_t"]] == pytest.approx(-(p["k5"] + p["k6"]))
    assert K[i["th_c"], i["th_c"]] == pytest.approx(p["k5"] * p["b6"] ** 2 + p["k6"] * p["b7"] ** 2)
    a3, a4 = p["b4"] + p["b3"], p["b4"] + p["b3"] + p["b9"]        # trailer axles behind the king pin
    assert K[i["th_s"], i["th_s"]] == pytest.approx(p["k3"] * a3 ** 2 + p["k4"] * a4 ** 2)
    assert K[i["z_1"], i["z_1"]] == pytest.approx(p["k1"] + p["kt1"])
    assert K[i["z_4"], i["th_s"]] == pytest.approx(-p["k4"] * -a4)
    assert K[i["z_1"], i["z_2"]] == 0.0


@pytest.mark.parametrize("suspension", tm.SUSPENSION_TYPES)
def test_uniform_static_lift_is_pure_translation(suspension):
    m = tm.build_model(suspension=suspension)
    lift = 0.01
    x = np.linalg.solve(m.A, -m.Bz @ (lift * np.ones(4)))
    y = m.outputs(x, lift * np.ones(4), np.zeros(4), np.zeros(2))
    get = dict(zip(m.output_names, y))
    for name in ["cab_z", "tractor_z", "trailer_z", "axle_z_1", "axle_z_2", "axle_z_3", "axle_z_4"]:
        assert get[name] == pytest.approx(lift, rel=1e-10)
    for name in ["cab_pitch", "tractor_pitch", "trailer_pitch", "cab_defl_front", "cab_defl_rear",
                 "tire_force_1", "mount_force_front", "cab_x", "trailer_x"]:
        assert abs(get[name]) < 1e-10
    assert np.allclose(x[tm.N_Q:2 * tm.N_Q], 0.0)


def test_undamped_frequencies_match_model_md_check_values():
    """7 of 9 to the printed digit; cab bounce and tractor rear axle hop are
    1.7415 and 8.9205 here (the check prints 1.742 and 8.921): within one unit
    of the last digit.  docs/model.md records the search for the difference."""
    f = [md.frequency_hz for md in tm.undamped_modes(tm.build_model(UNDAMPED))]
    assert np.max(np.abs(np.array(f) - CHECK_HZ)) < 6e-4
    exact = [round(a, 3) == b for a, b in zip(f, CHECK_HZ)]
    assert sum(exact) >= 7


def test_undamped_modes_equal_state_space_poles():
    m = tm.build_model(UNDAMPED)
    lam = np.linalg.eigvals(m.A)
    assert np.max(np.abs(lam.real)) < 1e-8
    w = np.sort(np.abs(lam.imag[lam.imag > 0])) / (2 * np.pi)
    assert np.allclose(w, [md.frequency_hz for md in tm.undamped_modes(m)], rtol=1e-9)


def test_mode_labels():
    labels = [md.label for md in tm.undamped_modes(tm.build_model(UNDAMPED))]
    assert labels[:5] == ["cab pitch", "trailer bounce", "cab bounce", "trailer pitch", "tractor pitch"]
    assert labels[5] == "front axle hop"


def test_energy_constant_undamped_unforced_100s():
    m = tm.build_model(UNDAMPED)
    phi, _ = tm.step_matrices(m, 0.001)
    x = np.zeros(m.n_states)
    x[:tm.N_Q] = [0.01, 0.005, 0.02, -0.003, 0.001, 0.004, -0.002, 0.003, 0.001]
    e0 = m.energy(x)
    worst = 0.0
    for _ in range(100):                        # 100 s in 1 s blocks of 1 ms steps
        x = np.linalg.matrix_power(phi, 1000) @ x
        worst = max(worst, abs(m.energy(x) / e0 - 1))
    assert worst < 1e-6


def test_energy_is_not_conserved_with_damping():
    """The energy test above can fail: with damping energy decays."""
    m = tm.build_model()
    phi, _ = tm.step_matrices(m, 0.01)
    x = np.zeros(m.n_states); x[0] = 0.01
    e0 = m.energy(x)
    assert m.energy(np.linalg.matrix_power(phi, 500) @ x) < 0.01 * e0


@pytest.mark.parametrize("suspension", tm.SUSPENSION_TYPES)
def test_step_matrices_exact_for_linear_road(suspension):
    """Phi/Gamma against scipy's DOP853 on x' = A x + Bz (u0 + v0 s) + Bv v0 + Bf f0."""
    m = tm.build_model(suspension=suspension)
    rng = np.random.default_rng(1)
    x0 = rng.normal(size=m.n_states) * 1e-3
    u0, v0, f0 = rng.normal(size=4) * 0.01, rng.normal(size=4) * 0.1, rng.normal(size=2) * 100
    h = 0.013
    phi, gamma = tm.step_matrices(m, h)
    x1 = phi @ x0 + gamma @ np.r_[u0, v0, f0]
    sol = scipy.integrate.solve_ivp(lambda s, x: m.derivative(x, u0 + v0 * s, v0, f0), (0, h), x0,
                                    method="DOP853", rtol=1e-12, atol=1e-15)
    assert np.allclose(x1, sol.y[:, -1], rtol=1e-8, atol=1e-12 * np.abs(sol.y).max())


def test_frequency_response_equals_second_order_form():
    """State-space eq. (4) against (K - w^2 M + i w C) q = (Ku + i w Cu) e, built independently."""
    m = tm.build_model()
    p = m.params
    f = np.array([0.3, 1.1, 2.7, 8.9, 25.0])
    H = tm.frequency_response(m, f, ["cab_z", "cab_defl_front", "seat_az"])
    D = m.mount_rows
    K = m.K + D.T @ np.diag([p["k5"], p["k6"]]) @ D
    C = m.C + D.T @ np.diag([p["c5"], p["c6"]]) @ D
    tau = tm.axle_delays(p)
    for k, fk in enumerate(f):
        w = 2 * np.pi * fk
        e = np.exp(-1j * w * tau)
        q = np.linalg.solve(K - w ** 2 * m.M + 1j * w * C, (m.Ku + 1j * w * m.Cu) @ e)
        assert H[0, k] == pytest.approx(q[0], rel=1e-9)
        assert H[1, k] == pytest.approx(D[0] @ q, rel=1e-9)
        seat = m.bodies["cab"].point_z(p["seat_x"])
        assert H[2, k] == pytest.approx(-w ** 2 * (seat @ q), rel=1e-9)


@pytest.mark.parametrize("suspension", ["eic", "ecd"])
def test_stiff_series_spring_tends_to_conventional(suspension):
    f = np.array([0.5, 1.5, 3.0, 10.0])
    conv = tm.frequency_response(tm.build_model(), f, ["seat_az", "cab_defl_front"])
    stiff = tm.frequency_response(tm.build_model({"k55": 1e11, "k66": 1e11}, suspension), f,
                                  ["seat_az", "cab_defl_front"])
    assert np.allclose(stiff, conv, rtol=1e-4)
    soft = tm.frequency_response(tm.build_model({"k55": 1e5, "k66": 1e5}, suspension), f, ["seat_az"])
    assert not np.allclose(soft[0], conv[0], rtol=1e-2)


def test_eic_series_spring_static_stiffness():
    """EIC statically is k ks/(k + ks) in series; ECD statically is k."""
    for sus, expect in [("eic", lambda k, ks: k * ks / (k + ks)), ("ecd", lambda k, ks: k)]:
        m = tm.build_model(suspension=sus)
        f = np.array([100.0, 0.0])
        x = np.linalg.solve(m.A, -m.Bf @ f)
        y = m.mount_rows @ x[:tm.N_Q]
        F = (m.mount_F @ x)[0]
        # the passive mount carries the actuator force statically
        assert F == pytest.approx(100.0, rel=1e-9)
        assert F / y[0] == pytest.approx(expect(m.params["k5"], m.params["k55"]), rel=1e-9)


@pytest.mark.slow
def test_nonlinear_rk4_accuracy():
    """RK4 with 1 ms substeps against DOP853 at rtol 1e-12 over 2 s of road."""
    m = tm.build_model({"kc5": 2e9, "kc6": 1e9, "kq5": 5e6, "cn5": 4e4, "cn6": 2e4})
    assert m.nonlinear
    x = np.zeros(m.n_states); x[0] = 0.02; x[tm.N_Q + 1] = 0.05
    u0 = np.array([0.01, 0.0, -0.01, 0.005]); v0 = np.array([0.1, -0.05, 0.02, 0.0]); f0 = np.zeros(2)
    h = 0.01
    xr = x.copy()
    for _ in range(200):
        xr = tm.rk4_step(m, xr, u0, v0, f0, h, tm.rk4_substeps(m, h))
    sol = scipy.integrate.solve_ivp(lambda s, xx: m.derivative(xx, u0 + v0 * (s % h), v0, f0),
                                    (0, 2.0), x, method="DOP853", rtol=1e-12, atol=1e-14,
                                    t_eval=[2.0], max_step=h / 4)
    ref = sol.y[:, -1]
    assert np.max(np.abs(xr - ref)) < 1e-6 * np.max(np.abs(ref))


def test_parameter_errors_name_the_parameter_and_range():
    with pytest.raises(tm.ParameterError, match=r"m_c = -1.0 kg is out of range: must be >= 50 and <= 5000"):
        tm.build_model({"m_c": -1.0})
    with pytest.raises(tm.ParameterError, match="c5"):
        tm.build_model({"c5": 0.0}, "eic")
    with pytest.raises(tm.ParameterError, match="suspension"):
        tm.build_model(suspension="airbag")
    with pytest.raises(tm.ParameterError, match="k5 = 0"):
        tm.build_model({"k5": 0.0})
    tm.build_model({"k5": 0.0, "kc5": 1e9})        # linear-cube with k_l = 0 is allowed (Table 4)
