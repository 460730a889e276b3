"""MuJoCo's warnings go to servogen's messages, never into MUJOCO_LOG.TXT in the user's
working folder (issue 21, item 8)."""

import os
import subprocess
import sys

import pytest

pytest.importorskip("mujoco")

_CODE = """
import numpy as np
from servogen.sim.mjcf import import_mujoco
mujoco = import_mujoco()
m = mujoco.MjModel.from_xml_string(
    '<mujoco><worldbody><body><joint type="hinge"/><geom size="0.1"/></body>'
    '</worldbody></mujoco>')
d = mujoco.MjData(m)
for _ in range(8):
    mujoco.mj_resetData(m, d)   # (MuJoCo warns once per kind until a reset)
    d.qpos[0] = np.nan          # MuJoCo warns: bad QPOS
    mujoco.mj_step(m, d)
from servogen.sim import mjcf
print("warned", len(mjcf._mujoco_warnings))
"""


def test_a_mujoco_warning_stays_out_of_the_working_folder(tmp_path):
    out = subprocess.run([sys.executable, "-c", _CODE], cwd=tmp_path, capture_output=True,
                         text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "warned 8"    # MuJoCo did warn, eight times ...
    assert list(tmp_path.iterdir()) == []      # ... and wrote no MUJOCO_LOG.TXT here
    lines = out.stderr.strip().splitlines()
    assert lines[0].startswith("MuJoCo warning: Nan, Inf or huge value in QPOS"), lines
    assert len(lines) == 6 and "not shown" in lines[-1]  # five, then one line for the rest


def test_the_plant_routes_its_warnings(tmp_path, monkeypatch):
    from servogen.sim import mjcf

    mujoco = mjcf.import_mujoco()
    assert mujoco.get_mju_user_warning() is mjcf.mujoco_warning
