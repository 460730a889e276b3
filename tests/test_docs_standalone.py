"""The product's files stand alone: none refers to the developers' reference folder.

A user's clone has only this repository, so no tracked file (code, docs, notebooks,
generated manifests, scenario comments) may point at a folder beside it or at the
developers' specification files by name; ``docs/algorithm.md`` and ``docs/scenarios.md``
are the project's own pages.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# Built from pieces so that this file does not match itself.
_NAMES = ["ALGO" + "RITHM", "SCEN" + "ARIOS", "PERF-" + "NOTES", "STY" + "LE"]
PATTERN = re.compile(r"\.\./" + "shared" + r"|\b(?:" + "|".join(_NAMES) + r")(?:\.md|\s*§)")


def _tracked_files():
    try:
        out = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [REPO / f for f in out.splitlines()]


def test_no_tracked_file_refers_outside_the_repository():
    hits = []
    for path in _tracked_files():
        if not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue  # binary files (figures, libraries)
        for i, line in enumerate(text.splitlines(), 1):
            if PATTERN.search(line):
                hits.append(f"{path.relative_to(REPO)}:{i}: {line.strip()[:100]}")
    assert not hits, "files refer to the developers' reference folder:\n" + "\n".join(hits)
