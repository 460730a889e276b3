"""Synthetic measurements for tests, benchmarks and examples: the torques a robot needs
to follow a reference, with optional sensor noise (:func:`sensor_noise`, also applied to
closed-loop records by :mod:`servogen.identify.demo`).

``tau = inverse_dynamics_theta(q, q', q'', theta) + fc tanh(q'/v_s)`` along the
reference (the plant's law, :mod:`servogen.sim.rk4_plant`), evaluated in one batched call;
noise: Gaussian, ``noise_q`` rad (or m) on ``q`` and ``noise_tau`` times each joint's
RMS torque on ``tau``, from a fixed seed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from servogen.identify.regressor import DEFAULT_V_S, Batched

if TYPE_CHECKING:
    from servogen.model.loader import Model


def measure(model: Model, reference: Callable[[np.ndarray], tuple[np.ndarray, ...]],
            rate: float = 1000.0, pi: ArrayLike | None = None, v_s: float = DEFAULT_V_S,
            noise_q: float = 0.0, noise_tau: float = 0.0, seed: int = 0,
            duration: float | None = None, t0: float = 0.0) -> dict[str, np.ndarray]:
    """Samples of ``reference`` (a callable ``t -> q, qd, qdd``) at ``rate`` Hz.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model (``servogen.load``).
    reference : FourierReference or callable
        The joint reference, ``t -> (q, qd, qdd)``.
    rate : float
        Samples per second.
    pi : array_like, optional
        True physical parameters (default ``model.pi_nominal``); their ``fc`` drive the
        Coulomb term.
    noise_q : float
        Standard deviation of the position noise.
    noise_tau : float
        Standard deviation of the torque noise relative to each joint's RMS torque.
    v_s : float
        Coulomb smoothing velocity (rad/s).
    seed : int
        The noise's seed.
    t0 : float
        The time of the first sample (s).
    duration : float, optional
        Default ``reference.duration``.

    Returns
    -------
    dict
        ``t, q, qd, qdd, tau`` (noisy ``q`` and ``tau``; ``qd, qdd`` exact), and
        ``tau_true``, ``q_true``, ``sigma_tau`` (per joint).
    """
    dur = float(getattr(reference, "duration", 0.0) if duration is None else duration)
    N = int(round(dur * float(rate))) + 1
    t = t0 + np.arange(N) / float(rate)
    q, qd, qdd = reference(t)
    pi = np.asarray(model.pi_nominal if pi is None else pi, float)
    theta = model.base_parameters(pi)
    per = model.n_pi // model.n
    fields = [nm[:-1] for nm in model.pi_names[:per]]
    fc = pi.reshape(model.n, per)[:, fields.index("fc")] if "fc" in fields else np.zeros(model.n)
    f = Batched(model, "inverse_dynamics_theta")
    tau = f(q, qd, qdd, np.broadcast_to(theta, (N, theta.size))) + fc * np.tanh(qd * (1.0 / v_s))
    qn, taun, sigma_tau = sensor_noise(q, tau, noise_q, noise_tau, seed)
    return {"t": t, "q": qn, "qd": qd, "qdd": qdd, "tau": taun, "tau_true": tau, "q_true": q,
            "sigma_tau": sigma_tau}


def sensor_noise(q: ArrayLike, tau: ArrayLike, noise_q: float = 0.0, noise_tau: float = 0.0,
                 seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``q`` and ``tau`` as sensors would record them: Gaussian noise of standard deviation
    ``noise_q`` on ``q`` and ``noise_tau`` times each joint's RMS torque on ``tau`` (one
    generator seeded ``seed``: ``q``'s noise drawn first).

    Parameters
    ----------
    q, tau : array_like
        ``(N, n)`` joint samples and torques.
    noise_q : float
        Standard deviation of the position noise.
    noise_tau : float
        Standard deviation of the torque noise relative to each joint's RMS torque.
    seed : int
        The generator's seed.

    Returns
    -------
    q_noisy, tau_noisy, sigma_tau
        ``sigma_tau`` the torque noise's standard deviation per joint.
    """
    q, tau = np.asarray(q, float), np.asarray(tau, float)
    rng = np.random.default_rng(seed)
    sigma_tau = noise_tau * np.sqrt((tau * tau).mean(axis=0))
    qn = q + noise_q * rng.standard_normal(q.shape) if noise_q else q.copy()
    taun = tau + sigma_tau * rng.standard_normal(tau.shape) if noise_tau else tau.copy()
    return qn, taun, sigma_tau
