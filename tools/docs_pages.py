"""Pages of the documentation site made at build time (run by mkdocs-gen-files, mkdocs.yml).

- ``api/``: one page per public module of ``src/servogen`` (found on disk, so a module added
  later is documented without editing anything), each a mkdocstrings ``::: module`` block,
  and ``api/SUMMARY.md``, the navigation of that section (mkdocs-literate-nav).
- ``notebooks/<name>.ipynb``: each notebook with its outputs, from its cached executed run
  (``build/notebooks/``, written by ``make notebooks`` or here when the script changed;
  ``tools/notebooks.py``), rendered by mkdocs-jupyter.
- ``benchmarks/generation_scaling.png``: the figure the benchmark report (``BENCHMARKS.md``,
  included by ``docs/benchmarks.md``) shows.

A developer tool of the source repository, not part of the wheel.
"""

from __future__ import annotations

import sys
from pathlib import Path

import mkdocs_gen_files

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "src" / "servogen"
sys.path.insert(0, str(REPO / "tools"))


def public_modules(root: Path = PACKAGE) -> list[tuple[str, ...]]:
    """Dotted module names (as tuples) of the package's public modules, sorted.

    A module is public when no part of its name starts with an underscore (``__init__``
    stands for its package); ``__main__`` and ``_version`` are not.
    """
    out = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root.parent).with_suffix("")
        parts = rel.parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if any(p.startswith("_") for p in parts):
            continue
        if "__pycache__" in rel.parts:
            continue
        out.append(tuple(parts))
    return sorted(set(out))


def write_api_pages() -> int:
    """Write ``api/<module path>.md`` for each public module and the section's SUMMARY.md."""
    modules = public_modules()
    packages = {m for m in modules if (PACKAGE.parent.joinpath(*m) / "__init__.py").is_file()}
    nav = mkdocs_gen_files.Nav()
    for parts in modules:
        dotted = ".".join(parts)
        doc = Path("api", *parts, "index.md") if parts in packages else Path("api", *parts).with_suffix(".md")
        nav[tuple(p for p in parts)] = doc.relative_to("api").as_posix()
        with mkdocs_gen_files.open(doc, "w") as f:
            f.write(f"---\ntitle: {dotted}\n---\n\n::: {dotted}\n")
        source = PACKAGE.parent.joinpath(*parts)
        source = source / "__init__.py" if parts in packages else source.with_suffix(".py")
        mkdocs_gen_files.set_edit_path(doc, source.relative_to(REPO))
    with mkdocs_gen_files.open("api/SUMMARY.md", "w") as f:
        f.writelines(nav.build_literate_nav())
    return len(modules)


def write_notebooks() -> int:
    """Write each notebook, executed (from its cache when the script is unchanged)."""
    import nbformat
    from notebooks import executed_notebook, list_notebooks

    paths = list_notebooks()
    for path in paths:
        nb = executed_notebook(path)
        nb.metadata.pop("servogen_source_sha256", None)
        with mkdocs_gen_files.open(f"notebooks/{path.stem}.ipynb", "w") as f:
            nbformat.write(nb, f)
    return len(paths)


def copy_file(source: Path, dest: str) -> None:
    """Copy one file of the repository into the site's sources."""
    with mkdocs_gen_files.open(dest, "wb") as f:
        f.write(Path(source).read_bytes())


write_api_pages()
write_notebooks()
copy_file(REPO / "benchmarks" / "generation_scaling.png", "benchmarks/generation_scaling.png")
