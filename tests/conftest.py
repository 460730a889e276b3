"""Shared fixtures: derived models of the presets (derived once per session) and a helper
that turns a SymPy matrix into a NumPy function."""

from __future__ import annotations

import os

import numpy as np
import pytest
import sympy as sp


def lambdify_matrix(args, M, cse=True):
    """``f(*values) -> ndarray`` of ``M``'s shape; ``args`` is a list of symbols or of
    SymPy matrices/sequences of symbols (each then takes a 1-D array). ``cse=False`` builds
    large matrices much faster (and evaluates them more slowly)."""
    groups = [list(a) if isinstance(a, (sp.MatrixBase, list, tuple)) else [a] for a in args]
    flat = [s for g in groups for s in g]
    M = sp.Matrix(M)
    free = M.free_symbols - set(flat)
    if free:
        raise ValueError(f"matrix has free symbols that are not arguments: {sorted(map(str, free))}")
    f = sp.lambdify(flat, M, modules="numpy", cse=cse, docstring_limit=0)
    shape = M.shape

    def call(*values):
        if len(values) != len(groups):
            raise TypeError(f"expected {len(groups)} arguments, got {len(values)}")
        xs = []
        for g, v in zip(groups, values):
            v = np.atleast_1d(np.asarray(v, float)).ravel()
            if v.size != len(g):
                raise ValueError(f"argument of size {v.size}, expected {len(g)}")
            xs.extend(v)
        return np.asarray(f(*xs), float).reshape(shape)

    return call


@pytest.fixture(scope="session")
def lambdify():
    """:func:`lambdify_matrix` as a fixture, memoised per session (worker): the large PUMA
    matrices are converted once for every test module that asks for them."""
    cache = {}

    def cached(args, M, cse=True):
        key = (tuple(tuple(a) if isinstance(a, (sp.MatrixBase, list, tuple)) else (a,) for a in args),
               sp.ImmutableMatrix(M), cse)
        if key not in cache:
            cache[key] = lambdify_matrix(args, M, cse=cse)
        return cache[key]

    return cached


def _derive(name, tmp_path_factory):
    """Derive a preset once per session; under pytest-xdist the first worker to ask derives
    it and pickles it for the others (a file lock makes them wait instead of re-deriving)."""
    from servogen.derive.model import derive

    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return derive(name)
    import fcntl
    import pickle

    path = tmp_path_factory.getbasetemp().parent / f"derived_{name}.pickle"
    with open(str(path) + ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if path.is_file():
                return pickle.loads(path.read_bytes())
            m = derive(name)
            path.write_bytes(pickle.dumps(m))
            return m
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@pytest.fixture(scope="session")
def derived_a465(tmp_path_factory):
    return _derive("a465_planar", tmp_path_factory)


@pytest.fixture(scope="session")
def derived_pelican(tmp_path_factory):
    return _derive("pelican", tmp_path_factory)


@pytest.fixture(scope="session")
def derived_puma(tmp_path_factory):
    return _derive("puma560", tmp_path_factory)


# Property-based tests: in CI (CI=true) the examples are derived from each test's name
# (derandomized), so a submission's CI run is repeatable; locally they stay random and
# keep hunting for new bad inputs.
try:
    import hypothesis as _hypothesis

    _hypothesis.settings.register_profile("ci", derandomize=True, database=None)
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        _hypothesis.settings.load_profile("ci")
except ImportError:  # hypothesis is a test extra
    pass
