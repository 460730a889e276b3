"""Reading robot descriptions from TOML files and named presets, with validation.

Every error names the file, the field and the value, and says what to do.
"""

from __future__ import annotations

import tomllib
from dataclasses import fields
from importlib import resources
from pathlib import Path

from servogen.robots.description import (
    DescriptionError,
    PlanarArm,
    PlanarLink,
    SpatialArm,
    SpatialLink,
)

_TOP = {
    "planar": {"name", "kind", "gravity", "g0", "target", "source", "links"},
    "spatial": {"name", "kind", "convention", "gravity", "g0", "target", "source", "links"},
}
_LINK = {
    "planar": (PlanarLink, {f.name for f in fields(PlanarLink)}, {"length", "m"}),
    "spatial": (SpatialLink, {f.name for f in fields(SpatialLink)}, {"a", "alpha", "d", "m"}),
}


def preset_names() -> list[str]:
    """Names of the presets shipped with servogen."""
    d = resources.files("servogen.robots") / "presets"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def preset(name: str):
    """Load a named preset (``a465_planar``, ``pelican``, ``puma560``)."""
    names = preset_names()
    if name not in names:
        raise DescriptionError(f"unknown preset {name!r}; available presets: {', '.join(names)}")
    path = resources.files("servogen.robots") / "presets" / f"{name}.toml"
    return from_toml_text(path.read_text(), origin=f"preset {name!r}")


def load_robot(spec):
    """A description from a preset name, a TOML path, or a description (returned as is)."""
    if isinstance(spec, (PlanarArm, SpatialArm)):
        return spec
    p = Path(spec)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise DescriptionError(f"robot file {str(p)!r} does not exist")
        return from_toml_text(p.read_text(), origin=str(p))
    return preset(str(spec))


def from_toml_text(text: str, origin: str = "<string>"):
    """Parse and validate a TOML robot description."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise DescriptionError(f"{origin}: not valid TOML: {e}") from None
    return from_dict(data, origin)


def from_dict(data: dict, origin: str = "<dict>"):
    """Build a validated description from a plain dictionary (the TOML layout)."""
    kind = data.get("kind", "planar")
    if kind not in _TOP:
        raise DescriptionError(f"{origin}: field 'kind' = {kind!r}; use 'planar' or 'spatial'")
    unknown = set(data) - _TOP[kind]
    if unknown:
        raise DescriptionError(
            f"{origin}: unknown field(s) {sorted(unknown)} for a {kind} robot; "
            f"allowed: {sorted(_TOP[kind])}"
        )
    if "name" not in data:
        raise DescriptionError(f"{origin}: missing field 'name'")
    links = data.get("links")
    if not isinstance(links, list) or not links:
        raise DescriptionError(f"{origin}: field 'links' must be a non-empty list of [[links]] tables, got {links!r}")
    cls, allowed, required = _LINK[kind]
    built = []
    for i, ld in enumerate(links, 1):
        if not isinstance(ld, dict):
            raise DescriptionError(f"{origin}: link {i} must be a table, got {ld!r}")
        bad = set(ld) - allowed
        if bad:
            raise DescriptionError(
                f"{origin}: link {i}: unknown field(s) {sorted(bad)}; allowed: {sorted(allowed)}"
            )
        missing = required - set(ld)
        if missing:
            raise DescriptionError(f"{origin}: link {i}: missing field(s) {sorted(missing)}")
        ld = dict(ld)
        if "zeros" in ld:
            if not isinstance(ld["zeros"], list) or not all(isinstance(z, str) for z in ld["zeros"]):
                raise DescriptionError(f"{origin}: link {i}: 'zeros' must be a list of field names, got {ld['zeros']!r}")
            ld["zeros"] = tuple(ld["zeros"])
        for k, v in ld.items():
            if k != "zeros" and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise DescriptionError(f"{origin}: link {i}, field {k!r}: expected a number, got {v!r}")
        built.append(cls(**ld))
    top = {k: v for k, v in data.items() if k not in ("kind", "links")}
    if "gravity" in top and not isinstance(top["gravity"], bool):
        raise DescriptionError(f"{origin}: field 'gravity' must be true or false, got {top['gravity']!r}")
    try:
        if kind == "planar":
            return PlanarArm(links=tuple(built), **top)
        return SpatialArm(links=tuple(built), **top)
    except DescriptionError as e:
        raise DescriptionError(f"{origin}: {e}") from None
