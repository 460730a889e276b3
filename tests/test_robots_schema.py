"""Robot-description validation (pydantic models of the file format): messages name the
file, the table, the key, the value and the allowed range; files that are not UTF-8 TOML
are input-file errors; the committed JSON Schema is current; random mutations of valid
files raise only servogen's errors; prismatic links parse."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
from arms import PLANAR_2
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from servogen.errors import DescriptionError, InputFileError, ServogenError
from servogen.robots import (
    PlanarArm,
    SpatialArm,
    from_dict,
    from_toml_text,
    load_robot,
    preset,
)
from servogen.robots.schema import json_schema, json_schema_text

REPO = Path(__file__).resolve().parents[1]

PLANAR = PLANAR_2

SPATIAL_PRISMATIC = """\
name = "stanford_like"
kind = "spatial"
[[links]]
a = 0.0
alpha = -1.5707963267948966
d = 0.4
m = 5.0
Ixx = 0.1
Iyy = 0.1
Izz = 0.05
[[links]]
joint = "prismatic"
a = 0.0
alpha = 0.0
theta = 0.3
offset = 0.2
m = 2.0
cz = -0.1
Ixx = 0.05
Iyy = 0.05
Izz = 0.01
fv = 1.5
"""


def _msg(exc_type, fn, *args):
    with pytest.raises(exc_type) as e:
        fn(*args)
    return str(e.value)


def test_message_names_file_table_key_value_and_range(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(PLANAR.replace("m = 0.5", "m = -0.5"))
    msg = _msg(DescriptionError, load_robot, str(p))
    assert msg == f"{p}: links[2] (link 2), m = -0.5 is invalid: input should be greater than or equal to 0"
    p.write_text(PLANAR.replace("length = 0.2", "length = 0"))
    assert _msg(DescriptionError, load_robot, str(p)) == f"{p}: links[2] (link 2), length = 0 is invalid: input should be greater than 0"
    p.write_text(PLANAR.replace("cx = 0.05", "cx = inf"))
    assert "links[2] (link 2), cx = inf is invalid: input should be a finite number" in _msg(DescriptionError, load_robot, str(p))
    p.write_text("g0 = -1\n" + PLANAR)
    assert _msg(DescriptionError, load_robot, str(p)) == f"{p}: g0 = -1 is invalid: input should be greater than or equal to 0"
    p.write_text('name = "9 bad-name"\n' + PLANAR.replace('name = "arm"\n', ""))
    assert "name = '9 bad-name': must be a C identifier" in _msg(DescriptionError, load_robot, str(p))
    p.write_text(PLANAR.replace("m = 0.5", "m = true"))
    assert "links[2] (link 2), m = True is invalid: input should be a valid number" in _msg(DescriptionError, load_robot, str(p))
    p.write_text(PLANAR.replace("m = 0.5", "m = 0.5\nvolume = 3"))
    msg = _msg(DescriptionError, load_robot, str(p))
    assert msg == f"{p}: links[2] (link 2), unknown key 'volume' = 3; allowed: Izz, cx, cy, fc, fv, joint, length, m, zeros"
    p.write_text(PLANAR.replace("Izz = 0.005\n", ""))
    assert _msg(DescriptionError, load_robot, str(p)) == f"{p}: links[2] (link 2), missing required key Izz"


def test_spatial_ranges():
    text = SPATIAL_PRISMATIC.replace("Ixx = 0.1", "Ixx = -0.1")
    msg = _msg(DescriptionError, from_toml_text, text)
    assert "links[1] (link 1)" in msg and "not positive definite" in msg and "eigenvalues" in msg
    # a point mass (zero inertia) is physical: positive semidefinite is enough
    r = from_toml_text(SPATIAL_PRISMATIC.replace("Ixx = 0.05\nIyy = 0.05\nIzz = 0.01\n", ""))
    assert r.links[1].Ixx == 0.0
    msg = _msg(DescriptionError, from_toml_text, SPATIAL_PRISMATIC.replace('"standard"', '"x"').replace(
        'kind = "spatial"', 'kind = "spatial"\nconvention = "dh"'))
    assert "convention = 'dh' is invalid: input should be 'standard' or 'modified'" in msg


def test_prismatic_links_parse_and_keep_revolute_identity():
    r = from_toml_text(SPATIAL_PRISMATIC)
    assert isinstance(r, SpatialArm) and r.joint_types == ("revolute", "prismatic")
    L = r.links[1]
    assert (L.d, L.theta, L.offset, L.fv) == (0.0, 0.3, 0.2, 1.5)
    d = r.to_dict()
    assert d["links"][1]["joint"] == "prismatic" and "joint" not in d["links"][0] and "theta" not in d["links"][0]
    assert from_dict(d) == r and from_dict(d).digest() == r.digest()
    # a prismatic link's d is its variable; a revolute link's theta is its variable
    msg = _msg(DescriptionError, from_toml_text, SPATIAL_PRISMATIC.replace("theta = 0.3", "theta = 0.3\nd = 0.1"))
    assert "links[2] (link 2)" in msg and "'d' = 0.1" in msg and "prismatic" in msg and "offset" in msg
    msg = _msg(DescriptionError, from_toml_text, SPATIAL_PRISMATIC.replace("d = 0.4", "d = 0.4\ntheta = 0.1"))
    assert "links[1] (link 1)" in msg and "'theta' = 0.1" in msg and "revolute" in msg
    msg = _msg(DescriptionError, from_toml_text, SPATIAL_PRISMATIC.replace("d = 0.4\n", ""))
    assert "links[1] (link 1)" in msg and "missing field 'd'" in msg
    msg = _msg(DescriptionError, from_toml_text, SPATIAL_PRISMATIC.replace('"prismatic"', '"helical"'))
    assert "joint = 'helical' is invalid: input should be 'revolute' or 'prismatic'" in msg
    # planar sliders
    p = from_toml_text(PLANAR.replace("length = 0.2", 'joint = "prismatic"\nlength = 0.2'))
    assert isinstance(p, PlanarArm) and p.joint_types == ("revolute", "prismatic")
    assert from_dict(p.to_dict()) == p
    # revolute links keep the layout they had before prismatic joints (that the generated
    # manifests recorded): no 'joint' or 'theta' keys
    for name in ("a465_planar", "pelican", "puma560"):
        man = json.loads((REPO / "generated" / name / "manifest.json").read_text())
        assert preset(name).to_dict()["links"] == man["description"]["links"]


def test_files_that_are_not_utf8_toml(tmp_path):
    p = tmp_path / "robot.toml"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    msg = _msg(InputFileError, load_robot, str(p))
    assert str(p) in msg and "not UTF-8 text" in msg and "\n" not in msg
    p.write_bytes(b"name = 'a'\x00\x00")
    assert "NUL" in _msg(InputFileError, load_robot, str(p))
    p.write_text("name = = 1")
    msg = _msg(InputFileError, load_robot, str(p))
    assert str(p) in msg and "not valid TOML" in msg and "\n" not in msg
    assert isinstance(pytest.raises(DescriptionError, load_robot, str(p)).value, InputFileError)
    assert "is a folder" in _msg(InputFileError, load_robot, str(tmp_path / "."))
    d = tmp_path / "dir.toml"
    d.mkdir()
    assert "is a folder" in _msg(InputFileError, load_robot, str(d))


def test_committed_json_schema_is_current():
    committed = REPO / "docs" / "schemas" / "robot.schema.json"
    assert committed.is_file(), "docs/schemas/robot.schema.json is missing: run python tools/write_schemas.py"
    assert committed.read_text() == json_schema_text(), (
        "docs/schemas/robot.schema.json is stale: run "
        "`python tools/write_schemas.py`"
    )
    s = json_schema()
    link = s["$defs"]["PlanarLink"]
    assert link["additionalProperties"] is False
    assert link["properties"]["m"]["minimum"] == 0 and link["properties"]["length"]["exclusiveMinimum"] == 0
    assert set(link["required"]) == {"length", "m", "Izz"}
    assert s["$defs"]["SpatialArm"]["properties"]["convention"]["enum"] == ["standard", "modified"]


# ---- property-based: random mutations raise only servogen errors ------------------------

VALID = [
    preset("a465_planar").to_dict(),
    preset("puma560").to_dict(),
    from_toml_text(SPATIAL_PRISMATIC).to_dict(),
    from_toml_text(PLANAR.replace("length = 0.2", 'joint = "prismatic"\nlength = 0.2')).to_dict(),
]
KEYS = sorted({k for d in VALID for k in d} | {k for d in VALID for L in d["links"] for k in L} | {"", "x"})
toml_scalars = st.one_of(
    st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.text(max_size=8), st.sampled_from(["planar", "spatial", "prismatic", "revolute", "modified", "cx", "Izz"]),
)
toml_values = st.recursive(toml_scalars, lambda inner: st.lists(inner, max_size=3)
                           | st.dictionaries(st.sampled_from(KEYS), inner, max_size=3), max_leaves=6)


def _paths(d, prefix=()):
    yield prefix
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated(draw):
    d = copy.deepcopy(draw(st.sampled_from(VALID)))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(d) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            parent[path[-1]] = draw(toml_values)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(KEYS))] = draw(toml_values)
        else:
            parent.append(draw(toml_values))
    return d


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_descriptions_raise_only_servogen_errors(d):
    try:
        r = from_dict(d, origin="mutated.toml")
    except DescriptionError as e:
        msg = str(e)
        assert msg.startswith("mutated.toml: ") and "\n" not in msg
        return
    assert isinstance(r, (PlanarArm, SpatialArm))
    for x in r.physical_vector():
        assert math.isfinite(x)


def _toml_text(d) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return json.dumps(v)
    top = "\n".join(f"{k} = {val(v)}" for k, v in d.items() if k != "links")
    links = "\n".join("[[links]]\n" + "\n".join(f"{k} = {val(v)}" for k, v in L.items()) for L in d["links"])
    return top + "\n" + links + "\n"


@settings(max_examples=200, deadline=None)
@given(d=st.sampled_from(VALID), data=st.data())
def test_mutated_file_bytes_raise_only_servogen_errors(d, data, tmp_path_factory):
    raw = bytearray(_toml_text(d).encode())
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        op = data.draw(st.sampled_from(["flip", "delete", "insert"]))
        b = data.draw(st.integers(0, 255))
        if op == "flip":
            raw[i] = b
        elif op == "delete":
            del raw[i]
        else:
            raw.insert(i, b)
    p = tmp_path_factory.mktemp("mut") / "robot.toml"
    p.write_bytes(bytes(raw))
    try:
        load_robot(str(p))
    except ServogenError as e:
        assert isinstance(e, (DescriptionError, InputFileError)) and "\n" not in str(e)
        assert str(p) in str(e)


def test_toml_writer_round_trips():
    for d in VALID:
        assert from_toml_text(_toml_text(d)) == from_dict(d)
