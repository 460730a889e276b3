"""How a sweep's point is run: one *runner* per kind of scenario.

A sweep's base scenario is either one of the paper's (:class:`servogen.sim.scenarios.
Scenario`, run by :func:`servogen.sim.simulation.simulate`) or a declared law's
(:class:`servogen.sim.law_scenario.LawScenario`, run by :func:`servogen.sim.law_loop.
run_law`). Everything else of a sweep — the spec, the expansion, the phases on Dask, the
rows on disk, the digest, the figures — is the same for both; what differs is here, behind
five methods:

- ``validate(data, source)``: the scenario of a point, validated (the expansion's check of
  every axis value);
- ``check(point)``: the run set up without running (nothing compiled): the metric columns
  its rows have, or None for a start that is a run outcome (``singular``);
- ``simulate(point, build_dir, duration, checked)``: the run, a :class:`~servogen.sim.
  result.Result`;
- ``row(result)``: its metrics as row columns (:mod:`servogen.sweep.results`);
- ``library_key(point)``: points with the same key use the same compiled libraries.

:func:`runner_for` picks the runner from a scenario's tables. Knows nothing of Dask or files.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from servogen.sim.law_loop import LawRun
    from servogen.sim.law_scenario import LawScenario
    from servogen.sim.result import Result
    from servogen.sim.scenarios import Scenario

# the paper's scenario keys that only change a run's start, length, measurement or the
# values of its compiled libraries' inputs (gains, cameras, bounds, true parameters, the
# circle's values: see servogen.control.parametric), never their C code (a key missing here
# only costs a compile during the runs)
RUN_ONLY = ("name", "description", "elbow", "theta_hat0_factor", "duration", "settle",
            "y_bound", "singular_tol", "y0", "measurement", "gains", "camera",
            "camera_nominal", "bounds")

# a declared law's: its gains and reference values are ``prm``, the true parameters,
# camera, torque limits and noise the plant's inputs (servogen.sim.law_loop.period_function)
LAW_RUN_ONLY = ("name", "description", "duration", "settle", "q0", "record_every", "y_bound",
                "q_error_bound", "params", "camera")
LAW_PLANT_RUN_ONLY = ("pi_scale", "torque_limits", "noise_q", "seed")


class Point(Protocol):
    """What a runner reads of a sweep's point (a :class:`servogen.sweep.expand.RunPoint`,
    which imports this module): its scenario's tables and the base scenario's file."""

    @property
    def scenario(self) -> dict[str, Any]: ...

    @property
    def source(self) -> str: ...


class PaperRunner:
    """The paper's scenarios: :func:`servogen.sim.run.make_run`, ``simulate`` on the fused
    loop, compiled (the per-sample loop when the measurement is rounded)."""

    kind = "paper"

    @staticmethod
    def validate(data: dict[str, Any], source: str) -> Scenario:
        """The point's scenario, validated.

        Parameters
        ----------
        data : dict
            The scenario's tables.
        source : str
            Where they came from.

        Returns
        -------
        servogen.sim.scenarios.Scenario
            The scenario.
        """
        from servogen.sim.scenarios import Scenario

        return Scenario(data, source)

    def scenario(self, point: Point) -> Scenario:
        """The point's scenario (a copy), validated.

        Parameters
        ----------
        point : servogen.sweep.expand.RunPoint
            The point.

        Returns
        -------
        servogen.sim.scenarios.Scenario
            The scenario.
        """
        return self.validate(copy.deepcopy(point.scenario), point.source)

    def check(self, point: Point) -> list[str] | None:
        """Set the point's run up without running it (nothing compiled).

        Parameters
        ----------
        point : servogen.sweep.expand.RunPoint
            The point.

        Returns
        -------
        list of str or None
            The metric columns, or None for a start that is a run outcome (``singular``).
        """
        from servogen.errors import ServogenError, Status, status_of
        from servogen.sim.run import make_run
        from servogen.sweep.results import metric_columns

        try:
            run = make_run(self.scenario(point), path="per-sample", compile=False, progress=False)
        except ServogenError as e:
            if status_of(e) is Status.SINGULAR:  # a run outcome, recorded by the run
                return None
            raise
        return metric_columns(int(run.model.n), list(run.meta["theta_names"]))

    def simulate(self, point: Point, build_dir: str | Path, duration: float | None = None,
                 checked: bool = False) -> Result:
        """``checked``: :meth:`check` passed, workspace included, so the simulator does not
        check the trajectory's workspace a second time.

        Parameters
        ----------
        point : servogen.sweep.expand.RunPoint
            The point.
        build_dir : str or pathlib.Path
            Where libraries are built.
        duration : float, optional
            The run's length (default the scenario's).
        checked : bool
            :meth:`check` passed.

        Returns
        -------
        servogen.sim.result.Result
            The run.
        """
        from servogen.sim.simulation import simulate

        return simulate(self.scenario(point), path="fused", compile=True, progress=False,
                        duration=duration, check_workspace=not checked, build_dir=build_dir)

    @staticmethod
    def row(result: Result) -> dict[str, Any]:
        """A run's metrics as row columns.

        Parameters
        ----------
        result : servogen.sim.result.Result
            The run.

        Returns
        -------
        dict
            Column -> value.
        """
        from servogen.sweep.results import metrics_row

        return metrics_row(result.metrics(), result.meta.get("theta_names", ()))

    @staticmethod
    def default_columns() -> list[str]:
        """The metric columns of a two-joint arm, for rows of runs whose set-up failed.

        Returns
        -------
        list of str
            The columns.
        """
        from servogen.sweep.results import metric_columns

        return metric_columns(2, [])

    @staticmethod
    def library_key(point: Point) -> str:
        """One per robot, law, trajectory kind, plant integration and loop (fused or not,
        and the fused loop's frame ring for a frame rate or latency).

        Parameters
        ----------
        point : servogen.sweep.expand.RunPoint
            The point.

        Returns
        -------
        str
            The key (JSON).
        """
        from servogen.sim.camera import Measurement
        from servogen.sim.fused import ring_size

        d = {k: v for k, v in point.scenario.items() if k not in RUN_ONLY}
        m = point.scenario.get("measurement", {})
        fused: bool | int  # the loop: per-sample (False), fused (True) or its ring's size
        if m.get("quantize", False):
            fused = False  # the per-sample loop
        elif m.get("latency", 0) or m.get("frame_rate") is not None:  # held frames: a ring
            meas = Measurement(frame_rate=m.get("frame_rate"), latency=m.get("latency", 0.0))
            fused = ring_size(*meas.frame_samples(float(point.scenario.get("T", 1e-3))))
        else:
            fused = True
        d["plant"] = {k: v for k, v in d.get("plant", {}).items()
                      if k not in ("pi_scale", "pi_true")}
        traj = dict(d.get("trajectory", {}))
        if traj.get("kind", "circle") == "circle":  # the circle's values are inputs
            d["trajectory"] = {"kind": "circle"}
        return json.dumps([d, fused, point.source], sort_keys=True, default=str)


class LawRunner:
    """A declared law's scenarios: :func:`servogen.sim.law_scenario.make_law_run` and the
    law loop (:func:`servogen.sim.law_loop.run_law`: fused and compiled on the servogen
    plant, the law's compiled step per sample on MuJoCo), one compiled library per law,
    robot, reference kind and plant integration."""

    kind = "law"

    @staticmethod
    def validate(data: dict[str, Any], source: str) -> LawScenario:
        """The point's scenario, validated.

        Parameters
        ----------
        data : dict
            The scenario's tables.
        source : str
            Where they came from.

        Returns
        -------
        servogen.sim.law_scenario.LawScenario
            The scenario.
        """
        from servogen.sim.law_scenario import LawScenario

        return LawScenario(data, source)

    def make_run(self, point: Point, duration: float | None = None,
                 backend: str | None = None) -> LawRun:
        """The point's run set up.

        Parameters
        ----------
        point : servogen.sweep.expand.RunPoint
            The point.
        duration : float, optional
            The run's length (default the scenario's).
        backend : str, optional
            The model's backend.

        Returns
        -------
        servogen.sim.law_loop.LawRun
            The run.
        """
        from servogen.sim.law_scenario import make_law_run

        return make_law_run(self.validate(copy.deepcopy(point.scenario), point.source),
                            duration=duration, backend=backend)

    def check(self, point: Point) -> list[str]:
        """Set the point's run up without running it (the law's graph built, nothing compiled).

        Parameters
        ----------
        point : servogen.sweep.expand.RunPoint
            The point.

        Returns
        -------
        list of str
            The metric columns.
        """
        from servogen.sweep.results import law_metric_columns

        run = self.make_run(point, backend="casadi")  # the law's graph built, nothing compiled
        blocks = [(b.name, b.size) for b in run.law.state_layout(run.model, run.params).blocks]
        return law_metric_columns(run.law.reference_kind, run.n, blocks,
                                  list(run.model.theta_names))

    def simulate(self, point: Point, build_dir: str | Path, duration: float | None = None,
                 checked: bool = False) -> Result:
        """Run the point (compiled law loop, or per sample on a plant without a generated step).

        Parameters
        ----------
        point : servogen.sweep.expand.RunPoint
            The point.
        build_dir : str or pathlib.Path
            Where libraries are built.
        duration : float, optional
            The run's length (default the scenario's).
        checked : bool
            :meth:`check` passed (unused).

        Returns
        -------
        servogen.sim.result.Result
            The run.
        """
        from servogen.sim.law_loop import run_law, run_law_per_sample

        run = self.make_run(point, duration)
        folder = Path(build_dir) / "laws"
        if getattr(run.plant, "plant_step_sx", None) is None:
            return run_law_per_sample(run, build_dir=folder)
        return run_law(run, compile=True, build_dir=folder)

    @staticmethod
    def row(result: Result) -> dict[str, Any]:
        """A run's metrics as row columns.

        Parameters
        ----------
        result : servogen.sim.result.Result
            The run.

        Returns
        -------
        dict
            Column -> value.
        """
        from servogen.sweep.results import law_metrics_row

        return law_metrics_row(result.metrics(), result.meta)

    @staticmethod
    def default_columns() -> list[str]:
        """The metric columns of a joint law on no joints, for rows of runs whose set-up failed.

        Returns
        -------
        list of str
            The columns.
        """
        from servogen.sweep.results import law_metric_columns

        return law_metric_columns("joint", 0, [], [])

    @staticmethod
    def library_key(point: Point) -> str:
        """One per law, robot, reference kind, plant engine and integration (``T``,
        substeps, ``v_s``): gains, reference values, true parameters, camera, torque
        limits and noise are run-time inputs.

        Parameters
        ----------
        point : servogen.sweep.expand.RunPoint
            The point.

        Returns
        -------
        str
            The key (JSON).
        """
        d = {k: v for k, v in point.scenario.items() if k not in LAW_RUN_ONLY}
        d["plant"] = {k: v for k, v in d.get("plant", {}).items() if k not in LAW_PLANT_RUN_ONLY}
        d["reference"] = {"kind": d.get("reference", {}).get("kind", "joint_sines")}
        return json.dumps([d, point.source], sort_keys=True, default=str)


PAPER, LAW = PaperRunner(), LawRunner()
Runner = PaperRunner | LawRunner


def runner_for(data: dict[str, Any]) -> Runner:
    """The runner of a scenario given as its tables: ``LAW`` for a declared law other
    than the paper's two (:func:`servogen.sim.law_scenario.is_law_scenario`), else
    ``PAPER``.

    Parameters
    ----------
    data : dict
        A scenario's tables.

    Returns
    -------
    PaperRunner or LawRunner
        The runner.
    """
    from servogen.sim.law_scenario import is_law_scenario

    return LAW if is_law_scenario(data) else PAPER
