"""Property-based: random mutations of a valid scenario raise only servogen's errors
(when the file is read, and when the run is set up), never a bare Python exception."""

import copy
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from runtime_model import get_model

import servogen.sim.run as run_setup
from servogen.errors import ServogenError
from servogen.sim.scenarios import load_scenario

BASE = load_scenario("paper-circle").data

values = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(-1e3, 1e3), max_size=4), st.dictionaries(st.text(max_size=4),
                                                                  st.integers(), max_size=2),
    st.sampled_from([0, -1, 0.0, -0.0, 1e-300, 1e300, math.nan, "x", "", [], {}]))

paths = st.sampled_from(
    [(k,) for k in BASE if not isinstance(BASE[k], dict)]
    + [(t, k) for t in BASE if isinstance(BASE[t], dict) for k in BASE[t]]
    + [("camera", "focal"), ("gains", "forgetting"), ("gains", "K_p"), ("plant", "engine"),
       ("measurement", "camera"), ("measurement", "frame_rate"), ("bounds", "u"),
       ("trajectory", "kind"), ("nonsense",), ("gains", "nonsense")])


def _mutate(data, path, value):
    d = copy.deepcopy(data)
    if value is None:  # delete the key
        node = d
        for p in path[:-1]:
            node = node.get(p, {})
        if isinstance(node, dict):
            node.pop(path[-1], None)
        return d
    node = d
    for p in path[:-1]:
        node = node.setdefault(p, {})
    node[path[-1]] = value
    return d


@settings(max_examples=300, deadline=None)
@given(paths, values)
def test_mutated_scenarios_raise_only_servogen_errors(path, value):
    data = _mutate(BASE, path, value)
    try:
        load_scenario(data)
    except ServogenError as e:
        assert str(e) and "\n" not in str(e)


@pytest.fixture(scope="module")
def model():
    return get_model()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(paths, values)
def test_mutated_scenarios_set_up_or_fail_cleanly(model, path, value):
    data = _mutate(BASE, path, value)
    try:
        run_setup.make_run(data, model=model, compile=False, duration=0.01)
    except ServogenError:
        pass


def test_a_line_break_inside_a_value_stays_one_line():
    # found by the mutation test above: pydantic quotes the bad tag with a raw line break
    data = _mutate(BASE, ("trajectory", "kind"), "\n")
    with pytest.raises(ServogenError) as e:
        load_scenario(data)
    assert "\n" not in str(e.value) and "\\n" in str(e.value)
