"""Straight-line symbolic programs: the recursive dynamics as shared subexpressions.

A :class:`Program` is an ordered list of assignments ``w_k = expr`` where each ``expr`` is
a small SymPy expression over the program's inputs and earlier ``w``'s. Recursions
(velocities, accelerations, forces propagated link by link) build their quantities with
:meth:`Program.let`, so nothing is ever re-expanded: the program's size grows linearly
with the recursion. ``let`` hash-conses (the same expression gets the same symbol) and
keeps atoms, numbers and ``number * atom`` inline; SymPy's own evaluation removes exact
zeros and ones, so structural zeros of a robot vanish while the program is built.

:func:`exact_evaluator` turns a program into a Python function over ``fractions``
(exact rational evaluation, used for exact base parameters); :func:`float_evaluator` the
same in floating point (a program that holds floating-point numbers).

SymPy only; knows nothing of CasADi.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from fractions import Fraction

import sympy as sp
from sympy.printing.str import StrPrinter

Evaluator = Callable[..., list[Fraction | float]]
"""What :func:`exact_evaluator` (Fractions) and :func:`float_evaluator` (floats) return: one
type, so a caller may hold either (``derive_recursive`` falls back from one to the other)."""


def _inline(e: sp.Expr) -> bool:
    if e.is_Atom:
        return True
    return bool(e.is_Mul and len(e.args) == 2 and e.args[0].is_Number and e.args[1].is_Atom)


class Program:
    """Assignments ``(symbol, expression)`` in evaluation order.

    Parameters
    ----------
    prefix : str
        The steps' symbols' prefix.
    """

    def __init__(self, prefix: str = "w") -> None:
        self.steps: list[tuple[sp.Symbol, sp.Expr]] = []
        self._prefix = prefix
        self._memo: dict[sp.Expr, sp.Symbol] = {}

    def let(self, e: sp.Expr | float) -> sp.Expr:
        """A symbol for ``e`` (or ``e`` itself when it is an atom or ``number * atom``).

        Parameters
        ----------
        e : sympy.Expr or float
            The expression (sympified).

        Returns
        -------
        sympy.Expr
            Its symbol (the same for an equal expression).
        """
        e = sp.sympify(e)
        if _inline(e):
            return e
        hit = self._memo.get(e)
        if hit is not None:
            return hit
        s = sp.Symbol(f"{self._prefix}{len(self.steps)}", real=True)
        self.steps.append((s, e))
        self._memo[e] = s
        return s

    def vec(self, v: Iterable[sp.Expr | float]) -> list[sp.Expr]:
        """:meth:`let` of each entry of ``v``.

        Parameters
        ----------
        v : iterable of sympy.Expr
            The expressions.

        Returns
        -------
        list of sympy.Expr
            Their symbols.
        """
        return [self.let(x) for x in v]

    def __len__(self) -> int:
        return len(self.steps)

    def used_by(self, outputs: Iterable[sp.Expr]) -> list[tuple[sp.Symbol, sp.Expr]]:
        """The steps the outputs depend on, in order (dead steps dropped).

        Parameters
        ----------
        outputs : iterable of sympy.Expr
            The outputs.

        Returns
        -------
        list of tuple
            ``(symbol, expression)`` steps.
        """
        need: set[sp.Symbol] = set()
        for o in outputs:
            need |= sp.sympify(o).free_symbols
        out = []
        for s, e in reversed(self.steps):
            if s in need:
                out.append((s, e))
                need |= e.free_symbols
        return out[::-1]

    def expand(self, outputs: Sequence[sp.Expr]) -> list[sp.Expr]:
        """The outputs as plain expressions (steps substituted) — for review and tests only.

        Parameters
        ----------
        outputs : sequence of sympy.Expr
            The outputs.

        Returns
        -------
        list of sympy.Expr
            The expressions.
        """
        sub: dict = {}
        for s, e in self.used_by(outputs):
            sub[s] = e.xreplace(sub)
        return [sp.sympify(o).xreplace(sub) for o in outputs]


class _FractionPrinter(StrPrinter):
    def _print_Rational(self, e):
        return f"_F({e.p}, {e.q})"

    def _print_Integer(self, e):
        return f"_F({e.p})"

    def _print_Float(self, e):
        raise ValueError("program holds a floating-point number: no exact evaluation")


class _FloatPrinter(StrPrinter):
    def _print_Rational(self, e):
        return repr(float(e))

    def _print_Integer(self, e):
        return repr(float(e))

    def _print_Float(self, e):
        return repr(float(e))


def _evaluator(program: Program, inputs, outputs, pr, ns):
    names = {s: f"x{i}" for i, s in enumerate(inputs)}
    steps = program.used_by(outputs)
    for k, (s, _) in enumerate(steps):
        names[s] = f"t{k}"
    ren = {s: sp.Symbol(n) for s, n in names.items()}
    lines = [f"def _f({', '.join(names[s] for s in inputs)}):"]
    for s, e in steps:
        if not e.is_number and not all(a in names for a in e.free_symbols):
            raise ValueError(f"step {s} uses symbols that are neither inputs nor steps: {e.free_symbols - set(names)}")
        lines.append(f"    {names[s]} = {pr.doprint(e.xreplace(ren))}")
    outs = ", ".join(pr.doprint(sp.sympify(o).xreplace(ren)) for o in outputs)
    lines.append(f"    return [{outs}]")
    exec("\n".join(lines), ns)  # noqa: S102 - source generated from our own expressions
    return ns["_f"]


def exact_evaluator(program: Program, inputs: Sequence[sp.Symbol],
                    outputs: Sequence[sp.Expr]) -> Evaluator:
    """``f(*input_values) -> list`` evaluating ``outputs`` exactly over ``Fraction``.

    Raises ``ValueError`` when the program holds a non-rational number.

    Parameters
    ----------
    program : Program
        The program.
    inputs : sequence of sympy.Symbol
        Its inputs.
    outputs : sequence of sympy.Expr
        What to evaluate.

    Returns
    -------
    callable
        ``f(*input_values)``.
    """
    return _evaluator(program, inputs, outputs, _FractionPrinter(), {"_F": Fraction})


def float_evaluator(program: Program, inputs: Sequence[sp.Symbol],
                    outputs: Sequence[sp.Expr]) -> Evaluator:
    """``f(*input_values) -> list`` evaluating ``outputs`` in floating point (inputs are
    converted to ``float``): :func:`exact_evaluator` for a program holding floating-point
    numbers.

    Parameters
    ----------
    program : Program
        The program.
    inputs : sequence of sympy.Symbol
        Its inputs.
    outputs : sequence of sympy.Expr
        What to evaluate.

    Returns
    -------
    callable
        ``f(*input_values)``.
    """
    f = _evaluator(program, inputs, outputs, _FloatPrinter(), {})
    return lambda *args: f(*(float(a) for a in args))
