"""The compiled fused loop's C driver (sim/fused.py: driver_c, CompiledLoop): the period
repeated in a C loop, equal to CasADi's mapaccum of the same period, m samples at a time."""

import numpy as np
import pytest
from runtime_model import get_model

from servogen.codegen.compile import have_compiler
from servogen.sim import fused
from servogen.sim.record import record_layout
from servogen.sim.run import make_run

pytestmark = pytest.mark.skipif(not have_compiler(), reason="no C compiler")


def _inputs(run, chunk):
    ctrl, plant = run.controller, run.plant
    plant.reset(run.q0)
    ctrl.reset(0.0, run.q0, plant.image())
    prm, pp = fused.fused_parameters(ctrl, plant)
    nr = record_layout(plant.n, ctrl.p)[1]
    args = (ctrl.x.copy(), plant.x.copy(), np.arange(chunk) * run.T, np.zeros((chunk, 2)), prm, pp)
    outs = (np.full((chunk, ctrl.x.size), np.nan), np.full((chunk, 2 * plant.n), np.nan),
            np.full((nr, chunk), np.nan))  # the record signal-major
    return args, outs


def test_driver_equals_mapaccum_and_runs_only_m_samples(tmp_path, monkeypatch):
    monkeypatch.setenv("SERVOGEN_C_MATH", "libm")   # the interpreter's math: equal bit for bit
    run = make_run("paper-circle", model=get_model(), duration=0.05, compile=False)
    chunk = 8
    loop, _ = fused.compiled_fused(run.controller, run.plant, chunk, tmp_path)
    args, outs = _inputs(run, chunk)
    call = loop.bind(args, outs, chunk)
    call(5)
    assert np.all(np.isfinite(outs[2][:, :5])) and np.all(np.isnan(outs[2][:, 5:]))
    F = fused.fused_function(run.controller, run.plant, chunk)
    ref = F(*[a.T if a.ndim == 2 else a for a in args])
    for got, want in zip(outs[:2], ref[:2]):
        np.testing.assert_array_equal(got[:5], np.asarray(want).T[:5])
    np.testing.assert_array_equal(outs[2][:, :5], np.asarray(ref[2])[:, :5])
    with pytest.raises(ValueError, match="bound for 1 to 8"):
        call(9)
