"""Robot descriptions: dataclasses, TOML loading and validation, named presets."""

from servogen.robots.description import (
    DescriptionError,
    PlanarArm,
    PlanarLink,
    SpatialArm,
    SpatialLink,
)
from servogen.robots.loading import from_dict, from_toml_text, load_robot, preset, preset_names

__all__ = [
    "DescriptionError", "PlanarArm", "PlanarLink", "SpatialArm", "SpatialLink",
    "from_dict", "from_toml_text", "load_robot", "preset", "preset_names",
]
