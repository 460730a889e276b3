"""Step-for-step agreement with the independent NumPy transcription (tests/reference_ivs.py)."""

import numpy as np
import pytest
import reference_ivs as R
from runtime_model import get_model

from servogen.sim.runner import simulate


@pytest.mark.parametrize("whole_step,core", [(False, "numpy"), (False, "generated"),
                                             (True, "numpy")])
def test_runtime_matches_reference_ivs(whole_step, core):
    ref = R.simulate_reference(1.0, np.radians(45.0), gains={"Gamma": 1000.0})
    # the reference starts elbow-up (q2 < 0) with Gamma = 1000 I: run the scenario there
    r = simulate("paper-circle-45", model=get_model(), duration=1.0, whole_step=whole_step,
                 core=core, progress=False, elbow="up", gains={"Gamma": 1000.0})
    n = len(ref["t"])
    for key in ("tau", "theta_hat", "y_hat", "y", "y_d"):
        np.testing.assert_allclose(r.signals[key][:n], np.asarray(ref[key]), rtol=0,
                                   atol=1e-9, err_msg=key)
