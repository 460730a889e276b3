"""Identification recovers known parameters: the stacked regressor, the standard-parameter
map, OLS, WLS and the physically consistent SDP, on a planar arm, a prismatic arm and the
PUMA 560 (noise-free data from the inverse dynamics along a Fourier trajectory)."""

from __future__ import annotations

import numpy as np
import pytest
from arms import PLANAR_SLIDER
from identify_data import random_consistent_pi, random_reference

import servogen
from servogen.identify.consistency import mass_matrices, mass_matrix_check, pseudo_inertia_check
from servogen.identify.regressor import Batched, build_regression
from servogen.identify.solve import ols, sdp, solve, wls
from servogen.identify.standard import (
    phi_of_pi,
    pi_of_phi,
    pseudo_inertia_eigenvalues,
    pseudo_inertias,
    standard_layout,
)
from servogen.identify.synthetic import measure

REL = 1e-6


@pytest.fixture(scope="module")
def slider(tmp_path_factory):
    from servogen.model.generate import generate
    from servogen.robots import from_toml_text

    robot = from_toml_text(PLANAR_SLIDER)
    out = tmp_path_factory.mktemp("identify_slider") / robot.name
    generate(robot, out)
    return servogen.load(out)


def _models(slider):
    return {"a465_planar": servogen.load("a465_planar"), "slider2": slider, "puma560": servogen.load("puma560")}


def _problem(model, seed, friction=("viscous", "coulomb"), rate=100.0, noise_tau=0.0):
    rng = np.random.default_rng(seed)
    pi = random_consistent_pi(model, rng)
    ref = random_reference(model.n, rng)
    d = measure(model, ref, rate, pi, noise_tau=noise_tau, seed=seed)
    reg = build_regression(model, d["q"], d["qd"], d["qdd"], d["tau"], friction)
    fields = [nm[:-1] for nm in model.pi_names[: model.n_pi // model.n]]
    fc = pi.reshape(model.n, -1)[:, fields.index("fc")]
    x_true = np.concatenate([model.base_parameters(pi)[reg.keep], fc if "coulomb" in friction else []])
    return reg, pi, x_true, d


def _max_rel(x, x_true):
    return float(np.max(np.abs(x - x_true) / np.abs(x_true)))


def test_batched_regressor_is_the_per_sample_regressor():
    m = servogen.load("puma560")
    rng = np.random.default_rng(0)
    N = 20000                                     # more than one chunk, and a remainder
    q, qd, qdd = (rng.normal(size=(N, 6)) for _ in range(3))
    Y = Batched(m, "regressor")(q, qd, qdd)
    assert Y.shape == (N, 6, m.n_theta)
    for k in (0, 1, 16383, 16384, N - 1):
        np.testing.assert_allclose(Y[k], m.regressor(q[k], qd[k], qdd[k]), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["a465_planar", "pelican", "puma560"])
def test_base_map_is_exact_and_linear(name):
    m = servogen.load(name)
    L = standard_layout(m)
    phi = phi_of_pi(L, m.pi_nominal)
    np.testing.assert_allclose(L.B @ phi, m.theta_nominal, rtol=0, atol=1e-13)
    # a second, unrelated point: theta(pi) = B phi(pi) (B does not depend on the point)
    pi = random_consistent_pi(m, np.random.default_rng(3))
    np.testing.assert_allclose(L.B @ phi_of_pi(L, pi), m.base_parameters(pi), rtol=1e-12, atol=1e-13)
    per = m.n_pi // m.n
    back = pi_of_phi(L, phi_of_pi(L, pi), pi.reshape(m.n, per)[:, -1])
    np.testing.assert_allclose(back, pi, rtol=1e-12, atol=1e-14)


def test_pseudo_inertia_sees_the_puma_preset_violation():
    """The preset's link 3 breaks the triangle inequality (0.0125 + 0.066 < 0.086)."""
    m = servogen.load("puma560")
    L = standard_layout(m)
    phi = phi_of_pi(L, m.pi_nominal)
    assert pseudo_inertia_check(L, phi, 1e-9)["non_psd_links"] == [3]
    J = pseudo_inertias(L, phi)[2]
    Sigma_c = J[:3, :3] - np.outer(J[:3, 3], J[:3, 3]) / J[3, 3]    # second moments about the COM
    assert np.linalg.eigvalsh(Sigma_c)[0] == pytest.approx((0.0125 + 0.066 - 0.086) / 2, rel=1e-9)


@pytest.fixture(scope="module")
def ur5(tmp_path_factory):
    """The UR5 generated from example-robot-data's URDF (base_link to ee_link)."""
    from test_urdf import UR5, _erd

    from servogen.model.generate import generate
    from servogen.robots.urdf import load_urdf

    chain = load_urdf(_erd(UR5), base="base_link", tip="ee_link", name="ur5")
    out = tmp_path_factory.mktemp("identify_ur5") / "ur5"
    generate(chain, out)
    return servogen.load(out)


@pytest.mark.parametrize("name", ["a465_planar", "slider2", "puma560"])
def test_noise_free_ols_and_sdp_recover_every_base_parameter(name, slider):
    _check_noise_free_recovery(_models(slider)[name])


@pytest.mark.slow  # generating the UR5 takes 5-12 s
def test_noise_free_ols_and_sdp_recover_every_base_parameter_of_a_urdf_arm(ur5):
    """The same on an arm read from a URDF (a chain: joint frames from <origin>, inertials
    rotated into the link frames): every base parameter within 1e-6 relative."""
    assert ur5.manifest["description"].get("chain") is not None and ur5.n == 6
    _check_noise_free_recovery(ur5)


def _check_noise_free_recovery(m):
    reg, pi, x_true, _ = _problem(m, seed=11)
    s = ols(reg)
    assert _max_rel(s.x, x_true) < 1e-9
    L = standard_layout(m)
    prior = phi_of_pi(L, m.pi_nominal)           # CAD values that are not the truth
    t = sdp(reg, L, prior)
    assert t.solver["status"] in ("optimal", "optimal_inaccurate")
    assert _max_rel(t.x, x_true) < REL
    # the SDP result satisfies its constraints
    assert pseudo_inertia_eigenvalues(L, t.phi).min() >= -1e-9
    assert (t.phi[L.indices("FV")] >= 0).all() and (t.x[reg.n_base:] >= 0).all()
    np.testing.assert_allclose(L.B[reg.keep] @ t.phi, t.x[: reg.n_base], rtol=0, atol=1e-12)


def test_sdp_reproduces_the_puma_preset_with_consistent_links():
    """The preset's link 3 is not physically consistent, yet its base parameters are:
    the SDP reproduces every one with PSD pseudo-inertias (other standard parameters)."""
    m = servogen.load("puma560")
    rng = np.random.default_rng(2)
    ref = random_reference(6, rng)
    d = measure(m, ref, 100.0)
    reg = build_regression(m, d["q"], d["qd"], d["qdd"], d["tau"], ("viscous",))
    L = standard_layout(m)
    t = sdp(reg, L, phi_of_pi(L, m.pi_nominal))
    assert pseudo_inertia_eigenvalues(L, t.phi).min() >= -1e-9
    assert pseudo_inertia_check(L, phi_of_pi(L, m.pi_nominal), 1e-9)["non_psd_links"] == [3]
    nz = np.abs(m.theta_nominal) > 1e-12
    assert _max_rel(t.x[nz], m.theta_nominal[nz]) < REL
    assert np.abs(t.x[~nz]).max() < 1e-9
    assert mass_matrix_check(m, t.x, count=2000)["positive_definite_share"] == 1.0


def test_sdp_with_an_inconsistent_truth_stays_consistent():
    """A truth no rigid bodies can produce (a negative wrist inertia): the SDP keeps every
    pseudo-inertia PSD and the mass matrix positive definite, and does not fit exactly."""
    m = servogen.load("puma560")
    rng = np.random.default_rng(2)
    ref = random_reference(6, rng)
    pi = m.pi_nominal.copy()
    pi[5 * 12 + 9] = -0.02                      # Izz6 < 0
    d = measure(m, ref, 100.0, pi)
    reg = build_regression(m, d["q"], d["qd"], d["qdd"], d["tau"], ("viscous",))
    L = standard_layout(m)
    assert mass_matrix_check(m, m.base_parameters(pi), count=500)["positive_definite_share"] < 1.0
    t = sdp(reg, L, phi_of_pi(L, m.pi_nominal))
    assert pseudo_inertia_eigenvalues(L, t.phi).min() >= -1e-9
    assert mass_matrix_check(m, t.x, count=2000)["positive_definite_share"] == 1.0
    rel = t.residual_rms / np.sqrt((reg.tau ** 2).mean(axis=0))
    assert rel.max() > 1e-3                                  # no consistent parameters fit it


def test_wls_weights_are_the_inverse_noise_levels():
    """Noise ten times larger on joint 1: the WLS weights are 1/sigma_i with sigma_i the
    noise of joint i (within the estimate's error), its standard deviations are honest
    and, over repeated noise, it estimates the parameters joint 2 sees better than OLS."""
    m = servogen.load("pelican")
    rng = np.random.default_rng(5)
    pi = random_consistent_pi(m, rng)
    ref = random_reference(2, rng)
    d = measure(m, ref, 1000.0, pi)
    sig = np.array([0.2, 0.02])
    fc = pi.reshape(2, -1)[:, -1]
    se_o, se_w, z2 = [], [], []
    for rep in range(20):
        tau = d["tau"] + sig * rng.standard_normal(d["tau"].shape)
        reg = build_regression(m, d["q"], d["qd"], d["qdd"], tau, ("viscous", "coulomb"))
        o = ols(reg)
        w = wls(reg, o)
        if rep == 0:
            np.testing.assert_allclose(o.sigma, sig, rtol=0.1)
            np.testing.assert_allclose(w.weights, 1.0 / o.sigma, rtol=1e-12)
        x_true = np.concatenate([m.base_parameters(pi)[reg.keep], fc])
        se_o.append((o.x - x_true) ** 2)
        se_w.append((w.x - x_true) ** 2)
        z2.append(((w.x - x_true) / w.std) ** 2)
    link2 = [k for k, nm in enumerate(reg.names) if nm.endswith("2")]
    assert np.mean(se_w, axis=0)[link2].sum() < 0.5 * np.mean(se_o, axis=0)[link2].sum()
    assert 0.5 < np.mean(z2) < 2.0                     # covariance of the WLS estimate


def test_mass_matrix_from_theta_is_the_inertia():
    m = servogen.load("puma560")
    q = np.random.default_rng(0).uniform(-3, 3, (7, 6))
    H = mass_matrices(m, m.theta_nominal, q)
    for k in range(len(q)):
        np.testing.assert_allclose(H[k], m.inertia(q[k], m.pi_nominal), rtol=0, atol=1e-12)
    th = m.theta_nominal.copy()
    th[m.theta_names.index("ZZ6")] = -1.0                   # a wrist inertia made negative
    assert mass_matrix_check(m, th, count=500)["positive_definite_share"] == 0.0


def test_friction_choices_change_the_columns(slider):
    m = slider
    reg, *_ = _problem(m, seed=4, friction=("coulomb", "offset"))
    assert "FV1" not in reg.names and "FC1" in reg.names and "OFF2" in reg.names
    assert reg.p == m.n_theta - 2 + 4
    W = reg.dense()
    x = np.random.default_rng(0).normal(size=reg.p)
    np.testing.assert_allclose(W @ x, reg.predict(x).reshape(-1), rtol=0, atol=1e-12)


def test_solve_dispatch_gives_a_standard_realisation():
    m = servogen.load("a465_planar")
    reg, pi, x_true, _ = _problem(m, seed=8)
    L = standard_layout(m)
    s = solve(reg, "wls", L, phi_of_pi(L, m.pi_nominal))
    np.testing.assert_allclose(L.B[reg.keep] @ s.phi, s.x[: reg.n_base], rtol=0, atol=1e-10)


def test_rotor_inertias_let_the_sdp_fit_a_geared_arm():
    """``puma560_motors`` carries each motor's ``Jm G^2`` on its link about the joint axis,
    an inertia no rigid body has: the plain SDP cannot fit its noise-free torques; with a
    rotor inertia ``Ir_i >= 0`` per joint on top of consistent rigid links it recovers
    every base parameter, and the rotor map reproduces the preset's construction."""
    from servogen.identify.standard import rotor_map

    m = servogen.load("puma560_motors")
    L = standard_layout(m)
    U = rotor_map(m, L)
    bare = servogen.load("puma560")
    Jm_G2 = np.array([200e-6] * 3 + [33e-6] * 3) * np.array([-62.61, 107.8, -53.71, 76.04, 71.92, 76.69]) ** 2
    added = phi_of_pi(L, m.pi_nominal) - phi_of_pi(L, bare.pi_nominal)
    np.testing.assert_allclose(added, U @ Jm_G2, rtol=0, atol=1e-3)      # the preset rounds to 1e-3
    d = measure(m, random_reference(6, np.random.default_rng(2)), 100.0)
    reg = build_regression(m, d["q"], d["qd"], d["qdd"], d["tau"], ("viscous",))
    prior = phi_of_pi(L, m.pi_nominal)
    plain = sdp(reg, L, prior)
    rel = plain.residual_rms / np.sqrt((reg.tau ** 2).mean(axis=0))
    assert rel.max() > 1e-3                                  # no rigid links fit it
    t = sdp(reg, L, prior, rotor=U)
    nz = np.abs(m.theta_nominal) > 1e-12
    assert _max_rel(t.x[nz], m.theta_nominal[nz]) < REL
    assert (t.rotor >= 0).all() and t.rotor.shape == (6,)
    assert pseudo_inertia_eigenvalues(L, t.phi - U @ t.rotor).min() >= -1e-9
    np.testing.assert_allclose(L.B[reg.keep] @ t.phi, t.x[: reg.n_base], rtol=0, atol=1e-12)


def test_filtered_data_give_the_measurement_noise_and_honest_deviations():
    """Rates estimated by the zero-phase filter and the fit filtered in parallel: the
    residuals are coloured noise of ``rho sigma^2`` (the filter's ends, where it
    multiplies the noise, dropped); the noise levels reported are the measurement noise
    ``sigma`` and the standard deviations describe the estimates' spread over repeated
    noise (without ``rho`` they were ``1/sqrt(rho)``, 14 times here, too small)."""
    from servogen.identify.data import prepare, raw_signals
    from servogen.identify.regressor import noise_gain

    m = servogen.load("pelican")
    rng = np.random.default_rng(7)
    pi = random_consistent_pi(m, rng)
    ref = random_reference(2, rng, f=0.2, duration=10.0)
    d = measure(m, ref, 1000.0, pi)
    sig = 0.01 * np.sqrt((d["tau"] ** 2).mean(axis=0))
    z2, sigmas = [], []
    for rep in range(12):
        tau = d["tau"] + sig * rng.standard_normal(d["tau"].shape)
        jd = prepare(raw_signals({"t": d["t"], "q": d["q"], "tau": tau}, 2), cutoff=3.0)
        reg = build_regression(m, jd.q, jd.qd, jd.qdd, jd.tau, ("viscous", "coulomb"), lowpass=jd.lowpass())
        if rep == 0:
            assert reg.noise_gain == pytest.approx(noise_gain(jd.lowpass(), reg.N))
            assert 1.7 < reg.noise_gain * 1000.0 / 3.0 < 1.9
        w = wls(reg)
        x_true = np.concatenate([m.base_parameters(pi)[reg.keep], pi.reshape(2, -1)[:, -1]])
        z2.append(((w.x - x_true) / w.std) ** 2)
        sigmas.append(w.sigma)
    np.testing.assert_allclose(np.mean(sigmas, axis=0), sig, rtol=0.1)    # 1.03, 1.04 measured
    assert 0.5 < np.mean(z2) < 1.6                                          # 0.90 measured
