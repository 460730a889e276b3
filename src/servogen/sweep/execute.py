"""Running a sweep's runs on a Dask client (made by :mod:`servogen.sweep.cluster`).

Three phases, each a ``client.map`` of plain functions on :class:`~servogen.sweep.expand.
RunPoint` objects (nothing but data crosses to the workers):

1. **check** every run's set-up (:func:`check_point`: the paper's ``make_run`` — gains,
   camera, bounds, measurement, start, the trajectory's workspace — or a declared law's
   ``make_law_run`` — the law against the robot, its gains per joint, the start; nothing
   compiled, nothing run) — a bad value stops the sweep before any run, naming the run's
   axis values;
2. **prepare** the compiled libraries: one short run per distinct library configuration
   (:func:`library_key`), so each library is generated and compiled once, keyed by the
   hash of its C source, in the worker's build folder (shared by the worker processes of
   one machine); the runs then find it built;
3. **run** (:func:`run_point`): each run on its fused loop, compiled (the paper's
   ``simulate``; a declared law's ``run_law``). A run that diverges, meets a singular
   configuration or raises becomes a row with its status and message; the sweep goes on.

How a point is set up, run and turned into a row is its runner's (:mod:`servogen.sweep.
runners`: the paper's scenarios or a declared law's); :func:`_simulate` and
:func:`check_point` are the only places here that call it. This module knows nothing of
files: finished rows go to a callback (see :mod:`servogen.sweep.results`).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Collection
from pathlib import Path
from typing import TYPE_CHECKING, Any

from servogen.errors import (
    SchedulerError,
    ServogenError,
    StopRequested,
    SweepSpecError,
    status_of,
)
from servogen.sweep.runners import RUN_ONLY, runner_for  # noqa: F401 - RUN_ONLY: the paper's

if TYPE_CHECKING:
    from distributed import Client

    from servogen.sweep.expand import RunPoint
    from servogen.util.interrupt import StopRequest


def default_build_dir() -> str:
    """Where a worker keeps compiled libraries: ``sweep/`` in the one build folder of
    :func:`servogen.model.loader.build_root` (``$SERVOGEN_BUILD_DIR``, else the per-user
    cache's ``build/``).

    Returns
    -------
    str
        The folder.
    """
    from servogen.model.loader import build_root

    return str(build_root() / "sweep")


# ------------------------------------------------------------------ the coupling
def _simulate(point, build_dir=None, duration=None, checked=False):
    """The one call that runs a point: its runner's ``simulate`` (the fused loop,
    compiled). ``checked``: :func:`check_point` passed whole, so the paper's simulator
    does not check the trajectory's workspace a second time."""
    return runner_for(point.scenario).simulate(point, build_dir or default_build_dir(),
                                               duration=duration, checked=checked)


def check_point(point: RunPoint, build_dir: str | Path | None = None,
                ) -> tuple[int, str | None, list[str] | None]:
    """Set a run up without running it (nothing compiled): ``(run, problem, columns)``.

    ``problem`` is None or the error's message; ``columns`` the metric columns of the
    run's row (:mod:`servogen.sweep.results`) when the set-up passed whole, None
    otherwise. Starts at the singularity, outside the reach or trajectories leaving the
    workspace are run outcomes (the run records them as ``singular``), not problems.

    Parameters
    ----------
    point : servogen.sweep.expand.RunPoint
        The run.
    build_dir : str or pathlib.Path, optional
        Where libraries are built.

    Returns
    -------
    tuple of (int, str or None, list of str or None)
        ``(run, problem, columns)``.
    """
    try:
        return point.run, None, runner_for(point.scenario).check(point)
    except (ServogenError, ValueError, TypeError) as e:
        return point.run, f"{type(e).__name__}: {e}", None


def run_point(point: RunPoint, build_dir: str | Path | None = None,
              checked: bool = False) -> dict[str, Any]:
    """Run one point; return its row (``run``, axis values, ``status``, ``message``, metrics).

    Never raises for a run's own failure: a diverged run keeps ``status = "diverged"``
    and its metrics so far; a start at the singularity or outside the workspace is
    ``"singular"``; any other exception has its status (:func:`servogen.errors.status_of`,
    ``"error"`` for most) with ``Type: message``.

    Parameters
    ----------
    point : servogen.sweep.expand.RunPoint
        The run.
    build_dir : str or pathlib.Path, optional
        Where libraries are built.
    checked : bool
        Its set-up passed :func:`check` (not checked again).

    Returns
    -------
    dict
        The row.
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {"run": point.run, **point.values}
    try:
        r = _simulate(point, build_dir, checked=checked)
        row.update(runner_for(point.scenario).row(r))
        row["status"], row["message"] = str(r.status), r.message
    except Exception as e:  # noqa: BLE001 - a run's failure is data, the sweep goes on
        row["status"] = str(status_of(e))
        row["message"] = f"{type(e).__name__}: {e}"
    row["run_time_s"] = time.perf_counter() - t0
    return row


def library_key(point: RunPoint) -> str:
    """Runs with the same key use the same compiled libraries (its runner's
    ``library_key``: for the paper's scenarios one per robot, law, trajectory kind, plant
    integration and loop; for a declared law one per law, robot, reference kind and plant
    integration).

    Parameters
    ----------
    point : servogen.sweep.expand.RunPoint
        The run.

    Returns
    -------
    str
        The key (JSON).
    """
    r = runner_for(point.scenario)
    return f"{r.kind}:{r.library_key(point)}"


def prepare_point(point: RunPoint, build_dir: str | Path | None = None) -> float:
    """Generate and compile the libraries of ``point``'s configuration (a 10-sample run).

    Parameters
    ----------
    point : servogen.sweep.expand.RunPoint
        A run of the configuration.
    build_dir : str or pathlib.Path, optional
        Where libraries are built.

    Returns
    -------
    float
        Seconds taken.
    """
    t0 = time.perf_counter()
    with contextlib.suppress(Exception):  # the real run records what went wrong
        _simulate(point, build_dir, duration=10 * float(point.scenario.get("T", 1e-3)))
    return time.perf_counter() - t0


# ------------------------------------------------------------------ the cluster
POLL_S = 0.1  # how often a wait for the workers looks at the stop request


def _honour(stop, what):
    """Raise :class:`~servogen.errors.StopRequested` when ``stop`` was asked for."""
    if stop is not None and stop.requested:
        raise StopRequested(f"interrupted by {stop.signame or 'a stop request'} {what}")


def _wait(futures, stop, what):
    """Wait for every future, looking at ``stop`` every :data:`POLL_S` seconds.

    Raises
    ------
    StopRequested
        the stop was asked for (the futures are cancelled).
    """
    pending = list(futures)
    while pending:
        if stop is not None and stop.requested:
            for f in futures:
                f.cancel()
            _honour(stop, f"during the sweep's {what}")
        time.sleep(min(POLL_S, 0.01 * len(pending)))
        pending = [f for f in pending if not f.done()]


def _wait_workers(client, timeout=30.0, stop=None):
    t_end = time.monotonic() + timeout
    _honour(stop, "before the sweep's check")
    while not client.scheduler_info().get("workers"):
        _honour(stop, "while waiting for a worker")
        if time.monotonic() > t_end:
            raise SchedulerError(f"the Dask scheduler at {client.scheduler.address} has no "
                                 f"worker after {timeout:g} s; start one with `dask worker "
                                 f"{client.scheduler.address}`")
        time.sleep(0.2)


def check(client: Client, points: list[RunPoint], build_dir: str | Path | None = None,
          stop: StopRequest | None = None) -> tuple[list[str] | None, set[int]]:
    """Phase 1: every run's set-up; returns the metric columns of the rows (None when no
    run's set-up passed whole) and the set of runs whose set-up passed whole.

    Parameters
    ----------
    client : distributed.Client
        The Dask client.
    points : list of servogen.sweep.expand.RunPoint
        The runs.
    build_dir : str or pathlib.Path, optional
        Where libraries are built.
    stop : servogen.util.interrupt.StopRequest, optional
        Checked while waiting.

    Returns
    -------
    tuple of (list of str or None, set of int)
        ``(info, passed)``: the metric columns and the runs whose set-up passed whole.

    Raises
    ------
    SweepSpecError
        naming the first bad run's axis values and the problem.
    StopRequested
        ``stop`` was asked for.
    """
    _wait_workers(client, stop=stop)
    info: list[str] | None = None
    passed: set[int] = set()
    futures = client.map(check_point, points, build_dir=build_dir, pure=False)
    _wait(futures, stop, "check")
    results = client.gather(futures)
    by_run = {p.run: p for p in points}
    for run, problem, inf in sorted(results, key=lambda r: r[0]):
        if problem:
            raise SweepSpecError(f"run {run} ({by_run[run].label()}): {problem}")
        if inf is not None:
            passed.add(run)
        info = info or inf
    return info, passed


def prepare(client: Client, points: list[RunPoint], build_dir: str | Path | None = None,
            stop: StopRequest | None = None) -> int:
    """Phase 2: compile each distinct library configuration once; returns its count.
    A ``stop`` raises :class:`~servogen.errors.StopRequested`.

    Parameters
    ----------
    client : distributed.Client
        The Dask client.
    points : list of servogen.sweep.expand.RunPoint
        The runs.
    build_dir : str or pathlib.Path, optional
        Where libraries are built.
    stop : servogen.util.interrupt.StopRequest, optional
        Checked while waiting.

    Returns
    -------
    int
        The number of library configurations.
    """
    first: dict[str, RunPoint] = {}
    for p in points:
        first.setdefault(library_key(p), p)
    futures = client.map(prepare_point, list(first.values()), build_dir=build_dir, pure=False)
    _wait(futures, stop, "compile")
    client.gather(futures)
    return len(first)


def run_all(client: Client, points: list[RunPoint], on_row: Callable[[dict[str, Any]], object],
            build_dir: str | Path | None = None, checked: Collection[int] = (),
            stop: StopRequest | None = None) -> int:
    """Phase 3: every point; ``on_row(row)`` is called as each run finishes (any order).
    ``checked``: the runs whose set-up :func:`check` passed whole. A ``stop`` (looked at
    every :data:`POLL_S` s) cancels the runs not finished and returns: the rows given to
    ``on_row`` are the ones kept. Returns the number of rows.

    Parameters
    ----------
    client : distributed.Client
        The Dask client.
    points : list of servogen.sweep.expand.RunPoint
        The runs.
    on_row : callable
        ``on_row(row)``, per finished run.
    build_dir : str or pathlib.Path, optional
        Where libraries are built.
    checked : collection of int
        The runs whose set-up passed.
    stop : servogen.util.interrupt.StopRequest, optional
        Checked while waiting.

    Returns
    -------
    int
        The number of rows.
    """
    from distributed import as_completed

    passed = set(checked)
    futures = [client.submit(run_point, p, build_dir=build_dir, checked=p.run in passed,
                             pure=False) for p in points]
    n = 0
    try:
        done = as_completed(futures, loop=client.loop)
        while not done.is_empty():
            if stop is not None and stop.requested:
                client.cancel(futures)
                break
            batch = done.next_batch(block=False)
            if not batch:
                time.sleep(min(POLL_S, 0.02))
                continue
            for fut in batch:
                on_row(fut.result())
                n += 1
    finally:
        for f in futures:
            f.release()
    return n
