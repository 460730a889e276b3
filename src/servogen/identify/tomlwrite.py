"""A small TOML writer for the files identification writes (trajectories, robot
descriptions, including a URDF chain's nested tables).

Values: strings, booleans, integers, floats (``repr``: round trip exact), lists of those
(nested), tables (``[a.b]``) and lists of tables (``[[a.b]]``, nested ones after their
parent element, as TOML 1.0 allows). ``tomllib`` reads back exactly what was written.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")
_ESC = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _key(k: str) -> str:
    k = str(k)
    return k if _BARE.match(k) else _string(k)


def _string(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESC:
            out.append(_ESC[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _value(v) -> str:
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_table_list(v) -> bool:
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def _emit(table: dict, path: list[str], lines: list[str]) -> None:
    subs = []
    for k, v in table.items():
        if v is None:
            continue
        if isinstance(v, dict) or _is_table_list(v):
            subs.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in subs:
        p = path + [_key(k)]
        if isinstance(v, dict):
            lines.append("")
            lines.append(f"[{'.'.join(p)}]")
            _emit(v, p, lines)
        else:
            for item in v:
                lines.append("")
                lines.append(f"[[{'.'.join(p)}]]")
                _emit(item, p, lines)


def dumps(data: dict[str, Any], header: str = "") -> str:
    """The TOML text of ``data`` (a dictionary), after the comment lines of ``header``.

    Parameters
    ----------
    data : dict
        Tables and values (numbers, strings, booleans, lists, numpy arrays).
    header : str
        Comment lines.

    Returns
    -------
    str
        The TOML.
    """
    lines = [f"# {ln}".rstrip() for ln in header.splitlines()] if header else []
    _emit(data, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"
