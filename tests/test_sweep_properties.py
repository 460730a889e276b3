"""Property-based: random mutations of a valid sweep spec raise only servogen's errors
(when the spec is read and when its runs are expanded and validated), never a bare Python
exception, and each error is one line."""

from __future__ import annotations

import copy
import math
import tomllib

from hypothesis import given, settings
from hypothesis import strategies as st

from servogen.errors import ServogenError
from servogen.sweep.expand import expand
from servogen.sweep.spec import load_sweep, sweep_dir

BASE = tomllib.loads((sweep_dir() / "paper-gamma.toml").read_text())
BASE["set"]["duration"] = 1.0
BASE["axis"] = [{"key": "gains.Gamma", "values": [100.0, 300.0]}, {"key": "elbow", "values": ["down"]},
                {"key": "measurement.noise_px", "uniform": [0.0, 1.0]}]
BASE["samples"], BASE["seed"] = 2, 1  # small: a spec that survives a mutation expands fast

values = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.one_of(st.floats(-1e3, 1e3), st.text(max_size=3)), max_size=4),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
    st.sampled_from([0, -1, 0.0, 1e300, math.nan, "x", "", [], {}, [1.0, 0.5], [0.0]]))

paths = st.sampled_from(
    [("name",), ("base",), ("description",), ("nonsense",), ("set",), ("axis",),
     ("samples",), ("seed",),
     ("set", "duration"), ("set", "gains.Gamma"), ("set", "camera.phi_deg"),
     ("set", "no.such.key"), ("set", "measurement.noise_px")]
    + [("axis", i, k) for i in range(3)
       for k in ("key", "values", "uniform", "loguniform", "choice", "samples", "seed",
                 "nonsense")])


def _mutate(data, path, value):
    d = copy.deepcopy(data)
    node = d
    for p in path[:-1]:
        node = node[p] if isinstance(node, list) else node.setdefault(p, {})
        if not isinstance(node, (dict, list)):
            return d
    last = path[-1]
    if value is None:
        if isinstance(node, dict):
            node.pop(last, None)
        return d
    if isinstance(node, list):
        node[last] = value
    else:
        node[last] = value
    return d


def test_a_negative_seed_is_a_spec_error():
    # found by the mutation test below (a ValueError from the sampler before the fix)
    import pytest
    from servogen.errors import SweepSpecError

    with pytest.raises(SweepSpecError, match="seed"):
        expand(load_sweep({**BASE, "seed": -346}))


def test_the_unmutated_spec_expands():
    assert len(expand(load_sweep(BASE))) == 2 * 1 * 2


@settings(max_examples=150, deadline=None, derandomize=True)
@given(paths, values)
def test_mutated_sweep_specs_raise_only_servogen_errors(path, value):
    data = _mutate(BASE, path, value)
    try:
        expand(load_sweep(data))
    except ServogenError as e:
        assert str(e) and "\n" not in str(e), repr(str(e))


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.binary(max_size=200))
def test_random_bytes_as_a_spec_file_raise_only_servogen_errors(tmp_path_factory, data):
    f = tmp_path_factory.mktemp("spec") / "s.toml"
    f.write_bytes(data)
    try:
        expand(load_sweep(f))
    except ServogenError as e:
        assert str(e) and "\n" not in str(e), repr(str(e))
