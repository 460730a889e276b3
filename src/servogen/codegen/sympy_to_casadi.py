"""SymPy → CasADi SX conversion, one walk of the expression graph.

The expressions are first reduced by :func:`sympy.cse`; each distinct node is then
converted once and memoised, so shared subexpressions stay shared in the SX graph.
Only the functions the derivation emits are supported; anything else is an error that
names the function (and every free symbol must be an input, or the error names it).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Protocol

import casadi as ca
import sympy as sp

from servogen.errors import ConversionError

_UNARY = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan,
    sp.asin: ca.asin, sp.acos: ca.acos, sp.atan: ca.atan,
    sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.tanh: ca.tanh,
    sp.exp: ca.exp, sp.log: ca.log, sp.Abs: ca.fabs, sp.sign: ca.sign,
    sp.floor: ca.floor, sp.ceiling: ca.ceil,
}


_CSE_MAX_HEIGHT = 100  # sympy.cse recurses (~3 frames per level): deeper batches skip it


def _height_exceeds(exprs, limit: int) -> bool:
    """Whether any expression tree is more than ``limit`` levels deep (iterative walk)."""
    height: dict[int, int] = {}
    for root in exprs:
        stack = [(root, False)]
        while stack:
            node, ready = stack.pop()
            k = id(node)
            if k in height:
                continue
            if not ready:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if id(a) not in height)
                continue
            h = 1 + max((height[id(a)] for a in node.args), default=0)
            if h > limit:
                return True
            height[k] = h
    return False



def _pow(base, e: sp.Expr):
    if e.is_Integer:
        k = int(e)
        if k == 2:
            return base**2
        if k == -1:
            return 1 / base
        if k == 1:
            return base
        return ca.power(base, k) if k > 0 else 1 / ca.power(base, -k)
    if e == sp.Rational(1, 2):
        return ca.sqrt(base)
    if e == sp.Rational(-1, 2):
        return 1 / ca.sqrt(base)
    return None


class Converter:
    """Converts SymPy expressions over the given input symbols to CasADi SX.

    Parameters
    ----------
    inputs : dict
        SymPy symbol -> SX.
    """

    def __init__(self, inputs: dict[sp.Symbol, ca.SX]):
        self.memo: dict[sp.Basic, ca.SX] = dict(inputs)
        self._inputs = set(inputs)
        self._calls = 0

    def _node(self, e: sp.Basic):
        memo = self.memo
        hit = memo.get(e)
        if hit is not None:
            return hit
        # iterative post-order walk: deep expressions must not hit the recursion limit
        stack = [(e, False)]
        while stack:
            node, ready = stack.pop()
            if node in memo:
                continue
            if node.is_Number or node is sp.pi or node is sp.E:
                memo[node] = ca.SX(float(node))
                continue
            if node.is_Symbol:
                raise ConversionError(
                    f"free symbol {node} is not an input of the function "
                    f"(inputs: {', '.join(sorted(map(str, self._inputs)))})"
                )
            if not ready:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if a not in memo)
                continue
            args = [memo[a] for a in node.args]
            memo[node] = self._apply(node, args)
        return memo[e]

    def _apply(self, node, args):
        if node.is_Add:
            out = args[0]
            for a in args[1:]:
                out = out + a
            return out
        if node.is_Mul:
            out = args[0]
            for a in args[1:]:
                out = out * a
            return out
        if node.is_Pow:
            p = _pow(args[0], node.exp)
            return p if p is not None else ca.power(args[0], args[1])
        f = _UNARY.get(node.func)
        if f is not None:
            return f(args[0])
        if node.func is sp.atan2:
            return ca.atan2(args[0], args[1])
        if node.func in (sp.Min, sp.Max):
            g = ca.fmin if node.func is sp.Min else ca.fmax
            out = args[0]
            for a in args[1:]:
                out = g(out, a)
            return out
        raise ConversionError(
            f"cannot convert SymPy function {node.func.__name__!r} (in {_short(node)}); "
            "supported: +, *, powers, sqrt, " + ", ".join(f.__name__ for f in _UNARY) + ", atan2, Min, Max"
        )

    def define(self, symbol: sp.Symbol, expr: sp.Expr) -> ca.SX:
        """Bind ``symbol`` to the conversion of ``expr`` (a program step): later
        expressions use the same SX node, so shared steps stay shared.

        Parameters
        ----------
        symbol : sympy.Symbol
            The step's symbol.
        expr : sympy.Expr
            Its expression.

        Returns
        -------
        casadi.SX
            The node.
        """
        self.memo[symbol] = out = self._node(sp.sympify(expr))
        return out

    def node(self, expr: sp.Expr) -> ca.SX:
        """Convert one expression node by node (no ``sympy.cse``: program steps are small).

        Parameters
        ----------
        expr : sympy.Expr
            The expression.

        Returns
        -------
        casadi.SX
            The node.
        """
        return self._node(sp.sympify(expr))

    def convert(self, exprs: Iterable[sp.Expr]) -> list[ca.SX]:
        """Convert a list of scalar expressions, sharing common subexpressions.

        Parameters
        ----------
        exprs : iterable of sympy.Expr
            The expressions.

        Returns
        -------
        list of casadi.SX
            The nodes.
        """
        exprs = list(exprs)
        self._calls += 1  # fresh CSE symbols per call: they are memo keys
        tmp = sp.numbered_symbols(f"_cse{self._calls}_")
        if _height_exceeds(exprs, _CSE_MAX_HEIGHT):
            # sympy.cse would hit the recursion limit; the memoised walk alone still shares
            # identical subtrees (and ca.cse runs on the result)
            repl, reduced = [], exprs
        else:
            repl, reduced = sp.cse(exprs, symbols=tmp, order="none")
        for s, e in repl:
            self.memo[s] = self._node(e)
        return [self._node(e) for e in reduced]


class _Program(Protocol):
    """What :func:`program_to_sx` needs of a :class:`~servogen.derive.program.Program`
    (derive lies above codegen: named here by its shape, not imported)."""

    def used_by(self, outputs: Sequence[sp.Expr]) -> Iterable[tuple[sp.Symbol, sp.Expr]]:
        ...


def program_to_sx(program: _Program, outputs: Sequence[sp.Expr],
                  inputs: dict[sp.Symbol, ca.SX]) -> list[ca.SX]:
    """Convert the outputs of a :class:`~servogen.derive.program.Program`, step by step,
    without re-expanding: each step becomes one SX node (CasADi simplifies the steps that
    ``inputs`` make zero). ``inputs`` maps the program's free symbols to SX.

    Parameters
    ----------
    program : servogen.derive.program.Program
        The program.
    outputs : sequence of sympy.Expr
        The outputs to convert.
    inputs : dict of sympy.Symbol to casadi.SX
        Free symbol -> SX.

    Returns
    -------
    list of casadi.SX
        The outputs.
    """
    conv = Converter(inputs)
    for s, e in program.used_by(outputs):
        conv.define(s, e)
    return [conv.node(o) for o in outputs]


def _short(node) -> str:
    try:
        return sp.sstr(node)[:80]
    except RecursionError:
        return f"{node.func.__name__}(...)"


def matrix_to_sx(M: sp.Matrix, inputs: dict[sp.Symbol, ca.SX]) -> ca.SX:
    """Convert a SymPy matrix into an SX matrix of the same shape.

    Parameters
    ----------
    M : sympy.Matrix
        The matrix.
    inputs : dict
        Symbol -> SX.

    Returns
    -------
    casadi.SX
        The matrix.
    """
    M = sp.Matrix(M)
    flat = Converter(inputs).convert(list(M))  # row-major
    out = ca.SX(M.shape[0], M.shape[1])
    for k, v in enumerate(flat):
        out[k // M.shape[1], k % M.shape[1]] = v
    return out


def linear_combinations(exprs: Sequence[sp.Expr], inputs: dict[sp.Symbol, ca.SX]) -> list[ca.SX]:
    """SX of expressions linear in the symbols of ``inputs`` with numeric coefficients (the
    base parameters' map ``theta = T std``), each written ``sum_c c (x_1 + x_2 + ...)``:
    the symbols of one coefficient summed before the one multiplication, and each sum
    folded from the right in the order of ``inputs``, so the sums of the distal masses
    ``M_k + ... + M_n`` that many base parameters carry are the same subexpressions for
    ``ca.cse`` to share (the term-by-term form multiplies and adds each mass again).

    Parameters
    ----------
    exprs : sequence of sympy.Expr
        Linear forms in the symbols of ``inputs``.
    inputs : dict
        SymPy symbol -> SX.

    Returns
    -------
    list of casadi.SX
        One per expression.
    """
    rank = {s: k for k, s in enumerate(inputs)}
    sums: dict[tuple, ca.SX] = {}

    def total(syms: tuple) -> ca.SX:               # x_1 + (x_2 + (... + x_m)), shared
        if syms not in sums:
            sums[syms] = inputs[syms[0]] if len(syms) == 1 else inputs[syms[0]] + total(syms[1:])
        return sums[syms]

    out = []
    for e in exprs:
        groups: dict[sp.Expr, list] = {}
        const = sp.Integer(0)
        for term, c in sp.expand(e).as_coefficients_dict().items():
            if term == 1:
                const += c
            elif term in rank:
                groups.setdefault(c, []).append(term)
            else:
                raise ConversionError(f"{e} is not linear in the inputs ({term})")
        acc: ca.SX | None = None
        for c, syms in sorted(groups.items(), key=lambda g: min(rank[s] for s in g[1])):
            t = total(tuple(sorted(syms, key=rank.__getitem__)))
            if c == 1 or c == -1:
                acc = (t if c == 1 else -t) if acc is None else (acc + t if c == 1 else acc - t)
            else:
                t = ca.SX(float(c)) * t
                acc = t if acc is None else acc + t
        if const != 0:
            acc = ca.SX(float(const)) if acc is None else acc + float(const)
        out.append(ca.SX(0) if acc is None else acc)
    return out


def symbol_inputs(symbols: Iterable[sp.Symbol], sx: ca.SX) -> dict[sp.Symbol, ca.SX]:
    """Pair SymPy symbols with the entries of an SX vector.

    Parameters
    ----------
    symbols : iterable of sympy.Symbol
        The symbols.
    sx : casadi.SX
        The vector.

    Returns
    -------
    dict
        Symbol -> entry.
    """
    symbols = list(symbols)
    if len(symbols) != sx.numel():
        raise ValueError(f"{len(symbols)} symbols for an SX of {sx.numel()} entries")
    return {s: sx[i] for i, s in enumerate(symbols)}
