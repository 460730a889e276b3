"""Control laws as plugins: the registry.

Every law — servogen's own and any other package's — is found the same way, through the
Python entry points of group :data:`ENTRY_POINT_GROUP` (``servogen.laws``), each naming a
:class:`~servogen.control.laws.base.Law` object::

    [project.entry-points."servogen.laws"]
    my-pd = "my_package.my_law:LAW"

A scenario names a law by ``law = "<name>"``; :func:`get_law` returns it,
:func:`available_laws` lists them (``servogen list``). servogen's own laws are declared in
its ``pyproject.toml`` like any plugin: ``arteaga-adaptive``, ``arteaga-nonadaptive``,
``kelly-1996``, ``slotine-li``, ``computed-torque``, ``pd-gravity``.
"""

from __future__ import annotations

from importlib.metadata import entry_points

from servogen.control.laws.base import Law, RobotNeeds
from servogen.errors import ScenarioError
from servogen.util.process_caches import process_cache

ENTRY_POINT_GROUP = "servogen.laws"

_LOADED = process_cache("control.laws.loaded")
"""law name -> the loaded :class:`Law`."""


def _entry_points():
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available_laws() -> list[str]:
    """The names of every installed law, sorted.

    Returns
    -------
    list of str
        The entry-point names of group ``servogen.laws``.
    """
    return sorted(_entry_points())


def get_law(name: str) -> Law:
    """The law registered as ``name``.

    Parameters
    ----------
    name : str
        The law's name (``"slotine-li"``).

    Returns
    -------
    Law
        The law.

    Raises
    ------
    ScenarioError
        Unknown name (the message lists the installed laws), or an entry point that does
        not load a :class:`Law` (the message names the package to fix).
    """
    if name in _LOADED:
        return _LOADED[name]
    eps = _entry_points()
    if name not in eps:
        raise ScenarioError(f"unknown law {name!r}; installed: {', '.join(sorted(eps))} "
                            f"(a law in your package registers an entry point in group "
                            f"{ENTRY_POINT_GROUP!r})")
    try:
        law = eps[name].load()
    except Exception as e:  # noqa: BLE001 -- a plugin's import error, named
        raise ScenarioError(f"law {name!r} ({eps[name].value}) cannot be loaded: "
                            f"{type(e).__name__}: {e}") from None
    if not isinstance(law, Law):
        raise ScenarioError(f"law {name!r} ({eps[name].value}) is a {type(law).__name__}, "
                            "not a servogen.control.laws.Law")
    if law.name != name:
        raise ScenarioError(f"law entry point {name!r} loads a law named {law.name!r}: make "
                            "them equal")
    _LOADED[name] = law
    return law


def clear_cache() -> None:
    """Forget loaded laws (after installing a plugin in a running process)."""
    _LOADED.clear()


__all__ = ["ENTRY_POINT_GROUP", "Law", "RobotNeeds", "available_laws", "clear_cache", "get_law"]
