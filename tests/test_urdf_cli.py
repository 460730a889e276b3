"""``servogen generate robot.urdf --base --tip [--name]``; bad URDFs and options exit 2 with
one line; ``servogen generate my.toml`` writes ./generated/<name> and ``servogen.load``
finds it there, then the packaged presets; its error lists where it looked."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_urdf import PRISMATIC_URDF

import servogen
from servogen.cli import main as cli_main
from servogen.errors import ModelNotFound
from servogen.model.loader import build_root, cache_root, presets_root
from servogen.robots import from_dict, load_urdf

TOML = """\
name = "my_arm"
kind = "planar"
[[links]]
length = 0.4
m = 3.0
cx = 0.2
Izz = 0.05
[[links]]
length = 0.3
m = 1.2
cx = 0.12
Izz = 0.01
"""


def test_generate_urdf_from_the_command_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "slider.urdf").write_text(PRISMATIC_URDF)
    assert cli_main(["generate", "slider.urdf", "--base", "base", "--tip", "tool", "--name", "slider"]) == 0
    assert "slider: generated" in capsys.readouterr().out
    man = json.loads((tmp_path / "generated" / "slider" / "manifest.json").read_text())
    assert man["n"] == 3 and man["description"]["chain"]["joints"][1]["type"] == "prismatic"
    assert from_dict(man["description"]) == load_urdf("slider.urdf", base="base", tip="tool", name="slider")
    m = servogen.load("slider", backend="casadi")          # found in ./generated
    assert m.path == tmp_path / "generated" / "slider"
    q = np.array([0.1, 0.05, -0.3])
    np.testing.assert_allclose(m.regressor(q, q, q) @ m.theta_nominal, m.inverse_dynamics(q, q, q, m.pi_nominal),
                               rtol=1e-12, atol=1e-12)
    assert cli_main(["generate", "slider.urdf", "--base", "base", "--tip", "tool", "--name", "slider"]) == 0
    assert "up to date" in capsys.readouterr().out


@pytest.mark.parametrize("argv, words", [
    (["slider.urdf"], ["--base LINK and --tip LINK"]),
    (["slider.urdf", "--base", "base", "--tip", "nowhere"], ["no link 'nowhere'"]),
    (["slider.urdf", "--base", "base", "--tip", "tool", "--name", "9 bad"], ["C identifier"]),
    (["notxml.urdf", "--base", "a", "--tip", "b"], ["not XML"]),
    (["loop.urdf", "--base", "base", "--tip", "tool"], ["closed loop", "'jloop'"]),
    (["mimic.urdf", "--base", "base", "--tip", "tool"], ["mimic"]),
    (["floating.urdf", "--base", "base", "--tip", "tool"], ["'floating'", "supported"]),
    (["slider.urdf", "--base", "l2", "--tip", "l1"], ["no chain from 'l2' to 'l1'"]),
    (["my.toml", "--base", "a", "--tip", "b"], ["URDF files only"]),
    (["my.toml", "--name", "9 bad"], ["C identifier"]),
])
def test_bad_generate_inputs_exit_2_with_one_line(tmp_path, argv, words):
    (tmp_path / "slider.urdf").write_text(PRISMATIC_URDF)
    (tmp_path / "notxml.urdf").write_text("robot: not xml\n")
    (tmp_path / "loop.urdf").write_text(PRISMATIC_URDF.replace(
        "</robot>", '<joint name="jloop" type="fixed"><parent link="l3"/><child link="l1"/></joint></robot>'))
    (tmp_path / "mimic.urdf").write_text(PRISMATIC_URDF.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><mimic joint="j1"/>'))
    (tmp_path / "floating.urdf").write_text(PRISMATIC_URDF.replace('name="j3" type="continuous"', 'name="j3" type="floating"'))
    (tmp_path / "my.toml").write_text(TOML)
    p = subprocess.run([sys.executable, "-m", "servogen.cli", "generate", *argv], cwd=tmp_path,
                       check=False, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    for w in words:
        assert w in lines[0]


def test_generate_toml_writes_dot_generated_and_load_finds_it(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SERVOGEN_GENERATED", raising=False)
    (tmp_path / "my.toml").write_text(TOML)
    assert cli_main(["generate", "my.toml"]) == 0
    assert (tmp_path / "generated" / "my_arm" / "manifest.json").is_file()
    assert servogen.load("my_arm", backend="casadi").path == tmp_path / "generated" / "my_arm"
    # presets come from the package when there is no ./generated/<preset>
    assert servogen.load("pelican", backend="casadi").path == presets_root() / "pelican"
    with pytest.raises(ModelNotFound) as e:
        servogen.load("not_an_arm", backend="casadi")
    msg = str(e.value)
    assert str(tmp_path / "generated" / "not_an_arm") in msg and str(presets_root() / "not_an_arm") in msg
    assert "servogen generate not_an_arm.toml" in msg
    with pytest.raises(ModelNotFound, match="servogen generate puma560`"):
        monkeypatch.setattr("servogen.model.loader.presets_root", lambda: tmp_path / "nothing")
        servogen.load("puma560", backend="casadi")


def test_cache_folders(tmp_path, monkeypatch):
    monkeypatch.delenv("SERVOGEN_BUILD_DIR", raising=False)
    monkeypatch.setenv("SERVOGEN_CACHE", str(tmp_path / "c"))
    assert cache_root() == tmp_path / "c" and build_root() == tmp_path / "c" / "build"
    monkeypatch.delenv("SERVOGEN_CACHE")
    root = cache_root()
    package = presets_root().parent                     # the servogen package (sources or site-packages)
    assert root.is_absolute() and root.name == "servogen" and not root.is_relative_to(package.parent)
    if sys.platform.startswith("linux"):
        base = os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
        assert root == Path(base) / "servogen"
