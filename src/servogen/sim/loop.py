"""The per-sample closed loop: sample, control, zero-order hold, integrate; record a Result.

:func:`run_closed_loop` calls the controller once per sample (``reset(t0, q0, y0)``,
``step(t, q, y) -> tau`` and the read-only views ``y_hat``, ``theta_hat``, ``sigma``,
``zeta_1``, ``y_d``), the plant (``reset``, ``step``, ``image``) and the measurement.
Samples are kept by a :class:`~servogen.sim.record.Recorder` (every ``record_every``-th,
with running checks over all). The helpers that start and end a run (:func:`begin`,
:func:`new_recorder`, :func:`end_of_run`, :func:`interrupted`, :func:`result_maker`) are
shared with the fused loop (:mod:`servogen.sim.fused`). Knows nothing of scenarios or of how the parts were built.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from servogen.errors import (
    DivergenceError,
    NonFiniteError,
    ServogenError,
    Status,
    status_of,
)
from servogen.sim.record import Recorder
from servogen.sim.result import Result, settle_time
from servogen.util.progress import progress_bar as _progress_bar

if TYPE_CHECKING:
    from servogen.control.bounds import Bounds
    from servogen.control.controller import Controller
    from servogen.sim.camera import Measurement
    from servogen.sim.specs import SimPlant
    from servogen.util.interrupt import StopRequest

Finish = Callable[..., Result]
"""``finish(k, status, message, error=None) -> Result`` (:func:`result_maker`)."""


def progress_bar(enabled: bool | None, total: int, desc: str) -> Any:
    """The samples' bar (:func:`servogen.util.progress.progress_bar`; ``enabled`` None: on a
    terminal, for runs over 5000 samples), or None.

    Parameters
    ----------
    enabled : bool or None
        Show it (None: on a terminal, for long runs).
    total : int
        The number of samples.
    desc : str
        Its label.

    Returns
    -------
    tqdm.tqdm or None
        The bar (``update(n)``, ``close()``), or None (annotated ``Any``: the loops name
        no tqdm, :mod:`servogen.util.progress` is the one place that does).
    """
    return _progress_bar(enabled, total, desc, unit="sample", auto_above=5000, leave=False)


def begin(controller: Controller, plant: SimPlant, measurement: Measurement, q0: ArrayLike,
          T: float, N: int, t0: float,
          image: Callable[[NDArray[np.float64]], ArrayLike] | None = None,
          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Reset plant, measurement and controller for ``N + 1`` samples from rest at ``q0``;
    returns the true and the measured image at ``t0`` (``image(q)``, when given, computes
    the true image instead of ``plant.image``).

    Parameters
    ----------
    controller : servogen.control.controller.Controller
        The controller.
    plant : servogen.sim.specs.SimPlant
        The plant.
    measurement : servogen.sim.camera.Measurement
        The measurement.
    q0 : array_like
        The start (rad), at rest.
    T : float
        The control period (s).
    N : int
        The number of control periods.
    t0 : float
        The start time (s).
    image : callable, optional
        ``image(q)``: the true image.

    Returns
    -------
    tuple of numpy.ndarray
        ``(y_true, y_meas)`` at ``t0`` (px).
    """
    plant.reset(q0)
    measurement.reset(T, N)
    y_true = np.zeros(2)
    if image is None:
        plant.image(y_true)
    else:
        y_true[:] = image(plant.q.copy())
    y_meas = measurement.measure(0, y_true)
    controller.reset(t0, plant.q.copy(), y_meas.copy())
    return y_true, y_meas


def new_recorder(N: int, n: int, controller: Controller, record_every: int, settle: float | None,
                 duration: float, block: int) -> Recorder:
    """The :class:`~servogen.sim.record.Recorder` of a run of ``N + 1`` samples.

    Parameters
    ----------
    N : int
        The number of control periods.
    n : int
        The number of joints.
    controller : servogen.control.controller.Controller
        The controller (its ``p`` and bounds).
    record_every : int
        Every how many samples one is kept.
    settle : float or None
        The settling time of the running metrics (s).
    duration : float
        The run's length (s), for the default settling time.
    block : int
        Samples per recorded block.

    Returns
    -------
    servogen.sim.record.Recorder
        The recorder.
    """
    ts = settle_time(duration, settle)
    return Recorder(N + 1, n, controller.p, record_every=record_every, block=block,
                    bounds=controller.bounds, settle=ts)


def end_of_run(e: ServogenError, k: int, finish: Finish) -> tuple[Status, str]:
    """How a run that raised ``e`` at sample ``k`` ends; returns ``(status, message)``.

    The status is the error's (:func:`servogen.errors.status_of`): the image beyond its
    bound is ``diverged``, a non-finite torque or plant state ``non-finite``, the marker
    lost by a rendered camera ``lost`` (a :class:`~servogen.errors.DivergenceError`: at
    any sample); a near-singular configuration (``singular``: the message gives the time
    and ``q``) or a non-finite measurement (``non-finite``) during the run, ``k > 0``.
    Each keeps the samples before ``k``. Bad input (a NaN or singular start...) is raised
    again with the samples so far attached as ``e.result``.

    Parameters
    ----------
    e : servogen.errors.ServogenError
        What the run raised.
    k : int
        The sample at which it did.
    finish : callable
        The run's :func:`result_maker` (for the samples so far).

    Returns
    -------
    tuple of (servogen.errors.Status, str)
        ``(status, message)``.
    """
    status = status_of(e)
    if status is not Status.ERROR and (isinstance(e, DivergenceError) or k > 0):
        return status, str(e)
    # the samples so far, attached to the error raised again (ServogenError declares no
    # result: only errors that end a run carry one)
    e.result = finish(k, Status.ERROR, f"{type(e).__name__}: {e}")  # type: ignore[attr-defined]
    raise e


def interrupted(stop: StopRequest | None, k: int, T: float, t0: float) -> tuple[Status, str]:
    """``(status, message)`` of a run stopped by ``stop`` after ``k`` samples.

    Parameters
    ----------
    stop : servogen.util.interrupt.StopRequest or None
        The stop request.
    k : int
        The samples done.
    T : float
        The control period (s).
    t0 : float
        The start time (s).

    Returns
    -------
    tuple of (servogen.errors.Status, str)
        ``(Status.INTERRUPTED, message)``.
    """
    by = stop.signame if stop is not None else None
    return Status.INTERRUPTED, (f"interrupted by {by or 'a stop request'} at t = "
                           f"{t0 + (k - 1) * T:.4f} s (after {k} samples)")


def result_maker(recorder: Recorder, meta: Mapping[str, Any] | None, duration: float, T: float,
                 bounds: Bounds | None) -> Finish:
    """``finish(k, status, message, error=None) -> Result`` of the ``k`` samples the
    recorder holds (wall time counted from this call; ``error`` the exception that ended
    the run, whose ``t``, ``q`` are kept in ``meta["stop"]``).

    Parameters
    ----------
    recorder : servogen.sim.record.Recorder
        The run's recorder.
    meta : dict or None
        The run's description.
    duration : float
        The run's length (s).
    T : float
        The control period (s).
    bounds : servogen.control.bounds.Bounds or None
        The parameter bounds, recorded in ``meta``.

    Returns
    -------
    callable
        ``finish``.
    """
    wall0 = time.perf_counter()

    def finish(k: int, status: Status | str, message: str,
               error: BaseException | None = None) -> Result:
        m = dict(meta or {})
        m.setdefault("duration", duration)
        m["T"] = T
        m["wall_time_s"] = time.perf_counter() - wall0
        if bounds is not None:
            m["bounds"] = {k2: getattr(bounds, k2).tolist() for k2 in "LlmMuU"}
        m["running"] = recorder.running()
        if status != "ok":
            stop: dict[str, Any] = {"sample": int(k)}
            for key in ("t", "q"):
                v = getattr(error, key, None)
                if v is not None:
                    stop[key] = np.asarray(v, float).tolist()
            m["stop"] = stop
        return Result(recorder.signals(), m, status, message)

    return finish


def diverged_image(k: int, t: float, y: Iterable[float], y_bound: float) -> DivergenceError:
    """The error of an image ``y`` beyond ``y_bound`` px from the principal point.

    Parameters
    ----------
    k : int
        The sample.
    t : float
        Its time (s).
    y : iterable of float
        The image (px).
    y_bound : float
        The bound (px).

    Returns
    -------
    servogen.errors.DivergenceError
        The error, naming the sample, time and image.
    """
    return DivergenceError(f"diverged at sample {k} (t = {t:.4f} s): image y = {list(y)} px is "
                           f"more than {y_bound:g} px from the image centre")


def run_closed_loop(controller: Controller, plant: SimPlant, measurement: Measurement,
                    q0: ArrayLike, duration: float, T: float, t0: float = 0.0,
                    progress: bool | None = None, y_bound: float = 1e4,
                    meta: Mapping[str, Any] | None = None, desc: str = "simulate",
                    record_every: int = 1, settle: float | None = None,
                    stop: StopRequest | None = None, block: int = 1000) -> Result:
    """Run the closed loop sample by sample from rest at ``q0`` for ``duration`` seconds.

    Parameters
    ----------
    controller : servogen.control.controller.Controller
        The controller.
    plant : servogen.sim.specs.SimPlant
        Plant interface (see :mod:`servogen.sim.engines`).
    measurement : servogen.sim.camera.Measurement
        Measurement interface (see :mod:`servogen.sim.engines`).
    q0 : array_like
        ``(n,)`` initial joint angles (at rest).
    duration : float
        The run's length (s).
    T : float
        The control period (s).
    t0 : float
        The start time (s).
    meta : dict, optional
        The run's description, kept in the result.
    desc : str
        The progress bar's label.
    block : int
        Samples between stop checks and recorded blocks.
    progress : bool or None
        None shows a tqdm bar on a terminal for long runs.
    y_bound : float
        ``|y - (u0, v0)|`` (px) beyond this stops the run as diverged, a non-finite torque
        or plant state as non-finite, a near-singular configuration as singular, each
        keeping the samples so far.
    record_every : int
        Keep every n-th sample (:class:`~servogen.sim.record.Recorder`).
    settle : float or None
        Settling time of the running metrics (s).
    stop : servogen.util.interrupt.StopRequest or None
        Checked every ``block`` samples: the run ends there with status ``interrupted``.

    Returns
    -------
    Result
        The run.
    """
    N = int(round(duration / T))
    n = plant.n
    rec = new_recorder(N, n, controller, record_every, settle, duration, block)
    B = rec.buffer
    t_, q_, qd_, y_, ym_, yd_, yh_, tau_, th_, sg_, z1_ = (B[k] for k in (
        "t", "q", "qd", "y", "y_meas", "y_d", "y_hat", "tau", "theta_hat", "sigma", "zeta_1"))
    center = plant.cam[6:8]
    status, message, error = Status.OK, "", None
    bar = progress_bar(progress, N + 1, desc)
    finish = result_maker(rec, meta, duration, T, controller.bounds)
    k = -1
    i = 0  # row of sample k in the block buffer
    try:
        y_true, y_meas = begin(controller, plant, measurement, q0, T, N, t0)
        for k in range(N + 1):
            t = t0 + k * T
            if k:
                plant.image(y_true)
                y_meas = measurement.measure(k, y_true)
            t_[i] = t
            q_[i] = plant.q
            qd_[i] = plant.qd
            y_[i] = y_true
            ym_[i] = y_meas
            yh_[i] = controller.y_hat
            th_[i] = controller.theta_hat
            sg_[i] = controller.sigma
            dy0, dy1 = y_true[0] - center[0], y_true[1] - center[1]
            if not (dy0 * dy0 + dy1 * dy1 <= y_bound * y_bound):
                raise diverged_image(k, t, y_true.tolist(), y_bound)
            tau = controller.step(t, q_[i], y_meas)
            if not (math.isfinite(tau[0]) and math.isfinite(tau[-1]) and np.all(np.isfinite(tau))):
                raise NonFiniteError(f"non-finite at sample {k} (t = {t:.4f} s): torque "
                                     f"{tau.tolist()} is not finite")
            tau_[i] = tau
            yd_[i] = controller.y_d
            z1_[i] = controller.zeta_1
            if k < N:
                plant.step(t, tau)
                if not np.all(np.isfinite(plant.x)):
                    raise NonFiniteError(f"non-finite at sample {k} (t = {t:.4f} s): plant "
                                         f"state {plant.x.tolist()} is not finite")
            i += 1
            if i == block:
                rec.add_block(rec.block, i)
                i = 0
                if bar is not None:
                    bar.update(block)
                if stop is not None and stop.requested and k < N:
                    break
        rec.add_block(rec.block, i)
        k = rec.k
        if k < N + 1:
            status, message = interrupted(stop, k, T, t0)
    except ServogenError as e:
        rec.add_block(rec.block, k - rec.k)
        error = e
        status, message = end_of_run(e, k, lambda kk, st, msg, err=e: finish(kk, st, msg, err))
    finally:
        if bar is not None:
            bar.close()
    return finish(k, status, message, error)
