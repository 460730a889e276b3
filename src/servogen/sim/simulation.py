"""Running a scenario: ``simulate(scenario, **overrides) -> Result``.

:func:`simulate` sets the run up (:func:`servogen.sim.run.make_run`) and executes it
with the loop the run chose (:func:`execute`): the fused loop (:mod:`servogen.sim.fused`,
the default) or the per-sample loop (:mod:`servogen.sim.loop`, ``path="per-sample"``).
:func:`reference_gamma` is a tuning aid built on the same set-up.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from servogen.sim.fused import run_fused
from servogen.sim.loop import run_closed_loop
from servogen.sim.run import Run, make_run

if TYPE_CHECKING:
    from servogen.sim.result import Result
    from servogen.sim.rk4_plant import Plant
    from servogen.sim.scenarios import Scenario
    from servogen.util.interrupt import StopRequest


def execute(run: Run, stop: StopRequest | None = None) -> Result:
    """Run a :class:`~servogen.sim.run.Run` with its loop; returns the Result.

    ``stop``: a :class:`servogen.util.interrupt.StopRequest` (or any object with
    ``requested``), checked between chunks of samples; the run then ends with status
    ``interrupted`` and the samples so far.

    Parameters
    ----------
    run : servogen.sim.run.Run
        The run, as :func:`servogen.sim.run.make_run` sets it up.
    stop : servogen.util.interrupt.StopRequest, optional
        Checked between chunks of samples (see above).

    Returns
    -------
    servogen.sim.result.Result
        The recorded run, with its status.
    """
    kw = dict(progress=run.progress, y_bound=run.y_bound, meta=run.meta,
              desc=run.meta["scenario"]["name"], record_every=run.record_every,
              settle=run.settle, stop=stop)
    if run.path == "fused":
        # the fused path is chosen for a plant with a generated step only (fused_eligible)
        plant = cast("Plant", run.plant)
        return run_fused(run.controller, plant, run.measurement, run.q0, run.duration,
                         run.T, compile=run.compile, build_dir=run.build_dir, **kw)
    return run_closed_loop(run.controller, run.plant, run.measurement, run.q0, run.duration,
                           run.T, **kw)


def simulate(scenario: str | Path | dict[str, Any] | Scenario, stop: StopRequest | None = None,
             **overrides: Any) -> Result:
    """Run a scenario and return its :class:`~servogen.sim.result.Result`.

    Parameters
    ----------
    scenario : str, pathlib.Path, dict or Scenario
        A packaged scenario name (``"paper-circle"``), a TOML file, or its content.
    **overrides
        ``phi``, ``phi_nominal`` (degrees), ``law`` ("adaptive"|"nonadaptive"),
        ``duration``, ``T``, ``substeps``, ``integrator``, ``path`` ("fused", the default,
        or "per-sample": the :class:`~servogen.control.controller.Controller`, one sample
        per call), ``compile`` (default: when a C compiler is found), ``build_dir``,
        ``progress``, ``backend``, ``gains`` (dict), ``measurement`` (dict), ``elbow``,
        ``theta_hat0_factor``, ``disturbance`` (callable ``d(t, q, qd)``), ``pi_true``,
        ``model`` (a loaded model), ``trajectory``, ``check_workspace``, ``y_bound``,
        ``theta_update`` ("implicit"|"explicit"), ``inspect``, ``record_every`` (keep
        every n-th sample; the metrics use all), ``settle`` (s). An unknown override is a
        ``TypeError``; a bad value a :class:`~servogen.errors.ScenarioError`.
        Overriding ``phi`` alone keeps the scenario's ``phi' - phi`` offset.
    stop : StopRequest or None
        See :func:`execute`.

    Returns
    -------
    Result
        The run, with ``status`` "ok", "interrupted", "diverged", "non-finite" or
        "singular".
    """
    return execute(make_run(scenario, **overrides), stop=stop)


def reference_gamma(scenario: str | Path | dict[str, Any] | Scenario, gamma: float = 100.0,
                    n_samples: int = 200, **overrides: Any) -> tuple[float, ...]:
    """Per-parameter ``Gamma`` scaled to the regressor's columns along the reference.

    Samples ``y_d, y_d', y_d''`` over the run, maps ``y_d`` to joint angles through the
    *nominal* camera (what the controller knows) and calls
    :func:`servogen.control.gains.scaled_gamma`; pass the result as
    ``simulate(..., gains={"Gamma": ...})``.

    An aid for exploring, not a tuned default: on ``paper-circle`` the median-normalised
    scaling with ``gamma=100`` gives the smallest columns ``Gamma`` below 1 and the loop
    diverges within 0.1 s; renormalised so that its smallest entry is 100 it is stable,
    but the gravity parameters then get ``Gamma`` ~1e6–1e7 and barely adapt.

    Parameters
    ----------
    scenario : str, pathlib.Path, dict or Scenario
        The scenario whose reference is sampled (as for :func:`simulate`).
    gamma : float
        The median ``Gamma`` the scaling is normalised to.
    n_samples : int
        The number of points sampled along the reference.
    **overrides
        Scenario overrides, as for :func:`simulate`.

    Returns
    -------
    tuple of float
        One ``Gamma`` per base parameter (:func:`servogen.control.gains.scaled_gamma`'s).
    """
    from servogen.control.gains import scaled_gamma
    from servogen.sim.ik import ik_image

    r = make_run(scenario, **dict(overrides, compile=False, path="per-sample"))
    # a copy rolled forward (Any: evaluate is defined by Trajectory's subclasses)
    traj: Any = copy.deepcopy(r.trajectory)
    cam = r.camera_nominal
    traj.reset(0.0, r.model.image(r.q0, r.camera.vector()))
    dt = r.duration / n_samples
    qs, vs, as_ = [], [], []
    out = np.zeros((3, 2))
    elbow = overrides.get("elbow") or r.scenario.get("elbow")
    for i in range(n_samples + 1):
        traj.evaluate(i * dt, out)
        qs.append(ik_image(r.model, cam, out[0], elbow=elbow))
        vs.append(out[1].copy())
        as_.append(out[2].copy())
        traj.advance(i * dt, dt)
    return scaled_gamma(r.model, cam.vector(), qs, vs, as_, gamma=gamma)
