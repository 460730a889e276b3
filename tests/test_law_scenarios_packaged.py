"""The packaged joint-space scenarios on spatial arms: a URDF robot named in a scenario
(its effort limits read from the file), the PUMA 560 Slotine-Li run on the MuJoCo plant
against servogen's own plant, MuJoCo saturating at the torque limits, and the adaptive
law's estimate reported against the truth."""

from __future__ import annotations

import json
import shutil
import tomllib

import numpy as np
import pytest

import servogen
from servogen.cli import main
from servogen.errors import ScenarioError
from servogen.robots.urdf import urdf_limits
from servogen.sim.law_loop import run_law
from servogen.sim.law_scenario import LawScenario, make_law_run
from servogen.sim.scenarios import load_scenario, scenario_dir

UR5 = scenario_dir() / "urdf" / "ur5.urdf"


def _scenario(name, **changes):
    data = tomllib.loads((scenario_dir() / f"{name}.toml").read_text())
    for k, v in changes.items():
        table, _, key = k.rpartition(".")
        (data.setdefault(table, {}) if table else data)[key] = v
    return LawScenario(data, str(scenario_dir() / f"{name}.toml"))


def test_urdf_limits_as_written():
    lim = urdf_limits(UR5)
    assert [lim[j].effort for j in ("shoulder_pan_joint", "elbow_joint", "wrist_3_joint")] \
        == [150.0, 150.0, 28.0]
    assert lim["elbow_joint"].lower == -3.14159265359 and lim["wrist_1_joint"].velocity == 3.2
    assert "ee_fixed_joint" not in lim  # a fixed joint writes no <limit>


def test_ur5_scenario_generates_from_its_urdf_with_the_effort_limits():
    run = make_law_run(_scenario("ur5-slotine-li"), duration=0.05)
    assert run.model.name == "ur5" and run.model.n == 6
    assert run.torque_limits.tolist() == [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
    assert run.meta["torque_limits_from"] == "urdf"
    # the model is the URDF's: its mass matrix is the one Pinocchio computes from the file
    pin = pytest.importorskip("pinocchio")
    pm = pin.buildModelFromUrdf(str(UR5))
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(-2, 2, 6)
        M = pin.crba(pm, pm.createData(), q)
        M = np.triu(M) + np.triu(M, 1).T
        H = np.asarray(run.model.inertia(q, run.model.pi_nominal), float)
        assert np.max(np.abs(H - M)) < 1e-10 * (1 + np.max(np.abs(M)))


def test_scenario_limits_override_the_urdf_and_are_checked():
    run = make_law_run(_scenario("ur5-slotine-li", **{"plant.torque_limits": 10.0}), duration=0.05)
    assert run.torque_limits.tolist() == [10.0] * 6 and run.meta["torque_limits_from"] == "scenario"
    with pytest.raises(ScenarioError, match="torque_limits has 2 values.*6 joints"):
        make_law_run(_scenario("ur5-slotine-li", **{"plant.torque_limits": [1.0, 2.0]}))
    with pytest.raises(ScenarioError, match=r"must be > 0"):
        make_law_run(_scenario("ur5-slotine-li", **{"plant.torque_limits": [0.0] * 6}))


@pytest.mark.parametrize("table, match", [
    ('urdf = "missing.urdf"\nbase = "base_link"\ntip = "ee_link"', "is not a file"),
    ('urdf = "UR5"\nbase = "base_link"', "tip"),
    ('urdf = "UR5"\nbase = "base_link"\ntip = "ee_link"\ncolour = 1', "colour"),
    ('urdf = "UR5"\nbase = "base_link"\ntip = "no_such_link"', "no_such_link"),
])
def test_a_bad_urdf_table_is_one_line_exit_2(tmp_path, capsys, table, match):
    text = (scenario_dir() / "ur5-slotine-li.toml").read_text()
    start, end = text.index("[robot]"), text.index("[params]")
    text = text[:start] + "[robot]\n" + table.replace("UR5", UR5.as_posix()) + "\n\n" + text[end:]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code = main(["simulate", str(path), "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and match in err[0] and "Traceback" not in err[0]


def test_mujoco_saturates_at_the_torque_limits():
    from servogen.sim.camera import Camera
    from servogen.sim.mujoco_plant import MujocoPlant

    model = servogen.load("puma560")
    lim = np.array([5.0, 4.0, 3.0, 2.0, 1.0, 0.5])
    limited = MujocoPlant(model, Camera(), T=1e-3, substeps=2, torque_limits=lim)
    free = MujocoPlant(model, Camera(), T=1e-3, substeps=2)
    assert 'ctrlrange="-0.5 0.5"' in limited.xml and "ctrlrange" not in free.xml
    q0 = np.array([0.1, -0.4, 0.3, 0.2, 0.3, 0.1])
    for p in (limited, free):
        p.reset(q0)
    big = 1e3 * np.array([1, -1, 1, -1, 1, -1])
    limited.step(0.0, big)
    free.step(0.0, np.clip(big, -lim, lim))
    assert np.array_equal(limited.q, free.q) and np.array_equal(limited.qd, free.qd)


@pytest.mark.slow
def test_puma560_slotine_li_on_mujoco_tracks_as_on_servogens_plant():
    """The packaged MuJoCo scenario (per-sample loop) and the fused loop on servogen's RK4
    plant integrate the same dynamics: their joint errors agree closely, both track within
    the issue's 1e-3 rad after 10 s, and theta_hat moves towards theta."""
    a = run_law(make_law_run(load_scenario("puma560-slotine-li-mujoco"), duration=12.0))
    b = run_law(make_law_run(load_scenario("puma560-slotine-li"), duration=12.0))
    assert a.meta["path"] == "per-sample" and b.meta["path"] == "fused"
    ma, mb = a.metrics(), b.metrics()
    assert a.status == b.status == "ok"
    assert max(ma["joint_error_max"]) < 1e-3 and max(mb["joint_error_max"]) < 1e-3
    assert np.max(np.abs(a.signals["q"] - b.signals["q"])) < 1e-5  # rad, over 12 s
    assert ma["theta_hat_error_start"] == pytest.approx(0.5)
    assert ma["theta_hat_error_end"] < 0.45


def test_simulate_prints_and_records_the_estimate_error(tmp_path, capsys):
    code = main(["simulate", "pelican-pd-gravity", "--out", str(tmp_path / "pd"), "--no-progress",
                 "--no-figures", "--duration", "0.2"])
    out = capsys.readouterr().out
    assert code == 0 and "theta_hat" not in out  # no estimate: nothing to report
    src = scenario_dir() / "puma560-slotine-li.toml"
    shutil.copy(src, tmp_path / "sl.toml")
    code = main(["simulate", str(tmp_path / "sl.toml"), "--out", str(tmp_path / "sl"),
                 "--no-progress", "--no-figures", "--duration", "0.5"])
    out = capsys.readouterr().out
    m = json.loads((tmp_path / "sl" / "summary.json").read_text())["metrics"]
    assert code == 0 and "|theta_hat - theta| / |theta| = 0.5 at the start" in out
    assert m["theta_hat_error_start"] == pytest.approx(0.5, rel=1e-12)
    x = np.load(tmp_path / "sl" / "result.npz")["x"]  # the law state: theta_hat
    theta = np.asarray(servogen.load("puma560_motors").theta_nominal)
    assert m["theta_hat_error_end"] == pytest.approx(
        np.linalg.norm(x[-1] - theta) / np.linalg.norm(theta), rel=1e-12)
    assert m["theta_hat_error_end"] != pytest.approx(0.5, rel=1e-3)  # it moved
