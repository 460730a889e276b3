"""Every notebook (``notebooks/NN_*.py``) executes without error.

The notebooks assert the model identities and the closed-loop results they show, so a
failing check in a notebook fails here. Together they take about a minute: slow.
"""

from __future__ import annotations

import pytest

pytest.importorskip("jupytext")
pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))  # a developer tool, not in the wheel
from notebooks import _select, execute_notebook, list_notebooks, notebook_dir  # noqa: E402

NOTEBOOKS = list_notebooks()


def test_notebooks_are_found():
    names = [p.stem for p in NOTEBOOKS]
    assert names == sorted(names)
    for expected in ("01_joint_space_model", "02_image_space_model", "03_paper_reproduction",
                     "04_your_robot"):
        assert expected in names, f"{expected} missing from {notebook_dir()}"


def test_select_by_prefix_and_unknown_name():
    assert [p.stem for p in _select(NOTEBOOKS, ["01"])] == ["01_joint_space_model"]
    assert [p.stem for p in _select(NOTEBOOKS, ["02_image_space_model.py"])] == ["02_image_space_model"]
    with pytest.raises(LookupError, match="matches no notebook"):
        _select(NOTEBOOKS, ["99_nothing"])


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path):
    _nb, seconds, error = execute_notebook(path, spec_dir=tmp_path)
    assert error is None, error
    assert seconds < 120, f"{path.name} took {seconds:.0f} s (budget: under a minute)"


def test_failure_names_notebook_and_cell(tmp_path):
    nb = tmp_path / "99_broken.py"
    nb.write_text("# %% [markdown]\n# a notebook that fails\n\n# %%\nx = 1\n\n# %%\n"
                  "assert x == 2, 'x is not 2'\n")
    _nb, _seconds, error = execute_notebook(nb, spec_dir=tmp_path / "kernels")
    assert error is not None
    assert "99_broken.py" in error and "code cell 2" in error
    assert "AssertionError: x is not 2" in error
