"""Reading a TOML file's text within bounds: :func:`parse_toml`.

Every TOML servogen reads (robot descriptions, scenarios, sweep specs) goes through
:func:`parse_toml`, which turns each way a hostile or broken file can fail into one
line naming the file: text longer than :data:`MAX_TOML_BYTES`, invalid TOML, an integer
outside TOML's 64-bit range (Python's parser would otherwise fail on 5000 digits with an
internal ``ValueError``), nesting deeper than :data:`MAX_DEPTH` (the parser recurses),
NUL bytes. Imports nothing from servogen but :mod:`servogen.util.validation`.
"""

from __future__ import annotations

import tomllib
from typing import Any

from servogen.util.validation import shown

MAX_TOML_BYTES = 4 * 2**20
"""Longest TOML text read (4 MiB; the packaged files are a few kilobytes)."""

MAX_DEPTH = 16
"""Deepest nesting of tables and arrays accepted (the packaged files use 3)."""

INT_RANGE = (-2**63, 2**63 - 1)
"""TOML integers are 64-bit signed (the TOML spec); larger ones are refused."""


def parse_toml(text: str, where: str, error: type[Exception] = ValueError) -> dict[str, Any]:
    """The tables of the TOML ``text``, checked; else ``error`` with one line.

    Parameters
    ----------
    text : str
        The file's text.
    where : str
        The file (or what the text is), starting the message.
    error : type of Exception
        Exception class raised.

    Returns
    -------
    dict
        The tables.
    """
    if len(text) > MAX_TOML_BYTES:
        raise error(f"{where}: {len(text)} characters is more than the {MAX_TOML_BYTES} a "
                    "TOML input may have; is it the right file?")
    if "\x00" in text:
        raise error(f"{where}: not valid TOML: the text contains NUL bytes (a binary file?)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{where}: not valid TOML: {e}") from None
    except RecursionError:
        raise error(f"{where}: not valid TOML: tables or arrays nested too deeply for the "
                    f"parser (servogen accepts {MAX_DEPTH} levels)") from None
    except ValueError:  # int() beyond Python's digit limit (5000-digit integers)
        raise error(f"{where}: not valid TOML: an integer has thousands of digits; TOML "
                    "integers are 64-bit (write a float, 1e30, for a large number)") from None
    _check_values(data, where, error)
    return data


def _check_values(data, where, error):
    """Depth and integer range, walked without recursion."""
    stack = [(data, 1, "")]
    while stack:
        node, depth, key = stack.pop()
        if depth > MAX_DEPTH:
            raise error(f"{where}: {key or 'a value'} is nested more than {MAX_DEPTH} levels "
                        "deep; servogen's files use a few levels")
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for k, v in items:
            name = f"{key}.{k}" if isinstance(k, str) and key else (
                k if isinstance(k, str) else f"{key}[{k}]")
            if isinstance(v, (dict, list)):
                stack.append((v, depth + 1, name))
            elif isinstance(v, int) and not isinstance(v, bool) and not (
                    INT_RANGE[0] <= v <= INT_RANGE[1]):
                raise error(f"{where}: {name} = {shown(v)} is outside TOML's 64-bit integer "
                            "range; write a float (1e30) if you mean a large number")
