"""The ``servogen list`` command: the presets, scenarios and sweeps shipped with servogen,
a line each (called by ``servogen.cli``).

``add_list_parser(subparsers)`` declares it; ``run_list(args)`` prints. Reads the
packaged TOML files only (no model is loaded, nothing is generated).
"""

from __future__ import annotations

import sys
import tomllib
from importlib import resources
from pathlib import Path


def _summary(path):
    """A file's one-line description: its ``description`` key, else its first comment."""
    text = Path(path).read_text(encoding="utf-8")
    try:
        desc = tomllib.loads(text).get("description")
    except tomllib.TOMLDecodeError:
        desc = None
    if isinstance(desc, str) and desc.strip():
        return desc.strip().splitlines()[0]
    for line in text.splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def catalog():
    """``{"presets": [(name, line)], "scenarios": [...], "sweeps": [...]}``."""
    from servogen.sim.scenarios import scenario_dir

    def folder(pkg, sub):
        d = Path(str(resources.files(pkg) / sub))
        return sorted(d.glob("*.toml")) if d.is_dir() else []

    return {"presets": [(p.stem, _summary(p)) for p in folder("servogen.robots", "presets")],
            "scenarios": [(p.stem, _summary(p)) for p in sorted(scenario_dir().glob("*.toml"))],
            "sweeps": [(p.stem, _summary(p)) for p in folder("servogen.sim", "sweeps")]}


def add_list_parser(subparsers):
    """Add the ``list`` sub-command to an ``argparse`` sub-parsers object."""
    p = subparsers.add_parser("list", help="list the robot presets, scenarios and sweeps",
                              description="List what ships with servogen: robot presets "
                                          "(servogen generate NAME), scenarios (servogen "
                                          "simulate NAME) and sweeps.")
    p.set_defaults(func=run_list)
    return p


def run_list(args=None, stream=None):
    """Print the catalog; returns the exit code 0."""
    stream = stream or sys.stdout
    cat = catalog()
    for kind, use in (("presets", "servogen generate NAME"),
                      ("scenarios", "servogen simulate NAME"), ("sweeps", "servogen sweep NAME")):
        rows = cat[kind]
        print(f"{kind} ({use}):" if rows else f"{kind}: none", file=stream)
        width = max((len(n) for n, _ in rows), default=0)
        for name, line in rows:
            print(f"  {name:<{width}}  {line}", file=stream)
    return 0
