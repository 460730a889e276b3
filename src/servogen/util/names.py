"""The one check of every name that becomes a C symbol or a file name: :func:`check_name`.

A robot's name prefixes its C symbols and names its ``generated/<robot>`` folder; a
sweep's name names its ``results/sweeps/<name>`` folder; ``export-controller --name``
prefixes the exported C. Each goes through :func:`check_name` before it is used, so a
name never leaves its folder (``../x``, ``/tmp/x``), never makes a file name the file
system refuses (300 characters), never carries a line break or a non-ASCII letter into
generated C, and is never empty. Imports nothing from servogen but the errors.
"""

from __future__ import annotations

import re

from servogen.util.validation import shown

NAME_MAX = 64
"""Longest accepted name (file systems allow 255 bytes; a C prefix this long is unusual)."""

_PATTERNS = {
    # a C identifier (ASCII): prefixes every generated C symbol, names a folder
    "c": (re.compile(r"[A-Za-z_][A-Za-z0-9_]*"),
          "a C identifier: ASCII letters, digits and '_', not starting with a digit "
          "(e.g. 'my_arm')"),
    # a plain file name: names a folder, never a path
    "file": (re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*"),
             "a plain folder name: ASCII letters, digits, '_', '-' and '.', not starting "
             "with '.' or '-' (e.g. 'my-sweep')"),
}


def name_problem(name: object, kind: str = "c") -> str | None:
    """Why ``name`` is not a valid name of ``kind`` (``"c"``: a C identifier, ``"file"``:
    a plain folder name), or ``None`` when it is.

    Parameters
    ----------
    name : object
        The name.
    kind : {"c", "file"}
        The kind of name.

    Returns
    -------
    str or None
        The problem.
    """
    pattern, rule = _PATTERNS[kind]
    if not isinstance(name, str):
        return f"must be a string, {rule}"
    if not name:
        return f"is empty; it must be {rule}"
    if len(name) > NAME_MAX:
        return f"is {len(name)} characters long; at most {NAME_MAX} allowed, {rule}"
    if not pattern.fullmatch(name):
        return f"must be {rule}"
    return None


def check_name(name: object, what: str, *, kind: str = "c",
               error: type[Exception] = ValueError) -> str:
    """``name`` if it is a valid name of ``kind``; else ``error`` with one line naming
    ``what``, the value (cut to a readable length) and the rule.

    Parameters
    ----------
    name : object
        The name (a string, to be valid).
    what : str
        What the name is, for the message (``"robot name"``, ``"sweep name"``).
    kind : {"c", "file"}
        ``"c"``: a C identifier (robot names, C prefixes); ``"file"``: a plain folder name
        (sweep names; ``-`` and ``.`` allowed).
    error : type of Exception
        Exception class raised.

    Returns
    -------
    str
        ``name``.
    """
    problem = name_problem(name, kind)
    if problem is not None:
        raise error(f"{what} {shown(name)} {problem}")
    assert isinstance(name, str)  # name_problem accepts strings only
    return name
