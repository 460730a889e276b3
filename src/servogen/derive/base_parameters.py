"""Base parameters: the minimal set of linear combinations of the standard parameters that
the model depends on (docs/algorithm.md §2, Property 25), and the map ``theta = beta(pi)``.

Deterministic by construction: columns of the standard regressor are taken in the fixed
standard order, and a column is kept (becomes a base parameter) iff it is independent of
the columns kept before it; every other column is regrouped onto the kept ones.

- Planar arms keep their lengths symbolic, so the regrouping is found *exactly*: every
  regressor entry is a sum of (coefficient in ``l, g0``) x (one trigonometric atom) x
  (monomial in ``q', q''``), and these are linearly independent functions, so linear
  dependence of the columns is linear dependence of their coefficient vectors — a
  reduced row echelon form over the field ``QQ(l, g0)``.
- Spatial arms have numeric geometry; the columns are sampled at random states (fixed
  seed) and reduced by Gram–Schmidt with a relative tolerance; the regrouping
  coefficients are least-squares solutions, checked; one within :data:`DECIMAL_ATOL` of
  a 12-decimal number is that number (products of lengths written in decimals), any
  other keeps its floating-point value. A
  coefficient below :data:`COEFF_RTOL` times the largest of its row (at least the kept
  column's own 1) is rounding residue — of the least squares, or of an angle written a
  hair off a right angle with snapping turned off — and becomes 0: it changes the
  regressed torque by less than the model's stated agreement, and would otherwise
  become a term ``2.4e-23*YY3`` of a base parameter.

Both results are checked against a numerical rank of the sampled regressor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import sympy as sp
from sympy.polys.matrices import DomainMatrix

if TYPE_CHECKING:
    from servogen.derive.parameters import Symbols

RANK_RTOL = 1e-8
COEFF_RTOL = 1e-9
DECIMAL_ATOL = 1e-13
"""A least-squares coefficient this close (relative, at least absolute) to a 12-decimal
number is that number."""
"""Regrouping coefficients smaller than this, relative to the largest of their row, are 0."""


@dataclass(frozen=True)
class BaseParameters:
    """The base parameters of a regressor: which standard columns are kept and what each
    kept one stands for.

    Attributes
    ----------
    pivots : tuple of int
        Indices (into the standard list) of the kept columns.
    names : tuple of str
        The base parameters' names (``"ZZ1R"``, ``"MX1R"``...).
    theta_of_std : sympy.Matrix
        ``theta`` as linear combinations of the standard symbols.
    descriptions : tuple of str
        The same in words (``"ZZ1 + l1**2*M2"``).
    """
    pivots: tuple[int, ...]        # indices (into the standard list) of the kept columns
    names: tuple[str, ...]         # e.g. ("ZZ1R", "MX1R", "FV1", ...)
    theta_of_std: sp.Matrix        # theta as linear combinations of the standard symbols
    descriptions: tuple[str, ...]  # human-readable, e.g. "ZZ1 + l1**2*M2"


def _coefficient_matrix(Y: sp.Matrix, sym) -> sp.Matrix:
    """Rows: (joint, state monomial) — a product of trigonometric atoms and rates;
    columns: parameters; entries: coefficients in the geometry and g0."""
    state = set(sym.q) | set(sym.qd) | set(sym.qdd)
    rows: dict[tuple, dict[int, sp.Expr]] = {}
    for j in range(Y.shape[1]):
        for k in range(Y.shape[0]):
            for term in sp.Add.make_args(sp.expand(Y[k, j])):
                if term == 0:
                    continue
                coeff: list = []
                factors: list = []
                for f in sp.Mul.make_args(term):
                    (factors if f.free_symbols & state else coeff).append(f)
                row = rows.setdefault((k, sp.Mul(*factors)), {})
                row[j] = row.get(j, 0) + sp.Mul(*coeff)
    keys = sorted(rows, key=lambda r: (r[0], sp.default_sort_key(r[1])))
    M = sp.zeros(len(keys), Y.shape[1])
    for r, key in enumerate(keys):
        for j, c in rows[key].items():
            M[r, j] = c
    return M


def _exact_reduction(Y: sp.Matrix, sym) -> tuple[list[int], sp.Matrix]:
    M = _coefficient_matrix(Y, sym)
    if M.shape[0] == 0:
        return [], sp.zeros(0, Y.shape[1])
    dM = DomainMatrix.from_Matrix(M).to_field()
    R, pivots = dM.rref()
    R = R.to_Matrix()
    return list(pivots), R[: len(pivots), :].applyfunc(sp.factor)


def sample_regressor(Y: sp.Matrix, sym: Symbols, subs: dict[sp.Symbol, Any], n_samples: int,
                     seed: int = 0) -> np.ndarray:
    """Stack ``Y`` evaluated at random states (fixed seed) into a tall numeric matrix.

    Parameters
    ----------
    Y : sympy.Matrix
        The regressor.
    sym : servogen.derive.parameters.Symbols
        Its symbols.
    subs : dict of sympy.Symbol
        Numbers for every non-state symbol.
    n_samples : int
        The number of random states.
    seed : int
        The random seed.

    Returns
    -------
    numpy.ndarray
        ``(n_samples n, columns)``.
    """
    args = list(sym.q) + list(sym.qd) + list(sym.qdd)
    f = sp.lambdify(args, Y.xreplace(subs), modules="numpy", cse=False)  # cse costs more than it saves here
    rng = np.random.default_rng(seed)
    n = len(sym.q)
    blocks = []
    for _ in range(n_samples):
        x = np.concatenate([rng.uniform(-np.pi, np.pi, n), rng.normal(size=2 * n)])
        blocks.append(np.asarray(f(*x), float).reshape(n, -1))
    return np.vstack(blocks)


def _greedy_independent(W: np.ndarray) -> list[int]:
    scale = np.linalg.norm(W, axis=0)
    ref = scale.max() if scale.size else 0.0
    basis: list[np.ndarray] = []
    keep = []
    for j in range(W.shape[1]):
        v = W[:, j].copy()
        if scale[j] <= RANK_RTOL * ref:
            continue
        for _ in range(2):  # Gram–Schmidt, re-orthogonalised
            for b in basis:
                v -= (b @ v) * b
        if np.linalg.norm(v) > RANK_RTOL * scale[j] * 1e2:
            basis.append(v / np.linalg.norm(v))
            keep.append(j)
    return keep


def _numeric_reduction(W: np.ndarray) -> tuple[list[int], sp.Matrix]:
    piv = _greedy_independent(W)
    K, *_ = np.linalg.lstsq(W[:, piv], W, rcond=None)
    K_dec = np.round(K, 12)
    K = np.where(np.abs(K - K_dec) <= DECIMAL_ATOL * np.maximum(1.0, np.abs(K)), K_dec, K)
    K[np.abs(K) < COEFF_RTOL * np.abs(K).max(axis=1, initial=1.0)[:, None]] = 0.0
    resid = np.linalg.norm(W[:, piv] @ K - W) / max(float(np.linalg.norm(W)), 1.0)
    if resid > 1e-9:
        raise RuntimeError(f"base-parameter regrouping does not reproduce the regressor (residual {resid:.2e})")
    def num(x):
        return sp.Integer(int(round(x))) if x == round(x) else sp.Float(float(x))

    R = sp.Matrix(len(piv), W.shape[1], lambda i, j: num(K[i, j]))
    for i, p in enumerate(piv):
        R[i, p] = sp.Integer(1)
    return piv, R


def _describe(pivot_name: str, row, std_names, pivot_idx) -> str:
    parts = [pivot_name]
    for j, c in enumerate(row):
        if j == pivot_idx or c == 0:
            continue
        term = sp.sstr(c * sp.Symbol(std_names[j]), order="none")
        parts.append(term)
    return " + ".join(parts).replace("+ -", "- ")


def find_base_parameters(Y_std: sp.Matrix, sym: Symbols, exact: bool,
                         subs: dict[sp.Symbol, Any]) -> BaseParameters:
    """Base parameters of a standard regressor ``Y_std`` (columns in ``sym.std`` order).

    ``subs`` gives numbers for every non-state symbol (geometry, g0) for the numerical
    rank check.

    Parameters
    ----------
    Y_std : sympy.Matrix
        The standard regressor.
    sym : servogen.derive.parameters.Symbols
        Its symbols.
    exact : bool
        Every number of the robot is exact.
    subs : dict of sympy.Symbol
        Numbers for every non-state symbol.

    Returns
    -------
    BaseParameters
        The base parameters.
    """
    p = Y_std.shape[1]
    n = Y_std.shape[0]
    W = sample_regressor(Y_std, sym, subs, n_samples=max(8, 3 * p // n + 4))
    if exact:
        piv, R = _exact_reduction(Y_std, sym)
        if len(piv) != len(_greedy_independent(W)):
            raise RuntimeError(
                "exact base-parameter reduction disagrees with the numerical rank "
                f"({len(piv)} vs {len(_greedy_independent(W))}); please report this robot"
            )
    else:
        piv, R = _numeric_reduction(W)
    names, descr = [], []
    for i, j in enumerate(piv):
        regrouped = any(R[i, k] != 0 for k in range(p) if k != j)
        names.append(sym.std_names[j] + ("R" if regrouped else ""))
        descr.append(_describe(sym.std_names[j], list(R[i, :]), sym.std_names, j))
    theta = R * sym.std if piv else sp.zeros(0, 1)
    return BaseParameters(tuple(piv), tuple(names), theta, tuple(descr))


def _coef(c) -> sp.Expr:
    """An exact coefficient for display: a finite decimal as a short Float, else as is."""
    c = sp.nsimplify(c) if not isinstance(c, sp.Basic) else c
    if c.is_Rational and not c.is_Integer:
        q = int(c.q)
        while q % 2 == 0:
            q //= 2
        while q % 5 == 0:
            q //= 5
        if q == 1 and len(repr(float(c))) < 18:
            return sp.Float(str(float(c)), 15)
        if c.q > 10**6:   # an exact but unwieldy rational (a generic twist): show its value
            return sp.Float(float(c), 15)
    return c


def _finite_samples(rows, p) -> np.ndarray:
    """The regressor samples ``rows`` as a float array of ``p`` columns.

    Raises
    ------
    DescriptionError
        When a sample is not finite in floating point: finite but absurd numbers (a
        length or an offset of 1e308 m, squared in the regressor).
    """
    from servogen.errors import DescriptionError

    try:
        W = np.array([[float(x) for x in r] for r in rows], float).reshape(-1, p)
    except OverflowError:
        W = None
    if W is None or not np.isfinite(W).all():
        raise DescriptionError(
            "the robot's regressor is not finite in floating point (its lengths, offsets or "
            "masses are too large to compute with, e.g. 1e308 m squared); use SI values of a "
            "real robot")
    return W


def base_from_samples(rows: Sequence[Sequence[Fraction | float]],
                      check_rows: Sequence[Sequence[Fraction | float]],
                      std_names: Sequence[str], std: sp.Matrix, exact: bool) -> BaseParameters:
    """Base parameters from exact samples of the standard regressor (rows of Fractions,
    columns in ``std_names`` order).

    With ``exact`` (every number of the robot exact), the reduced row echelon form over
    QQ gives the pivots (greedy in the fixed order) and exact regrouping coefficients; they
    must reproduce ``check_rows`` (fresh samples) exactly and agree with the numerical
    rank. Otherwise (a twist or offset that is not a multiple of pi/2: its sine and cosine
    are rounded) the regrouping is found numerically, as for spatial arms before.

    Parameters
    ----------
    rows : sequence of sequence of Fraction or float
        Samples of the standard regressor (Fractions when ``exact``).
    check_rows : sequence of sequence of Fraction or float
        Fresh samples, for the check (Fractions when ``exact``).
    std_names : sequence of str
        The columns' names.
    std : sympy.Matrix
        The standard symbols.
    exact : bool
        Every number of the robot is exact.

    Returns
    -------
    BaseParameters
        The base parameters.
    """
    from sympy.polys.domains import QQ

    p = len(std_names)
    W = _finite_samples(rows, p)
    piv_num = _greedy_independent(W)
    R = None
    if exact:  # the samples are Fractions (exact_evaluator's)
        rows_q = cast(Sequence[Sequence[Fraction]], rows)
        dM = DomainMatrix([[QQ(x.numerator, x.denominator) for x in r] for r in rows_q],
                          (len(rows), p), QQ)
        Rd, piv = dM.rref()
        piv = list(piv)
        Rrows = Rd.to_Matrix()[: len(piv), :]
        ok = len(piv) == len(piv_num)
        if ok:
            for r in cast(Sequence[Sequence[Fraction]], check_rows):
                rv = sp.Matrix([[sp.Rational(x.numerator, x.denominator) for x in r]])
                if rv.extract([0], piv) * Rrows != rv:
                    ok = False
                    break
        if ok:
            R = Rrows
    if R is None:
        piv, R = _numeric_reduction(W)
    names, descr = [], []
    for i, j in enumerate(piv):
        regrouped = any(R[i, k] != 0 for k in range(p) if k != j)
        names.append(std_names[j] + ("R" if regrouped else ""))
        descr.append(_describe(std_names[j], [_coef(c) for c in R[i, :]], std_names, j))
    theta = R * std if piv else sp.zeros(0, 1)
    return BaseParameters(tuple(piv), tuple(names), theta, tuple(descr))
