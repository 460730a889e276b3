"""A law in the user's own package works without changing servogen: a PD + gravity law in
one small file of a temporary package, its entry point in group ``servogen.laws``,
listed, simulated from a scenario, and refused on a robot it does not accept."""

from __future__ import annotations

import json
import sys
import textwrap

import pytest

from servogen.cli import main
from servogen.control.laws import available_laws, clear_cache, get_law

USER_LAW = '''
"""my-pd: PD + gravity with one gain per joint pair, written against servogen's law API."""
import casadi as ca
import numpy as np
from pydantic import BaseModel, ConfigDict

from servogen.control.laws import Law, RobotNeeds
from servogen.control.laws import joint
from servogen.layout import Layout


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")
    K_p: joint.Gain = 50.0
    K_d: joint.Gain = 10.0


def param_layout(model, params, reference):
    n = int(model.n)
    return Layout((joint.gain_block("K_p", params.K_p, n, "position gain"),
                   joint.gain_block("K_d", params.K_d, n, "velocity gain"),
                   joint.theta_block(model), *joint.reference_blocks(reference, n)))


def build(model, params, reference):
    n = int(model.n)
    prm, P = param_layout(model, params, reference).symbol("prm")
    t, m, x = ca.SX.sym("t"), ca.SX.sym("m", 2 * n), ca.SX.sym("x", 0)
    q, qd = m[:n], m[n:]
    q_d, qd_d, _ = joint.joint_reference(t, P)
    g = model.casadi("inverse_dynamics_theta")(q, ca.DM.zeros(n), ca.DM.zeros(n), P["theta"])
    tau = -P["K_p"] * (q - q_d) - P["K_d"] * (qd - qd_d) + g
    return joint.step("my_pd", t, m, x, prm, tau, ca.SX(0, 1), q_d)


LAW = Law(name="my-pd", reference="a user's law", description="PD + gravity, from a plugin",
          measures=("q", "qd"), reference_kind="joint",
          robots=RobotNeeds(n_joints=(2,), planar=True), params=Params,
          param_layout=param_layout, state_layout=lambda model, params: Layout(()),
          build=build, init_state=lambda model, params, reference, t0, m0: np.zeros(0))
'''


@pytest.fixture
def user_law(tmp_path, monkeypatch):
    site = tmp_path / "site"
    (site / "userlaws").mkdir(parents=True)
    (site / "userlaws" / "__init__.py").write_text("")
    (site / "userlaws" / "my_pd.py").write_text(textwrap.dedent(USER_LAW))
    dist = site / "userlaws-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: userlaws\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text('[servogen.laws]\nmy-pd = "userlaws.my_pd:LAW"\n'
                                           .replace('"', ""))
    monkeypatch.syspath_prepend(str(site))
    clear_cache()
    yield site
    clear_cache()
    sys.modules.pop("userlaws.my_pd", None)
    sys.modules.pop("userlaws", None)


def test_the_plugin_is_found_listed_and_simulated(user_law, tmp_path, capsys):
    assert "my-pd" in available_laws()
    assert get_law("my-pd").description == "PD + gravity, from a plugin"
    sc = tmp_path / "mine.toml"
    sc.write_text('robot = "pelican"\nlaw = "my-pd"\nduration = 4.0\nq0 = [0.0, 0.0]\n'
                  '[params]\nK_p = 30.0\nK_d = [7.0, 3.0]\n'
                  '[reference]\nkind = "joint_sines"\noffset = [0.5, 1.0]\namplitude = 0.0\n')
    out = tmp_path / "out"
    assert main(["simulate", str(sc), "--no-figures", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["meta"]["law"] == "my-pd"
    assert max(s["metrics"]["joint_error_max"]) < 1e-3
    assert main(["list"]) == 0
    assert "my-pd" in capsys.readouterr().out


def test_the_plugin_refuses_a_robot_it_does_not_accept(user_law, tmp_path, capsys):
    sc = tmp_path / "puma.toml"
    sc.write_text('robot = "puma560_motors"\nlaw = "my-pd"\n')
    assert main(["simulate", str(sc), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "law 'my-pd' needs a two-joint planar arm" in err[0]


def test_a_broken_plugin_is_one_line(tmp_path, monkeypatch):
    site = tmp_path / "site"
    dist = site / "broken-0.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[servogen.laws]\nbroken = nowhere.at_all:LAW\n")
    monkeypatch.syspath_prepend(str(site))
    clear_cache()
    from servogen.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"law 'broken' \(nowhere.at_all:LAW\) cannot be "
                                            r"loaded: ModuleNotFoundError"):
        get_law("broken")


@pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="needs gcc and make")
def test_the_plugin_is_exported_to_c_and_its_harness_equals_the_simulation(user_law, tmp_path):
    """export-controller takes the user's law as it is (nothing of servogen changed): its
    harness gives the fused loop's torques and joint angles."""
    import numpy as np

    from servogen.deploy.build import STRICT_CFLAGS, make, run_harness
    from servogen.sim.law_loop import run_law
    from servogen.sim.law_scenario import make_law_run
    from servogen.sim.scenarios import load_scenario

    sc = tmp_path / "mine.toml"
    sc.write_text('robot = "pelican"\nlaw = "my-pd"\nduration = 0.5\nq0 = [0.0, 0.0]\n'
                  '[params]\nK_p = 30.0\nK_d = [7.0, 3.0]\n'
                  '[reference]\nkind = "joint_sines"\noffset = [0.5, 1.0]\namplitude = 0.1\n')
    assert main(["export-controller", str(sc), "--out", str(tmp_path / "c"), "--name",
                 "my_pd"]) == 0
    make(tmp_path / "c", "harness", cflags=STRICT_CFLAGS, cc="gcc")
    lines = run_harness(tmp_path / "c", 0.5).splitlines()
    head = lines[0].split(",")
    d = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    s = run_law(make_law_run(load_scenario(str(sc)))).signals
    n = s["t"].size
    for col, sig in (("tau", "tau"), ("q", "q"), ("q_d", "ref")):
        got = d[:n, [head.index(f"{col}_{i + 1}") for i in range(2)]]
        assert np.max(np.abs(got - s[sig])) <= 1e-9, col
