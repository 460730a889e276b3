"""A scenario's robot: the name, generated folder or description it gives, resolved and
loaded once per process (every scenario format calls these: :mod:`servogen.sim.run`,
:mod:`servogen.sim.law_scenario`)."""

from __future__ import annotations

from pathlib import Path

from servogen.errors import ScenarioError

_MODEL_CACHE = {}


def resolve_robot(robot, source):
    """A scenario's ``robot``: a preset name, a generated folder, or a robot description
    TOML (generated on first use into ``build/models/``); relative paths are taken from
    the scenario file's folder.

    Parameters
    ----------
    robot : str
        The scenario's ``robot`` value.
    source : str
        The scenario file (relative paths are taken from its folder).

    Returns
    -------
    str
        What :func:`load_model` loads: a name or a folder.
    """
    robot = str(robot)
    from servogen.model.loader import is_name
    from servogen.robots import preset_names

    if is_name(robot) and robot in preset_names():  # a preset: the packaged one, never a folder
        return robot
    p = Path(robot)
    if not p.is_absolute() and source and not source.startswith("<"):
        cand = Path(source).resolve().parent / p
        if cand.exists():
            p = cand
    if p.suffix == ".toml":
        if not p.is_file():
            raise ScenarioError(f"scenario {source}: robot description {str(p)!r} does not exist")
        from servogen.model.generate import (
            generate,  # needs SymPy: only for descriptions
        )
        from servogen.model.loader import build_root
        from servogen.robots import load_robot

        desc = load_robot(p)
        out = build_root(p.parent / "generated" / desc.name) / "models" / desc.name
        generate(desc, out)
        return str(out)
    return str(p) if p.exists() else robot


def load_model(robot, backend):
    """``servogen.load(robot, backend)``, cached (a regenerated folder reloads).

    Parameters
    ----------
    robot : str or path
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
