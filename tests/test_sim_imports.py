"""The package's import graph — every ``import`` in every module, at any level (function
bodies included) — has no cycle, and nothing imports ``servogen.cli``."""

import ast
from pathlib import Path

import servogen

ROOT = Path(servogen.__file__).parent


def _modules():
    mods = {}
    for f in ROOT.rglob("*.py"):
        rel = f.relative_to(ROOT.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = f
    return mods


def import_graph():
    """module -> set of servogen modules it imports (anywhere in its source)."""
    mods = _modules()
    graph = {}
    for name, f in mods.items():
        pkg = name if f.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                if t in mods and t != name:
                    deps.add(t)
        graph[name] = deps
    return graph


def _cycle(graph):
    state, stack = {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(graph[n]):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state:
                c = visit(d)
                if c:
                    return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            c = visit(n)
            if c:
                return c
    return None


def test_graph_sees_function_level_imports():
    g = import_graph()
    assert "servogen.export.compile" in g["servogen.runtime.controller"]  # inside __init__
    assert "servogen.sim.scenarios" in g["servogen.sim.run"]


def test_no_import_cycle():
    cycle = _cycle(import_graph())
    assert cycle is None, " -> ".join(cycle)


def test_a_cycle_would_be_found():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_nothing_imports_cli():
    g = import_graph()
    assert not [m for m, deps in g.items() if "servogen.cli" in deps]


def test_runtime_never_imports_derive_or_sim():
    g = import_graph()
    for m, deps in g.items():
        if m.startswith("servogen.runtime"):
            assert not [d for d in deps if d.startswith(("servogen.derive", "servogen.sim"))], m
