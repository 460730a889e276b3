"""Reading robot descriptions from TOML files and named presets, with validation.

Every error names the file, the field and the value, and says what to do.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from servogen.errors import DescriptionError, DescriptionFileError
from servogen.robots.chain import Chain, Inertial, Joint, Origin
from servogen.robots.description import PlanarArm, Robot, SpatialArm
from servogen.robots.schema import validate
from servogen.util.toml_input import parse_toml


def preset_names() -> list[str]:
    """Names of the presets shipped with servogen.

    Returns
    -------
    list of str
        The names, sorted.
    """
    d = resources.files("servogen.robots") / "presets"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def preset(name: str) -> Robot:
    """Load a named preset (``a465_planar``, ``pelican``, ``puma560``).

    Parameters
    ----------
    name : str
        The preset's name.

    Returns
    -------
    PlanarArm or SpatialArm
        The validated description.
    """
    names = preset_names()
    if name not in names:
        raise DescriptionError(f"unknown preset {name!r}; available presets: {', '.join(names)}")
    path = resources.files("servogen.robots") / "presets" / f"{name}.toml"
    origin = f"preset {name!r}"
    return validate(parse_toml(path.read_text(), origin, DescriptionFileError), origin)


def read_text_file(path: Path, what: str = "robot description") -> str:
    """The UTF-8 text of ``path``, or one :class:`InputFileError` line saying why not.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What the file is, for the message.

    Returns
    -------
    str
        The file's text.
    """
    try:
        data = Path(path).read_bytes()
    except IsADirectoryError:
        raise DescriptionFileError(f"{what} {str(path)!r} is a folder, not a file") from None
    except OSError as e:
        raise DescriptionFileError(f"{what} {str(path)!r} cannot be read: {e.strerror or e}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise DescriptionFileError(
            f"{what} {str(path)!r} is not UTF-8 text (byte {e.start}: {data[e.start:e.start + 1]!r}); "
            "give a TOML robot description"
        ) from None


def load_robot(spec: str | Path | Robot | Chain) -> Robot | Chain:
    """A description from a preset name, a TOML path, or a description or
    :class:`~servogen.robots.chain.Chain` (returned as is).

    Parameters
    ----------
    spec : str, path, description or Chain
        A preset's name, a TOML file, or a robot already loaded.

    Returns
    -------
    PlanarArm, SpatialArm or Chain
        The robot.
    """
    if isinstance(spec, (PlanarArm, SpatialArm, Chain)):
        return spec
    p = Path(spec)
    if p.suffix.lower() == ".urdf":
        raise DescriptionError(
            f"{str(p)!r} is a URDF: say which chain to model, with "
            "servogen.robots.load_urdf(path, base=LINK, tip=LINK) or "
            "`servogen generate robot.urdf --base LINK --tip LINK`"
        )
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise DescriptionFileError(f"robot file {str(p)!r} does not exist")
        return from_toml_text(read_text_file(p), origin=str(p))
    return preset(str(spec))


def from_toml_text(text: str, origin: str = "<string>") -> Robot | Chain:
    """Parse and validate a TOML robot description.

    Parameters
    ----------
    text : str
        The TOML text.
    origin : str
        Where it came from, for the messages.

    Returns
    -------
    PlanarArm, SpatialArm or Chain
        The validated description.
    """
    return from_dict(parse_toml(text, origin, DescriptionFileError), origin)


def from_dict(data: dict, origin: str = "<dict>") -> Robot | Chain:
    """Build a validated description from a plain dictionary (the TOML layout).

    Parameters
    ----------
    data : dict
        The description's tables (the TOML layout; ``{"chain": ...}`` for a manifest's
        chain).
    origin : str
        Where it came from, for the messages.

    Returns
    -------
    PlanarArm, SpatialArm or Chain
        The validated description.

    Raises
    ------
    DescriptionError
        Naming ``origin``, the table (``links[2]``), the key, the value and the allowed range.
    """
    if isinstance(data, dict) and set(data) == {"chain"}:   # a chain given directly (URDF)
        return chain_from_dict(data["chain"], origin)
    return validate(data, origin)


def chain_from_dict(d: dict, origin: str = "<dict>") -> Chain:
    """The :class:`Chain` of ``dataclasses.asdict(chain)`` in JSON form (what a generated
    manifest records as ``description["chain"]`` for a chain given directly, e.g. a URDF's).

    Parameters
    ----------
    d : dict
        The chain's fields, as JSON.
    origin : str
        Where it came from, for the messages.

    Returns
    -------
    Chain
        The chain.
    """
    def origins(seq):
        return tuple(Origin(tuple(o["xyz"]), tuple(o["rpy"])) for o in seq)

    try:
        joints = tuple(
            Joint(j["name"], j["type"], origins(j["origin"]), tuple(j["axis"]),
                  Inertial(j["inertial"]["m"], tuple(j["inertial"]["com"]), tuple(j["inertial"]["inertia"]),
                           origins(j["inertial"]["frame"])),
                  j["fv"], j["fc"], j["offset"], tuple(j["zeros"]))
            for j in d["joints"])
        return Chain(d["name"], joints, tuple(d["gravity"]), origins(d["tip"]), tuple(d["fields"]),
                     bool(d["planar"]), d["source"], float(d.get("snap_tolerance", 0.0)),
                     tuple(d.get("snapped", ())))
    except (KeyError, TypeError, ValueError) as e:
        raise DescriptionError(f"{origin}: not a chain description ({type(e).__name__}: {e})") from None
