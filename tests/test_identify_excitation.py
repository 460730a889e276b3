"""The Fourier-series reference and the excitation design: derivatives, rest, file round
trip, limits met on a fine grid, the reported condition number."""

from __future__ import annotations

import numpy as np
import pytest
from identify_data import random_reference

import servogen
from servogen.errors import IdentificationError
from servogen.identify.excitation import design_excitation, stacked_gram, write_excitation
from servogen.identify.fourier import FourierReference, fourier_basis, fourier_reference, read_reference
from servogen.identify.limits import JointLimits, default_limits, resolve_limits
from servogen.identify.regressor import Batched


def test_fourier_rates_are_the_derivatives():
    ref = random_reference(3, np.random.default_rng(0), K=4, f=0.3)
    t = np.linspace(0.1, 3.0, 7)
    h = 1e-5
    q, qd, qdd = ref(t)
    qp, qdp, _ = ref(t + h)
    qm, qdm, _ = ref(t - h)
    np.testing.assert_allclose((qp - qm) / (2 * h), qd, rtol=0, atol=1e-8)
    np.testing.assert_allclose((qdp - qdm) / (2 * h), qdd, rtol=0, atol=1e-7)
    # the mean over a period is q0; scalar t gives (n,) arrays
    tt = np.arange(1000) / 1000 / ref.base_frequency
    np.testing.assert_allclose(ref(tt)[0].mean(axis=0), ref.q0, atol=1e-12)
    assert ref(0.5)[0].shape == (3,)
    Pq, Pv, Pa = fourier_basis(t, ref.base_frequency, ref.harmonics)
    np.testing.assert_allclose(ref.q0 + Pq @ np.hstack([ref.a, ref.b]).T, q, atol=1e-13)
    np.testing.assert_allclose(Pa @ np.hstack([ref.a, ref.b]).T, qdd, atol=1e-12)


def test_fourier_file_round_trip(tmp_path):
    m = servogen.load("pelican")
    exc = design_excitation(m, duration=5.0, harmonics=3, starts=1, n_check=400)
    path = tmp_path / "traj.toml"
    write_excitation(exc, path, m.name)
    ref = read_reference(path)
    t = np.linspace(0, 5, 11)
    for a, b in zip(ref(t), exc.reference(t)):
        np.testing.assert_array_equal(a, b)
    assert ref.duration == 5.0 and ref.harmonics == 3
    # a pure function of the coefficients
    q, qd, qdd = fourier_reference(t, ref.base_frequency, ref.q0, ref.a, ref.b)
    np.testing.assert_array_equal(q, ref(t)[0])


def test_excitation_meets_its_limits_on_a_fine_grid():
    m = servogen.load("pelican")
    lim = resolve_limits(m, q_min="-1.5,-2", q_max="1,2.5", qd_max="1.5", qdd_max="6,8", tau_max="9,0.4")
    # four starts: from the first three IPOPT ends "Infeasible_Problem_Detected" (the torque
    # limit of joint 2 is below its largest holding torque, 0.46 N m)
    exc = design_excitation(m, duration=8.0, harmonics=4, limits=lim, starts=4)
    ref = exc.reference
    t = np.linspace(0.0, ref.duration, 40001)                # 20x the check grid
    q, qd, qdd = ref(t)
    assert (q >= lim.q_min - 1e-12).all() and (q <= lim.q_max + 1e-12).all()
    assert (np.abs(qd) <= lim.qd_max + 1e-12).all()
    assert (np.abs(qdd) <= lim.qdd_max + 1e-12).all()
    tau = Batched(m, "inverse_dynamics")(q, qd, qdd, np.broadcast_to(m.pi_nominal, (t.size, m.n_pi)))
    assert (np.abs(tau) <= lim.tau_max * (1 + 1e-6)).all()
    # the limits are used, not just respected (a trajectory at rest would meet them)
    assert np.abs(qd).max(axis=0).min() > 0.5 * lim.qd_max.min()
    assert (np.abs(tau).max(axis=0) > 0.9 * lim.tau_max).all()      # the torque limits are active
    # at rest at both ends
    for k in (0, -1):
        np.testing.assert_allclose(qd[k], 0, atol=1e-12)
        np.testing.assert_allclose(qdd[k], 0, atol=1e-10)
    np.testing.assert_allclose(q[0], q[-1], atol=1e-12)
    # the reported condition number is the stacked regressor's on the check grid
    _, cond = stacked_gram(m, ref, exc.solver["n_check"])
    assert exc.condition_number == pytest.approx(cond, rel=1e-9)
    # and it is much better than a random trajectory's with the same limits
    rnd = random_reference(2, np.random.default_rng(1), K=4, f=1 / 8.0, amplitude=0.3)
    _, cond_rnd = stacked_gram(m, rnd, 400)
    assert exc.condition_number < 0.5 * cond_rnd


def test_dopt_criterion_and_defaults():
    m = servogen.load("a465_planar")
    exc = design_excitation(m, duration=6.0, harmonics=3, criterion="dopt", starts=1)
    lim = default_limits(("revolute", "revolute"))
    for k in ("q_min", "q_max", "qd_max", "qdd_max", "tau_max"):
        np.testing.assert_array_equal(getattr(exc.limits, k), getattr(lim, k))
    assert lim.qd_max.tolist() == [2.0, 2.0] and np.isinf(lim.tau_max).all()
    assert np.isfinite(exc.logdet) and exc.condition_number < 100


@pytest.mark.parametrize("kwargs, match", [
    ({"duration": 10.0, "base_frequency": 0.15}, "whole number of periods"),
    ({"criterion": "aopt"}, "criterion"),
    ({"harmonics": 0}, "harmonics"),
])
def test_excitation_bad_options(kwargs, match):
    m = servogen.load("pelican")
    with pytest.raises(IdentificationError, match=match):
        design_excitation(m, **kwargs)


def test_limits_validation():
    with pytest.raises(IdentificationError, match="below q_max"):
        JointLimits([0.0], [-1.0], [1.0], [1.0], [np.inf])
    m = servogen.load("pelican")
    with pytest.raises(IdentificationError, match="1 or 2 values"):
        resolve_limits(m, qd_max="1,2,3")
    with pytest.raises(IdentificationError, match="must be positive"):
        resolve_limits(m, qdd_max="-1")


def test_reference_file_errors(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[reference]\nkind = "spline"\n')
    with pytest.raises(IdentificationError, match="expected 'fourier'"):
        read_reference(p)
    p.write_text('[reference]\nkind = "fourier"\nbase_frequency = 0.1\nq0 = [0.0]\na = [[1.0, 2.0]]\nb = [[1.0]]\n')
    with pytest.raises(IdentificationError, match="must be"):
        read_reference(p)
    with pytest.raises(IdentificationError, match="positive"):
        FourierReference(-1.0, [0.0], [[0.0]], [[0.0]], 1.0)


@pytest.mark.slow
def test_puma_excitation_meets_its_limits_and_is_well_conditioned():
    m = servogen.load("puma560")
    lim = resolve_limits(m, tau_max="60,80,30,5,5,5")
    exc = design_excitation(m, limits=lim, starts=1)
    t = np.linspace(0.0, exc.reference.duration, 20001)
    q, qd, qdd = exc.reference(t)
    assert (q >= lim.q_min).all() and (q <= lim.q_max).all()
    assert (np.abs(qd) <= lim.qd_max + 1e-12).all() and (np.abs(qdd) <= lim.qdd_max + 1e-12).all()
    tau = Batched(m, "inverse_dynamics")(q, qd, qdd, np.broadcast_to(m.pi_nominal, (t.size, m.n_pi)))
    assert (np.abs(tau) <= lim.tau_max * (1 + 1e-6)).all()
    assert exc.condition_number < 30
