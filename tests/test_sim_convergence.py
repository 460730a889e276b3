"""Acceptance: the paper's scenarios converge (the paper's section 10 table), measured after 15 s."""

import time

import numpy as np
import pytest
from runtime_model import get_model

from servogen.sim.simulation import simulate

DURATION = 30.0  # > 15 s settling + one half-period; 40 s runs are the demo's


@pytest.fixture(scope="module")
def model():
    return get_model()


def _run(model, scenario, **kw):
    t0 = time.perf_counter()
    r = simulate(scenario, model=model, duration=DURATION, path="fused", progress=False, **kw)
    m = r.metrics(settle=15.0)
    print(f"{scenario} {kw}: {r.status} track {np.round(m['tracking_max_px'], 3)} px, "
          f"obs {np.round(m['observation_max_px'], 3)} px, wall {time.perf_counter() - t0:.1f} s")
    assert r.status == "ok", r.message
    return r, m


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper-circle", "paper-circle-45"])
def test_paper_circle_converges(model, scenario):
    r, m = _run(model, scenario)
    assert max(m["tracking_max_px"]) < 1.0
    assert max(m["observation_max_px"]) < 0.1
    assert m["theta_hat_in_bounds"]


@pytest.mark.slow
def test_paper_circle_misaligned(model):
    r, m = _run(model, "paper-circle-misaligned")
    assert abs(r.meta["phi_deg"] - r.meta["phi_nominal_deg"] - np.degrees(0.5)) < 1e-9
    assert max(m["tracking_max_px"]) < 1.5
    assert m["theta_hat_in_bounds"]


@pytest.mark.slow
def test_nonadaptive_law(model):
    r, m = _run(model, "paper-circle", law="nonadaptive")
    assert max(m["tracking_max_px"]) < 1.5
    np.testing.assert_array_equal(r.theta_hat[-1], r.theta_hat[0])  # adaptation off


@pytest.mark.slow
def test_runtime_path_converges_too(model):
    """The per-sample runtime path, not only the fused loop."""
    r = simulate("paper-circle-45", model=model, duration=DURATION, progress=False,
                 path="per-sample")
    m = r.metrics(settle=15.0)
    assert max(m["tracking_max_px"]) < 1.0 and max(m["observation_max_px"]) < 0.1
