"""The per-sample closed loop: sample, control, zero-order hold, integrate; record a Result.

:func:`run_closed_loop` calls the controller once per sample (``reset(t0, q0, y0)``,
``step(t, q, y) -> tau`` and the read-only views ``y_hat``, ``theta_hat``, ``sigma``,
``zeta_1``, ``y_d``), the plant (``reset``, ``step``, ``image``) and the measurement.
The helpers that allocate the signals and end a run (:func:`new_signals`,
:func:`end_of_run`, :func:`make_result`) are shared with the fused loop
(:mod:`servogen.sim.fused`). Knows nothing of scenarios or of how the parts were built.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from servogen.errors import (
    DivergenceError,
    MarkerLostError,
    ServogenError,
    SingularConfigurationError,
)
from servogen.sim.result import Result


def progress_bar(enabled, total, desc):
    """A tqdm bar (``enabled`` None: on a terminal, for runs over 5000 samples), or None."""
    if enabled is None:
        enabled = sys.stderr.isatty() and total > 5000
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="sample", unit_scale=True, leave=False)


def new_signals(n_samples, n, p):
    """Zeroed signal arrays for ``n_samples`` samples, ``n`` joints, ``p`` parameters."""
    N = n_samples
    return {"t": np.zeros(N), "q": np.zeros((N, n)), "qd": np.zeros((N, n)),
            "y": np.zeros((N, 2)), "y_meas": np.zeros((N, 2)), "y_d": np.zeros((N, 2)),
            "y_hat": np.zeros((N, 2)), "tau": np.zeros((N, n)),
            "theta_hat": np.zeros((N, p)), "sigma": np.zeros((N, 2)), "zeta_1": np.zeros(N)}


def begin(controller, plant, measurement, q0, T, N, t0):
    """Reset plant, measurement and controller for ``N + 1`` samples from rest at ``q0``;
    returns the true and the measured image at ``t0``."""
    plant.reset(q0)
    measurement.reset(T, N)
    y_true = np.zeros(2)
    plant.image(y_true)
    y_meas = measurement.measure(0, y_true)
    controller.reset(t0, plant.q.copy(), y_meas.copy())
    return y_true, y_meas


def end_of_run(e, k, finish):
    """How a run that raised ``e`` at sample ``k`` ends: a divergence stops it (its
    samples kept); bad input (NaN measurement, singular start...) is raised again with
    the samples so far attached as ``e.result``. Returns ``(status, message)``."""
    if isinstance(e, MarkerLostError):
        return "lost", str(e)
    if isinstance(e, DivergenceError):
        return "diverged", str(e)
    if isinstance(e, SingularConfigurationError):
        if k <= 0:
            raise e
        return "diverged", f"diverged into the singularity: {e}"
    e.result = finish(k, "error", f"{type(e).__name__}: {e}")
    raise e


def result_maker(sig, meta, duration, T, bounds):
    """``finish(k, status, message) -> Result`` of the samples before ``k`` (wall time
    counted from this call)."""
    wall0 = time.perf_counter()

    def finish(k, status, message):
        signals = {key: v[:max(k, 0)] for key, v in sig.items()}
        m = dict(meta or {})
        m.setdefault("duration", duration)
        m["T"] = T
        m["wall_time_s"] = time.perf_counter() - wall0
        m["bounds"] = {k2: getattr(bounds, k2).tolist() for k2 in "LlmMuU"}
        return Result(signals, m, status, message)

    return finish


def diverged_image(k, t, y, y_bound):
    return DivergenceError(f"diverged at sample {k} (t = {t:.4f} s): image y = {list(y)} px is "
                           f"more than {y_bound:g} px from the image centre")


def run_closed_loop(controller, plant, measurement, q0, duration, T, t0=0.0, progress=None,
                    y_bound=1e4, meta=None, desc="simulate"):
    """Run the closed loop sample by sample from rest at ``q0`` for ``duration`` seconds.

    Parameters
    ----------
    controller : servogen.runtime.controller.Controller
    plant : plant interface (see :mod:`servogen.sim.plants`)
    measurement : measurement interface (see :mod:`servogen.sim.plants`)
    q0 : (n,) initial joint angles (at rest)
    duration, T : s
    progress : bool or None; None shows a tqdm bar on a terminal for long runs
    y_bound : px; ``|y - (u0, v0)|`` beyond this (or a non-finite torque) stops the run
        as diverged, keeping the samples so far

    Returns
    -------
    Result
    """
    N = int(round(duration / T))
    n, p = plant.n, controller.p
    sig = new_signals(N + 1, n, p)
    t_, q_, qd_, y_, ym_, yd_, yh_, tau_, th_, sg_, z1_ = (sig[k] for k in (
        "t", "q", "qd", "y", "y_meas", "y_d", "y_hat", "tau", "theta_hat", "sigma", "zeta_1"))
    center = plant.cam[6:8]
    status, message = "ok", ""
    bar = progress_bar(progress, N + 1, desc)
    finish = result_maker(sig, meta, duration, T, controller.bounds)
    k = -1
    try:
        y_true, y_meas = begin(controller, plant, measurement, q0, T, N, t0)
        for k in range(N + 1):
            t = t0 + k * T
            if k:
                plant.image(y_true)
                y_meas = measurement.measure(k, y_true)
            t_[k] = t
            q_[k] = plant.q
            qd_[k] = plant.qd
            y_[k] = y_true
            ym_[k] = y_meas
            yh_[k] = controller.y_hat
            th_[k] = controller.theta_hat
            sg_[k] = controller.sigma
            dy0, dy1 = y_true[0] - center[0], y_true[1] - center[1]
            if not (dy0 * dy0 + dy1 * dy1 <= y_bound * y_bound):
                raise diverged_image(k, t, y_true.tolist(), y_bound)
            tau = controller.step(t, q_[k], y_meas)
            if not (math.isfinite(tau[0]) and math.isfinite(tau[-1]) and np.all(np.isfinite(tau))):
                raise DivergenceError(f"diverged at sample {k} (t = {t:.4f} s): torque "
                                      f"{tau.tolist()} is not finite")
            tau_[k] = tau
            yd_[k] = controller.y_d
            z1_[k] = controller.zeta_1
            if k < N:
                plant.step(t, tau)
                if not np.all(np.isfinite(plant.x)):
                    raise DivergenceError(f"diverged at sample {k} (t = {t:.4f} s): plant state "
                                          f"{plant.x.tolist()} is not finite")
            if bar is not None and k % 1000 == 0:
                bar.update(min(1000, N + 1 - k))
        k = N + 1
    except ServogenError as e:
        status, message = end_of_run(e, k, finish)
    finally:
        if bar is not None:
            bar.close()
    return finish(k, status, message)
