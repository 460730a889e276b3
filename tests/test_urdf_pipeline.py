"""URDF robots through the whole pipeline: load_urdf -> derive -> export -> servogen.load;
the generated functions equal Pinocchio's dynamics of the same URDF (reduced where joints
are held) at random states to 1e-9, ``Y theta = tau``, and the number of base parameters
equals the numerical rank of Pinocchio's joint-torque regressor stacked over random
samples (plus one viscous-friction parameter per joint, which Pinocchio's regressor lacks).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from test_urdf import PANDA, PRISMATIC_URDF, UR5, _erd, pin_model, pin_q

import servogen
from servogen.model.generate import generate
from servogen.robots.urdf import load_urdf

CASES = {
    "ur5": (UR5, "base_link", "ee_link", []),
    "panda": (PANDA, "panda_link0", "panda_hand", ["panda_finger_joint1", "panda_finger_joint2"]),
    "slider_arm": (None, "base", "tool", ["jflap"]),
}


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    root = tmp_path_factory.mktemp("urdf_gen")
    cache = {}

    def get(name):
        if name not in cache:
            rel, base, tip, held = CASES[name]
            if rel is None:
                path = root / "slider.urdf"
                path.write_text(PRISMATIC_URDF)
                model, data = pin_model(PRISMATIC_URDF, held, xml=True)
            else:
                path = _erd(rel)
                model, data = pin_model(path, held)
            chain = load_urdf(path, base=base, tip=tip, name=name)
            generate(chain, root / name)
            cache[name] = (chain, servogen.load(root / name, backend="casadi"), model, data)
        return cache[name]

    return get


def _rank(W: np.ndarray) -> int:
    s = np.linalg.svd(W, compute_uv=False)
    return int(np.sum(s > 1e-9 * s[0]))


@pytest.mark.parametrize("name", list(CASES))
def test_generated_functions_match_pinocchio(generated, name):
    chain, m, model, data = generated(name)
    assert m.n == chain.n == model.nv
    fv = np.array([j.fv for j in chain.joints])
    pi = m.pi_nominal
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, m.n)
        qd, qdd = rng.normal(size=m.n), rng.normal(size=m.n)
        qp = pin_q(model, q)
        tau = pin.rnea(model, data, qp, qd, qdd) + fv * qd
        tol = 1e-9 * (1 + np.abs(tau).max())
        np.testing.assert_allclose(m.inverse_dynamics(q, qd, qdd, pi), tau, rtol=0, atol=tol)
        np.testing.assert_allclose(m.regressor(q, qd, qdd) @ m.theta_nominal, tau, rtol=0, atol=tol)
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(m.inertia(q, pi), M, rtol=0, atol=1e-9 * (1 + np.abs(M).max()))
        g = pin.computeGeneralizedGravity(model, data, qp)
        np.testing.assert_allclose(m.gravity(q, pi), g, rtol=0, atol=1e-9 * (1 + np.abs(g).max()))
        qdd_fd = m.forward_dynamics(q, qd, tau, pi)
        np.testing.assert_allclose(qdd_fd, qdd, rtol=0, atol=1e-7 * (1 + np.abs(qdd).max()))


@pytest.mark.parametrize("name", list(CASES))
def test_base_parameter_count_is_the_rank_of_pinocchios_regressor(generated, name):
    _, m, model, data = generated(name)
    rng = np.random.default_rng(11)
    blocks = []
    for _ in range(max(20, 12 * model.nv)):
        q = rng.uniform(-np.pi, np.pi, m.n)
        blocks.append(pin.computeJointTorqueRegressor(model, data, pin_q(model, q),
                                                      rng.normal(size=m.n), rng.normal(size=m.n)).copy())
    rank = _rank(np.vstack(blocks))
    assert m.n_theta == rank + m.n, (m.theta_names, rank)  # + one FV column per joint


def test_compiled_backend_agrees(generated, tmp_path, monkeypatch):
    monkeypatch.setenv("SERVOGEN_BUILD_DIR", str(tmp_path / "build"))
    _, m, _, _ = generated("panda")
    c = servogen.load(m.path, backend="compiled")
    assert (tmp_path / "build") in c.library.parents
    rng = np.random.default_rng(3)
    q, qd, qdd = rng.normal(size=(3, m.n))
    for name, args in (("inverse_dynamics", (q, qd, qdd, m.pi_nominal)), ("regressor", (q, qd, qdd)),
                       ("inertia", (q, m.pi_nominal)), ("fk", (q,))):
        want = m.call(name, *args)
        np.testing.assert_allclose(c.call(name, *args), want, rtol=0, atol=1e-12 * (1 + np.abs(want).max()))
