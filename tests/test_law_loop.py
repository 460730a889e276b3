"""A declared law on a plant (servogen.sim.law_loop, law_scenario): the compiled fused loop,
the interpreted one and the per-sample loop agree; scenarios of joint-space laws run from
the command line; torque limits saturate; a mismatch is one line, exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

import servogen
from servogen.cli import main
from servogen.control.laws import get_law
from servogen.control.trajectories import JointSines
from servogen.sim.law_loop import LawRun, run_law, run_law_per_sample
from servogen.sim.rk4_plant import Plant


def _run(name, duration=0.3, limits=None, **params):
    model = servogen.load("pelican")
    law = get_law(name)
    ref = JointSines(offset=[0.3, 1.2], amplitude=[0.2, 0.1], frequency=[0.5, 0.7])
    plant = Plant(model, np.zeros(8), pi_true=1.2 * np.asarray(model.pi_nominal), T=1e-3,
                  substeps=4)
    return LawRun(law, law.parameters(model, **params), ref, model, plant, [0.1, 1.0],
                  duration, 1e-3, torque_limits=limits)


GAINS = {"pd-gravity": {}, "computed-torque": {},
         "slotine-li": {"Lambda": 10.0, "K_D": [20.0, 5.0], "Gamma": 5.0}}


@pytest.mark.parametrize("law", sorted(GAINS))
def test_compiled_interpreted_and_per_sample_loops_agree(law):
    run = _run(law, **GAINS[law])
    a = run_law(run, compile=True, chunk=128)
    b = run_law(run, compile=False, chunk=128)
    c = run_law_per_sample(run)
    assert a.status == b.status == c.status == "ok"
    assert len(a.signals["t"]) == 300
    for key in ("q", "qd", "tau", "x", "ref"):
        np.testing.assert_allclose(a.signals[key], b.signals[key], rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(a.signals[key], c.signals[key], rtol=1e-9, atol=1e-9)


def test_slotine_li_tracks_and_adapts_on_the_pelican():
    """From theta_hat(0) = 0.5 theta_nominal on a plant 20 % heavier: the start transient
    of about 0.2 rad falls below 5 mrad (the plant's Coulomb friction, which the model
    does not have, leaves a residual of a few mrad at these gains)."""
    run = _run("slotine-li", duration=8.0, **GAINS["slotine-li"])
    r = run_law(run)
    m = r.metrics(settle=4.0)
    assert r.status == "ok"
    t, e = r.signals["t"], np.abs(r.signals["q"] - r.signals["ref"])
    assert e[t < 1].max() > 0.1
    assert max(m["joint_error_max"]) < 5e-3, m["joint_error_max"]
    th = r.signals["x"]
    assert np.linalg.norm(th[-1] - th[0]) > 1e-2 * np.linalg.norm(th[0])  # theta_hat moved


def test_torque_limits_saturate_and_are_reported():
    run = _run("pd-gravity", duration=0.2, limits=[5.0, 5.0], K_p=500.0)
    r = run_law(run)
    assert np.max(np.abs(r.signals["tau"])) <= 5.0 + 1e-12
    m = r.metrics()
    assert 0 < m["saturated_fraction"] <= 1
    assert np.any(r.signals["sat"] == 1)


def test_packaged_pd_gravity_scenario_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "pelican-pd-gravity", "--duration", "4", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["meta"]["law"] == "pd-gravity" and s["meta"]["space"] == "joint"
    assert max(s["metrics"]["joint_error_max"]) < 1e-6  # regulation with exact gravity
    for f in ("joint_error", "torques", "law_state"):
        assert (out / "figures" / f"{f}.png").is_file()
    assert "law pd-gravity, robot pelican" in capsys.readouterr().out


def test_a_joint_scenario_with_a_bad_gain_is_one_line(tmp_path, capsys):
    sc = tmp_path / "bad.toml"
    sc.write_text('robot = "pelican"\nlaw = "pd-gravity"\n[params]\nK_p = -1.0\n')
    assert main(["simulate", str(sc), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "K_p" in err[0] and "pd-gravity" in err[0]


def test_a_spatial_arm_under_kelly_is_refused_before_building(tmp_path, capsys):
    sc = tmp_path / "k.toml"
    sc.write_text('robot = "puma560"\nlaw = "kelly-1996"\nq0 = [0, 0, 0, 0, 0, 0]\n'
                  '[reference]\nkind = "point"\ny_d = [300, 200]\n')
    assert main(["simulate", str(sc), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "law 'kelly-1996' needs a two-joint planar arm" in err[0]
    assert not (tmp_path / "o").exists()


def test_kelly_regulates_to_the_image_target_from_the_papers_start(tmp_path):
    """kelly-1996 from the paper's start (the image of y_d(0) = (265, 125) px) to the
    circle's centre (265, 185) px: within 0.1 px after 12 s (the issue's target)."""
    out = tmp_path / "k"
    assert main(["simulate", "a465-kelly-1996", "--no-figures", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    err = s["metrics"]["image_error_max_px"]
    assert max(err) < 0.1, err
    assert s["meta"]["reference_kind"] == "image"
