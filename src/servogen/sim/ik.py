"""Inverse kinematics of an image point for a two-link planar arm, and workspace checks.

The arm's geometry is read off the generated model
(:func:`servogen.control.singularity.arm_geometry`: ``l1``, the elbow-to-target distance
``r`` and its angle ``delta``, so that ``det J = l1 r sin(q2 + delta)`` for any target
offset); a Newton polish on ``fk`` makes the result exact.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from servogen.control.singularity import arm_geometry
from servogen.errors import (
    ScenarioError,
    SingularConfigurationError,
    UnreachableError,
    WorkspaceError,
)

if TYPE_CHECKING:
    from servogen.control.trajectories import Trajectory
    from servogen.model.loader import Model
    from servogen.sim.camera import Camera


def link_lengths(model: Model) -> tuple[float, float]:
    """``(l1, r)`` of a two-link planar model: the first link and the elbow-to-target
    distance (``l2`` when the target is on the tip).

    Parameters
    ----------
    model : servogen.model.loader.Model
        A two-link planar model.

    Returns
    -------
    tuple of float
        ``(l1, r)`` in m.
    """
    l1, r, _ = arm_geometry(model)
    return l1, r


def ik_plane(model: Model, x: ArrayLike, elbow: str = "up", singular_tol: float = 0.02,
             where: str = "point") -> NDArray[np.float64]:
    """Joint angles putting the target at the plane point ``x``.

    Parameters
    ----------
    model : servogen.model.loader.Model
        A two-link planar model.
    x : array_like
        The plane point (m), in the robot frame.
    elbow : {"up", "down"}
        ``"up"`` is the solution whose elbow is higher (larger y).
    singular_tol : float
        ``|sin(q2 + delta)| = |det J| / (l1 r)`` below this is an error.
    where : str
        What the point is, for the message (``"y_d(0)"``).

    Returns
    -------
    numpy.ndarray
        ``q`` (rad).

    Raises
    ------
    UnreachableError
        The point is out of reach.
    SingularConfigurationError
        The solution is within ``singular_tol`` of a singular configuration.
    """
    if elbow not in ("up", "down"):
        raise ScenarioError(f"elbow must be 'up' or 'down', got {elbow!r}")
    l1, l2, delta = arm_geometry(model)  # l2: the elbow-to-target distance r
    x = np.asarray(x, float)
    r2 = float(x @ x)
    c2 = (r2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        raise UnreachableError(
            f"{where} at plane point {x.round(4).tolist()} m (distance {math.sqrt(r2):.4f} m) is "
            f"outside the reach [{abs(l1 - l2):.4f}, {l1 + l2:.4f}] m of the arm")
    best = None
    for sgn in (1.0, -1.0):
        q2e = sgn * math.acos(c2)  # the angle of the elbow-to-target line, q2 + delta
        q1 = math.atan2(x[1], x[0]) - math.atan2(l2 * math.sin(q2e), l1 + l2 * math.cos(q2e))
        q = np.array([q1, q2e - delta])
        # Newton polish on the generated fk (exact for any target offset)
        for _ in range(20):
            e = x - np.asarray(model.fk(q))
            if np.max(np.abs(e)) < 1e-13:
                break
            J = np.asarray(model.jacobian(q))
            if abs(np.linalg.det(J)) < 1e-12:
                break
            q = q + np.linalg.solve(J, e)
        elbow_y = l1 * math.sin(q[0])
        if best is None or (elbow == "up") == (elbow_y > best[0]):
            best = (elbow_y, q)
    assert best is not None  # both solutions were looked at
    q = best[1]
    q = np.array([math.remainder(q[0], 2 * math.pi), math.remainder(q[1], 2 * math.pi)])
    if abs(math.sin(q[1] + delta)) < singular_tol:
        raise SingularConfigurationError(
            f"{where} at plane point {x.round(4).tolist()} m needs q2 = {q[1]:.4f} rad: "
            f"|det J| / (l1 r) = {abs(math.sin(q[1] + delta)):.3g} < {singular_tol:g}, at or "
            "near the singularity; move the start away from a stretched or folded arm",
            q=q.tolist())
    return q


def ik_image(model: Model, camera: Camera, y: ArrayLike, elbow: str = "up",
             singular_tol: float = 0.02) -> NDArray[np.float64]:
    """Joint angles whose image through ``camera`` is ``y`` (px).

    Parameters
    ----------
    model : servogen.model.loader.Model
        A two-link planar model.
    camera : servogen.sim.camera.Camera
        The camera.
    y : array_like
        The image point (px).
    elbow : {"up", "down"}
        Which solution.
    singular_tol : float
        As for :func:`ik_plane`.

    Returns
    -------
    numpy.ndarray
        ``q`` (rad).
    """
    return ik_plane(model, camera.to_plane(y), elbow=elbow, singular_tol=singular_tol,
                    where=f"image point {np.asarray(y, float).round(3).tolist()} px")


def check_trajectory_workspace(model: Model, camera: Camera, trajectory: Trajectory, t0: float,
                               duration: float, y0: ArrayLike, dt: float = 0.01,
                               singular_tol: float = 0.02) -> None:
    """Check that ``y_d`` stays in the reachable, non-singular image region over the run.

    Every ``dt`` over ``[t0, t0 + duration]``, or only up to the trajectory's
    :meth:`~servogen.control.trajectories.Trajectory.horizon` (a circle's period, a
    quintic's ``t_f``: the rest repeats values already checked), so a long run's check
    costs no more than one period. Honours a stop request
    (:func:`servogen.util.interrupt.honour_stop`) every 2000 points.

    Raises :class:`WorkspaceError` naming the first time where it leaves, or
    :class:`~servogen.errors.StopRequested`. Stateful trajectories are rolled forward on
    a copy.

    Parameters
    ----------
    model : servogen.model.loader.Model
        A two-link planar model.
    camera : servogen.sim.camera.Camera
        The camera the controller assumes.
    trajectory : servogen.control.trajectories.Trajectory
        The desired image trajectory.
    t0 : float
        The run's start (s).
    duration : float
        The run's length (s).
    y0 : array_like
        The image at the start (px).
    dt : float
        The checking step (s).
    singular_tol : float
        As for :func:`ik_plane`.
    """
    import copy

    from servogen.util.interrupt import honour_stop

    # a copy rolled forward (Any: evaluate is defined by Trajectory's subclasses)
    traj: Any = copy.deepcopy(trajectory)
    traj.reset(t0, y0)
    h = traj.horizon()
    if h is not None:
        duration = min(duration, h + dt)
    l1, l2 = link_lengths(model)
    rmin2 = l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(math.pi - math.asin(singular_tol))
    rmax2 = l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(math.asin(singular_tol))
    out = np.zeros((3, 2))
    n = int(math.ceil(duration / dt))
    for i in range(n + 1):
        if i % 2000 == 1999:
            honour_stop("the trajectory's workspace check")
        t = t0 + min(i * dt, duration)
        traj.evaluate(t, out)
        x = camera.to_plane(out[0])
        r2 = float(x @ x)
        if not (rmin2 <= r2 <= rmax2) or not np.all(np.isfinite(out)):
            raise WorkspaceError(
                f"the desired trajectory leaves the reachable image region at t = {t:.3f} s: "
                f"y_d = {out[0].round(2).tolist()} px maps to plane point {x.round(4).tolist()} m"
                f" at distance {math.sqrt(r2):.4f} m, outside [{math.sqrt(rmin2):.4f}, "
                f"{math.sqrt(rmax2):.4f}] m (reach with |sin q2| >= {singular_tol:g})", t=t)
        traj.advance(t, dt)
