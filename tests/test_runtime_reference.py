"""Step-for-step agreement with the independent NumPy transcription (tests/reference_ivs.py)."""

import ast
from pathlib import Path

import numpy as np
import pytest
import reference_ivs as R
from runtime_model import get_model

from servogen.sim.simulation import simulate


@pytest.mark.parametrize("path,compile_", [("per-sample", False), ("fused", False),
                                           ("per-sample", True), ("fused", True)])
def test_runtime_matches_reference_ivs(path, compile_, tmp_path):
    ref = R.simulate_reference(1.0, np.radians(45.0), gains={"Gamma": 1000.0})
    # the reference starts elbow-up (q2 < 0) with Gamma = 1000 I: run the scenario there
    r = simulate("paper-circle-45", model=get_model(), duration=1.0, path=path,
                 compile=compile_, build_dir=str(tmp_path), progress=False, elbow="up",
                 gains={"Gamma": 1000.0})
    assert r.meta["path"] == path
    n = len(ref["t"])
    for key in ("tau", "theta_hat", "y_hat", "y", "y_d"):
        np.testing.assert_allclose(r.signals[key][:n], np.asarray(ref[key]), rtol=0,
                                   atol=1e-9, err_msg=key)


def test_reference_imports_nothing_from_servogen():
    """The reference is independent: no import of servogen, at any level of the file."""
    tree = ast.parse(Path(R.__file__).read_text())
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            names.append(node.module or "")
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") == "__import__":
            names += [a.value for a in node.args if isinstance(a, ast.Constant)]
    assert names, "the parse found no imports at all"
    tops = {n.split(".")[0] for n in names}
    assert "numpy" in tops
    assert not tops & {"servogen", "casadi"}, names  # its own NumPy, not our graphs
