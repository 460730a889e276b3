"""Vectors and spatial vectors as lists of SymPy expressions, for the recursive programs.

Three-vectors are lists of three expressions (``cross``, ``dot``, ``matvec``,
``matTvec``); :class:`Spatial` adds the spatial algebra of the derivative recursion
(:mod:`servogen.derive.rnea_derivatives`) on a :class:`~servogen.derive.program.Program`:
motions ``(v, w)`` (the linear velocity of the point at the frame's origin, the angular
velocity) and forces ``(f, n)`` (the force, the moment about that origin), each result
one program step per entry.

SymPy only; knows nothing of CasADi.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import sympy as sp

from servogen.derive.program import Program

Z = sp.Integer(0)

Vector = Sequence[Any]
"""A vector: a sequence of SymPy expressions (three for :func:`cross` and :func:`matvec`)."""
SpatialVector = tuple[Vector, Vector]
"""A motion ``(v, w)`` or a force ``(f, n)``: two three-vectors."""
SpatialInertia = tuple[Any, Vector, Any]
"""``(M, h, I)``: the mass, the first moment and the 3 x 3 rotational inertia (a SymPy matrix)."""


def cross(a: Vector, b: Vector) -> list:
    """The cross product of two 3-vectors (lists of expressions).

    Parameters
    ----------
    a, b : sequence
        The vectors.

    Returns
    -------
    list
        ``a x b``.
    """
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def dot(a: Vector, b: Vector) -> Any:
    """The dot product of two vectors (lists of expressions).

    Parameters
    ----------
    a, b : sequence
        The vectors.

    Returns
    -------
    sympy.Expr
        ``a . b``.
    """
    return sum((x * y for x, y in zip(a, b)), sp.Integer(0))


def matvec(R: Any, v: Vector) -> list:
    """``R v`` for a 3 x 3 matrix and a 3-vector.

    Parameters
    ----------
    R : sympy.Matrix
        The matrix.
    v : sequence
        The vector.

    Returns
    -------
    list
        ``R v``.
    """
    return [sum((R[r, k] * v[k] for k in range(3)), sp.Integer(0)) for r in range(3)]


def matTvec(R: Any, v: Vector) -> list:
    """``R^T v`` for a 3 x 3 matrix and a 3-vector.

    Parameters
    ----------
    R : sympy.Matrix
        The matrix.
    v : sequence
        The vector.

    Returns
    -------
    list
        ``R^T v``.
    """
    return [sum((R[k, r] * v[k] for k in range(3)), sp.Integer(0)) for r in range(3)]


class Spatial:
    """Spatial algebra on a program: motions and forces as ``(linear, angular)`` pairs of
    three expressions, each result one step per entry.

    Parameters
    ----------
    P : servogen.derive.program.Program
        The program the steps go into.
    """

    def __init__(self, P: Program) -> None:
        self.P = P

    def vec(self, x: Vector) -> list:
        """Each entry of ``x`` as a step of the program.

        Parameters
        ----------
        x : sequence of sympy.Expr
            The expressions.

        Returns
        -------
        list
            Their symbols.
        """
        return self.P.vec(x)

    def add(self, a: SpatialVector, b: SpatialVector) -> SpatialVector:
        """``a + b`` of two spatial vectors.

        Parameters
        ----------
        a, b : tuple
            ``(linear, angular)`` pairs.

        Returns
        -------
        tuple
            The sum.
        """
        return (self.vec([x + y for x, y in zip(a[0], b[0])]), self.vec([x + y for x, y in zip(a[1], b[1])]))

    def sub(self, a: SpatialVector, b: SpatialVector) -> SpatialVector:
        """``a - b`` of two spatial vectors.

        Parameters
        ----------
        a, b : tuple
            ``(linear, angular)`` pairs.

        Returns
        -------
        tuple
            The difference.
        """
        return (self.vec([x - y for x, y in zip(a[0], b[0])]), self.vec([x - y for x, y in zip(a[1], b[1])]))

    def scale(self, a: SpatialVector, s: Any) -> SpatialVector:
        """``a s`` of a spatial vector and a scalar.

        Parameters
        ----------
        a : tuple
            A ``(linear, angular)`` pair.
        s : sympy.Expr
            The scalar.

        Returns
        -------
        tuple
            The product.
        """
        return (self.vec([x * s for x in a[0]]), self.vec([x * s for x in a[1]]))

    def cross_motion(self, m1: SpatialVector, m2: SpatialVector) -> SpatialVector:
        """``m1 x m2`` of two motions.

        Parameters
        ----------
        m1, m2 : tuple
            Motions ``(v, w)``.

        Returns
        -------
        tuple
            The motion.
        """
        (v1, w1), (v2, w2) = m1, m2
        return (self.vec([x + y for x, y in zip(cross(w1, v2), cross(v1, w2))]), self.vec(cross(w1, w2)))

    def cross_force(self, m: SpatialVector, f: SpatialVector) -> SpatialVector:
        """``m x* f``, a motion acting on a force.

        Parameters
        ----------
        m : tuple
            A motion ``(v, w)``.
        f : tuple
            A force ``(f, n)``.

        Returns
        -------
        tuple
            The force.
        """
        (v, w), (fl, n) = m, f
        return (self.vec(cross(w, fl)), self.vec([x + y for x, y in zip(cross(w, n), cross(v, fl))]))

    def inertia_times(self, Y: SpatialInertia, m: SpatialVector) -> SpatialVector:
        """``Y m`` of a spatial inertia ``Y = (M, h, I)`` (mass, first moment, rotational
        inertia about the origin): ``(M v + w x h, h x v + I w)``.

        Parameters
        ----------
        Y : tuple
            ``(M, h, I)``.
        m : tuple
            A motion ``(v, w)``.

        Returns
        -------
        tuple
            The force.
        """
        (M, h, I), (v, w) = Y, m
        return (self.vec([M * v[r] + x for r, x in enumerate(cross(w, h))]),
                self.vec([x + y for x, y in zip(cross(h, v), matvec(I, w))]))

    def dot(self, m: SpatialVector, f: SpatialVector) -> Any:
        """The scalar product of a motion and a force (power), as one step.

        Parameters
        ----------
        m : tuple
            A motion ``(v, w)``.
        f : tuple
            A force ``(f, n)``.

        Returns
        -------
        sympy.Expr
            Its symbol.
        """
        return self.P.let(dot(m[0], f[0]) + dot(m[1], f[1]))

    def rate_of_inertia(self, Y: SpatialInertia, m: SpatialVector) -> SpatialInertia:
        """``m x* Y - Y m x``: the rate of ``Y`` carried by the motion ``m``, the spatial
        inertia of mass rate 0, first moment rate ``M v + w x h`` and rotational inertia
        rate ``[w] I - I [w] + 2 (h . v) E - v h^T - h v^T``.

        Parameters
        ----------
        Y : tuple
            ``(M, h, I)``.
        m : tuple
            A motion ``(v, w)``.

        Returns
        -------
        tuple
            ``(0, h', I')``.
        """
        (M, h, I), (v, w) = Y, m
        hd = self.vec([M * v[r] + x for r, x in enumerate(cross(w, h))])
        W = sp.Matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) * I
        hv = self.P.let(dot(h, v))
        E = sp.eye(3)
        Id = sp.Matrix(3, 3, lambda r, k: W[r, k] + W[k, r] + 2 * hv * E[r, k] - v[r] * h[k] - h[r] * v[k])
        Id = sp.Matrix(3, 3, lambda r, k: Id[max(r, k), min(r, k)])
        return Z, hd, sp.Matrix(3, 3, lambda r, k: self.P.let(Id[r, k]))

    def add_inertia(self, Y1: SpatialInertia | None, Y2: SpatialInertia) -> SpatialInertia:
        """The sum of two spatial inertias ``(M, h, I)`` (``Y1`` None: ``Y2``).

        Parameters
        ----------
        Y1 : tuple or None
            A spatial inertia.
        Y2 : tuple
            A spatial inertia.

        Returns
        -------
        tuple
            The sum.
        """
        if Y1 is None:
            return Y2
        (M1, h1, I1), (M2, h2, I2) = Y1, Y2
        I = sp.Matrix(3, 3, lambda r, k: self.P.let(I1[max(r, k), min(r, k)] + I2[max(r, k), min(r, k)]))
        return self.P.let(M1 + M2), self.vec([x + y for x, y in zip(h1, h2)]), I
