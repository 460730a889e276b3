"""The ``servogen list`` command: the presets, scenarios and sweeps shipped with servogen,
each with its whole description, wrapped to the terminal (called by ``servogen.cli``).

``add_list_parser(subparsers)`` declares it; ``run_list(args)`` prints. Reads the
packaged TOML files only (no model is loaded, nothing is generated).
"""

from __future__ import annotations

import shutil
import sys
import textwrap
import tomllib
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    import argparse


def _summary(path):
    """A file's description: its ``description`` key, else its first comment paragraph
    (the leading ``#`` lines up to the first other line), as one line of text."""
    text = Path(path).read_text(encoding="utf-8")
    try:
        desc = tomllib.loads(text).get("description")
    except tomllib.TOMLDecodeError:
        desc = None
    if isinstance(desc, str) and desc.strip():
        return " ".join(desc.split())
    para = []
    for line in text.splitlines():
        if line.startswith("#"):
            para.append(line.lstrip("#").strip())
        elif para or line.strip():
            break
    return " ".join(" ".join(para).split())


def catalog() -> dict[str, list[tuple[str, str]]]:
    """``{"presets": [(name, line)], "scenarios": [...], "sweeps": [...]}``.

    Returns
    -------
    dict
        Kind -> list of ``(name, line)``.
    """
    from servogen.sim.scenarios import scenario_dir

    def folder(pkg, sub):
        d = Path(str(resources.files(pkg) / sub))
        return sorted(d.glob("*.toml")) if d.is_dir() else []

    # the paper's scenarios first (paper-circle leading), then the other laws' by name
    by_name = lambda paths: sorted(paths, key=lambda p: (not p.stem.startswith("paper-"), p.stem))
    return {"presets": [(p.stem, _summary(p)) for p in folder("servogen.robots", "presets")],
            "laws": _laws(),
            "scenarios": [(p.stem, _summary(p)) for p in by_name(scenario_dir().glob("*.toml"))],
            "sweeps": [(p.stem, _summary(p)) for p in folder("servogen.sim", "sweeps")]}


def _laws():
    """``(name, line)`` of every installed law (servogen's and plugins'): its description,
    the robots it accepts and its source; a plugin that does not load says so."""
    from servogen.control.laws import available_laws, get_law
    from servogen.errors import ScenarioError

    rows = []
    for name in available_laws():
        try:
            law = get_law(name)
        except ScenarioError as e:
            rows.append((name, f"(cannot be loaded: {e})"))
            continue
        rows.append((name, f"{law.description}; {law.robots.text()}, measures "
                           f"{', '.join(law.measures)}. {law.reference}"))
    return rows


def add_list_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]
                    ) -> argparse.ArgumentParser:
    """Add the ``list`` sub-command to an ``argparse`` sub-parsers object.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-parsers.

    Returns
    -------
    argparse.ArgumentParser
        The sub-command's parser.
    """
    p = subparsers.add_parser("list", help="list the robot presets, scenarios and sweeps",
                              description="List what ships with servogen: robot presets "
                                          "(servogen generate NAME), scenarios (servogen "
                                          "simulate NAME) and sweeps.")
    p.set_defaults(func=run_list)
    return p


def run_list(args: argparse.Namespace | None = None, stream: TextIO | None = None,
             width: int | None = None) -> int:
    """Print the catalog, each description wrapped to ``width`` columns (default the
    terminal's, at least 60) under its name's column; returns the exit code 0.

    Parameters
    ----------
    args : argparse.Namespace, optional
        The parsed arguments (unused).
    stream : file, optional
        Where to print (default stdout).
    width : int, optional
        Columns.

    Returns
    -------
    int
        0.
    """
    stream = stream or sys.stdout
    width = width or max(60, min(shutil.get_terminal_size((100, 24)).columns, 120))
    cat = catalog()
    for kind, use in (("presets", "servogen generate NAME"),
                      ("laws", 'law = "NAME" in a scenario'),
                      ("scenarios", "servogen simulate NAME"), ("sweeps", "servogen sweep NAME")):
        rows = cat[kind]
        print(f"{kind} ({use}):" if rows else f"{kind}: none", file=stream)
        col = max((len(n) for n, _ in rows), default=0)
        indent = " " * (col + 4)
        for name, text in rows:
            lines = textwrap.wrap(text, width=max(width - len(indent), 20),
                                  break_on_hyphens=False, break_long_words=False) or [""]
            print(f"  {name:<{col}}  {lines[0]}", file=stream)
            for line in lines[1:]:
                print(indent + line, file=stream)
    return 0
