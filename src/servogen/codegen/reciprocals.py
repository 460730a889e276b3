"""Divisions by a shared denominator as multiplications by its reciprocal, in an SX function.

A division costs several times a multiplication and sits on the dependency chains that
bound a sequential computation (an RK4 stage's solve of ``H``, the law's projections):
``x1/d, x2/d, ...`` becomes ``r = 1/d; x1 r, x2 r, ...``. CasADi folds ``x*(1/d)`` back
into ``x/d`` as an expression is built, so the reciprocal is written ``(-1)/(-d)``, which
CasADi keeps as ``-(-1/d)`` and each product as ``-(x (-1/d))``: the same doubles as
``1/d`` and ``x (1/d)`` (negation is exact), a sign flip (free in C) instead of a fold.
Each quotient moves by at most one rounding (``x r`` against ``x/d``). A denominator used
once keeps its division, and a division whose reciprocal ``1/d`` is also an operation of
the function keeps both: writing that ``1/d`` as the shared reciprocal (``2/(2 d)``, the
same double) cut 7 of the 14 divisions of a 7-joint arm's ``forward_dynamics_derivatives``
(15 of its 6 147 operations) but put a multiplication and a doubling on each LDLᵀ pivot's
dependency chain: the exported RK4 plant step ran 10 % slower with 3 % fewer instructions
(``python benchmarks/bench_c_controller.py``, a465_planar, minima 2 051-2 153 ns against
2 284-2 434 ns in interleaved runs), so it was taken back.

:func:`shared_reciprocals` replays the function's algorithm instruction by instruction
into a new SX graph; the per-sample graphs (the law, the plant step, the model's
functions) go through it before anything evaluates or compiles them, so the interpreter
and the C run the same operations.
"""

from __future__ import annotations

from collections import Counter

import casadi as ca

_SPECIAL = (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST)


def division_count(f: ca.Function) -> int:
    """The number of divisions in the SX function ``f``.

    Parameters
    ----------
    f : casadi.Function
        An SX function.

    Returns
    -------
    int
        The count.
    """
    return sum(f.instruction_id(k) == ca.OP_DIV for k in range(f.n_instructions()))


def shared_reciprocals(f: ca.Function, min_uses: int = 2) -> ca.Function:
    """``f`` (an SX function) with every denominator that divides at least ``min_uses``
    times inverted once; same name, inputs, outputs and sparsity. Functions that are not
    SX functions, or have no shared denominator, are returned as they are.

    Parameters
    ----------
    f : casadi.Function
        The function.
    min_uses : int
        Divisions by one denominator from which it is inverted once.

    Returns
    -------
    casadi.Function
        The function, rewritten (or ``f``).
    """
    if not f.is_a("SXFunction"):
        return f
    n = f.n_instructions()
    ops = [f.instruction_id(k) for k in range(n)]
    args = [f.instruction_input(k) for k in range(n)]
    res = [f.instruction_output(k) for k in range(n)]
    # a value is named by the instruction that wrote it (work registers are reused)
    writer: dict = {}
    uses: Counter = Counter()
    for k in range(n):
        if ops[k] == ca.OP_DIV:
            uses[writer[args[k][1]]] += 1
        if ops[k] != ca.OP_OUTPUT:
            writer[res[k][0]] = k
    shared = {d for d, u in uses.items() if u >= min_uses}
    if not shared:
        return f
    ins = f.sx_in()
    reg: dict = {}
    writer = {}
    inverse: dict = {}
    outs: list[list] = [[None] * f.nnz_out(i) for i in range(f.n_out())]
    for k in range(n):
        op, a = ops[k], args[k]
        if op == ca.OP_OUTPUT:
            outs[res[k][0]][res[k][1]] = reg[a[0]]
            continue
        if op == ca.OP_INPUT:
            v = ins[a[0]].nz[a[1]]
        elif op == ca.OP_CONST:
            v = ca.SX(f.instruction_constant(k))
        elif op == ca.OP_DIV and writer[a[1]] in shared:
            d = writer[a[1]]
            if d not in inverse:
                inverse[d] = ca.SX(-1.0) / (-reg[a[1]])   # = 1/d, not folded back into x/d
            v = reg[a[0]] * inverse[d]
        elif len(a) == 1:
            v = ca.SX.unary(op, reg[a[0]])
        elif len(a) == 2:
            v = ca.SX.binary(op, reg[a[0]], reg[a[1]])
        else:  # an operation this replay does not know (e.g. a call node): leave f alone
            return f
        reg[res[k][0]] = v
        writer[res[k][0]] = k
    out = [ca.SX(f.sparsity_out(i), ca.vertcat(*outs[i]) if outs[i] else ca.SX(0, 1))
           for i in range(f.n_out())]
    return ca.Function(f.name(), ins, out, f.name_in(), f.name_out())
