"""The Slotine–Li form of an inverse-dynamics expression: ``H a + C(q, q') v + D v + g``
with ``C`` the Christoffel matrix, from a recursion ``f(q, x, z) = H z + C(q, x) x + D x + g``
(the base regressor, or the recursion in the base parameters) by forward mode.

Used by the generated ``regressor_sl`` (:mod:`servogen.model.functions`) and by the
``slotine-li`` law's step (:mod:`servogen.control.laws.slotine_li`). CasADi only.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca


def slotine_li_form(f_of: Callable[[ca.SX, ca.SX], ca.SX], qd: ca.SX, v: ca.SX,
                    a: ca.SX) -> ca.SX:
    """``f(q, 0, a) + (d f(q, x, 0)/dx . v at x = q' + the same at x = 0) / 2``: the
    Slotine–Li form of an inverse-dynamics-like expression ``f_of(x, z) = f(q, x, z)`` (the
    base regressor, or the recursion in the base parameters).

    ``f(q, x, 0) = h(x) + D x + g`` with ``h(x) = C(q, x) x`` a quadratic form whose symmetric
    bilinear form is ``C(q, x) v`` (Christoffel symbols are symmetric in their two velocity
    slots), so the directional derivative is ``2 C(q, x) v + D v``, and the result is
    ``H a + C(q, q') v + D v + g`` (the first half gives ``C(q, q') v + D v / 2``, the second
    ``D v / 2``): forward mode through the recursion, about 1.7 regressors' operations for
    ``Y`` on the PUMA 560 (2,132 against 5,050 for the polarisation ``(Y(q, q'+v, 0) -
    Y(q, q'-v, 0)) / 4 + ...``).

    Parameters
    ----------
    f_of : callable
        ``(x, z) -> casadi.SX``: the expression at velocity ``x`` and acceleration ``z``.
    qd, v, a : casadi.SX
        The velocity ``q'``, the velocity slot ``v`` and the acceleration ``a`` (n x 1).

    Returns
    -------
    casadi.SX
        The expression in ``q, q', v, a``.
    """
    n = qd.numel()
    x, zero = ca.SX.sym("x", n), ca.SX.zeros(n)
    d = ca.jtimes(f_of(x, zero), x, v)
    return f_of(zero, a) + (ca.substitute(d, x, qd) + ca.substitute(d, x, zero)) / 2
