"""Long runs (issue 28): the trajectory's workspace check costs one period, not the whole
run, still finds where a trajectory leaves, and a stop request ends it (and any set-up
step that calls :func:`servogen.util.interrupt.honour_stop`) at once."""

from __future__ import annotations

import signal
import time

import pytest

import servogen
from servogen.control.trajectories import Circle, Quintic, VelocityField
from servogen.errors import StopRequested, WorkspaceError
from servogen.sim.camera import Camera
from servogen.sim.ik import check_trajectory_workspace
from servogen.util.interrupt import current_stop, honour_stop, interruptible


@pytest.fixture(scope="module")
def model():
    return servogen.load("a465_planar", backend="casadi")


def test_horizons():
    assert Circle(omega=0.2).horizon() == pytest.approx(2 * 3.141592653589793 / 0.2)
    assert Circle(omega=-0.5).horizon() == pytest.approx(2 * 3.141592653589793 / 0.5)
    assert Circle(omega=0.0).horizon() == 0.0
    assert Quintic(t_f=3.0).horizon() == 3.0
    assert VelocityField().horizon() is None


def test_a_million_second_circle_is_checked_in_one_period(model, monkeypatch):
    c = Circle()
    calls = []
    real = Circle.evaluate
    monkeypatch.setattr(Circle, "evaluate", lambda self, t, out: calls.append(t) or real(self, t, out))
    check_trajectory_workspace(model, Camera(), c, 0.0, 1e6, c.initial(0.0))
    period = c.horizon()
    assert len(calls) <= period / 0.01 + 3  # one period every 10 ms, not 10^8 points
    assert max(calls) >= period  # ... the whole period


def test_a_long_circle_that_leaves_is_still_found(model):
    big = Circle(center=(265.0, 185.0), radius=140.0)
    with pytest.raises(WorkspaceError) as e:
        check_trajectory_workspace(model, Camera(), big, 0.0, 1e6, big.initial(0.0))
    with pytest.raises(WorkspaceError) as short:
        check_trajectory_workspace(model, Camera(), big, 0.0, 40.0, big.initial(0.0))
    assert e.value.t == short.value.t  # the same first time


def test_a_stop_request_ends_the_check(model):
    """A trajectory without a horizon over a long run: the check looks at the stop."""
    vf = VelocityField(y_f=(300.0, 200.0))
    with interruptible() as stop:
        assert current_stop() is stop
        stop.request(signal.SIGINT)
        t0 = time.monotonic()
        with pytest.raises(StopRequested, match="SIGINT during the trajectory's workspace"):
            check_trajectory_workspace(model, Camera(), vf, 0.0, 1e6, (300.0, 190.0))
        assert time.monotonic() - t0 < 60  # a hang bound, not a timing
    assert current_stop() is None
    honour_stop("nothing")  # no open block: nothing to honour


def test_honour_stop_reads_the_innermost_block():
    with interruptible() as outer:
        with interruptible() as inner:
            outer.request(signal.SIGTERM)
            honour_stop()  # the inner one was not asked
            inner.request(signal.SIGINT)
            with pytest.raises(StopRequested, match="SIGINT during the set-up"):
                honour_stop("the set-up")
        with pytest.raises(StopRequested, match="SIGTERM"):
            honour_stop()


@pytest.mark.slow
def test_simulate_a_million_seconds_stops_on_sigint_in_seconds(tmp_path):
    """The issue's command: once spent minutes in the workspace check, deaf to Ctrl-C."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1] / "src")
    proc = subprocess.Popen(
        [sys.executable, "-m", "servogen.cli", "simulate", "paper-circle", "--duration", "1e6",
         "--record-every", "1000", "--out", str(tmp_path / "o"), "--no-figures",
         "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        time.sleep(6)
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert time.monotonic() - t0 < 60  # a hang bound (it was minutes), not a timing
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted by SIGINT" in lines[0], err
