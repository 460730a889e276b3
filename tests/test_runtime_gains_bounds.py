"""Gains and bounds: defaults of the paper's section 10, validation naming field and value."""

import math

import numpy as np
import pytest

from servogen.control.bounds import Bounds
from servogen.errors import BoundsError, CameraMisalignmentError, GainsError
from servogen.control.gains import Gains, check_camera_alignment, check_sample_time


def test_defaults_are_section_10():
    g = Gains()
    assert (g.Lambda_z, g.Lambda_y, g.k_d, g.K_beta, g.K_gamma, g.K_p, g.k) == (20, 5, 30, 5, 2, 0.05, 5)
    assert (g.lambda_f, g.forgetting, g.zeta_0, g.zeta_2) == (20, 1, 1, 1)
    assert (g.alpha_1, g.alpha_2, g.eps_1, g.eps_2, g.Gamma, g.rho) == (2.5, 1, 1000, 1, 100, 2)


def test_gains_frozen_and_per_parameter_gamma():
    g = Gains(Gamma=[1, 2, 3, 4, 5, 6])
    assert g.diag("Gamma", 6).tolist() == [1, 2, 3, 4, 5, 6]
    with pytest.raises(Exception):
        g.k = 3.0
    with pytest.raises(GainsError, match="Gamma has 6 values"):
        g.diag("Gamma", 8)


@pytest.mark.parametrize("field,value", [("K_p", -1.0), ("Lambda_z", 0.0), ("rho", 1.0),
                                         ("eps_1", math.nan), ("Gamma", [1, -2]),
                                         ("k_d", -0.1), ("lambda_f", math.inf)])
def test_invalid_gain_names_field_and_value(field, value):
    with pytest.raises(GainsError, match=field) as e:
        Gains(**{field: value})
    assert str(value).split(",")[0].strip("[") in str(e.value)


def test_gains_replace_rejects_unknown():
    with pytest.raises(GainsError, match="Kp"):
        Gains().replace(Kp=1.0)


def test_sample_time():
    assert check_sample_time(1e-3) == 1e-3
    with pytest.raises(GainsError, match="sample time"):
        check_sample_time(0.0)


def test_bounds_from_nominal_factors_and_mirror():
    b = Bounds.from_nominal([2.0, -1.0])
    np.testing.assert_allclose([b.L[0], b.l[0], b.m[0], b.M[0], b.u[0], b.U[0]],
                               [0.1, 0.2, 0.4, 6.0, 8.0, 10.0])
    np.testing.assert_allclose([b.L[1], b.l[1], b.m[1], b.M[1], b.u[1], b.U[1]],
                               [-5.0, -4.0, -3.0, -0.2, -0.1, -0.05])
    assert b.contains([1.0, -1.0]) and not b.contains([11.0, -1.0])


def test_bounds_zero_nominal_is_an_error():
    with pytest.raises(BoundsError, match="MX2"):
        Bounds.from_nominal([1.0, 0.0], names=("ZZ1", "MX2"))


def test_bounds_order_checked():
    with pytest.raises(BoundsError, match="need l < m"):
        Bounds(L=[0.0], l=[1.0], m=[0.5], M=[2.0], u=[3.0], U=[4.0])


def test_camera_alignment_pi_half():
    """R_phi' R_phi positive definite iff |phi - phi'| < pi/2 (§9, (35))."""
    check_camera_alignment(math.radians(45), math.radians(45) - 0.5)
    for d in (math.pi / 2, 2.0, -1.6):
        with pytest.raises(CameraMisalignmentError, match="pi/2"):
            check_camera_alignment(0.3, 0.3 + d)
    for d in (0.3, 1.5, 1.58, 3.0):
        R = lambda p: np.array([[np.cos(p), np.sin(p)], [np.sin(p), -np.cos(p)]])  # noqa: E731
        M = R(0.2 + d) @ R(0.2)
        pd = np.all(np.linalg.eigvalsh((M + M.T) / 2) > 0)
        assert pd == (abs(d) < math.pi / 2)
