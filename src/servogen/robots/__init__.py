"""Robots: descriptions (the TOML file format, pydantic), the chain every robot becomes, URDF loading, presets.

The names below load on first use (PEP 562), so that importing a light submodule
(``servogen.robots.angles``, for a command-line default) does not import the pydantic
schema of every description.
"""

from __future__ import annotations

from importlib import import_module
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from servogen.robots.chain import Chain

_EXPORTS = {
    "DescriptionError": "servogen.errors",
    "Chain": "servogen.robots.chain",
    "PlanarArm": "servogen.robots.description",
    "PlanarLink": "servogen.robots.description",
    "SpatialArm": "servogen.robots.description",
    "SpatialLink": "servogen.robots.description",
    "from_dict": "servogen.robots.loading",
    "from_toml_text": "servogen.robots.loading",
    "load_robot": "servogen.robots.loading",
    "preset": "servogen.robots.loading",
    "preset_names": "servogen.robots.loading",
}


def load_urdf(path: str | Path, base: str, tip: str, name: str | None = None, **kwargs: Any) -> Chain:
    """The chain from ``base`` to ``tip`` of a URDF file; see :func:`servogen.robots.urdf.load_urdf`
    (needs the ``urdf`` extra: yourdfpy).

    Parameters
    ----------
    path : path
        The URDF file.
    base, tip : str
        The chain's first and last links.
    name : str, optional
        The model's name.
    **kwargs
        The other options of :func:`servogen.robots.urdf.load_urdf`.

    Returns
    -------
    servogen.robots.chain.Chain
        The chain.
    """
    from servogen.robots.urdf import load_urdf as _load_urdf

    return _load_urdf(path, base=base, tip=tip, name=name, **kwargs)


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'servogen.robots' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "Chain", "DescriptionError", "PlanarArm", "PlanarLink", "SpatialArm", "SpatialLink",
    "from_dict", "from_toml_text", "load_robot", "load_urdf", "preset", "preset_names",
]
