"""Turning a pydantic ``ValidationError`` into servogen's one-line messages.

The schemas themselves live next to what they validate (``control/gains.py``,
``sim/scenarios.py``); this module only knows how to name the file, the table, the key,
the value and the allowed range of the most telling error. It imports nothing from
servogen.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pydantic import ValidationError

SHOWN_MAX = 80
"""Longest value a message shows: longer ones are cut, with their length."""


def shown(value: object, limit: int = SHOWN_MAX) -> str:
    """``repr(value)`` cut to ``limit`` characters, with the full length when cut (a
    million-element array or a 5000-digit integer stays one readable line); line breaks
    are shown as ``\\n``.

    Parameters
    ----------
    value : object
        The value.
    limit : int
        The most characters.

    Returns
    -------
    str
        The text.
    """
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 3 * limit:
        return f"<an integer of about {int(value.bit_length() * 0.30103)} digits>"
    if isinstance(value, (list, tuple)) and len(value) > limit // 4:
        head = ", ".join(shown(v, limit // 4) for v in value[:4])
        return f"[{head}, ... ({len(value)} elements)]"
    text = repr(value)
    text = text.replace("\r", "\\r").replace("\n", "\\n")
    if len(text) <= limit:
        return text
    return f"{text[:limit - 3]}... ({len(text)} characters)"


# errors that only say "not this type of the union": a constraint error is more telling
_TYPE_ONLY = ("_type", "_parsing", "union_tag", "literal_error", "model_attributes_type")


def _rank(err):
    kind = err.get("type", "")
    # a misspelt key also shows as a missing one: the unknown key first
    return (kind.endswith(_TYPE_ONLY) or kind in ("literal_error",), kind == "missing",
            -len(err.get("loc", ())))


def _key(loc, tags=()):
    """``('gains', 'Gamma', 'tuple[...]', 1)`` -> ``('gains', 'Gamma[1]')``: drop union tags."""
    parts = []
    for p in loc:
        if p in tags:
            continue
        if isinstance(p, int):
            if parts:
                parts[-1] = f"{parts[-1]}[{p}]"
            continue
        if (any(c in p for c in "[]()") or p.startswith(("constrained-", "function-"))
                or p in ("float", "int", "str", "bool", "list", "tuple", "dict")):
            continue
        parts.append(p)
    return parts


def describe(exc: ValidationError, where: str, tables: Collection[str] = (),
             tags: Collection[str] = (), counted: Mapping[str, str] | None = None,
             known: Callable[[str | None], Sequence[str]] | None = None) -> str:
    """One line for the pydantic ``ValidationError`` ``exc`` (line breaks inside a quoted
    value are written as ``\\n``, so the message stays one line).

    Parameters
    ----------
    exc : pydantic.ValidationError
        The error.
    where : str
        Where the values came from (a file name, ``"gains"``...).
    tables : collection of str
        Names of the sub-models that are TOML tables (written ``[name] key``).
    tags : collection of str
        Discriminator values of tagged unions (left out of the key's name).
    counted : dict of str to str, optional
        Lists of TOML tables (``[[links]]``) -> the word for one item: their items are
        counted from 1 as in the file (``links[2] (link 2), key``).
    known : callable, optional
        The table's name (``None`` at the top level) -> the keys it allows, listed after
        an unknown key (default: a pointer to the schema).

    Returns
    -------
    str
        The line.
    """
    text = _describe(exc, where, tables, tags, counted or {}, known)
    return text.replace("\r", "\\r").replace("\n", "\\n")


def _describe(exc, where, tables, tags, counted, known):
    errs = sorted(exc.errors(include_url=False), key=_rank)
    e = errs[0]
    loc = tuple(e.get("loc", ()))
    item = None
    if len(loc) >= 2 and loc[0] in counted and isinstance(loc[1], int):
        item = f"{loc[0]}[{loc[1] + 1}] ({counted[loc[0]]} {loc[1] + 1})"
        table, loc = str(loc[0]), loc[2:]
    parts = _key(loc, tags)
    if item is not None:
        table = table if parts else None
        name = f"{item}, {'.'.join(parts)}" if parts else item
    elif parts and parts[0] in tables:
        table = parts[0]
        name = f"[{parts[0]}] " + ".".join(parts[1:]) if len(parts) > 1 else f"[{parts[0]}]"
    else:
        table = None
        name = ".".join(parts)
    msg = e.get("msg", "invalid")
    kind = e.get("type", "")
    if kind == "extra_forbidden":
        hint = (f"allowed: {', '.join(known(table))}" if known is not None
                else "check its spelling against the schema")
        if item is not None:
            return f"{where}: {item}, unknown key {parts[-1]!r} = {shown(e.get('input'))}; {hint}"
        if parts and parts[0] in tables and len(parts) > 1:
            return (f"{where}: unknown key {parts[-1]!r} in [{parts[0]}]; "
                    + (hint if known is not None else f"{hint} (docs/schemas/)"))
        return f"{where}: unknown key {name!r}; {hint}"
    if kind == "missing":
        if item is not None:
            return f"{where}: {item}, missing required key {'.'.join(parts)}"
        return f"{where}: missing required key {name}"
    if kind == "value_error":  # a check of one key (its value shown) or across keys
        value = e.get("input")
        shown_value = f" = {shown(value)}" if parts and not isinstance(value, dict) else ""
        return (f"{where}: {name + shown_value + ': ' if name else ''}"
                f"{msg.removeprefix('Value error, ')}")
    value = e.get("input")
    return f"{where}: {name} = {shown(value)} is invalid: {msg[0].lower() + msg[1:]}"
