"""C and Markdown text made from layouts: struct members, default initialisers, the
parameter checks, tables, ``printf`` columns and row offsets.

Pure text functions of :class:`~servogen.layout.Block` lists and names; they know nothing
of laws, CasADi or files (the exporter, :mod:`servogen.deploy.generator`, puts them in
its templates).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from servogen.control.parametric import offsets
from servogen.errors import ScenarioError
from servogen.layout import Block

#: A field's rules (:meth:`Checks.fields`): ``(text, [(C difference of {v}, op), ...])``.
Rule = tuple[str, list[tuple[str, str]]]


def c_double(x: float) -> str:
    """``x`` as a C double literal (``repr``: round-trips exactly); a non-finite value is a
    :class:`~servogen.errors.ScenarioError`.

    Parameters
    ----------
    x : float
        The value.

    Returns
    -------
    str
        The literal.
    """
    x = float(x)
    if not math.isfinite(x):
        raise ScenarioError(f"parameter value {x!r} is not finite")
    return repr(x)


def initializer(fields: Sequence[Block]) -> str:
    """The body of ``<name>_params_default()``: ``p.<field> = <value>;`` per double.

    Parameters
    ----------
    fields : sequence of servogen.layout.Block
        The fields, with their defaults.

    Returns
    -------
    str
        The C statements.
    """
    lines = []
    for f in fields:
        v = ", ".join(c_double(x) for x in f.value)
        lines.append(f"    p.{f.name} = {v};" if f.size == 1 else
                     "\n".join(f"    p.{f.name}[{i}] = {c_double(x)};"
                               for i, x in enumerate(f.value)))
    return "\n".join(lines)


def struct_body(fields: Sequence[Block]) -> str:
    """The members of a C struct of doubles, aligned, each with its doc as a comment.

    Parameters
    ----------
    fields : sequence of servogen.layout.Block
        The fields.

    Returns
    -------
    str
        The C members.
    """
    w = max(len(f.c_decl()) for f in fields)
    return "\n".join(f"    {f.c_decl():<{w}}  /* {f.doc} */" for f in fields)


def md_table(fields: Sequence[Block], values: bool = True) -> str:
    """A Markdown table of ``fields``: name, doubles, offset, meaning (and default).

    Parameters
    ----------
    fields : sequence of servogen.layout.Block
        The fields.
    values : bool
        Add a column of the defaults.

    Returns
    -------
    str
        The Markdown table.
    """
    off, _ = offsets(fields)
    head = "| field | doubles | offset | meaning |" + (" default |" if values else "")
    rule = "|---|---|---|---|" + ("---|" if values else "")
    rows = [head, rule]
    for f in fields:
        row = f"| `{f.name}` | {f.size} | {off[f.name].start} | {f.doc} |"
        if values:
            v = ", ".join(f"{x:.6g}" for x in f.value)
            row += f" {v} |"
        rows.append(row)
    return "\n".join(rows)


class Checks:
    """The body of the controller's ``params_ok(p)`` and the same rules as Markdown.

    Each rule is a difference that must be > 0 (or >= 0): for finite doubles ``a - b > 0``
    exactly when ``a > b`` (gradual underflow; an overflow keeps the sign), so the C keeps
    the smallest of each kind (``pos0..3``, ``nonneg``: one ``minsd`` per value, no branch)
    and compares those once; every double is checked finite first (the template)."""

    def __init__(self) -> None:
        self.c: list[str] = []
        self.md = ["- every field finite (no NaN or infinity);"]

    def rule(self, expr: str, op: str, why: str) -> None:
        """One rule ``expr op 0`` (``op`` ``">"`` or ``">="``), ``why`` its comment;
        "> 0" rules go into four minima in turn (four short chains).

        Parameters
        ----------
        expr : str
            The C difference.
        op : {">", ">="}
            The comparison with 0.
        why : str
            The comment.
        """
        if op == ">":
            a = f"pos{sum(ln.lstrip().startswith('pos') for ln in self.c) % 4}"
        else:
            a = "nonneg"
        self.c.append(f"    {a} = min2({a}, {expr});  /* {why} */")

    def fields(self, fields: Sequence[Block], rules: Mapping[str, Rule | None],
               where: str = "PARAM_RULES") -> None:
        """The per-field rules: ``rules[name]`` is ``(text, [(C difference of one element
        {v}, ">" or ">="), ...])`` or ``None`` (finite only); every field needs an entry.

        Parameters
        ----------
        fields : sequence of servogen.layout.Block
            The parameters' fields.
        rules : dict
            Field name -> its rules, or None.
        where : str
            The rules' name, for the message.

        Raises
        ------
        ValueError
            A field without an entry.
        """
        missing = [f.name for f in fields if f.name not in rules]
        if missing:
            raise ValueError(f"params field(s) {missing} have no rule in {where}")
        groups: dict[str, list[str]] = {}
        for f in fields:
            rule = rules[f.name]
            if rule is None:
                continue
            text, parts = rule
            for i in range(f.size):
                v = f"p->{f.name}" + (f"[{i}]" if f.size > 1 else "")
                for expr, op in parts:
                    self.rule(expr.format(v=v), op, f"{f.name} {text}")
            groups.setdefault(text, []).append(f"`{f.name}`")
        self.md += [f"- {', '.join(names)} {text};" for text, names in groups.items()]

    def text(self) -> tuple[str, str]:
        """``(C body, Markdown list)``.

        Returns
        -------
        tuple of str
            ``(c_body, markdown)``.
        """
        return "\n".join(self.c), "\n".join(self.md)


def bound_rule(kind: str, c: float) -> Rule:
    """The rule of a pydantic bound ``kind`` (``gt``, ``ge``, ``lt``, ``le``) at ``c``:
    ``(text, [(difference, op)])`` in :class:`Checks`'s form.

    Parameters
    ----------
    kind : {"gt", "ge", "lt", "le"}
        The bound.
    c : float
        Its value.

    Returns
    -------
    tuple
        ``(text, [(difference, op)])``.
    """
    lit = c_double(c)
    text = {"gt": f"> {c:g}", "ge": f">= {c:g}", "lt": f"< {c:g}", "le": f"<= {c:g}"}[kind]
    op = ">" if kind in ("gt", "lt") else ">="
    if kind in ("gt", "ge"):
        expr = "{v}" if c == 0 else f"{{v}} - {lit}"
    else:
        expr = "-{v}" if c == 0 else f"{lit} - {{v}}"
    return text, [(expr, op)]


# ------------------------------------------------------------------------------ rows
def offset_text(const: int, n_multiple: int, NAME: str) -> str:
    """``const + k NAME_N`` as C (``1``, ``1 + NAME_N``, ``1 + 2 * NAME_N``).

    Parameters
    ----------
    const : int
        The constant part.
    n_multiple : int
        The multiple of ``NAME_N``.
    NAME : str
        The upper-case C prefix.

    Returns
    -------
    str
        The C expression.
    """
    if n_multiple == 0:
        return f"{const}"
    return f"{const} + {NAME}_N" if n_multiple == 1 else f"{const} + {n_multiple} * {NAME}_N"


def printf_columns(columns: Sequence[tuple[str, int | str]], NAME: str,
                   indent: str = "        ") -> str:
    """C that prints ``columns`` as ``,%.17g`` fields after ``t``: each column is ``(element
    of index {i}, count)`` with ``count`` ``"N"`` (a loop over ``NAME_N``), ``"P"`` or a
    number; consecutive fixed columns of at most three doubles share one ``printf``.

    Parameters
    ----------
    columns : sequence of tuple
        ``(element, count)`` per column.
    NAME : str
        The upper-case C prefix.
    indent : str
        The statements' indentation.

    Returns
    -------
    str
        The C statements.
    """
    out = [f'{indent}printf("%.17g", t);']
    fixed: list[str] = []

    def flush() -> None:
        if fixed:
            out.append(f'{indent}printf("{",%.17g" * len(fixed)}", {", ".join(fixed)});')
            fixed.clear()

    for expr, count in columns:
        if isinstance(count, int) and count <= 3:
            fixed.extend(expr.replace("{i}", str(j)) for j in range(count))
            continue
        flush()
        if count == 0:
            continue
        bound = f"{NAME}_{count}" if isinstance(count, str) else str(count)
        out.append(f"{indent}for (i = 0; i < {bound}; ++i)")
        out.append(f'{indent}    printf(",%.17g", {expr.replace("{i}", "i")});')
    flush()
    return "\n".join(out) + "\n"
