"""The camera vector's layout: one tuple of names, used by every module that builds,
reads or checks a camera vector ``cam``.

``cam = [alpha, focal, o3, phi, o1, o2, u0, v0]`` (the paper's ``alpha, lambda, o3, phi,
o1, o2, u0, v0``): ``alpha`` pixels per metre, ``focal`` the focal length ``lambda`` (m),
``o3`` the distance from the camera to the robot plane (m), ``phi`` the rotation (rad),
``(o1, o2)`` the camera origin in the robot plane (m), ``(u0, v0)`` the principal point
(px). Imports nothing from servogen (every layer may import it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

CAMERA_NAMES = ("alpha", "focal", "o3", "phi", "o1", "o2", "u0", "v0")
"""Names of the camera vector's entries, in order."""

CAMERA_INDEX = {name: i for i, name in enumerate(CAMERA_NAMES)}


def camera_problem(values: Mapping[str, Any]) -> str | None:
    """Why the camera values ``values`` (a mapping name -> float) are invalid, or ``None``.

    A camera needs finite values, ``alpha > 0`` and ``o3 > focal > 0`` (the plane lies
    beyond the focal point).

    Parameters
    ----------
    values : mapping
        Camera name -> value (``alpha``, ``focal``, ``o3``...).

    Returns
    -------
    str or None
        The problem, in one line.
    """
    for name in CAMERA_NAMES:
        v = values[name]
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            return f"camera {name} = {v!r} must be a finite number"
    if not values["alpha"] > 0:
        return f"camera alpha = {values['alpha']!r} must be > 0 (pixels per metre)"
    if not values["focal"] > 0:
        return f"camera focal length focal = {values['focal']!r} must be > 0 (m)"
    if not values["o3"] > values["focal"]:
        return (f"camera o3 = {values['o3']!r} must be > focal = {values['focal']!r} (the robot "
                "plane lies beyond the focal point)")
    return None
