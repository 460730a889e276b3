"""Physical consistency of an identified parameter set.

- The **mass matrix** ``H(q; theta)`` at random configurations: it must be positive
  definite everywhere for the model to be usable (forward dynamics, simulation). It is
  obtained from the base parameters alone, so it applies to OLS results too: column
  ``k`` of ``H`` is ``inverse_dynamics_theta(q, 0, e_k, theta) -
  inverse_dynamics_theta(q, 0, 0, theta)`` (at rest the Coriolis and friction terms
  vanish and the difference removes gravity), all ``n + 1`` evaluations of every
  configuration in one batched call.
- The **pseudo-inertias** of standard parameters (:mod:`.standard`): the links whose
  smallest eigenvalue is negative.

Random configurations: revolute joints uniform on ``[-pi, pi)``, prismatic joints
uniform on the range given (by default the range of the identification data).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from servogen.identify.limits import joint_types
from servogen.identify.regressor import Batched
from servogen.identify.standard import StandardLayout, pseudo_inertia_eigenvalues

if TYPE_CHECKING:
    from servogen.model.loader import Model

N_CONFIGURATIONS = 10_000


def random_configurations(model: Model, count: int = N_CONFIGURATIONS,
                          prismatic_range: tuple[float, float] | None = None,
                          seed: int = 0) -> np.ndarray:
    """``count`` configurations, shape ``(count, n)`` (see the module docstring).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    count : int
        The number of configurations.
    prismatic_range : tuple of float, optional
        The range of prismatic joints (m).
    seed : int
        The random seed.

    Returns
    -------
    numpy.ndarray
        ``(count, n)``.
    """
    rng = np.random.default_rng(seed)
    n = model.n
    types = joint_types(model)
    q = rng.uniform(-np.pi, np.pi, (count, n))
    lo, hi = (np.full(n, -0.2), np.full(n, 0.2)) if prismatic_range is None else \
        (np.asarray(prismatic_range[0], float), np.asarray(prismatic_range[1], float))
    for j, t in enumerate(types):
        if t == "prismatic":
            q[:, j] = rng.uniform(lo[j], hi[j], count)
    return q


def mass_matrices(model: Model, theta: ArrayLike, q: ArrayLike,
                  batched: Batched | None = None) -> np.ndarray:
    """``H(q_k; theta)`` for every row of ``q``: shape ``(N, n, n)``.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    theta : array_like
        Base parameters.
    q : array_like
        ``(N, n)`` configurations.
    batched : servogen.identify.regressor.Batched, optional
        A batched ``inertia`` in the base parameters (made if not given).

    Returns
    -------
    numpy.ndarray
        ``(N, n, n)``.
    """
    f = batched or Batched(model, "inverse_dynamics_theta")
    q = np.asarray(q, float)
    N, n = q.shape
    E = np.vstack([np.zeros((1, n)), np.eye(n)])             # qdd = 0, e_1, ..., e_n
    Q = np.repeat(q, n + 1, axis=0)
    A = np.tile(E, (N, 1))
    th = np.asarray(theta, float)
    T = np.broadcast_to(th, (N * (n + 1), len(th)))
    tau = f(Q, np.zeros_like(Q), A, T).reshape(N, n + 1, n)
    H = tau[:, 1:, :] - tau[:, :1, :]                          # row k: H e_k (H symmetric)
    return 0.5 * (H + H.transpose(0, 2, 1))


def mass_matrix_check(model: Model, theta: ArrayLike, q: ArrayLike | None = None,
                      count: int = N_CONFIGURATIONS,
                      prismatic_range: tuple[float, float] | None = None,
                      seed: int = 0) -> dict[str, Any]:
    """Share of configurations where ``H(q; theta)`` is positive definite, and the
    smallest eigenvalue met (relative to the largest at that configuration).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    theta : array_like
        Base parameters.
    q : array_like, optional
        Configurations (default :func:`random_configurations`).
    count : int
        The number of random configurations.
    prismatic_range : tuple of float, optional
        The range of prismatic joints (m).
    seed : int
        The random seed.

    Returns
    -------
    dict
        ``configurations``, ``positive_definite_share``, the smallest relative eigenvalue.
    """
    q = (random_configurations(model, count, prismatic_range, seed) if q is None
         else np.asarray(q, float))
    H = mass_matrices(model, theta, q)
    w = np.linalg.eigvalsh(H)
    pd = w[:, 0] > 0
    rel = w[:, 0] / np.maximum(np.abs(w[:, -1]), 1e-300)
    return {"configurations": int(len(q)), "positive_definite_share": float(pd.mean()),
            "min_eigenvalue": float(w[:, 0].min()), "min_relative_eigenvalue": float(rel.min())}


def pseudo_inertia_check(layout: StandardLayout, phi: ArrayLike,
                         tol: float = 0.0) -> dict[str, Any]:
    """Per link the smallest pseudo-inertia eigenvalue, and the links (1-based) below
    ``-tol``.

    Parameters
    ----------
    layout : servogen.identify.standard.StandardLayout
        The standard-parameter layout.
    phi : array_like
        Standard parameters.
    tol : float
        The tolerance.

    Returns
    -------
    dict
        ``min_eigenvalues`` and the links that fail.
    """
    w = pseudo_inertia_eigenvalues(layout, phi)
    mins = w[:, 0]
    return {"min_eigenvalues": mins.tolist(),
            "non_psd_links": [int(i + 1) for i in np.flatnonzero(mins < -tol)]}
