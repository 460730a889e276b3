"""Every public function of the package has type hints (issue 20), so that `make typecheck`
(mypy) checks its body and its callers.

Public: a module-level function, or a method of a public class, whose name does not start
with ``_`` (``__init__`` too: its parameters). Each parameter (``self``/``cls`` aside,
``*args``/``**kwargs`` included) and the return value need an annotation (``__init__``'s
return aside). Read from the source with ``ast``, so nothing is imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "servogen"


def _missing(path: Path, root: Path = PACKAGE.parent) -> list[str]:
    """``module:line name: what`` for each public function of ``path`` lacking a hint."""
    out = []

    def visit(body, cls):
        for node in body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                visit(node.body, node.name)
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if node.name.startswith("_") and node.name != "__init__":
                    continue
                a = node.args
                params = a.posonlyargs + a.args + a.kwonlyargs
                if cls is not None and params and params[0].arg in ("self", "cls") \
                        and not any(isinstance(d, ast.Name) and d.id == "staticmethod" for d in node.decorator_list):
                    params = params[1:]
                params += [p for p in (a.vararg, a.kwarg) if p is not None]
                lacking = [p.arg for p in params if p.annotation is None]
                if node.returns is None and node.name != "__init__":
                    lacking.append("return")
                if lacking:
                    name = f"{cls}.{node.name}" if cls else node.name
                    out.append(f"{path.relative_to(root)}:{node.lineno} {name}: {', '.join(lacking)}")

    visit(ast.parse(path.read_text(encoding="utf-8")).body, None)
    return out


def test_the_check_sees_a_missing_hint(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("class A:\n    def f(self, x: int, y) -> int: ...\n    def _g(self, z): ...\n"
                     "    def __init__(self, a: int): ...\n"
                     "def h(*args: int, **kw) -> None: ...\ndef k(a: int): ...\n"
                     "class _C:\n    def f(self, x): ...\n"
                     "class B:\n    @staticmethod\n    def s(self) -> int: ...\n")
    got = _missing(probe, tmp_path)
    assert [m.split(" ", 1)[1] for m in got] == ["A.f: y", "h: kw", "k: return", "B.s: self"]


@pytest.mark.parametrize("package", sorted(p.name for p in PACKAGE.iterdir()
                                           if p.is_dir() and (p / "__init__.py").exists()) + ["(top level)"])
def test_public_functions_have_type_hints(package):
    files = (sorted(PACKAGE.glob("*.py")) if package == "(top level)"
             else sorted((PACKAGE / package).rglob("*.py")))
    missing = [m for f in files for m in _missing(f)]
    assert not missing, f"{len(missing)} public functions without type hints:\n" + "\n".join(missing)
