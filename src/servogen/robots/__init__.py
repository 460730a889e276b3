"""Robot descriptions: dataclasses, TOML and URDF loading, validation (pydantic), the chain form, presets."""

from servogen.robots.description import (
    DescriptionError,
    PlanarArm,
    PlanarLink,
    SpatialArm,
    SpatialLink,
)
from servogen.robots.loading import (
    from_dict,
    from_toml_text,
    load_robot,
    preset,
    preset_names,
)


def load_urdf(path, base: str, tip: str, name: str | None = None, **kwargs):
    """The chain from ``base`` to ``tip`` of a URDF file; see :func:`servogen.robots.urdf.load_urdf`
    (needs the ``urdf`` extra: yourdfpy)."""
    from servogen.robots.urdf import load_urdf as _load_urdf

    return _load_urdf(path, base=base, tip=tip, name=name, **kwargs)


__all__ = [
    "DescriptionError", "PlanarArm", "PlanarLink", "SpatialArm", "SpatialLink",
    "from_dict", "from_toml_text", "load_robot", "load_urdf", "preset", "preset_names",
]
