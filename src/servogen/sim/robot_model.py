"""A scenario's robot: the name, generated folder, description or URDF chain it gives,
resolved and loaded once per process (every scenario format calls these:
:mod:`servogen.sim.run`, :mod:`servogen.sim.law_scenario`).

A URDF robot is a table naming the file and the chain's two links::

    [robot]
    urdf = "ur5.urdf"        # relative to the scenario file
    base = "base_link"
    tip = "ee_link"
    # name = "ur5"           # default: the URDF's robot name
    # snap = 1e-4            # angle snapping tolerance (rad; 0: as written)

It is generated on first use into the per-user cache (``models/<name>-<hash>``, the hash
of the file's bytes and the table), like a description TOML.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from servogen.errors import ScenarioError
from servogen.robots.angles import SNAP_TOLERANCE
from servogen.util.process_caches import process_cache
from servogen.util.validation import describe

if TYPE_CHECKING:
    from servogen.model.loader import Model


class UrdfRobot(BaseModel):
    """A scenario's ``[robot]`` table: the chain from ``base`` to ``tip`` of a URDF file."""

    model_config = ConfigDict(extra="forbid")
    urdf: str = Field(min_length=1)
    base: str = Field(min_length=1)
    tip: str = Field(min_length=1)
    name: str | None = None
    snap: Annotated[float, Field(ge=0, le=0.1, allow_inf_nan=False)] = SNAP_TOLERANCE


def _relative(path, source) -> Path:
    """``path`` taken from the scenario file's folder when relative and found there."""
    p = Path(path)
    if not p.is_absolute() and source and not source.startswith("<"):
        cand = Path(source).resolve().parent / p
        if cand.exists():
            p = cand
    return p


def urdf_robot(table: Mapping[str, Any], source: str) -> UrdfRobot:
    """The validated ``[robot]`` table of a scenario (its ``urdf`` made absolute).

    Parameters
    ----------
    table : dict
        The ``[robot]`` table.
    source : str
        The scenario file (relative paths are taken from its folder).

    Returns
    -------
    UrdfRobot
        The validated table.
    """
    try:
        r = UrdfRobot.model_validate(table)
    except ValidationError as e:
        raise ScenarioError(describe(e, f"{source} [robot]")) from None
    p = _relative(r.urdf, source)
    if not p.is_file():
        raise ScenarioError(f"scenario {source}: [robot] urdf = {r.urdf!r} is not a file; give "
                            "the URDF's path, relative to the scenario file")
    return r.model_copy(update={"urdf": str(p.resolve())})


def _generate_urdf(r: UrdfRobot) -> str:
    from servogen.model.generate import generate  # needs SymPy: only for descriptions
    from servogen.model.loader import build_root
    from servogen.robots.urdf import load_urdf

    chain = load_urdf(r.urdf, base=r.base, tip=r.tip, name=r.name, snap=r.snap)
    h = hashlib.sha256(Path(r.urdf).read_bytes())
    h.update(json.dumps(r.model_dump(exclude={"urdf"}), sort_keys=True).encode())
    out = build_root() / "models" / f"{chain.name}-{h.hexdigest()[:12]}"
    generate(chain, out)
    return str(out)

_MODEL_CACHE = process_cache("sim.robot_model.models")
"""(model folder, backend, manifest mtime) -> the loaded model."""


def resolve_robot(robot: str | Path | dict[str, Any], source: str) -> str:
    """A scenario's ``robot``: a preset name, a generated folder, a robot description
    TOML (generated on first use into ``build/models/``) or a URDF table
    (:class:`UrdfRobot`); relative paths are taken from the scenario file's folder.

    Parameters
    ----------
    robot : str, pathlib.Path or dict
        The scenario's ``robot`` value (a dict: a URDF table).
    source : str
        The scenario file (relative paths are taken from its folder).

    Returns
    -------
    str
        What :func:`load_model` loads: a name or a folder.
    """
    if isinstance(robot, dict):
        return _generate_urdf(urdf_robot(robot, source))
    name = str(robot)
    from servogen.model.loader import is_name
    from servogen.robots import preset_names

    if is_name(name) and name in preset_names():  # a preset: the packaged one, never a folder
        return name
    p = _relative(name, source)
    if p.suffix == ".toml":
        if not p.is_file():
            raise ScenarioError(f"scenario {source}: robot description {str(p)!r} does not exist")
        from servogen.model.generate import (
            generate,  # needs SymPy: only for descriptions
        )
        from servogen.model.loader import build_root
        from servogen.robots import load_robot

        desc = load_robot(p)
        out = build_root() / "models" / desc.name
        generate(desc, out)
        return str(out)
    return str(p) if p.exists() else name


def load_model(robot: str | Path, backend: str) -> Model:
    """``servogen.load(robot, backend)``, cached (a regenerated folder reloads).

    Parameters
    ----------
    robot : str or pathlib.Path
        A name or a generated folder.
    backend : str
        The loader's backend.

    Returns
    -------
    servogen.model.loader.Model
        The model (the same object for the same folder, backend and files).
    """
    from servogen.model.loader import load, resolve

    folder = resolve(robot)
    man = folder / "manifest.json"
    key = (str(folder.resolve()), backend, man.stat().st_mtime_ns)
    if key not in _MODEL_CACHE:
        _MODEL_CACHE[key] = load(folder, backend=backend)
    return _MODEL_CACHE[key]


def torque_limits(robot: str | Path | dict[str, Any], source: str,
                  model: Model) -> NDArray[np.float64] | None:
    """Per-joint torque (force) limits from a URDF robot's ``<limit effort>``: an array of
    ``model.n`` values (``inf`` where a chain joint writes none), or ``None`` when the robot
    is not a URDF table or no chain joint writes an effort.

    Parameters
    ----------
    robot : str, pathlib.Path or dict
        The scenario's ``robot`` value.
    source : str
        The scenario file.
    model : servogen.model.loader.Model
        The loaded model.

    Returns
    -------
    numpy.ndarray or None
        The limits.
    """
    if not isinstance(robot, dict):
        return None
    from servogen.robots.urdf import urdf_limits

    r = urdf_robot(robot, source)
    limits = urdf_limits(r.urdf)
    names = [j["name"] for j in model.manifest["description"]["chain"]["joints"]]
    effort = [getattr(limits.get(nm), "effort", None) for nm in names]
    if all(e is None for e in effort):
        return None
    return np.array([np.inf if e is None or e <= 0 else e for e in effort], float)
