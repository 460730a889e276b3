"""The process-global caches, registered in one place so that they can be cleared.

Every cache servogen keeps for the life of a process (loaded models, built graphs,
compiled libraries, source hashes, probed compiler flags, loaded laws...) is made by
:func:`process_cache`, so :func:`clear_all` empties them all (a test that simulates a new
process, a long-lived service that regenerated a model). A cache holds its keys by value,
or weakly (``weak=True``) where the key is an object whose lifetime decides the entry:
never by ``id(obj)``, which Python reuses after an object is collected.

This module imports nothing from servogen.
"""

from __future__ import annotations

import weakref
from collections.abc import MutableMapping
from typing import Any

_REGISTRY: dict[str, MutableMapping[Any, Any]] = {}


def process_cache(name: str, weak: bool = False) -> MutableMapping[Any, Any]:
    """A new empty cache registered as ``name`` (``"module.what"``): a ``dict``, or with
    ``weak`` a ``weakref.WeakKeyDictionary`` (the entry goes with its key object).

    Parameters
    ----------
    name : str
        The cache's name.
    weak : bool
        Weak keys.

    Returns
    -------
    collections.abc.MutableMapping
        The cache.

    Raises
    ------
    ValueError
        ``name`` is registered already (two caches would share a name).
    """
    if name in _REGISTRY:
        raise ValueError(f"process cache {name!r} is registered already")
    cache: MutableMapping[Any, Any] = weakref.WeakKeyDictionary() if weak else {}
    _REGISTRY[name] = cache
    return cache


def registered() -> dict[str, int]:
    """Every registered cache's name and its number of entries.

    Returns
    -------
    dict
        Name -> number of entries.
    """
    return {name: len(c) for name, c in sorted(_REGISTRY.items())}


def clear_all() -> None:
    """Empty every registered cache (what a new process would start with)."""
    for cache in _REGISTRY.values():
        cache.clear()
