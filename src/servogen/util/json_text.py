"""Standard JSON only: :func:`dumps`; and the committed JSON Schemas' text: :func:`schema_text`,
:func:`write_schema`.

Python's ``json`` writes ``NaN`` and ``Infinity``, which are not JSON (other readers
refuse them). Every JSON file servogen writes goes through :func:`dumps`: non-finite
numbers become ``null`` (a diverged run's metrics), and ``allow_nan=False`` makes any
that slip through an error instead of a file other tools cannot read. Imports only
:mod:`servogen.util.atomic`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from servogen.util.atomic import write_text


def finite_or_none(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, +-inf) replaced by ``None``.

    Parameters
    ----------
    obj : object
        A JSON-like value (dicts, lists, numbers...).

    Returns
    -------
    object
        The same structure.
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    return obj


def dumps(obj: Any, default: Callable[[Any], Any] | None = None, **kw: Any) -> str:
    """``json.dumps`` of ``obj`` as standard JSON (non-finite numbers as ``null``);
    ``default`` converts other objects first (NumPy arrays...), as in ``json.dumps``.

    Parameters
    ----------
    obj : object
        The value.
    default : callable, optional
        Converts objects JSON does not know.
    **kw : Any
        ``json.dumps``'s other options (``indent``, ``sort_keys``...).

    Returns
    -------
    str
        The JSON.
    """
    if default is not None:  # convert first, so converted arrays are cleaned too
        obj = json.loads(json.dumps(obj, default=default))
    return json.dumps(finite_or_none(obj), allow_nan=False, **kw)


def schema_text(schema: dict[str, Any]) -> str:
    """A JSON Schema as the bytes committed to ``docs/schemas/``: indented, sorted keys, a
    final newline (deterministic: a test compares the committed file with it).

    Parameters
    ----------
    schema : dict
        The schema.

    Returns
    -------
    str
        The text.
    """
    return json.dumps(schema, indent=2, sort_keys=True) + "\n"


def write_schema(path: str | Path, schema: dict[str, Any]) -> Path:
    """Write :func:`schema_text` of ``schema`` to ``path`` (its folder made, atomically).

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    schema : dict
        The schema.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text(path, schema_text(schema))
