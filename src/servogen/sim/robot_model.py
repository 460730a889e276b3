"""A scenario's robot: the name, generated folder or description it gives, resolved and
loaded once per process (every scenario format calls these: :mod:`servogen.sim.run`,
:mod:`servogen.sim.law_scenario`)."""

from __future__ import annotations

from pathlib import Path

from servogen.errors import ScenarioError
from servogen.util.process_caches import process_cache

_MODEL_CACHE = process_cache("sim.robot_model.models")
"""(model folder, backend, manifest mtime) -> the loaded model."""


def resolve_robot(robot, source):
    """A scenario's ``robot``: a preset name, a generated folder, or a robot description
    TOML (generated on first use into ``build/models/``); relative paths are taken from
    the scenario file's folder."""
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
        out = build_root() / "models" / desc.name
        generate(desc, out)
        return str(out)
    return str(p) if p.exists() else robot


def load_model(robot, backend):
    """``servogen.load(robot, backend)``, cached (a regenerated folder reloads)."""
    from servogen.model.loader import load, resolve

    folder = resolve(robot)
    man = folder / "manifest.json"
    key = (str(folder.resolve()), backend, man.stat().st_mtime_ns)
    if key not in _MODEL_CACHE:
        _MODEL_CACHE[key] = load(folder, backend=backend)
    return _MODEL_CACHE[key]
