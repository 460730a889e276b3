"""Where a two-link planar arm is singular: ``det J = l1 r sin(q2 + delta)``.

With the target at ``(t_x, t_y)`` in the last link's frame, ``det J = l1 [(l2 + t_x) sin q2
+ t_y cos q2] = l1 r sin(q2 + delta)``, ``r = |(l2 + t_x, t_y)|`` (the distance from the
elbow to the target) and ``delta = atan2(t_y, l2 + t_x)``. :func:`arm_geometry` reads
``l1, r, delta`` off a generated model's Jacobian; :func:`singularity_measure` is
``|det J| / (l1 r) = |sin(q2 + delta)|`` (1: best conditioned, 0: singular), the number
``singular_tol`` bounds; :func:`check_configuration` raises below it. Pure numerics on
the model's ``jacobian``; knows nothing of controllers or simulation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from servogen.errors import SingularConfigurationError

if TYPE_CHECKING:
    from servogen.model.loader import Model


def arm_geometry(model: Model) -> tuple[float, float, float]:
    """``(l1, r, delta)`` of a two-link planar model (see the module docstring).

    ``J[:, 0] - J[:, 1]`` is the elbow position turned by 90 degrees (length ``l1``),
    ``J[:, 1]`` the elbow-to-target vector turned (length ``r``); ``delta`` follows from
    ``det J`` at ``q2 = 0`` (``l1 r sin delta``) and ``q2 = pi/2`` (``l1 r cos delta``).

    Parameters
    ----------
    model : servogen.model.loader.Model
        A two-link planar model (its ``jacobian``).

    Returns
    -------
    tuple of float
        ``(l1, r, delta)``: m, m, rad.
    """
    J = np.asarray(model.jacobian(np.array([0.3, 0.7])), float)
    l1 = float(np.hypot(*(J[:, 0] - J[:, 1])))
    r = float(np.hypot(*J[:, 1]))
    d0 = float(np.linalg.det(np.asarray(model.jacobian(np.array([0.0, 0.0])), float)))
    d90 = float(np.linalg.det(np.asarray(model.jacobian(np.array([0.0, math.pi / 2])), float)))
    return l1, r, math.atan2(d0, d90)


def singularity_measure(q2: float | np.ndarray, delta: float = 0.0) -> float | np.ndarray:
    """``|det J| / (l1 r) = |sin(q2 + delta)|`` (NumPy arrays accepted).

    Parameters
    ----------
    q2 : float or numpy.ndarray
        The elbow angle (rad).
    delta : float
        The target's offset angle (rad).

    Returns
    -------
    float or numpy.ndarray
        The measure, in ``[0, 1]``.
    """
    return np.abs(np.sin(np.asarray(q2) + delta))


def check_configuration(q: Sequence[float] | np.ndarray, sample: int, t: float, singular_tol: float,
                        delta: float = 0.0) -> None:
    """Raise :class:`SingularConfigurationError` when ``|sin(q2 + delta)| < singular_tol``.

    Parameters
    ----------
    q : array_like
        Joint angles (rad).
    sample : int
        The sample, for the message.
    t : float
        Its time (s), for the message.
    singular_tol : float
        The smallest measure allowed.
    delta : float
        The target's offset angle (rad).

    Raises
    ------
    SingularConfigurationError
        Below the tolerance (the message gives the sample, time and ``q``).
    """
    m = abs(math.sin(q[1] + delta))
    if m < singular_tol:
        what = "sin q2" if delta == 0 else f"sin(q2 + {delta:.4g})"
        raise SingularConfigurationError(
            f"configuration q = {np.asarray(q).tolist()} at sample {sample} (t = {t:.6g} s) is "
            f"at or near the singularity: |{what}| = {m:.3g} < {singular_tol:g}"
            " (det J ~ 0); start away from a stretched or folded arm",
            index=sample, t=t, q=np.asarray(q, float).tolist())
