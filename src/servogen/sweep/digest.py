"""What a sweep's rows depend on, as one hash: ``--resume`` refuses a folder of another
experiment.

:func:`experiment` hashes, each on its own (so a refusal can say what changed): the spec's
content, the base scenario file's bytes, the files the runs' scenarios name (a robot
description or URDF file, a declared law's ``[robot] urdf``, a ``kind = "fourier"``
reference's trajectory file: their bytes; a generated model folder or a preset: its
``manifest.json``), and the servogen version. :func:`digest` is the hash of all four.
Knows nothing of Dask or of running.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from servogen.sim.law_scenario import fourier_file

if TYPE_CHECKING:
    from servogen.sweep.expand import RunPoint
    from servogen.sweep.spec import SweepSpec


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _file_sha(path) -> str:
    try:
        return _sha(Path(path).read_bytes())
    except OSError as e:
        return f"unreadable: {e.strerror or e}"


def _robot_file(robot, source):
    """The file a scenario's ``robot`` names, or None (the run reports a bad name)."""
    p = Path(str(robot))
    if not p.is_absolute() and source and not str(source).startswith("<"):
        cand = Path(source).resolve().parent / p
        if cand.exists():
            p = cand
    if p.is_file():
        return p
    if p.is_dir():
        return p / "manifest.json"
    try:
        from servogen.model.loader import resolve

        return Path(resolve(str(robot))) / "manifest.json"
    except Exception:  # noqa: BLE001 - an unknown robot: the check phase names it
        return None


def _reference_file(scenario: dict, source: str) -> Path | None:
    """The trajectory file of a ``kind = "fourier"`` ``[reference]``, found as the run finds
    it (:func:`servogen.sim.law_scenario.fourier_file`), or None."""
    ref = scenario.get("reference")
    if not (isinstance(ref, dict) and ref.get("kind") == "fourier" and ref.get("file")):
        return None
    return fourier_file(str(ref["file"]), str(source)).resolve()


def experiment(spec: SweepSpec, points: list[RunPoint]) -> dict[str, Any]:
    """The parts of the digest: ``{"spec", "base", "files", "servogen"}``.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    points : list of RunPoint
        The expanded runs (:func:`servogen.sweep.expand.expand`).

    Returns
    -------
    dict
        The parts.
    """
    from servogen._version import __version__

    source = points[0].source if points else "<dict>"
    base = _file_sha(source) if not str(source).startswith("<") else "<dict>"
    files = {}
    robots = set()
    for p in points:
        robot = p.scenario.get("robot", "")
        # a declared law's [robot] table names a URDF file (its chain: in the spec's digest)
        robots.add(str(robot.get("urdf", "")) if isinstance(robot, dict) else str(robot))
    for robot in sorted(robots):
        f = _robot_file(robot, source)
        if f is not None:
            files[str(f)] = _file_sha(f)
    for p in points:          # the coefficients a fourier reference reads from its file
        f = _reference_file(p.scenario, source)
        if f is not None:
            files[str(f)] = _file_sha(f)
    return {"spec": spec.digest(), "base": {str(source): base}, "files": files,
            "servogen": __version__}


def digest(parts: dict[str, Any]) -> str:
    """One hash of :func:`experiment`'s parts.

    Parameters
    ----------
    parts : dict
        :func:`experiment`'s parts.

    Returns
    -------
    str
        The hash.
    """
    return _sha(json.dumps(parts, sort_keys=True).encode())


def what_changed(old: Any, new: dict[str, Any]) -> str:
    """The parts that differ, in words (for the refusal's message).

    Parameters
    ----------
    old : dict or object
        The recorded parts (anything else: an older record without them).
    new : dict
        The current parts.

    Returns
    -------
    str
        E.g. ``"the spec, the base scenario"``.
    """
    if not isinstance(old, dict):
        return "the record has no digest parts (written by an older servogen)"
    said = []
    if old.get("spec") != new["spec"]:
        said.append("the spec")
    if old.get("base") != new["base"]:
        said.append(f"the base scenario file {', '.join(new['base'])}")
    if old.get("files") != new["files"]:
        changed = sorted(set(old.get("files") or {}) ^ set(new["files"])
                         | {k for k in new["files"] if (old.get("files") or {}).get(k)
                            not in (None, new["files"][k])})
        said.append(f"the files it names ({', '.join(changed) or '?'})")
    if old.get("servogen") != new["servogen"]:
        said.append(f"the servogen version ({old.get('servogen')} -> {new['servogen']})")
    return ", ".join(said) or "nothing that can be named"
