"""The package is one strict stack: every ``import`` in every module, at any level (function
bodies included), goes to the module's own package or to a package below it (:data:`LAYERS`);
the graph has no cycle, and nothing imports ``servogen.cli``."""

import ast
from pathlib import Path

import servogen

ROOT = Path(servogen.__file__).parent

LAYERS = (
    ("servogen._version", "servogen.errors", "servogen.camera_layout", "servogen.layout"),
    ("servogen.util",),       # atomic writes and locks, stop requests, progress, validation, cache
    ("servogen.codegen",),    # CasADi graph helpers, SymPy -> CasADi, C math, C source, compile, load
    ("servogen.robots",),     # the one in-memory robot (the chain); TOML and URDF load into it
    ("servogen.derive",),     # SymPy: the recursive production path, Euler-Lagrange reference
    ("servogen.model",),      # the contract, generate, manifest, loader, backends
    ("servogen.control",),    # laws, their state and parameters, the per-sample controller
    ("servogen.sim",),        # plants, cameras, loops, results, figures
    ("servogen.sweep", "servogen.deploy", "servogen.identify"),  # beside each other, not on each other
    ("servogen.cli",),
)
"""The stack, bottom first. A module may import its own package (the first two parts of its
name; the bottom layer's modules each stand alone) and any package of a lower layer."""

FACADE = "servogen"  # the package's __init__: lazy entry points (load, sweep) to any layer but cli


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
    assert "servogen.codegen.compile" in g["servogen.control.controller"]  # inside __init__
    assert "servogen.sim.scenarios" in g["servogen.sim.run"]


def test_no_import_cycle():
    cycle = _cycle(import_graph())
    assert cycle is None, " -> ".join(cycle)


def test_a_cycle_would_be_found():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_nothing_imports_cli():
    g = import_graph()
    assert not [m for m, deps in g.items()
                if "servogen.cli" in deps and not m.startswith("servogen.cli")]


def layer_of(module):
    """``(index, package)`` of the layer that holds ``module`` (None for the facade and data)."""
    for i, packages in enumerate(LAYERS):
        for pkg in packages:
            if module == pkg or module.startswith(pkg + "."):
                return i, pkg
    return None


def violations(graph):
    """``(module, imported)`` pairs that go sideways or up the stack."""
    out = []
    for m, deps in sorted(graph.items()):
        if m == FACADE or m == "servogen.generated":
            continue
        where = layer_of(m)
        assert where is not None, f"{m} is in no layer of LAYERS: place it"
        for d in sorted(deps):
            if d == FACADE:
                out.append((m, d))
                continue
            to = layer_of(d)
            if to is None or to == where and where[0] > 0:
                continue  # its own package
            if to[0] >= where[0]:
                out.append((m, d))
    return out


def test_each_package_imports_only_packages_below_it():
    bad = violations(import_graph())
    assert not bad, "imports up or across the stack: " + "; ".join(f"{a} -> {b}" for a, b in bad)


def test_the_layer_rule_would_catch_an_import_up_the_stack():
    g = {"servogen.codegen.c_code": {"servogen.model.loader"},
         "servogen.sweep.run": {"servogen.deploy.generator"},
         "servogen.control.law": {"servogen.codegen.linalg", "servogen.control.state"}}
    assert violations(g) == [("servogen.codegen.c_code", "servogen.model.loader"),
                             ("servogen.sweep.run", "servogen.deploy.generator")]


def test_the_facade_imports_no_cli():
    assert not [d for d in import_graph()[FACADE] if d.startswith("servogen.cli")]


def test_runtime_never_imports_derive_or_sim():
    g = import_graph()
    for m, deps in g.items():
        if m.startswith("servogen.control"):
            assert not [d for d in deps if d.startswith(("servogen.derive", "servogen.sim"))], m
