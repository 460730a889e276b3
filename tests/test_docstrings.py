"""Every public function's docstring parses (numpydoc) and has its Parameters and Returns.

Public: a module with no underscore in its dotted name, and in it a function, class or
method whose name has no leading underscore and that the module exports (its ``__all__``
when it has one, else what it defines: imported names are not its API) — the objects the
documentation site's API reference shows. Griffe (the parser behind mkdocstrings) reads the
sources statically, so nothing is imported.

For each public function and method (properties and special methods aside, ``__init__``
included with its class; a method without a docstring that overrides a documented one
inherits it, as the site shows it):

- it has a docstring, and the numpydoc parser reads it without a warning;
- if it takes arguments (``self``/``cls`` aside), a Parameters section names every one
  (``*args``/``**kwargs`` as ``*args``/``**kwargs``), and names nothing else; every entry
  (of Attributes too) has a description under its ``name : type`` line;
- if it returns a value (an annotation other than ``None``, or a ``return <value>`` in its
  body), a Returns section (Yields for a generator).

A public class has a docstring; if its own ``__init__`` takes arguments, the class's or the
``__init__``'s docstring documents them (a dataclass may list its fields as Attributes).
``python tests/test_docstrings.py`` prints every problem, one line per object.
"""

from __future__ import annotations

import ast
import logging
import textwrap
from pathlib import Path

import pytest

griffe = pytest.importorskip("griffe")

REPO = Path(__file__).resolve().parents[1]
SPECIAL_OK = {"__init__", "__call__"}


def _private(path: str) -> bool:
    return any(p.startswith("_") and not (p.startswith("__") and p.endswith("__"))
               for p in path.split("."))


def load_package():
    return griffe.load("servogen", search_paths=[str(REPO / "src")], docstring_parser="numpy",
                       resolve_aliases=False)


def public_modules(pkg):
    """The package's public modules (depth first)."""
    out = []

    def walk(m):
        if _private(m.path) or m.name == "__main__":
            return
        out.append(m)
        for member in m.members.values():
            if not member.is_alias and member.is_module:
                walk(member)

    walk(pkg)
    return out


def _exports(module):
    for name, member in module.members.items():
        if member.is_alias or member.is_module or name.startswith("_"):
            continue
        if module.exports is not None and name not in module.exports:
            continue
        if member.is_function or member.is_class:
            yield member


def public_objects(pkg):
    """Public functions, classes and methods of the public modules."""
    for module in public_modules(pkg):
        for obj in _exports(module):
            yield obj
            if obj.is_class:
                for name, m in obj.members.items():
                    if m.is_alias or not m.is_function:
                        continue
                    if name.startswith("_") and name not in SPECIAL_OK:
                        continue
                    if "property" in m.labels or "overload" in m.labels:
                        continue
                    yield m


def _parse(obj):
    """The docstring's sections and the parser's warnings."""
    records = []

    class Catch(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    handler = Catch(level=logging.WARNING)
    log = logging.getLogger("griffe")
    log.addHandler(handler)
    try:
        sections = obj.docstring.parse("numpy", warn_unknown_params=True, warn_missing_types=False)
    finally:
        log.removeHandler(handler)
    return sections, records


def _function_node(obj):
    """The ``ast`` node of a function, from its source lines."""
    try:
        src = textwrap.dedent("\n".join(obj.lines))
        tree = ast.parse(src)
    except (SyntaxError, OSError, TypeError):
        return None
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            return node
    return None


def _returns_value(obj):
    """``"yield"``, ``"return"`` or ``None``: what the function hands back."""
    ann = obj.returns
    if ann is not None and str(ann) in ("None", "NoReturn", "Never"):
        return None
    node = _function_node(obj)
    if node is None:
        return "return" if ann is not None else None
    kind = None
    stack = list(node.body)
    while stack:
        n = stack.pop()
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            continue
        if isinstance(n, (ast.Yield, ast.YieldFrom)):
            return "yield"
        if isinstance(n, ast.Return) and n.value is not None and not (
                isinstance(n.value, ast.Constant) and n.value.value is None):
            kind = "return"
        stack.extend(ast.iter_child_nodes(n))
    if kind is None and ann is not None:
        # annotated, only raises (an abstract method) or returns None: no Returns needed
        return None
    return kind


def _param_names(obj):
    out = []
    for p in obj.parameters:
        if p.name in ("self", "cls"):
            continue
        kind = str(p.kind.value) if p.kind is not None else ""
        if "variadic positional" in kind:
            out.append("*" + p.name)
        elif "variadic keyword" in kind:
            out.append("**" + p.name)
        else:
            out.append(p.name)
    return out


_ENTRY_SECTIONS = (griffe.DocstringSectionKind.parameters,
                   griffe.DocstringSectionKind.other_parameters,
                   griffe.DocstringSectionKind.attributes)


def _documented_params(sections):
    names = set()
    for s in sections:
        if s.kind in (griffe.DocstringSectionKind.parameters,
                      griffe.DocstringSectionKind.other_parameters):
            for p in s.value:
                names.add(p.name)
    return names


def _inherited(obj):
    """The documented method a method without a docstring overrides (the site shows that
    docstring: mkdocs.yml's griffe-inherited-docstrings), or None."""
    cls = obj.parent
    if obj.is_function and cls is not None and cls.is_class:
        try:
            bases = cls.mro()
        except Exception:  # noqa: BLE001 - a base outside servogen
            return None
        for base in bases:
            m = base.members.get(obj.name)
            if m is not None and not m.is_alias and m.docstring is not None:
                return m
    return None


def problems(obj):
    """The problems of one object's docstring: a list of short strings (empty: fine)."""
    if obj.docstring is None or not obj.docstring.value.strip():
        if obj.name == "__init__":
            return []  # documented by its class (checked there)
        base = _inherited(obj)
        if base is not None:
            return [f"inherits {base.path}: {p}" for p in problems(base)]
        return ["no docstring"]
    sections, warnings = _parse(obj)
    out = [f"does not parse: {w.split(': ', 1)[-1]}" for w in warnings]
    kinds = {s.kind for s in sections}
    bare = [p.name for s in sections if s.kind in _ENTRY_SECTIONS for p in s.value
            if not (p.description or "").strip()]
    if bare:
        out.append("no description under: " + ", ".join(bare))
    if obj.is_class:
        init = obj.members.get("__init__")
        if init is not None and not init.is_alias and init.is_function and _param_names(init):
            documented = _documented_params(sections)
            if init.docstring is not None:
                documented |= _documented_params(_parse(init)[0])
            missing = [n for n in _param_names(init) if n not in documented and n.lstrip("*") not in documented]
            if missing and griffe.DocstringSectionKind.attributes not in kinds:
                out.append("Parameters missing: " + ", ".join(missing))
        return out
    if obj.name == "__init__":
        return out
    params = _param_names(obj)
    documented = _documented_params(sections)
    missing = [n for n in params if n not in documented and n.lstrip("*") not in documented]
    if missing:
        out.append("Parameters missing: " + ", ".join(missing))
    what = _returns_value(obj)
    if what == "yield" and not kinds & {griffe.DocstringSectionKind.yields,
                                        griffe.DocstringSectionKind.returns}:
        out.append("no Yields section")
    elif what == "return" and griffe.DocstringSectionKind.returns not in kinds:
        out.append("no Returns section")
    return out


def all_problems():
    pkg = load_package()
    found = {}
    for obj in public_objects(pkg):
        for p in problems(obj):
            found.setdefault(obj.path, []).append(p)
    return found


def test_public_api_docstrings():
    found = all_problems()
    assert not found, (
        f"{len(found)} public objects with docstring problems (numpydoc: a Parameters section "
        "naming every argument, Returns for a value):\n"
        + "\n".join(f"  {k}: {'; '.join(v)}" for k, v in sorted(found.items())))


def test_the_check_finds_what_it_should(tmp_path):
    """The checker itself: a missing section, an unknown or missing parameter, a generator."""
    (tmp_path / "demo").mkdir()
    (tmp_path / "demo" / "__init__.py").write_text(textwrap.dedent('''
        def good(a, *rest, key=1):
            """Fine.

            Parameters
            ----------
            a : int
                A.
            *rest
                More.
            key : int
                Key.

            Returns
            -------
            int
                The sum.
            """
            return a + key

        def no_returns(a):
            """Missing Returns.

            Parameters
            ----------
            a : int
                A.
            """
            return a

        def wrong_name(a):
            """Names b.

            Parameters
            ----------
            b : int
                Not a parameter.
            """

        def gen():
            """A generator without Yields."""
            yield 1

        def nothing() -> None:
            """No arguments, no value."""

        def compact(a, b):
            """The compact style: a name and a type, no description.

            Parameters
            ----------
            a : int, the first; b : int
            """
    '''))
    pkg = griffe.load("demo", search_paths=[str(tmp_path)], docstring_parser="numpy")
    got = {o.name: problems(o) for o in pkg.functions.values()}
    assert got["good"] == [] and got["nothing"] == []
    assert got["no_returns"] == ["no Returns section"]
    assert any("does not appear" in p for p in got["wrong_name"])
    assert "Parameters missing: a" in got["wrong_name"]
    assert got["gen"] == ["no Yields section"]
    assert "no description under: a" in got["compact"] and "Parameters missing: b" in got["compact"]


if __name__ == "__main__":
    problems_found = all_problems()
    for path, found in sorted(problems_found.items()):
        print(f"{path}: {'; '.join(found)}")
    print(f"{len(problems_found)} public objects with docstring problems")
