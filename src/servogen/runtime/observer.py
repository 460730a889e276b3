"""Velocity observer (17)–(20) in image space, as pure in-place functions.

States ``y_hat`` (``y_hat(t0) = y(t0)``) and ``w = ∫ z`` (``w(t0) = 0``). Knows nothing of
the robot: only image vectors and the observer gains.
"""

from __future__ import annotations

import numpy as np


def observer_rates(y, y_hat, w, yd, yd_d, s_d, Lambda_z, Lambda_y, k_d, z, yhat_d, yo_d, tmp):
    """Observer outputs at one sample, written into ``z, yhat_d, yo_d``.

    ``z = y - y_hat`` (17);
    ``y'_hat = y_d' - Lambda_y (y_hat - y_d) + s_d + k_d Lambda_z w + (Lambda_z + k_d) z``
    (19)–(20); ``y'_o = y'_hat - Lambda_z z`` (18). ``Lambda_z, Lambda_y`` are diagonals
    (length-2 arrays); ``tmp`` is a length-2 work array.
    """
    np.subtract(y, y_hat, out=z)  # (17)
    np.subtract(y_hat, yd, out=tmp)
    np.multiply(Lambda_y, tmp, out=tmp)
    np.subtract(yd_d, tmp, out=yhat_d)
    np.add(yhat_d, s_d, out=yhat_d)  # y'_hat0 (20) ...
    np.multiply(Lambda_z, w, out=tmp)
    tmp *= k_d
    np.add(yhat_d, tmp, out=yhat_d)  # ... + k_d Lambda_z w
    np.add(Lambda_z, k_d, out=tmp)
    tmp *= z
    np.add(yhat_d, tmp, out=yhat_d)  # (19)
    np.multiply(Lambda_z, z, out=tmp)
    np.subtract(yhat_d, tmp, out=yo_d)  # (18)


def observer_advance(y_hat, w, yhat_d, z, T):
    """Explicit Euler step of the observer states: ``y_hat += T y'_hat``, ``w += T z``."""
    y_hat += T * yhat_d
    w += T * z
