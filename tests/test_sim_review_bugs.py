"""Bugs found in review (issue 15), each pinned: zero nominal parameters and the bounds,
the scenario's ``settle``, ``alpha_1 > 2``, the singularity with a target offset,
trajectory mistakes through the CLI."""

import math

import numpy as np
import pytest
from runtime_model import get_model

from servogen.cli import main
from servogen.errors import (
    BoundsError,
    GainsError,
    ScenarioError,
    SingularConfigurationError,
)
from servogen.control.bounds import Bounds
from servogen.control.gains import Gains
from servogen.control.singularity import (
    arm_geometry,
    check_configuration,
    singularity_measure,
)
from servogen.sim.camera import Camera
from servogen.sim.ik import ik_plane
from servogen.sim.simulation import simulate
from servogen.sim.scenarios import load_scenario


@pytest.fixture(scope="module")
def model():
    return get_model()


@pytest.fixture(scope="module")
def pelican():
    import servogen

    return servogen.load("pelican", backend="casadi")


# ---- (a) zero nominal parameters: bounds only for the adaptive law; zero_scale
def test_pelican_nonadaptive_needs_no_bounds(pelican):
    assert 0.0 in list(pelican.theta_nominal)  # MY1, MY2 (and FV1, FV2) are 0
    r = simulate({"robot": "pelican", "law": "nonadaptive", "trajectory": {"radius": 20.0}},
                 model=pelican, duration=0.2, compile=False)
    assert r.status == "ok" and "bounds" not in r.meta
    assert r.metrics()["theta_hat_in_bounds"] is None  # nothing adapts, nothing to bound


def test_pelican_adaptive_says_what_to_set_and_runs_with_zero_scale(pelican):
    sc = {"robot": "pelican", "trajectory": {"radius": 20.0}, "gains": {"Gamma": 1000.0}}
    with pytest.raises(BoundsError, match=r"MY1 is 0.*\[bounds\] zero_scale"):
        simulate(sc, model=pelican, duration=0.1, compile=False)
    r = simulate(dict(sc, bounds={"zero_scale": 0.01}), model=pelican, duration=3.0,
                 compile=False)
    assert r.status == "ok" and r.metrics()["theta_hat_in_bounds"]
    names = list(pelican.theta_names)
    i = names.index("MY1")
    assert r.meta["bounds"]["L"][i] == pytest.approx(-0.05) and r.meta["bounds"]["U"][i] == 0.05


def test_zero_scale_bounds_are_symmetric_and_ordered():
    b = Bounds.from_nominal([2.0, 0.0, -1.0], zero_scale=0.1)
    np.testing.assert_allclose([b.L[1], b.l[1], b.m[1], b.M[1], b.u[1], b.U[1]],
                               [-0.5, -0.4, -0.3, 0.3, 0.4, 0.5])
    np.testing.assert_allclose([b.L[0], b.U[0], b.L[2], b.U[2]], [0.1, 10.0, -5.0, -0.05])
    with pytest.raises(BoundsError, match="zero_scale"):
        Bounds.from_nominal([2.0, 0.0])
    with pytest.raises(ScenarioError, match="zero_scale"):
        load_scenario({"bounds": {"zero_scale": -1.0}})


# ---- (b) the scenario's settle is the metrics' settling time
def test_scenario_settle_is_used_by_the_metrics(model):
    r = simulate({"settle": 0.3, "gains": {"Gamma": 1000.0}}, model=model, duration=1.0,
                 compile=False)
    m = r.metrics()
    assert m["settle_time"] == 0.3
    sel = r.t >= 0.3 - 1e-12
    np.testing.assert_allclose(m["tracking_max_px"], np.abs(r.y[sel] - r.y_d[sel]).max(axis=0))
    default = simulate({"gains": {"Gamma": 1000.0}}, model=model, duration=1.0, compile=False)
    assert default.metrics()["settle_time"] == 0.5  # half of a run shorter than 30 s
    assert m["tracking_max_px"] != default.metrics()["tracking_max_px"]
    assert r.metrics(settle=0.8)["settle_time"] == 0.8  # an explicit one still wins
    assert simulate("paper-circle", model=model, duration=1.0, compile=False,
                    settle=0.1).metrics()["settle_time"] == 0.1


# ---- (c) alpha_1 > 2 (the zeta_1 rule (48))
@pytest.mark.parametrize("bad", [0.0, 1.5, 2.0])
def test_alpha_1_must_exceed_two(bad):
    with pytest.raises(GainsError, match="alpha_1.*greater than 2"):
        Gains(alpha_1=bad)
    with pytest.raises(ScenarioError, match=r"\[gains\] alpha_1 = .*greater than 2"):
        load_scenario({"gains": {"alpha_1": bad}})
    assert Gains(alpha_1=2.01).alpha_1 == 2.01


# ---- (d) the singularity with a target offset: det J = l1 [(l2 + tx) sin q2 + ty cos q2]
@pytest.fixture(scope="module")
def offset_arm(tmp_path_factory):
    """a465_planar with the target at (0.03, 0.06) in the last link's frame."""
    from pathlib import Path

    import servogen
    import servogen.robots
    from servogen.model.generate import generate
    from servogen.robots import load_robot

    base = (Path(servogen.robots.__file__).parent / "presets" / "a465_planar.toml").read_text()
    lines = [ln for ln in base.splitlines() if not ln.startswith(("target", "name"))]
    d = tmp_path_factory.mktemp("offset")
    (d / "in.toml").write_text('name = "offset_arm"\ntarget = [0.03, 0.06]\n'
                               + "\n".join(lines) + "\n")
    src = load_robot(d / "in.toml")
    generate(src, d / "offset_arm")
    return servogen.load(d / "offset_arm", backend="casadi"), src


def test_arm_geometry_gives_the_real_determinant(offset_arm):
    m, src = offset_arm
    l1, l2 = src.links[0].length, src.links[1].length
    tx, ty = 0.03, 0.06
    g1, r, delta = arm_geometry(m)
    assert g1 == pytest.approx(l1) and r == pytest.approx(math.hypot(l2 + tx, ty))
    assert delta == pytest.approx(math.atan2(ty, l2 + tx))
    rng = np.random.default_rng(0)
    for q in rng.uniform(-math.pi, math.pi, (20, 2)):
        det = np.linalg.det(np.asarray(m.jacobian(q)))
        assert det == pytest.approx(l1 * ((l2 + tx) * math.sin(q[1]) + ty * math.cos(q[1])),
                                    abs=1e-12)
        assert abs(det) / (g1 * r) == pytest.approx(float(singularity_measure(q[1], delta)))


def test_singularity_check_uses_the_offset(offset_arm):
    m, _ = offset_arm
    delta = arm_geometry(m)[2]
    q_sing = np.array([0.4, -delta])  # det J = 0 although |sin q2| = 0.16
    assert abs(np.linalg.det(np.asarray(m.jacobian(q_sing)))) < 1e-12
    with pytest.raises(SingularConfigurationError, match="sin\\(q2 \\+"):
        check_configuration(q_sing, 3, 0.003, 0.02, delta)
    check_configuration(np.array([0.4, 0.0]), 3, 0.003, 0.02, delta)  # |det J| = l1 ty: fine
    from servogen.control.controller import Controller
    from servogen.control.trajectories import Circle

    c = Controller(m, Camera(), Circle(), T=1e-3)
    assert c.singular_offset == pytest.approx(delta)
    with pytest.raises(SingularConfigurationError):
        c.reset(0.0, q_sing, np.array([265.0, 125.0]))


def test_ik_with_a_target_offset(offset_arm):
    m, _ = offset_arm
    for x in ([0.35, 0.3], [0.2, 0.45], [0.5, -0.1]):
        for elbow in ("up", "down"):
            q = ik_plane(m, x, elbow=elbow)
            np.testing.assert_allclose(np.asarray(m.fk(q)), x, atol=1e-12)
    with pytest.raises(SingularConfigurationError):  # the stretched arm, reach l1 + r
        l1, r, _ = arm_geometry(m)
        ik_plane(m, [l1 + r - 1e-9, 0.0])


# ---- (e) trajectory mistakes through the CLI: one line, exit 2
@pytest.mark.parametrize(("body", "needle"), [
    ('[trajectory]\nkind = "velocity_field"\n', "y0"),
    ('[trajectory]\nkind = "circle"\nbogus = 3\n', "unknown key 'bogus' in [trajectory]"),
    ('[trajectory]\nkind = "quintic"\nt_f = 2.0\nspeed = 1\n', "'speed'"),
    ('[trajectory]\nkind = "spiral"\n', "spiral")])
def test_trajectory_mistakes_are_scenario_errors(tmp_path, capsys, body, needle):
    f = tmp_path / "s.toml"
    f.write_text(body)
    assert main(["simulate", str(f), "--duration", "0.01", "--no-figures",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
