"""Fixed angles (issue 27, issue 21 item 1): one snapping rule (robots/angles.py), origins
taken as the URDF writes them, and the derivation's exactness.

- The rule: within the tolerance (1e-4 rad) of ``k pi/2`` is ``k pi/2``; 0 turns it off.
- A URDF written with ``1.5708`` / ``1.57079632679`` gives, snapped, the very chain (and
  the same operation counts and exact base parameters) as the file at full precision, and
  Pinocchio on the full-precision file agrees to 1e-9; with snapping off, Pinocchio on the
  file as written agrees — to 1e-12 for the UR5, where recovering the pitch through asin
  used to cost 3.5e-10 N m.
- A DH description's alpha is snapped the same way.
- Angles that are not multiples of pi/2 enter as floats, never as rational approximations,
  and no base-parameter coefficient is rounding residue.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import sympy as sp
from test_urdf import UR5, _erd, compare, pin_model, pin_q

from servogen.derive.recursive import cos_sin, derive_recursive
from servogen.errors import DescriptionError
from servogen.model.functions import build_functions
from servogen.robots import from_dict
from servogen.robots.angles import SNAP_TOLERANCE, Snapper, check_tolerance, quarter_turn_name, quarter_turns
from servogen.robots.description import chain_from_description
from servogen.robots.urdf import load_urdf

HALF_PI = repr(math.pi / 2)

# a 3-joint arm with right angles written three ways, a fixed joint, an inertial origin and
# a held branch, each with such an angle; {R} and {P} are filled in per test
ARM = """<?xml version="1.0"?>
<robot name="right_angles">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0.01 0.1" rpy="{R} 0 0"/><mass value="2.0"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.15 0 0.01" rpy="0 0 0"/><mass value="1.5"/>
    <inertia ixx="0.004" ixy="0.0005" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <link name="bracket"><inertial><origin xyz="0.02 0 0" rpy="0 0 0"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="0.8"/>
    <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.001"/></inertial></link>
  <link name="flap"><inertial><origin xyz="0 0.02 0" rpy="0 0 0"/><mass value="0.2"/>
    <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0002"/></inertial></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.1" rpy="-{R} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="jb" type="fixed"><parent link="l2"/><child link="bracket"/>
    <origin xyz="0.3 0 0" rpy="0 {P} 0"/></joint>
  <joint name="j3" type="revolute"><parent link="bracket"/><child link="l3"/>
    <origin xyz="0 0 0.05" rpy="{P} 0 -{R}"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="jflap" type="revolute"><parent link="l3"/><child link="flap"/>
    <origin xyz="0 0 0.1" rpy="0 0 {R}"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="jtool" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0 0 0.12" rpy="3.14159265359 0 0"/></joint>
</robot>
"""


def arm(tmp_path, R, P, name="arm"):
    text = ARM.format(R=R, P=P)
    p = tmp_path / f"{name}.urdf"
    p.write_text(text)
    return p, text


# ---- the rule ----------------------------------------------------------------------------

def test_the_rule():
    assert SNAP_TOLERANCE == 1e-4
    for a, k in [(1.5708, 1), (1.57079632679, 1), (-1.57079632679, -1), (3.14159265359, 2), (-3.1416, -2),
                 (4.71239, 3), (0.00005, 0), (-0.00009, 0), (6.2832, 4)]:
        assert quarter_turns(a, 1e-4) == k, a
        assert quarter_turns(a) is None, a            # off: as written
    for a in (1.57, 1.5706, 0.0002, 0.7853981633974483, -2.0):
        assert quarter_turns(a, 1e-4) is None, a
    # the floating-point right angles themselves are right angles with snapping off
    for a, k in [(math.pi / 2, 1), (math.radians(90), 1), (3 * math.pi / 2, 3), (1.5 * math.pi, 3),
                 (-math.pi, -2), (0.0, 0), (-0.0, 0)]:
        assert quarter_turns(a) == k, a
    assert quarter_turns(5e-324) is None              # 0 is only 0 when snapping is off
    assert [quarter_turn_name(k) for k in (-3, -2, -1, 0, 1, 2, 3, 4)] == \
        ["-3*pi/2", "-pi", "-pi/2", "0", "pi/2", "pi", "3*pi/2", "2*pi"]
    s = Snapper(1e-4)
    assert s(1.5708, "x") == math.pi / 2 and s(math.pi, "y") == math.pi and s(0.3, "z") == 0.3
    assert s.rpy((0.0, -1.57079632679, 2.0), "o") == (0.0, -math.pi / 2, 2.0)
    assert s.snapped == ["x: 1.5708 -> pi/2", "o rpy[1]: -1.57079632679 -> -pi/2"]   # only what moved
    for bad in (-1e-3, float("nan"), float("inf"), 1.0, "abc", None):
        with pytest.raises(DescriptionError, match="snap tolerance"):
            check_tolerance(bad)


def test_cos_sin_is_exact_only_for_right_angles_and_never_a_rational_approximation():
    for a, (c, s) in [(0.0, (1, 0)), (math.pi / 2, (0, 1)), (math.pi, (-1, 0)), (-math.pi / 2, (0, -1))]:
        assert cos_sin(a) == (c, s, True)
    for a in (1.57079632679, 1.5708, 0.3, -2.1):
        c, s, exact = cos_sin(a)
        assert not exact and isinstance(c, sp.Float) and isinstance(s, sp.Float)
        assert (float(c), float(s)) == (math.cos(a), math.sin(a))


# ---- URDF --------------------------------------------------------------------------------

@pytest.mark.parametrize("R, P", [("1.5708", "1.5708"), ("1.57079632679", "3.14159265359")])
def test_snapped_urdf_is_the_full_precision_chain_and_matches_pinocchio(tmp_path, R, P):
    p, _ = arm(tmp_path, R, P)
    full, full_text = arm(tmp_path, HALF_PI, repr(math.pi) if P.startswith("3") else HALF_PI, "full")
    full_text = full_text.replace("3.14159265359", repr(math.pi))
    full.write_text(full_text)
    chain = load_urdf(p, base="base", tip="tool", name="arm")
    ref = load_urdf(full, base="base", tip="tool", name="arm")
    assert chain.snap_tolerance == 1e-4 and ref.snapped == ()
    # every angle near k pi/2 is listed: joint origins on the chain, the fixed joint, the
    # held branch, the inertial origin and the tip's fixed joint
    where = {s.split(":")[0] for s in chain.snapped}
    assert where == {"link 'l1' inertial origin rpy[0]", "joint 'j2' origin rpy[0]", "joint 'jb' origin rpy[1]",
                     "joint 'j3' origin rpy[0]", "joint 'j3' origin rpy[2]", "joint 'jflap' origin rpy[2]",
                     "joint 'jtool' origin rpy[0]"}
    assert chain.joints == ref.joints and chain.tip == ref.tip
    model, data = pin_model(full_text, ["jflap"], xml=True)
    compare(chain, model, data, seed=1)
    # the derivation: exact (rational) base parameters and the same programs as at full precision
    rm, rf = derive_recursive(chain), derive_recursive(ref)
    assert rm.exact and rf.exact and rm.base.names == rf.base.names
    assert list(rm.base.theta_of_std) == list(rf.base.theta_of_std)
    for e in rm.base.theta_of_std:
        assert all(c.is_Rational for c in sp.Poly(e, *rm.sym.std).coeffs()), e
    ops = {k: f.n_instructions() for k, f in build_functions(rm)[0].items()}
    assert ops == {k: f.n_instructions() for k, f in build_functions(rf)[0].items()}


def test_unsnapped_urdf_matches_pinocchio_on_the_same_file_without_residue_coefficients(tmp_path):
    p, text = arm(tmp_path, "1.57079632679", "1.5708")
    chain = load_urdf(p, base="base", tip="tool", name="arm", snap=0)
    assert chain.snapped == () and chain.snap_tolerance == 0.0
    assert chain.joints[1].origin[0].rpy == (-1.57079632679, 0.0, 0.0)     # as written
    model, data = pin_model(text, ["jflap"], xml=True)
    compare(chain, model, data, seed=2)
    rm = derive_recursive(chain)
    assert not rm.exact                                # float cos/sin: regrouped numerically
    snapped = derive_recursive(load_urdf(p, base="base", tip="tool", name="arm"))
    assert rm.base.names == snapped.base.names         # 4.9e-12 and 3.7e-6 rad change no rank
    for e in rm.base.theta_of_std:
        coeffs = [abs(float(c)) for c in sp.Poly(e, *rm.sym.std).coeffs()]
        # nothing at the scale of cos(1.57079632679) = 4.9e-12 or its powers
        assert min(coeffs) > 1e-9 * max(coeffs), e
    F, _ = build_functions(rm)
    rng = np.random.default_rng(5)
    for _ in range(3):
        q, qd, qdd = rng.normal(size=(3, chain.n))
        pi_ = np.array(chain.physical_vector())
        tau = np.array(F["inverse_dynamics"](q, qd, qdd, pi_)).ravel()
        tau_pin = pin.rnea(model, data, pin_q(model, q), qd, qdd) + np.array([j.fv for j in chain.joints]) * qd
        np.testing.assert_allclose(tau, tau_pin, rtol=0, atol=1e-12 * (1 + np.abs(tau_pin).max()))
        th = np.array(F["base_parameters"](pi_)).ravel()
        np.testing.assert_allclose(np.array(F["regressor"](q, qd, qdd)) @ th, tau, rtol=0,
                                   atol=1e-9 * (1 + np.abs(tau).max()))


def test_ur5_origins_as_written():
    """The UR5 writes ``rpy="0.0 1.57079632679 0.0"``: recovered through asin it became
    exactly pi/2 (3.5e-10 N m from Pinocchio on the same file); as written, with snapping
    off, the derived model agrees with Pinocchio to 1e-12, and snapped it says so."""
    path = _erd(UR5)
    chain = load_urdf(path, base="base_link", tip="ee_link", snap=0)
    assert (0.0, 1.57079632679, 0.0) in [o.rpy for j in chain.joints for o in j.origin]
    model, data = pin_model(path, [])
    F, _ = build_functions(derive_recursive(chain))
    rng = np.random.default_rng(0)
    pi_ = np.array(chain.physical_vector())
    for _ in range(4):
        q, qd, qdd = rng.uniform(-2, 2, size=(3, chain.n))
        tau = pin.rnea(model, data, pin_q(model, q), qd, qdd)
        np.testing.assert_allclose(np.array(F["inverse_dynamics"](q, qd, qdd, pi_)).ravel(), tau,
                                   rtol=0, atol=1e-12 * (1 + np.abs(tau).max()))
    snapped = load_urdf(path, base="base_link", tip="ee_link")
    assert any("1.57079632679 -> pi/2" in s for s in snapped.snapped)
    assert (0.0, math.pi / 2, 0.0) in [o.rpy for j in snapped.joints for o in j.origin]


# ---- DH ----------------------------------------------------------------------------------

DH = {"name": "dh3", "kind": "spatial", "convention": "standard", "target": [0.05, 0.0, 0.0],
      "links": [{"a": 0.0, "alpha": 1.5708, "d": 0.3, "m": 2.0, "Izz": 0.02, "Ixx": 0.03, "Iyy": 0.03},
                {"a": 0.4, "alpha": 0.0, "d": 0.0, "m": 3.0, "cx": -0.2, "Ixx": 0.01, "Iyy": 0.1, "Izz": 0.1},
                {"a": 0.0, "alpha": -1.57079632679, "d": 0.0, "offset": 3.14159, "m": 1.0, "cz": 0.1,
                 "Ixx": 0.01, "Iyy": 0.01, "Izz": 0.005}]}


def test_dh_angles_are_snapped_by_the_same_rule():
    desc = from_dict(DH)
    chain = chain_from_description(desc)
    assert chain.snap_tolerance == 1e-4
    assert chain.snapped == ("links[1] alpha: 1.5708 -> pi/2", "links[3] alpha: -1.57079632679 -> -pi/2",
                             "links[3] offset: 3.14159 -> pi")
    assert chain.joints[2].offset == math.pi
    # a tighter tolerance: only the 4.9e-12 residue goes (1.5708 is 3.7e-6 off, 3.14159 2.7e-6)
    tight = chain_from_description(desc, snap=1e-6)
    assert tight.snapped == ("links[3] alpha: -1.57079632679 -> -pi/2",) and tight.joints[2].offset == 3.14159
    off = chain_from_description(desc, snap=0)
    assert off.snapped == () and off.snap_tolerance == 0.0
    assert off.joints[0].inertial.frame[0].rpy == (1.5708, 0.0, 0.0)
    assert derive_recursive(desc).exact and not derive_recursive(desc, snap=0).exact
