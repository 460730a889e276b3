"""Negations moved into the additions, subtractions and products that use them, in an SX
function.

CasADi keeps ``-(x)`` as an operation of its own where it cannot fold it at once: an
output that is the negation of a sum (``H_0j = -(a - b)`` when the first joint's axis is
the parent's ``-y``), a product of a negated factor (``x (-y)`` becomes ``-(x y)``) whose
sign only a later sum could absorb. :func:`fold_negations` replays the function's
algorithm instruction by instruction carrying each value as ``(node, sign)``: a negation
flips the sign, a sum or difference of signed terms picks the operation that needs no
negation (``-a + b = b - a``, ``-a - b = -(a + b)``), a product or quotient multiplies the
signs, and a negation is written only where a value with a sign reaches an output or an
operation that needs the value itself (once per value). The doubles are the same (a
negation is exact, ``a - b = -(b - a)`` in every rounding to nearest), up to the sign of
a zero.

The model's functions go through it after :func:`~servogen.codegen.reciprocals.shared_reciprocals`
(:func:`servogen.model.functions.build_functions`); the rewritten function is kept only
when it has fewer operations.
"""

from __future__ import annotations

import casadi as ca

_SIGNED = {ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_DIV, ca.OP_NEG, ca.OP_TWICE, ca.OP_INV, ca.OP_SQ, ca.OP_FABS}


def fold_negations(f: ca.Function) -> ca.Function:
    """``f`` (an SX function) with its negations moved into the operations that use them
    where that spares them; same name, inputs, outputs and sparsity. Returned as it is
    when it is not an SX function, has no negation, or the rewrite is not shorter.

    Parameters
    ----------
    f : casadi.Function
        The function.

    Returns
    -------
    casadi.Function
        The function, rewritten (or ``f``).
    """
    if not f.is_a("SXFunction"):
        return f
    n = f.n_instructions()
    ops = [f.instruction_id(k) for k in range(n)]
    if ca.OP_NEG not in ops:
        return f
    ins = f.sx_in()
    uses: dict = {}     # writer -> how many operations and outputs read its value
    writer: dict = {}
    for k in range(n):
        for r in f.instruction_input(k) if ops[k] not in (ca.OP_INPUT, ca.OP_CONST) else ():
            uses[writer[r]] = uses.get(writer[r], 0) + 1
        if ops[k] != ca.OP_OUTPUT:
            writer[f.instruction_output(k)[0]] = k
    node: dict = {}     # writer -> the node written (the value, or its negation: sign[k])
    sign: dict = {}
    how: dict = {}      # writer -> (operation, operand writers) of node[k], for negating it
    plain: dict = {}    # writer -> the value itself, written once per negated value
    reg: dict = {}      # work register -> writer
    outs: list[list] = [[None] * f.nnz_out(i) for i in range(f.n_out())]

    def negated(k, depth=0):
        """``-node[k]`` without a negation, or None: a difference swapped, a constant
        negated, or the negation moved into a single-use operand of a sum or product
        (``k`` itself: a value written once, however many read it)."""
        if k in how and how[k][0] == ca.OP_CONST:
            return ca.SX(-f.instruction_constant(k))
        if (depth and uses.get(k, 0) != 1) or depth > 8 or k not in how:
            return None
        op, (a, *b) = how[k]
        if op == ca.OP_NEG:                              # node[k] is node[a]
            return negated(a, depth + 1)
        if op == ca.OP_SUB:
            return node[b[0]] - node[a]
        if op == ca.OP_TWICE:
            t = negated(a, depth + 1)
            return None if t is None else ca.SX.unary(op, t)
        if op in (ca.OP_ADD, ca.OP_MUL, ca.OP_DIV):
            t = negated(a, depth + 1)
            if t is not None:
                return t - node[b[0]] if op == ca.OP_ADD else ca.SX.binary(op, t, node[b[0]])
            t = negated(b[0], depth + 1)
            if t is not None:
                return t - node[a] if op == ca.OP_ADD else ca.SX.binary(op, node[a], t)
        return None

    def value(r):
        k = reg[r]
        if not sign[k]:
            return node[k]
        if k not in plain:
            t = negated(k)
            plain[k] = -node[k] if t is None else t
        return plain[k]

    for k in range(n):
        op, a = ops[k], f.instruction_input(k)
        res = f.instruction_output(k)
        if op == ca.OP_OUTPUT:
            outs[res[0]][res[1]] = value(a[0])
            continue
        if op == ca.OP_INPUT:
            v, neg = ins[a[0]].nz[a[1]], False
        elif op == ca.OP_CONST:
            v, neg = ca.SX(f.instruction_constant(k)), False
            how[k] = (op, (k,))
        elif op not in _SIGNED:
            if len(a) == 1:
                v = ca.SX.unary(op, value(a[0]))
            elif len(a) == 2:
                v = ca.SX.binary(op, value(a[0]), value(a[1]))
            else:  # an operation this replay does not know (e.g. a call node): leave f alone
                return f
            neg = False
        else:
            kx = reg[a[0]]
            x, sx = node[kx], sign[kx]
            if op == ca.OP_NEG:
                v, neg = x, not sx                       # the same node, the other sign
                how[k] = (op, (kx,))
            elif op in (ca.OP_SQ, ca.OP_FABS):
                v, neg = ca.SX.unary(op, x), False
            elif op in (ca.OP_TWICE, ca.OP_INV):
                v, neg = ca.SX.unary(op, x), sx
                how[k] = (op, (kx,))
            else:
                ky = reg[a[1]]
                y, sy = node[ky], sign[ky]
                if op in (ca.OP_MUL, ca.OP_DIV):
                    v, neg = ca.SX.binary(op, x, y), sx != sy
                    how[k] = (op, (kx, ky))
                else:
                    if op == ca.OP_SUB:
                        sy = not sy                      # x - y = x + (-y)
                    if sx == sy:                         # (+x) + (+y), (-x) + (-y) = -(x + y)
                        v, neg = x + y, sx
                        how[k] = (ca.OP_ADD, (kx, ky))
                    elif sy:                             # x + (-y) = x - y
                        v, neg = x - y, False
                        how[k] = (ca.OP_SUB, (kx, ky))
                    else:                                # (-x) + y = y - x
                        v, neg = y - x, False
                        how[k] = (ca.OP_SUB, (ky, kx))
        node[k], sign[k] = v, neg
        reg[res[0]] = k
    out = [ca.SX(f.sparsity_out(i), ca.vertcat(*outs[i]) if outs[i] else ca.SX(0, 1))
           for i in range(f.n_out())]
    g = ca.Function(f.name(), ins, ca.cse(out), f.name_in(), f.name_out())
    return g if g.n_instructions() < n else f
