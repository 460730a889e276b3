"""Execute the repository's notebooks (``notebooks/NN_*.py``, jupytext percent scripts).

``run_notebooks()`` converts each script to a notebook with jupytext, executes it with
nbclient in a ``python3`` kernel running **the current interpreter** (working directory
``notebooks/``, 300 s per cell) and, if asked, renders ``notebooks/<name>.html`` with
nbconvert. ``make notebooks`` runs it (``python tools/notebooks.py [NAMES] [--no-html]``).
Every executed notebook is also kept, with its outputs, in ``build/notebooks/<name>.ipynb``
(the cache the documentation site renders: :func:`executed_notebook`).

A developer tool of the source repository (not in the wheel): the notebooks are located
relative to this file (``<repo>/notebooks``).
"""

from __future__ import annotations

import json
import re
import sys
import tempfile
import time
from pathlib import Path

CELL_TIMEOUT = 300  # s per cell
KERNEL_NAME = "python3"
CACHE_KEY = "servogen_source_sha256"  # notebook metadata: the hash of the script it ran


def notebook_dir() -> Path:
    """``<repo>/notebooks``."""
    return Path(__file__).resolve().parents[1] / "notebooks"


def list_notebooks(directory: Path | None = None) -> list[Path]:
    """The notebook scripts ``NN_*.py``, in order."""
    d = Path(directory) if directory is not None else notebook_dir()
    return sorted(p for p in d.glob("*.py") if re.match(r"^\d\d_", p.name))


def _select(paths: list[Path], names) -> list[Path]:
    """Match names against stems: full stem, stem prefix ("01"), or file name."""
    if not names:
        return paths
    out = []
    for name in names:
        key = Path(str(name)).name
        key = key[:-3] if key.endswith(".py") else key
        hits = [p for p in paths if p.stem == key] or [p for p in paths if p.stem.startswith(key)]
        if len(hits) != 1:
            known = ", ".join(p.stem for p in paths)
            what = "matches no notebook" if not hits else "is ambiguous"
            raise LookupError(f"notebook {name!r} {what}; available: {known}")
        if hits[0] not in out:
            out.append(hits[0])
    return out


def _kernel_manager(spec_dir: Path):
    """A kernel manager for a private ``python3`` kernelspec that runs ``sys.executable``.

    A user-level ``python3`` kernelspec may point at another interpreter; this one cannot.
    """
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager

    kdir = spec_dir / KERNEL_NAME
    kdir.mkdir(parents=True, exist_ok=True)
    (kdir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (servogen)",
        "language": "python",
    }))
    ksm = KernelSpecManager(kernel_dirs=[str(spec_dir)], ensure_native_kernel=False)
    return KernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=ksm)


def _cell_label(nb, index: int | None) -> str:
    if index is None or index >= len(nb.cells):
        return "before the first cell"
    cell = nb.cells[index]
    code_no = sum(1 for c in nb.cells[: index + 1] if c.cell_type == "code")
    first = next((ln for ln in cell.source.splitlines() if ln.strip()), "").strip()
    if len(first) > 70:
        first = first[:67] + "..."
    return f"cell {index + 1} (code cell {code_no}: {first!r})"


def _error_summary(nb, index, exc) -> str:
    """The exception name and value of the failing cell (no full traceback)."""
    if index is not None and index < len(nb.cells):
        for out in nb.cells[index].get("outputs", []):
            if out.get("output_type") == "error":
                return f"{out.get('ename')}: {out.get('evalue')}"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[-1] if text else ''}"


def execute_notebook(path: Path, *, timeout: int = CELL_TIMEOUT, spec_dir: Path | None = None):
    """Execute one notebook script; return ``(notebook, seconds, error_message_or_None)``."""
    import jupytext
    from nbclient import NotebookClient

    path = Path(path)
    nb = jupytext.read(path)
    nb.metadata["kernelspec"] = {"name": KERNEL_NAME, "display_name": "Python 3", "language": "python"}
    current = {"index": None}

    def on_cell_start(cell, cell_index, **_):
        current["index"] = cell_index

    tmp = None
    if spec_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="servogen-kernels-")
        spec_dir = Path(tmp.name)
    client = NotebookClient(
        nb, km=_kernel_manager(Path(spec_dir)), timeout=timeout, kernel_name=KERNEL_NAME,
        resources={"metadata": {"path": str(path.parent)}}, on_cell_start=on_cell_start,
    )
    t0 = time.perf_counter()
    error = None
    # the kernel's own stderr (e.g. its "running over TCP" notice) goes to a log, shown
    # only if the kernel dies
    log_path = Path(spec_dir) / f"{path.stem}.kernel.log"
    try:
        with open(log_path, "w") as log:
            client.execute(stderr=log)
    except Exception as exc:  # CellExecutionError, CellTimeoutError, DeadKernelError...
        idx = current["index"]
        error = f"{path.name}: {_cell_label(nb, idx)} failed: {_error_summary(nb, idx, exc)}"
        if "Timeout" in type(exc).__name__:
            error += f" (cell timeout {timeout} s)"
        if "DeadKernel" in type(exc).__name__ and log_path.exists():
            tail = [ln for ln in log_path.read_text(errors="replace").splitlines()
                    if ln.strip() and "running over TCP" not in ln][-10:]
            if tail:
                error += "\n  kernel stderr:\n    " + "\n    ".join(tail)
    finally:
        if tmp is not None:
            tmp.cleanup()
    return nb, time.perf_counter() - t0, error


def cache_dir() -> Path:
    """``<repo>/build/notebooks``: the executed notebooks, with their outputs (ignored by git)."""
    return Path(__file__).resolve().parents[1] / "build" / "notebooks"


def source_hash(path: Path) -> str:
    """SHA-256 of a notebook script's bytes: the key of its cached run."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_cache(nb, path: Path, directory: Path | None = None) -> Path:
    """Keep an executed notebook as ``<cache>/<stem>.ipynb``, keyed by its script's hash."""
    import nbformat

    d = Path(directory) if directory is not None else cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    nb.metadata[CACHE_KEY] = source_hash(path)
    out = d / (Path(path).stem + ".ipynb")
    tmp = out.with_suffix(".ipynb.tmp")
    nbformat.write(nb, str(tmp))
    tmp.replace(out)
    return out


def executed_notebook(path: Path, directory: Path | None = None):
    """The executed notebook of ``path`` with its outputs: from the cache when the script is
    unchanged since that run, else executed now (and cached).

    Returns
    -------
    nbformat.NotebookNode
        The notebook with outputs.

    Raises
    ------
    RuntimeError
        If the notebook fails (the message names the notebook and the cell).
    """
    import nbformat

    d = Path(directory) if directory is not None else cache_dir()
    cached = d / (Path(path).stem + ".ipynb")
    if cached.is_file():
        nb = nbformat.read(str(cached), as_version=4)
        if nb.metadata.get(CACHE_KEY) == source_hash(path):
            return nb
    nb, _seconds, error = execute_notebook(path)
    if error:
        raise RuntimeError(error)
    write_cache(nb, path, d)
    return nb


def write_html(nb, out: Path) -> Path:
    from nbconvert import HTMLExporter

    body, _ = HTMLExporter().from_notebook_node(nb)
    out.write_text(body, encoding="utf-8")
    return out


def run_notebooks(html: bool = True, names=None, out_dir=None) -> int:
    """Execute the notebooks (all, or those named); write HTML if ``html``.

    Parameters
    ----------
    html : write ``<out_dir>/<name>.html`` for each notebook executed (failed ones too,
        with the error in place)
    names : notebook names (``"01_joint_space_model"``, ``"01"``, or the file name);
        default all ``notebooks/NN_*.py``
    out_dir : where the HTML goes (default ``notebooks/``)

    Returns
    -------
    0 if every notebook executed, 1 if one failed (the message names notebook and cell),
    2 if there is nothing to run.
    """
    d = notebook_dir()
    paths = list_notebooks(d)
    if not paths:
        print(f"notebooks: no notebooks found in {d} (they live in the source "
              "repository)", file=sys.stderr)
        return 2
    try:
        paths = _select(paths, names)
    except LookupError as e:
        print(f"notebooks: {e}", file=sys.stderr)
        return 2
    out = Path(out_dir) if out_dir is not None else d
    if html:
        out.mkdir(parents=True, exist_ok=True)
    failures = []
    with tempfile.TemporaryDirectory(prefix="servogen-kernels-") as spec_dir:
        for p in paths:
            print(f"{p.stem}: executing ...", flush=True)
            nb, dt, err = execute_notebook(p, spec_dir=Path(spec_dir))
            if not err:
                write_cache(nb, p)
            where = ""
            if html:
                where = f" -> {write_html(nb, out / (p.stem + '.html'))}"
            if err:
                failures.append(err)
                print(f"{p.stem}: FAILED after {dt:.1f} s{where}\n  {err}", file=sys.stderr, flush=True)
            else:
                print(f"{p.stem}: ok in {dt:.1f} s{where}", flush=True)
    if failures:
        print(f"notebooks: {len(failures)} of {len(paths)} failed:", file=sys.stderr)
        for err in failures:
            print(f"  {err}", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    """``python tools/notebooks.py [NAMES...] [--no-html]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="tools/notebooks.py", description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="notebook names (default: all)")
    ap.add_argument("--no-html", action="store_true", help="execute only")
    args = ap.parse_args(argv)
    return run_notebooks(html=not args.no_html, names=args.names)


if __name__ == "__main__":
    sys.exit(main())
