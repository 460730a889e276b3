"""Robot descriptions: validation errors name the field and the value; presets load,
document their source and survive a round trip through to_dict."""

from __future__ import annotations

import re

import numpy as np
import pytest
from arms import PLANAR_2

from servogen.robots import (
    DescriptionError,
    PlanarArm,
    PlanarLink,
    SpatialArm,
    SpatialLink,
    from_dict,
    from_toml_text,
    load_robot,
    preset,
    preset_names,
)

PLANAR = "\n" + PLANAR_2

SPATIAL = """
name = "sarm"
kind = "spatial"
convention = "standard"
[[links]]
a = 0.0
alpha = 1.5707963267948966
d = 0.1
m = 1.0
Ixx = 0.01
Iyy = 0.01
Izz = 0.01
"""


def _raises(match_all, fn, *args, **kw):
    with pytest.raises(DescriptionError) as e:
        fn(*args, **kw)
    msg = str(e.value)
    for part in match_all:
        assert part in msg, f"{part!r} not in error message {msg!r}"
    return msg


def test_valid_descriptions_load():
    r = from_toml_text(PLANAR)
    assert isinstance(r, PlanarArm) and r.n == 2 and r.kind == "planar"
    s = from_toml_text(SPATIAL)
    assert isinstance(s, SpatialArm) and s.n == 1 and s.kind == "spatial"


def test_negative_mass():
    _raises(["link 2", "m = -0.5", "greater than or equal to 0"], from_toml_text, PLANAR.replace("m = 0.5", "m = -0.5"))
    _raises(["robot 'x'", "link 1", "m = -2.0"], PlanarArm,
            name="x", links=({"length": 0.3, "m": -2.0, "Izz": 0.01},))
    _raises(["PlanarLink", "m = -2.0", "greater than or equal to 0"], PlanarLink, length=0.3, m=-2.0, Izz=0.01)
    _raises(["m = -1.0"], from_toml_text, SPATIAL.replace("m = 1.0", "m = -1.0"))


def test_inertia_not_positive_definite():
    msg = _raises(["link 1", "not positive definite", "Ixx"], from_toml_text,
                  SPATIAL.replace("Iyy = 0.01", "Iyy = 0.01\nIxy = 0.05"))
    assert re.search(r"eigenvalues \[.*-", msg), msg
    _raises(["link 1", "Izz = 0.0", "greater than 0"], from_toml_text, PLANAR.replace("Izz = 0.01", "Izz = 0.0"))
    _raises(["Izz = -0.01"], from_toml_text, PLANAR.replace("Izz = 0.01", "Izz = -0.01"))


def test_unknown_and_wrong_fields():
    _raises(["unknown key", "mass", "link 1"], from_toml_text, PLANAR.replace("m = 1.0", "mass = 1.0", 1))
    _raises(["unknown key", "color"], from_toml_text, 'color = "red"\n' + PLANAR)
    _raises(["missing required key", "length"], from_toml_text, PLANAR.replace("length = 0.3\n", "", 1))
    _raises(["m = 'heavy'", "valid number"], from_toml_text, PLANAR.replace("m = 1.0", 'm = "heavy"', 1))
    _raises(["gravity = 'yes'"], from_toml_text, 'gravity = "yes"\n' + PLANAR)
    _raises(["zeros = ['Izz']", "cannot be a structural zero"], from_toml_text,
            PLANAR.replace("Izz = 0.01", 'Izz = 0.01\nzeros = ["Izz"]', 1))
    _raises(["convention = 'craig'"], from_toml_text, SPATIAL.replace('"standard"', '"craig"'))
    _raises(["missing required key name"], from_dict, {"kind": "planar", "links": [{"length": 1.0, "m": 1.0, "Izz": 1.0}]})
    _raises(["links = []", "non-empty"], from_dict, {"name": "x", "kind": "planar", "links": []})


@pytest.mark.parametrize("length", ["0.0", "-0.3"])
def test_bad_link_length(length):
    _raises(["link 1", f"length = {float(length)}", "greater than 0"], from_toml_text,
            PLANAR.replace("length = 0.3", f"length = {length}"))


def test_target_with_wrong_number_of_entries():
    _raises(["target = [0.1, 0.2, 0.3]", "[tx, ty]"], from_toml_text, "target = [0.1, 0.2, 0.3]\n" + PLANAR)
    _raises(["target = [0.1]", "[tx, ty, tz]"], from_toml_text, "target = [0.1]\n" + SPATIAL)


def test_unknown_preset():
    msg = _raises(["'nosuchrobot'", "a465_planar", "pelican", "puma560"], preset, "nosuchrobot")
    assert "unknown preset" in msg
    _raises(["'nosuchrobot'"], load_robot, "nosuchrobot")
    _raises(["does not exist", "missing.toml"], load_robot, "/nonexistent/missing.toml")


def test_structural_zero_that_is_not_zero():
    _raises(["link 1", "'cy'", "0.02", "structural zero"], from_toml_text,
            PLANAR.replace("Izz = 0.01", 'Izz = 0.01\ncy = 0.02\nzeros = ["cy"]', 1))
    _raises(["'cz'", "0.1", "structural zero"], from_toml_text,
            SPATIAL.replace("Izz = 0.01", 'Izz = 0.01\ncz = 0.1\nzeros = ["cz"]'))


def test_invalid_toml():
    _raises(["not valid TOML", "<string>"], from_toml_text, "name = \n[[links]\n")
    _raises(["my.toml", "not valid TOML"], from_toml_text, "name = = 1", origin="my.toml")


def test_kind_must_be_planar_or_spatial():
    _raises(["'kind'", "'cartesian'", "planar", "spatial"], from_toml_text, PLANAR.replace('"planar"', '"cartesian"'))


def test_non_finite_values():
    _raises(["cx = nan"], from_toml_text, PLANAR.replace("cx = 0.1", "cx = nan", 1))
    _raises(["g0 = -9.81"], from_toml_text, "g0 = -9.81\n" + PLANAR)


def test_errors_from_a_file_name_the_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(PLANAR.replace("m = 0.5", "m = -0.5"))
    _raises([str(p), "link 2", "m = -0.5"], load_robot, str(p))


@pytest.mark.parametrize("name", ["a465_planar", "pelican", "puma560"])
def test_presets_load_document_source_and_round_trip(name):
    assert name in preset_names()
    r = preset(name)
    assert r.name == name
    assert isinstance(r.source, str) and len(r.source) > 40
    d = r.to_dict()
    back = from_dict({k: v for k, v in d.items()})
    assert back == r
    assert back.digest() == r.digest()
    np.testing.assert_array_equal(back.physical_vector(), r.physical_vector())
    assert load_robot(name) == r
    assert load_robot(r) is r


def test_preset_values_match_scenarios():
    a = preset("a465_planar")
    assert [L.length for L in a.links] == [0.305, 0.330]
    assert a.gravity and a.g0 == 9.81
    assert all(L.zeros == ("cy",) for L in a.links)
    np.testing.assert_array_equal(a.physical_vector(),
                                  [2.0, 0.15, 0.0, 0.020, 0.5, 0.3, 1.5, 0.16, 0.0, 0.015, 0.3, 0.2])
    p = preset("pelican")
    assert [L.length for L in p.links] == [0.26, 0.26]
    assert [L.m for L in p.links] == [6.5225, 2.0458]
    assert "0.01616" in p.source and "pi/2" in p.source
    u = preset("puma560")
    assert u.n == 6 and u.convention == "standard"
    assert [L.a for L in u.links][:3] == [0.0, 0.4318, 0.0203]
    assert "Corke" in u.source


def test_physical_vector_layout():
    r = PlanarArm(name="x", links=(PlanarLink(length=1.0, m=2.0, cx=0.1, cy=0.2, Izz=0.3, fv=0.4, fc=0.5),))
    np.testing.assert_array_equal(r.physical_vector(), [2.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    s = SpatialArm(name="s", links=(SpatialLink(a=0, alpha=0, d=0, m=1.0, cx=0.1, cy=0.2, cz=0.3, Ixx=1,
                                                Ixy=0.01, Ixz=0.02, Iyy=1, Iyz=0.03, Izz=1, fv=0.4, fc=0.5),))
    np.testing.assert_array_equal(s.physical_vector(), [1.0, 0.1, 0.2, 0.3, 1, 0.01, 0.02, 1, 0.03, 1, 0.4, 0.5])
