"""Code in the documentation runs as written (issue 21, item 7)."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _block_after(doc, heading):
    text = (REPO / doc).read_text(encoding="utf-8")
    section = text.split(heading, 1)[1]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m, f"no Python block after {heading!r} in {doc}"
    return m.group(1)


def test_robots_md_urdf_block_is_self_contained():
    code = _block_after("docs/robots.md", "## URDF files")
    assert code.startswith("import servogen\n")  # every name it uses is imported
    compile(code, "docs/robots.md", "exec")


@pytest.mark.slow
def test_robots_md_urdf_block_runs(tmp_path):
    """The block, verbatim, in a fresh folder holding the Panda's URDF."""
    from test_urdf import PANDA, _erd

    shutil.copy(_erd(PANDA), tmp_path / "panda.urdf")
    code = _block_after("docs/robots.md", "## URDF files") + "print(m.n, m.name)\n"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path),
           "SERVOGEN_BUILD_DIR": str(tmp_path / "build")}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-2:] == ["7", "panda"]
    assert (tmp_path / "generated" / "panda" / "manifest.json").is_file()
