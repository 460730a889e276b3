"""A scenario can name the user's own robot: a description TOML (generated on first use)
or a generated folder, by a path relative to the scenario file."""

import numpy as np
import pytest

from servogen.errors import ScenarioError
from servogen.sim.simulation import simulate

ROBOT = """
name = "my_arm"
kind = "planar"
[[links]]
length = 0.30
m = 1.8
cx = 0.14
Izz = 0.018
fv = 0.4
fc = 0.2
zeros = ["cy"]
[[links]]
length = 0.32
m = 1.2
cx = 0.15
Izz = 0.012
fv = 0.25
fc = 0.15
zeros = ["cy"]
"""

SCENARIO = """
name = "my-circle"
robot = "{robot}"
duration = 1.0
[camera]
alpha = 72727.0
focal = 0.008
o3 = 1.2
phi_deg = 0.0
o1 = 0.413
o2 = 0.137
u0 = 320.0
v0 = 240.0
[trajectory]
kind = "circle"
center = [265.0, 185.0]
radius = 40.0
omega = 0.2
[gains]
Gamma = 1000.0
"""


def test_scenario_with_a_robot_description_relative_to_the_file(tmp_path, monkeypatch):
    monkeypatch.setenv("SERVOGEN_BUILD_DIR", str(tmp_path / "build"))
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "my_arm.toml").write_text(ROBOT)
    sc = tmp_path / "my-circle.toml"
    sc.write_text(SCENARIO.format(robot="robots/my_arm.toml"))
    monkeypatch.chdir("/")  # the path is resolved from the scenario's folder, not the cwd
    r = simulate(str(sc), progress=False)
    assert r.status == "ok", r.message
    assert r.meta["robot"] == "my_arm"
    assert np.all(np.isfinite(r.y)) and r.t[-1] == pytest.approx(1.0)
    assert (tmp_path / "build" / "models" / "my_arm" / "manifest.json").is_file()


def test_missing_robot_description_is_named(tmp_path):
    sc = tmp_path / "bad.toml"
    sc.write_text(SCENARIO.format(robot="nowhere/arm.toml"))
    with pytest.raises(ScenarioError, match="nowhere/arm.toml"):
        simulate(str(sc), progress=False)
