"""Identities of the derived joint-space model (docs/algorithm.md §2).

Every check is numerical, on many random states with fixed seeds, against either an
identity of the model (regressor, Property 22, Property 24) or an independent plain-NumPy
computation of the kinematics and of the link energies (kinetic energy from link COM
velocities and angular velocities; gravity torques from COM Jacobians; Lagrange's equation
for the Coriolis/centrifugal torque).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import sympy as sp

from servogen.derive.model import derive
from servogen.robots import PlanarArm, PlanarLink, SpatialArm, SpatialLink, preset
from servogen.robots.description import inertia_matrix

N_STATES = 40
REL = 1e-9


# --------------------------------------------------------------------------------------
# robots beyond the presets
# --------------------------------------------------------------------------------------
def random_planar3() -> PlanarArm:
    """Three joints, cy free (not a structural zero), target offset from the tip."""
    rng = np.random.default_rng(3)
    links = tuple(
        PlanarLink(length=L, m=float(rng.uniform(0.5, 3)), cx=float(rng.uniform(0.05, 0.2)),
                   cy=float(rng.uniform(-0.05, 0.05)), Izz=float(rng.uniform(0.005, 0.05)),
                   fv=float(rng.uniform(0.1, 1)), fc=0.1)
        for L in (0.4, 0.3, 0.25)
    )
    return PlanarArm(name="planar3_cy", links=links, target=(0.05, -0.02))


def horizontal2() -> PlanarArm:
    links = (PlanarLink(length=0.35, m=2.0, cx=0.15, cy=0.01, Izz=0.02, fv=0.4),
             PlanarLink(length=0.25, m=1.0, cx=0.1, cy=-0.02, Izz=0.01, fv=0.2))
    return PlanarArm(name="horizontal2", links=links, gravity=False)


def modified_dh3() -> SpatialArm:
    """Three joints in modified (Craig) DH with generic twists, offsets and COMs."""
    rng = np.random.default_rng(5)
    geo = [dict(a=0.0, alpha=0.0, d=0.12, offset=0.0),
           dict(a=0.05, alpha=np.pi / 2, d=0.03, offset=0.2),
           dict(a=0.3, alpha=-0.4, d=-0.02, offset=-0.1)]
    links = []
    for g in geo:
        A = rng.normal(size=(3, 3)) * 0.05
        Ic = A @ A.T + 0.01 * np.eye(3)
        c = rng.uniform(-0.1, 0.1, 3)
        links.append(SpatialLink(**g, m=float(rng.uniform(0.5, 3)), cx=c[0], cy=c[1], cz=c[2],
                                 Ixx=Ic[0, 0], Ixy=Ic[0, 1], Ixz=Ic[0, 2], Iyy=Ic[1, 1],
                                 Iyz=Ic[1, 2], Izz=Ic[2, 2], fv=float(rng.uniform(0.1, 1))))
    return SpatialArm(name="mdh3", links=tuple(links), convention="modified", target=(0.05, 0.0, 0.1))


def a465_cy_free() -> PlanarArm:
    r = preset("a465_planar")
    return r.replace(name="a465_cy_free", links=tuple(L.replace(zeros=()) for L in r.links))


# --------------------------------------------------------------------------------------
# independent plain-NumPy reference: frames, COM Jacobians, energies
# --------------------------------------------------------------------------------------
def _rz(t):
    c, s = np.cos(t), np.sin(t)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def _tr(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def reference_frames(robot, q):
    """Per link: (R_i, p_i) of link frame i, (z_j, o_j) of joint j's axis, in the base frame."""
    frames, axes = [], []
    T = np.eye(4)
    for qi, L in zip(q, robot.links):
        if robot.kind == "planar":
            axes.append((T[:3, 2].copy(), T[:3, 3].copy()))
            T = T @ _rz(qi)
            frames.append(T.copy())
            T = T @ _tr(L.length, 0, 0)
        elif robot.convention == "standard":
            axes.append((T[:3, 2].copy(), T[:3, 3].copy()))
            T = T @ _rz(qi + L.offset) @ _tr(0, 0, L.d) @ _tr(L.a, 0, 0) @ _rx(L.alpha)
            frames.append(T.copy())
        else:
            T = T @ _rx(L.alpha) @ _tr(L.a, 0, 0) @ _rz(qi + L.offset) @ _tr(0, 0, L.d)
            axes.append((T[:3, 2].copy(), T[:3, 3].copy()))
            frames.append(T.copy())
    if robot.kind == "planar":
        tip = frames[-1] @ _tr(robot.links[-1].length + robot.target[0], robot.target[1], 0)
    else:
        tip = frames[-1] @ _tr(*robot.target)
    return frames, axes, tip[:3, 3]


def link_inertial(robot, i, pi):
    """(m, c, I_com) of link i in its link frame from the physical vector."""
    k = len(robot.field_names)
    v = dict(zip(robot.field_names, pi[i * k:(i + 1) * k]))
    if robot.kind == "planar":
        I = np.diag([v["Izz"], v["Izz"], v["Izz"]])
        return v["m"], np.array([v["cx"], v["cy"], 0.0]), I
    L = SpatialLink(a=0, alpha=0, d=0, m=1, **{f: v[f] for f in ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")})
    return v["m"], np.array([v["cx"], v["cy"], v["cz"]]), inertia_matrix(L)


def reference_H_g(robot, q, pi):
    """H from link COM Jacobians (sum m Jv^T Jv + Jw^T R I R^T Jw) and g = sum Jv^T m g0 e_up."""
    frames, axes, _ = reference_frames(robot, q)
    n = robot.n
    H, g = np.zeros((n, n)), np.zeros(n)
    up = np.array([0, 1.0, 0]) if robot.kind == "planar" else np.array([0, 0, 1.0])
    g0 = robot.g0 if robot.gravity else 0.0
    for i in range(n):
        m, c, Ic = link_inertial(robot, i, pi)
        R, p = frames[i][:3, :3], frames[i][:3, 3]
        pc = p + R @ c
        Jv, Jw = np.zeros((3, n)), np.zeros((3, n))
        for j in range(i + 1):
            z, o = axes[j]
            Jv[:, j] = np.cross(z, pc - o)
            Jw[:, j] = z
        H += m * Jv.T @ Jv + Jw.T @ R @ Ic @ R.T @ Jw
        g += m * g0 * Jv.T @ up
    fv = pi[robot.field_names.index("fv")::len(robot.field_names)]
    return H, g, np.diag(fv)


def reference_tau(robot, q, qd, qdd, pi, h=1e-5):
    """Lagrange: H qdd + (H' qd - 1/2 d/dq (qd^T H qd)) + D qd + g, derivatives by central
    differences of the reference H."""
    H, g, D = reference_H_g(robot, q, pi)
    Hp = reference_H_g(robot, q + h * qd, pi)[0]
    Hm = reference_H_g(robot, q - h * qd, pi)[0]
    Hdot = (Hp - Hm) / (2 * h)
    dK = np.zeros(robot.n)
    for k in range(robot.n):
        e = np.zeros(robot.n)
        e[k] = h
        dK[k] = 0.5 * qd @ (reference_H_g(robot, q + e, pi)[0] - reference_H_g(robot, q - e, pi)[0]) @ qd / (2 * h)
    return H @ qdd + Hdot @ qd - dK + D @ qd + g, Hdot @ qd - dK


# --------------------------------------------------------------------------------------
# numeric functions of a derived model
# --------------------------------------------------------------------------------------
class Num:
    """The model's matrices as NumPy functions of (q, qd, qdd, pi).

    Planar arms go through ``in_pi`` (pi substituted symbolically); spatial arms, whose
    matrices are large, are lambdified in the standard parameters with ``std(pi)``
    evaluated separately, and ``H'`` is a 4th-order central difference along ``qd``.
    """

    def __init__(self, m, lambdify):
        s = m.sym
        self.m, self.robot = m, m.robot
        if m.robot.kind == "spatial":
            lambdify = functools.partial(lambdify, cse=False)
        self.std = lambdify([s.pi], s.std_of_pi)
        self.beta = lambdify([s.pi], m.beta)
        self.Y = lambdify([s.q, s.qd, s.qdd], m.numeric(m.Y))
        # (the PUMA's 6 x 66 standard regressor is not converted: its Y is checked against
        # Pinocchio in test_derive_pinocchio.py)
        self.Y_std = lambdify([s.q, s.qd, s.qdd], m.numeric(m.Y_std)) if m.n < 6 else None
        self.x = lambdify([s.q], m.numeric(m.x))
        self.J = lambdify([s.q], m.numeric(m.J))
        self.Jd = lambdify([s.q, s.qd], m.numeric(m.Jd))
        if m.robot.kind == "planar":
            self._H = lambdify([s.q, s.pi], m.in_pi(m.H))
            self._C = lambdify([s.q, s.qd, s.pi], m.in_pi(m.C))
            self._g = lambdify([s.q, s.pi], m.in_pi(m.g))
            self._D = lambdify([s.pi], m.in_pi(m.D))
            Hdot = sum((m.H.diff(qi) * qdi for qi, qdi in zip(s.q, s.qd)), sp.zeros(m.n, m.n))
            self._Hdot = lambdify([s.q, s.qd, s.pi], m.in_pi(Hdot))
        else:
            st = lambda f: (lambda *a: f(*a[:-1], self.std(a[-1])))  # noqa: E731
            self._H = st(lambdify([s.q, s.std], m.numeric(m.H)))
            self._C = st(lambdify([s.q, s.qd, s.std], m.numeric(m.C)))
            self._g = st(lambdify([s.q, s.std], m.numeric(m.g)))
            self._D = st(lambdify([s.std], m.numeric(m.D)))
            self._Hdot = None

    def H(self, q, pi):
        return self._H(q, pi)

    def C(self, q, qd, pi):
        return self._C(q, qd, pi)

    def g(self, q, pi):
        return self._g(q, pi)

    def D(self, pi):
        return self._D(pi)

    def Hdot(self, q, qd, pi):
        if self._Hdot is not None:
            return self._Hdot(q, qd, pi)
        h = 2e-4  # truncation ~(h |qd|)^4, round-off ~1e-16/h: both well below 1e-9
        H = lambda t: self._H(q + t * qd, pi)  # noqa: E731
        return (-H(2 * h) + 8 * H(h) - 8 * H(-h) + H(-2 * h)) / (12 * h)

    def tau_parts(self, q, qd, qdd, pi):
        return (self.H(q, pi) @ qdd, self.C(q, qd, pi) @ qd, self.D(pi) @ qd, self.g(q, pi).ravel())


def random_pi(robot, rng):
    """Random physically consistent parameters; structural zeros stay 0."""
    out = []
    for L in robot.links:
        if robot.kind == "planar":
            v = dict(m=rng.uniform(0.5, 3), cx=rng.uniform(-0.1, 0.3), cy=rng.uniform(-0.05, 0.05),
                     Izz=rng.uniform(0.005, 0.05), fv=rng.uniform(0.05, 1), fc=rng.uniform(0, 0.5))
        else:
            A = rng.normal(size=(3, 3)) * 0.1
            Ic = A @ A.T + 0.005 * np.eye(3)
            c = rng.uniform(-0.15, 0.15, 3)
            v = dict(m=rng.uniform(0.5, 5), cx=c[0], cy=c[1], cz=c[2], Ixx=Ic[0, 0], Ixy=Ic[0, 1],
                     Ixz=Ic[0, 2], Iyy=Ic[1, 1], Iyz=Ic[1, 2], Izz=Ic[2, 2],
                     fv=rng.uniform(0.05, 1), fc=rng.uniform(0, 0.5))
        for z in L.zeros:
            v[z] = 0.0
        out.extend(v[k] for k in robot.field_names)
    return np.array(out)


def states(n, rng, count=N_STATES):
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, n), rng.normal(size=n) * 2, rng.normal(size=n) * 3


def rel_err(a, b, scale=None):
    scale = np.linalg.norm(b) if scale is None else scale
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(scale, 1e-300)


# --------------------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------------------
ROBOTS = ["a465_planar", "pelican", "puma560", "planar3_cy", "horizontal2", "mdh3", "a465_cy_free"]


@pytest.fixture(scope="module")
def _extra_models():
    return {}


@pytest.fixture(scope="module")
def model(request, _extra_models, derived_a465, derived_pelican):
    name = request.param
    if name == "a465_planar":
        return derived_a465
    if name == "pelican":
        return derived_pelican
    if name == "puma560":
        return request.getfixturevalue("derived_puma")
    if name not in _extra_models:
        make = {"planar3_cy": random_planar3, "horizontal2": horizontal2, "mdh3": modified_dh3,
                "a465_cy_free": a465_cy_free}[name]
        _extra_models[name] = derive(make())
    return _extra_models[name]


_NUM_CACHE: dict = {}


@pytest.fixture
def num(model, lambdify):
    key = id(model)
    if key not in _NUM_CACHE:
        _NUM_CACHE[key] = Num(model, lambdify)
    return _NUM_CACHE[key]


def n_states(robot):
    return 10 if robot.n >= 6 else N_STATES


def param_sets(robot, rng):
    """The description's own parameters, then random ones."""
    yield robot.physical_vector()
    while True:
        yield random_pi(robot, rng)


# --------------------------------------------------------------------------------------
# regressor and parameterisations
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", ROBOTS, indirect=True)
def test_regressor_times_beta_is_the_model(model, num):
    """Y(q, qd, qdd) beta(pi) = H qdd + C qd + D qd + g = Y_std std(pi), random pi."""
    rng = np.random.default_rng(11)
    robot = model.robot
    pis = param_sets(robot, rng)
    worst = 0.0
    for q, qd, qdd in states(robot.n, rng, n_states(robot)):
        pi = next(pis)
        parts = num.tau_parts(q, qd, qdd, pi)
        tau = sum(parts)
        scale = sum(np.linalg.norm(p) for p in parts)
        tau_base = num.Y(q, qd, qdd) @ num.beta(pi).ravel()
        worst = max(worst, rel_err(tau_base, tau, scale))
        if num.Y_std is not None:
            tau_std = num.Y_std(q, qd, qdd) @ num.std(pi).ravel()
            worst = max(worst, rel_err(tau_std, tau, scale))
    assert worst < REL


@pytest.mark.parametrize("model", ROBOTS, indirect=True)
def test_model_matches_independent_lagrangian(model, num):
    """H, g, D from COM Jacobians and C qd from Lagrange's equation (plain NumPy)."""
    rng = np.random.default_rng(12)
    robot = model.robot
    pis = param_sets(robot, rng)
    for q, qd, qdd in states(robot.n, rng, n_states(robot) // 2):
        pi = next(pis)
        H_ref, g_ref, D_ref = reference_H_g(robot, q, pi)
        assert rel_err(num.H(q, pi), H_ref) < REL
        assert rel_err(num.g(q, pi).ravel(), g_ref, max(np.linalg.norm(g_ref), 1.0)) < REL
        assert rel_err(num.D(pi), D_ref) < REL
        tau_ref, cqd_ref = reference_tau(robot, q, qd, qdd, pi)
        cqd = num.C(q, qd, pi) @ qd
        # central differences with h = 1e-5: truncation ~1e-10, round-off ~1e-11
        assert rel_err(cqd, cqd_ref, np.linalg.norm(H_ref) * np.linalg.norm(qd) ** 2) < 1e-7
        assert rel_err(sum(num.tau_parts(q, qd, qdd, pi)), tau_ref) < 1e-7


@pytest.mark.parametrize("model", ROBOTS, indirect=True)
def test_base_regressor_has_full_column_rank(model, num):
    rng = np.random.default_rng(13)
    robot = model.robot
    count = max(12, 2 * len(model.base.names) // robot.n + 4)
    W = np.vstack([num.Y(q, qd, qdd) for q, qd, qdd in states(robot.n, rng, count)])
    s = np.linalg.svd(W, compute_uv=False)
    assert W.shape[1] == len(model.base.names) == len(model.theta)
    assert s[-1] / s[0] > 1e-8
    if num.Y_std is not None:
        Ws = np.vstack([num.Y_std(q, qd, qdd) for q, qd, qdd in states(robot.n, rng, count)])
        s_std = np.linalg.svd(Ws, compute_uv=False)
        assert int(np.sum(s_std > 1e-9 * s_std[0])) == W.shape[1]


# --------------------------------------------------------------------------------------
# Properties 22 and 24, and H
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", ROBOTS, indirect=True)
def test_inertia_symmetric_positive_definite(model, num):
    rng = np.random.default_rng(14)
    robot = model.robot
    pis = param_sets(robot, rng)
    for q, _, _ in states(robot.n, rng, n_states(robot)):
        H = num.H(q, next(pis))
        assert np.array_equal(H, H.T) or rel_err(H, H.T) < 1e-14
        assert np.linalg.eigvalsh(H).min() > 0


@pytest.mark.parametrize("model", ROBOTS, indirect=True)
def test_hdot_minus_2c_is_skew(model, num):
    rng = np.random.default_rng(15)
    robot = model.robot
    pis = param_sets(robot, rng)
    for q, qd, _ in states(robot.n, rng, n_states(robot)):
        pi = next(pis)
        Hd, C = num.Hdot(q, qd, pi), num.C(q, qd, pi)
        N = Hd - 2 * C
        scale = np.linalg.norm(Hd) + np.linalg.norm(C)
        assert np.linalg.norm(N + N.T) < REL * scale
        # equivalently H' = C + C^T; x^T (H' - 2C) x = 0 for any x
        assert np.linalg.norm(Hd - C - C.T) < REL * scale
        x = rng.normal(size=robot.n)
        assert abs(x @ N @ x) < REL * scale * (x @ x)


@pytest.mark.parametrize("model", ROBOTS, indirect=True)
def test_coriolis_is_symmetric_in_its_two_velocities(model, num):
    """Property 24: C(q, x) y = C(q, y) x."""
    rng = np.random.default_rng(16)
    robot = model.robot
    pis = param_sets(robot, rng)
    for q, x, y in states(robot.n, rng, n_states(robot)):
        pi = next(pis)
        a, b = num.C(q, x, pi) @ y, num.C(q, y, pi) @ x
        scale = np.linalg.norm(num.C(q, x, pi)) * np.linalg.norm(y) + np.linalg.norm(num.C(q, y, pi)) * np.linalg.norm(x)
        assert np.linalg.norm(a - b) < REL * scale


# --------------------------------------------------------------------------------------
# kinematics
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("model", ROBOTS, indirect=True)
def test_kinematics_against_hand_computation_and_finite_differences(model, num):
    rng = np.random.default_rng(17)
    robot = model.robot
    h = 1e-6
    for q, qd, _ in states(robot.n, rng, min(20, n_states(robot))):
        x = num.x(q).ravel()
        _, _, tip = reference_frames(robot, q)
        assert rel_err(x, tip[: x.size]) < 1e-12
        J = num.J(q)
        J_fd = np.column_stack([(num.x(q + h * e).ravel() - num.x(q - h * e).ravel()) / (2 * h)
                                for e in np.eye(robot.n)])
        # truncation ~h^2 = 1e-12, round-off ~1e-16/h = 1e-10
        assert rel_err(J, J_fd) < 1e-8
        Jd = num.Jd(q, qd)
        Jd_fd = (num.J(q + h * qd) - num.J(q - h * qd)) / (2 * h)
        assert rel_err(Jd, Jd_fd, np.linalg.norm(J) * np.linalg.norm(qd)) < 1e-8


# --------------------------------------------------------------------------------------
# base parameters: names, count, determinism
# --------------------------------------------------------------------------------------
def _parse(model, text):
    """A description string as a SymPy expression in the model's symbols."""
    names = {str(s): s for s in list(model.sym.std) + list(model.sym.geometry)}
    loc = {nm: names.get(nm, sp.Symbol(nm, real=True)) for nm in
           {str(a) for a in sp.sympify(text).free_symbols}}
    return sp.sympify(text, locals=loc)


def _expected(model, texts):
    return [_parse(model, t) for t in texts]


def test_a465_base_parameters(derived_a465):
    m = derived_a465
    want = _expected(m, ["ZZ1 + M2*l1**2", "MX1 + M2*l1", "FV1", "ZZ2", "MX2", "FV2"])
    assert len(m.base.names) == 6
    assert [sp.expand(_parse(m, d) - w) for d, w in zip(m.base.descriptions, want)] == [0] * 6
    assert [sp.expand(t - w) for t, w in zip(m.theta, want)] == [0] * 6
    assert m.base.names == ("ZZ1R", "MX1R", "FV1", "ZZ2", "MX2", "FV2")
    # beta at the description's numbers, by hand (docs/scenarios.md table)
    l1 = 0.305
    m1, cx1, I1, m2, cx2, I2 = 2.0, 0.15, 0.020, 1.5, 0.16, 0.015
    hand = [I1 + m1 * cx1**2 + m2 * l1**2, m1 * cx1 + m2 * l1, 0.5, I2 + m2 * cx2**2, m2 * cx2, 0.3]
    beta = np.array([float(b.xreplace(dict(zip(m.sym.pi, m.robot.physical_vector())))) for b in m.beta])
    np.testing.assert_allclose(beta, hand, rtol=1e-14)


def test_a465_with_cy_free_has_8_base_parameters():
    m = derive(a465_cy_free())
    want = _expected(m, ["ZZ1 + M2*l1**2", "MX1 + M2*l1", "MY1", "FV1", "ZZ2", "MX2", "MY2", "FV2"])
    assert len(m.base.names) == 8
    assert {sp.expand(t) for t in m.theta} == {sp.expand(w) for w in want}
    assert {sp.expand(_parse(m, d)) for d in m.base.descriptions} == {sp.expand(w) for w in want}


def test_horizontal_arm_loses_gravity_and_mx1():
    """With g0 = 0, MX1 and M2 no longer reach the torques through gravity: the base set of a
    2R horizontal arm with cy free is ZZ1 + M2 l1^2, FV1, ZZ2, MX2, MY2, FV2."""
    m = derive(horizontal2())
    assert m.sym.g0 == 0 and m.g == sp.zeros(2, 1)
    want = _expected(m, ["ZZ1 + M2*l1**2", "FV1", "ZZ2", "MX2", "MY2", "FV2"])
    assert {sp.expand(t) for t in m.theta} == {sp.expand(w) for w in want}
    assert {sp.expand(_parse(m, d)) for d in m.base.descriptions} == {sp.expand(w) for w in want}


def spatial2() -> SpatialArm:
    """A small spatial arm (numerical base-parameter path) for the determinism check."""
    return SpatialArm(name="s2", links=(
        SpatialLink(a=0.1, alpha=np.pi / 2, d=0.2, m=1.0, cx=0.05, cz=0.02, Ixx=0.02, Iyy=0.03, Izz=0.01),
        SpatialLink(a=0.3, alpha=0.0, d=0.0, m=0.7, cx=0.1, cy=0.01, Ixx=0.01, Iyy=0.02, Izz=0.02, fv=0.1)))


def test_derivation_is_deterministic():
    for spec in ("a465_planar", spatial2()):
        a, b = derive(spec), derive(spec)
        assert a.base.names == b.base.names
        assert a.base.descriptions == b.base.descriptions
        assert a.base.pivots == b.base.pivots
        assert list(a.theta) == list(b.theta)
        assert a.Y == b.Y
