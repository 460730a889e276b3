"""The generated dynamics derivatives (issue 25): ``inverse_dynamics_derivatives``,
``forward_dynamics_derivatives`` and their ``_theta`` forms

- against central finite differences of the compiled ``inverse_dynamics`` /
  ``forward_dynamics`` (and ``_theta``) at random states, for every preset and for the UR5
  and the Panda generated from example-robot-data's URDFs (relative error ≤ 1e-6; a wrong
  entry is off by its own size);
- ``d qdd/d tau`` is the inverse of ``inertia``, and the ``_theta`` forms equal the ``pi``
  forms at ``theta = base_parameters(pi)``;
- against Pinocchio's ``computeRNEADerivatives`` and ``computeABADerivatives`` (≤ 1e-9 of
  ``1 + max |reference|``) for the PUMA 560 (its DH model rebuilt in Pinocchio, as in
  test_derive_pinocchio.py) and the URDF arms (viscous friction zero: Pinocchio has none).
"""

from __future__ import annotations

import numpy as np
import pytest

import servogen

FD_REL = 1e-6     # central differences against the derivative, relative to its largest entry
PIN_REL = 1e-9    # against Pinocchio, relative to 1 + its largest entry
STEP = 1e-5       # central-difference step (rad, rad/s, N m): truncation ~1e-10, rounding ~1e-11

URDF_ARMS = {
    "ur5": ("robots/ur_description/urdf/ur5_robot.urdf", "base_link", "ee_link", []),
    "panda": ("robots/panda_description/urdf/panda.urdf", "panda_link0", "panda_hand",
              ["panda_finger_joint1", "panda_finger_joint2"]),
}


@pytest.fixture(scope="module")
def urdf_arm(tmp_path_factory):
    """name -> (compiled model, Pinocchio model, data), generated once per module."""
    from test_urdf import _erd, pin_model

    from servogen.model.generate import generate
    from servogen.robots.urdf import load_urdf

    root, cache = tmp_path_factory.mktemp("deriv_gen"), {}

    def get(name):
        if name not in cache:
            rel, base, tip, held = URDF_ARMS[name]
            chain = load_urdf(_erd(rel), base=base, tip=tip, name=name)
            generate(chain, root / name)
            cache[name] = (servogen.load(root / name, backend="compiled"), *pin_model(_erd(rel), held))
        return cache[name]

    return get


def _states(m, seed, count):
    """Random states: q, qd, qdd, tau, pi (near nominal, positive masses)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-np.pi, np.pi, m.n)
        if m.n == 2:
            q[1] = rng.choice([-1.0, 1.0]) * rng.uniform(0.25, np.pi - 0.25)
        pi = m.pi_nominal * rng.uniform(0.8, 1.2, m.n_pi)
        yield q, rng.normal(size=m.n), rng.normal(size=m.n), rng.normal(size=m.n) * 5, pi


def central(f, x, step=STEP):
    """Central differences ``(f(x + h e_k) - f(x - h e_k)) / 2h`` as the columns of a
    Jacobian."""
    cols = []
    for k in range(x.size):
        e = np.zeros(x.size)
        e[k] = step
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * step))
    return np.column_stack(cols)


def assert_rel(got, ref, tol, what):
    err = np.max(np.abs(got - ref)) / np.max(np.abs(ref))
    assert err <= tol, f"{what}: relative error {err:.2e} > {tol:.0e}"


def check_against_differences(m, seed, count):
    for q, qd, qdd, tau, pi in _states(m, seed, count):
        th = m.base_parameters(pi)
        for suffix, p in (("", pi), ("_theta", th)):
            ID, FD = getattr(m, "inverse_dynamics" + suffix), getattr(m, "forward_dynamics" + suffix)
            dq, dqd = getattr(m, "inverse_dynamics_derivatives" + suffix)(q, qd, qdd, p)
            assert_rel(dq, central(lambda x: ID(x, qd, qdd, p), q), FD_REL, f"{m.name} dtau/dq{suffix}")
            assert_rel(dqd, central(lambda x: ID(q, x, qdd, p), qd), FD_REL, f"{m.name} dtau/dqd{suffix}")
            aq, aqd, atau = getattr(m, "forward_dynamics_derivatives" + suffix)(q, qd, tau, p)
            assert_rel(aq, central(lambda x: FD(x, qd, tau, p), q), FD_REL, f"{m.name} dqdd/dq{suffix}")
            assert_rel(aqd, central(lambda x: FD(q, x, tau, p), qd), FD_REL, f"{m.name} dqdd/dqd{suffix}")
            assert_rel(atau, central(lambda x: FD(q, qd, x, p), tau), FD_REL, f"{m.name} dqdd/dtau{suffix}")
        H = m.inertia(q, pi)
        assert_rel(atau @ H, np.eye(m.n), 1e-9, f"{m.name} dqdd/dtau H")
        # the base-parameter forms are the same functions at theta = beta(pi)
        for a, b in zip(m.inverse_dynamics_derivatives(q, qd, qdd, pi),
                        m.inverse_dynamics_derivatives_theta(q, qd, qdd, th)):
            assert_rel(b, a, 1e-9, f"{m.name} ID derivatives: theta vs pi")
        for a, b in zip(m.forward_dynamics_derivatives(q, qd, tau, pi),
                        m.forward_dynamics_derivatives_theta(q, qd, tau, th)):
            assert_rel(b, a, 1e-9, f"{m.name} FD derivatives: theta vs pi")


@pytest.mark.parametrize("name", ["a465_planar", "pelican"])
def test_two_link_presets_against_central_differences(name):
    check_against_differences(servogen.load(name, backend="compiled"), 25, 10)


@pytest.mark.slow
def test_puma560_against_central_differences():  # a cold build of puma560.c: ~20 s
    check_against_differences(servogen.load("puma560", backend="compiled"), 26, 5)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(URDF_ARMS))
def test_urdf_arms_against_central_differences(urdf_arm, name):
    check_against_differences(urdf_arm(name)[0], 27, 3)


def test_output_names_and_shapes():
    m = servogen.load("a465_planar", backend="casadi")
    sig = m.manifest["functions"]
    assert [d["name"] for d in sig["inverse_dynamics_derivatives"]["outputs"]] == ["dtau_dq", "dtau_dqd"]
    assert [d["name"] for d in sig["forward_dynamics_derivatives_theta"]["inputs"]] == ["q", "qd", "tau", "theta"]
    assert [d["name"] for d in sig["forward_dynamics_derivatives"]["outputs"]] == [
        "dqdd_dq", "dqdd_dqd", "dqdd_dtau"]
    for name in ("inverse_dynamics_derivatives", "forward_dynamics_derivatives"):
        assert all(d["shape"] == [2, 2] for d in sig[name]["outputs"])


# ---- Pinocchio ---------------------------------------------------------------------------


def _no_friction(m):
    return np.array([0.0 if k.startswith("fv") else v for k, v in zip(m.pi_names, m.pi_nominal)])


def check_against_pinocchio(m, model, data, seed, count, pin_q=lambda q: q):
    pin = pytest.importorskip("pinocchio")
    pi = _no_friction(m)
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-np.pi, np.pi, m.n)
        qd, qdd, tau = rng.normal(size=m.n), rng.normal(size=m.n), rng.normal(size=m.n) * 5
        qp = pin_q(q)
        ref = pin.computeRNEADerivatives(model, data, qp, qd, qdd)
        for got, want, what in zip(m.inverse_dynamics_derivatives(q, qd, qdd, pi), ref, ("dq", "dqd")):
            np.testing.assert_allclose(got, want, rtol=0, atol=PIN_REL * (1 + np.abs(want).max()),
                                       err_msg=f"{m.name} dtau/{what} vs computeRNEADerivatives")
        ref = pin.computeABADerivatives(model, data, qp, qd, tau)
        Minv = np.triu(ref[2]) + np.triu(ref[2], 1).T
        for got, want, what in zip(m.forward_dynamics_derivatives(q, qd, tau, pi), (ref[0], ref[1], Minv),
                                   ("dq", "dqd", "dtau")):
            np.testing.assert_allclose(got, want, rtol=0, atol=PIN_REL * (1 + np.abs(want).max()),
                                       err_msg=f"{m.name} dqdd/{what} vs computeABADerivatives")


@pytest.mark.slow
def test_puma560_against_pinocchio():
    pytest.importorskip("pinocchio")
    from test_derive_pinocchio import dh_pinocchio

    from servogen.robots import load_robot

    m = servogen.load("puma560", backend="compiled")
    robot = load_robot("puma560")
    np.testing.assert_array_equal(m.pi_nominal, robot.physical_vector())
    model = dh_pinocchio(robot)
    check_against_pinocchio(m, model, model.createData(), 31, 10)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(URDF_ARMS))
def test_urdf_arms_against_pinocchio(urdf_arm, name):
    from test_urdf import pin_q

    m, model, data = urdf_arm(name)
    check_against_pinocchio(m, model, data, 32, 10, pin_q=lambda q: pin_q(model, q))


@pytest.mark.slow
def test_seven_joint_products_in_every_backend(urdf_arm):
    """The Panda's forward-dynamics derivatives are an MX function (the products as dense
    loops, codegen/derivatives.with_products): the serialised CasADi function, the
    compiled C and the finite differences above agree."""
    m = urdf_arm("panda")[0]
    assert m.manifest["functions"]["forward_dynamics_derivatives"]["n_instructions"] > (
        m.manifest["functions"]["inverse_dynamics_derivatives"]["n_instructions"] + 2 * 2 * m.n ** 3)
    c = servogen.load(m.path, backend="casadi")
    for q, qd, _, tau, pi in _states(m, 33, 3):
        th = m.base_parameters(pi)
        for name, p in (("forward_dynamics_derivatives", pi), ("forward_dynamics_derivatives_theta", th)):
            for a, b in zip(getattr(m, name)(q, qd, tau, p), getattr(c, name)(q, qd, tau, p)):
                assert_rel(np.asarray(a), np.asarray(b), 1e-12, f"panda {name}: compiled vs casadi")
