"""URDF input: the chain parsed from a URDF reproduces Pinocchio's dynamics of the same
file (reduced where joints are held) — rnea, crba and gravity at random states to 1e-9 —
for the UR5, the Franka Panda (to panda_hand, fingers held), a prismatic test arm and random
trees (fixed links, held branches) written by hypothesis; bad
URDFs end in one clear error each."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from robots_reference import RefJoint, mass_matrix, rnea, rpy, transform

from servogen.errors import DescriptionError, InputFileError, ServogenError
from servogen.robots.urdf import load_urdf


def _erd(rel: str) -> Path:
    """A file of the example-robot-data package's share folder."""
    for f in importlib.metadata.files("example-robot-data") or ():
        if str(f).endswith(rel):
            return Path(f.locate())
    pytest.skip(f"example-robot-data has no {rel}")


UR5 = "robots/ur_description/urdf/ur5_robot.urdf"
PANDA = "robots/panda_description/urdf/panda.urdf"

PRISMATIC_URDF = """<?xml version="1.0"?>
<robot name="slider_arm">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0.01 0.02 0.15" rpy="0.1 -0.2 0.3"/><mass value="3.0"/>
      <inertia ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" izz="0.02"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0.0 0.0 -0.1" rpy="0 0 0"/><mass value="1.5"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.004"/></inertial>
  </link>
  <link name="bracket">
    <inertial><origin xyz="0.05 0 0" rpy="0 0.5 0"/><mass value="0.4"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0015"/></inertial>
  </link>
  <link name="l3">
    <inertial><origin xyz="0.1 0.0 0.0" rpy="0 0 0"/><mass value="0.8"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/></inertial>
  </link>
  <link name="flap">
    <inertial><origin xyz="0 0.03 0" rpy="0 0 0"/><mass value="0.2"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0002"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><origin xyz="0 0 0.1" rpy="0 0 0.2"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="1"/>
    <dynamics damping="0.7" friction="0.2"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="l1"/><child link="l2"/><origin xyz="0.05 0 0.3" rpy="1.5707963267948966 0 0.4"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-0.2" upper="0.2" effort="50" velocity="1"/>
    <dynamics damping="3.0"/>
  </joint>
  <joint name="jb" type="fixed">
    <parent link="l2"/><child link="bracket"/><origin xyz="0 0.04 -0.2" rpy="0.3 0 0"/>
  </joint>
  <joint name="j3" type="continuous">
    <parent link="bracket"/><child link="l3"/><origin xyz="0.1 0 0" rpy="0 -0.7 0.1"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="jflap" type="revolute">
    <parent link="l3"/><child link="flap"/><origin xyz="0.15 0 0.02" rpy="0 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="jtool" type="fixed">
    <parent link="l3"/><child link="tool"/><origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
</robot>
"""


def _T(origins) -> np.ndarray:
    T = np.eye(4)
    for o in origins:
        T = T @ transform(rpy(*o.rpy), o.xyz)
    return T


def ref_chain(chain) -> list[RefJoint]:
    out = []
    for j in chain.joints:
        inn = j.inertial
        F = _T(inn.frame)
        R = F[:3, :3]
        ixx, ixy, ixz, iyy, iyz, izz = inn.inertia
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        out.append(RefJoint(j.type, _T(j.origin), np.array(j.axis), inn.m,
                            F[:3, 3] + R @ np.array(inn.com), R @ I @ R.T, j.fv))
    return out


def pin_model(urdf: Path | str, held: list[str], xml: bool = False):
    model = pin.buildModelFromXML(urdf) if xml else pin.buildModelFromUrdf(str(urdf))
    if held:
        ids = [model.getJointId(n) for n in held]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return model, model.createData()


def pin_q(model, q) -> np.ndarray:
    """Pinocchio's configuration of joint values ``q`` (continuous joints: cos, sin)."""
    out = []
    for k in range(1, model.njoints):
        qi = q[model.joints[k].idx_v]
        out += [np.cos(qi), np.sin(qi)] if model.joints[k].nq == 2 else [qi]
    return np.array(out)


def compare(chain, model, data, seed=0, samples=5):
    assert model.nv == chain.n
    assert [model.names[i] for i in range(1, model.njoints)] == [j.name for j in chain.joints]
    ref = ref_chain(chain)
    rng = np.random.default_rng(seed)
    for _ in range(samples):
        q = rng.uniform(-1.5, 1.5, chain.n)
        qd, qdd = rng.normal(size=chain.n), rng.normal(size=chain.n)
        qp = pin_q(model, q)
        tau = pin.rnea(model, data, qp, qd, qdd)
        np.testing.assert_allclose(rnea(ref, q, qd, qdd, gravity=chain.gravity, friction=False), tau,
                                   rtol=0, atol=1e-9 * (1 + np.abs(tau).max()))
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(mass_matrix(ref, q), M, rtol=0, atol=1e-9 * (1 + np.abs(M).max()))
        g = pin.computeGeneralizedGravity(model, data, qp)
        np.testing.assert_allclose(rnea(ref, q, 0 * q, 0 * q, gravity=chain.gravity, friction=False), g,
                                   rtol=0, atol=1e-9 * (1 + np.abs(g).max()))


def test_ur5_matches_pinocchio():
    path = _erd(UR5)
    chain = load_urdf(path, base="base_link", tip="ee_link")
    assert chain.name == "ur5" and chain.n == 6 and chain.gravity == (0.0, 0.0, -9.81)
    assert all(j.type == "revolute" for j in chain.joints)
    compare(chain, *pin_model(path, []))


def test_panda_to_hand_with_fingers_held_matches_pinocchio():
    path = _erd(PANDA)
    chain = load_urdf(path, base="panda_link0", tip="panda_hand", name="panda")
    assert chain.name == "panda" and chain.n == 7
    assert [j.fv for j in chain.joints] == [0.003] * 7
    # the hand and both fingers are merged into link 7
    model, data = pin_model(path, ["panda_finger_joint1", "panda_finger_joint2"])
    assert chain.joints[-1].inertial.m == pytest.approx(model.inertias[7].mass, abs=1e-12)
    compare(chain, model, data)


def test_prismatic_urdf_matches_pinocchio(tmp_path):
    p = tmp_path / "slider.urdf"
    p.write_text(PRISMATIC_URDF)
    chain = load_urdf(p, base="base", tip="tool")
    assert [j.type for j in chain.joints] == ["revolute", "prismatic", "revolute"]
    assert [(j.fv, j.fc) for j in chain.joints] == [(0.7, 0.2), (3.0, 0.0), (0.0, 0.0)]
    assert chain.joints[1].axis == pytest.approx((0.6, 0.0, 0.8))
    # l2 + bracket merged; l3 + flap (held) merged; the tool frame is the tip
    assert chain.joints[1].inertial.m == pytest.approx(1.9)
    assert chain.joints[2].inertial.m == pytest.approx(1.0)
    np.testing.assert_allclose(_T(chain.tip)[:3, 3], [0.2, 0, 0])
    model, data = pin_model(PRISMATIC_URDF, ["jflap"], xml=True)
    compare(chain, model, data, seed=3)
    # gravity given explicitly
    assert load_urdf(p, base="base", tip="tool", gravity=(0, -9.8, 0)).gravity == (0.0, -9.8, 0.0)


def test_partial_chain_and_tip_frame(tmp_path):
    """A tip in the middle: everything below it (movable joints included) is held and
    merged; the tip may be reached by fixed joints only."""
    p = tmp_path / "slider.urdf"
    p.write_text(PRISMATIC_URDF)
    chain = load_urdf(p, base="base", tip="bracket")
    assert [j.name for j in chain.joints] == ["j1", "j2"]
    assert chain.joints[1].inertial.m == pytest.approx(1.5 + 0.4 + 0.8 + 0.2)
    model, data = pin_model(PRISMATIC_URDF, ["j3", "jflap"], xml=True)
    compare(chain, model, data, seed=4)


def _bad(tmp_path, text, match, exc=DescriptionError, **kw):
    p = tmp_path / "bad.urdf"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    kw = {"base": "base", "tip": "tool", **kw}
    with pytest.raises(exc) as e:
        load_urdf(p, **kw)
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg
    for m in match:
        assert m in msg, msg
    return msg


def test_bad_urdfs(tmp_path):
    _bad(tmp_path, "name = 'toml'\n", ["not XML"], InputFileError)
    _bad(tmp_path, "<sdf version='1.6'/>", ["not a URDF", "<sdf>"], InputFileError)
    _bad(tmp_path, "<robot name='x'><link name='a'></robot>", ["not XML"], InputFileError)
    _bad(tmp_path, b"\xff\xfe<robot/>", ["not UTF-8"], InputFileError)
    with pytest.raises(InputFileError, match="cannot be read"):
        load_urdf(tmp_path / "missing.urdf", base="a", tip="b")
    _bad(tmp_path, PRISMATIC_URDF.replace('<child link="l3"/>', '<child link="l33"/>'),
         ["joint 'j3'", "child link 'l33'", "not defined"])
    _bad(tmp_path, PRISMATIC_URDF, ["no link 'hand'", "links:", "bracket"], tip="hand")
    loop = PRISMATIC_URDF.replace("</robot>", '<joint name="jloop" type="fixed"><parent link="l3"/>'
                                  '<child link="l1"/></joint></robot>')
    _bad(tmp_path, loop, ["closed loop", "'l1'", "'j1'", "'jloop'"])
    mimic = PRISMATIC_URDF.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><mimic joint="j1"/>')
    _bad(tmp_path, mimic, ["'j3'", "mimic", "'j1'"])
    for t in ("floating", "planar"):
        _bad(tmp_path, PRISMATIC_URDF.replace('name="j3" type="continuous"', f'name="j3" type="{t}"'),
             ["'j3'", repr(t), "supported"])
    _bad(tmp_path, PRISMATIC_URDF, ["no chain from 'l2' to 'l1'", "not below"], base="l2", tip="l1")
    _bad(tmp_path, PRISMATIC_URDF, ["no movable joint"], base="l2", tip="bracket")
    _bad(tmp_path, PRISMATIC_URDF, ["'9x'", "C identifier"], name="9x")
    _bad(tmp_path, PRISMATIC_URDF.replace('damping="3.0"', 'damping="fast"'), ["'j2'", "damping", "fast"])


# ---- property-based: mutated URDFs raise only servogen errors ----------------------------

_TOKENS = ["0", "-1", "nan", "inf", "1e400", "x", "", "1 2", "0 0 0", "fixed", "floating", "prismatic",
           "base", "l1", "l3", "tool", "<", ">", "\"", "</joint>", "<link name='z'/>", "\x00"]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # yourdfpy's transforms of nan origins
def test_mutated_urdfs_raise_only_servogen_errors(data, tmp_path):
    text = PRISMATIC_URDF
    values = [m.span(1) for m in re.finditer(r'="([^"]*)"', text)]
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(values) - 1))
        a, b = values[i]
        new = data.draw(st.sampled_from(_TOKENS) | st.text(max_size=4))
        text = text[:a] + new.replace('"', "'") + text[b:]
        values = [m.span(1) for m in re.finditer(r'="([^"]*)"', text)]
        if not values:
            break
    p = tmp_path / "m.urdf"
    p.write_bytes(text.encode("utf-8", "surrogatepass"))
    try:
        chain = load_urdf(p, base="base", tip="tool")
    except ServogenError as e:
        assert isinstance(e, (DescriptionError, InputFileError)) and "\n" not in str(e), str(e)
        return
    assert all(np.isfinite(chain.physical_vector()))


def test_chain_dict_round_trip_and_urdf_paths_in_load_robot(tmp_path):
    from servogen.robots import from_dict, load_robot

    chain = load_urdf(_erd(PANDA), base="panda_link0", tip="panda_hand", name="panda")
    d = {"chain": json.loads(json.dumps(dataclasses.asdict(chain)))}   # a manifest's description
    assert len(d["chain"]["joints"]) == 7
    assert from_dict(d) == chain
    with pytest.raises(DescriptionError, match="not a chain description"):
        from_dict({"chain": {**d["chain"], "joints": [{"name": "x"}]}})
    p = tmp_path / "r.urdf"
    p.write_text(PRISMATIC_URDF)
    with pytest.raises(DescriptionError, match="is a URDF: say which chain"):
        load_robot(str(p))


@st.composite
def random_urdfs(draw):
    """A random tree: a chain of 1-4 movable joints (revolute, continuous, prismatic) with
    fixed links between them, and branches off the chain (fixed and movable, to be held)."""
    f = st.floats(-1.0, 1.0)
    links, joints, held = [], [], []
    counter = iter(range(1000))

    def inertial():
        if draw(st.booleans()) and len(links) > 0 and draw(st.integers(0, 4)) == 0:
            return ""   # a link without <inertial>
        a = np.array([draw(f) for _ in range(9)]).reshape(3, 3)
        I = a @ a.T * 0.1 + np.eye(3) * 0.01
        xyz = " ".join(f"{draw(f) * 0.2:.6g}" for _ in range(3))
        rpy = " ".join(f"{draw(f) * 3:.6g}" for _ in range(3))
        return (f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{draw(st.floats(0.0, 3.0)):.6g}"/>'
                f'<inertia ixx="{I[0, 0]:.9g}" ixy="{I[0, 1]:.9g}" ixz="{I[0, 2]:.9g}" iyy="{I[1, 1]:.9g}" '
                f'iyz="{I[1, 2]:.9g}" izz="{I[2, 2]:.9g}"/></inertial>')

    def link(name):
        links.append(f'<link name="{name}">{inertial()}</link>')
        return name

    def joint(kind, parent, child):
        name = f"j{next(counter)}"
        xyz = " ".join(f"{draw(f) * 0.3:.6g}" for _ in range(3))
        rpy = " ".join(f"{draw(f) * 3:.6g}" for _ in range(3))
        axis = np.array([draw(f) for _ in range(3)]) + np.array([0, 0, 1.5])
        extra = ""
        if kind != "fixed":
            extra = f'<axis xyz="{" ".join(f"{x:.6g}" for x in axis)}"/>'
            if kind in ("revolute", "prismatic"):
                extra += '<limit lower="-1" upper="1" effort="1" velocity="1"/>'
        joints.append(f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                      f'<origin xyz="{xyz}" rpy="{rpy}"/>{extra}</joint>')
        return name

    def branch(parent, depth):
        for _ in range(draw(st.integers(0, 1 if depth else 2))):
            kind = draw(st.sampled_from(["fixed", "revolute", "prismatic"]))
            child = link(f"b{next(counter)}")
            name = joint(kind, parent, child)
            if kind != "fixed":
                held.append(name)
            if depth < 1:
                branch(child, depth + 1)

    prev = link("base")
    chain = []
    for _ in range(draw(st.integers(1, 4))):
        for _ in range(draw(st.integers(0, 1))):
            nxt = link(f"f{next(counter)}")
            joint("fixed", prev, nxt)
            prev = nxt
        nxt = link(f"m{next(counter)}")
        chain.append(joint(draw(st.sampled_from(["revolute", "continuous", "prismatic"])), prev, nxt))
        branch(nxt, 0)
        prev = nxt
    tip = link("tip")
    joint("fixed", prev, tip)
    text = '<?xml version="1.0"?>\n<robot name="rand">' + "".join(links) + "".join(joints) + "</robot>"
    return text, chain, held


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=random_urdfs(), seed=st.integers(0, 2**16))
def test_random_urdf_trees_match_pinocchio(case, seed, tmp_path_factory):
    text, chain_joints, held = case
    p = tmp_path_factory.mktemp("rand") / "rand.urdf"
    p.write_text(text)
    # as written (snapping off): Pinocchio on the same file
    chain = load_urdf(p, base="base", tip="tip", snap=0)
    assert [j.name for j in chain.joints] == chain_joints and chain.snapped == ()
    model, data = pin_model(text, held, xml=True)
    compare(chain, model, data, seed=seed, samples=2)
    # snapped (the default): Pinocchio on the file with its angles near k pi/2 replaced,
    # so every origin (chain, fixed, held branch, inertial) used the snapped angles
    chain = load_urdf(p, base="base", tip="tip")
    model, data = pin_model(snapped_text(text), held, xml=True)
    compare(chain, model, data, seed=seed, samples=2)


def snapped_text(text: str, tol: float = 1e-4) -> str:
    """The URDF text with every ``rpy`` angle within ``tol`` of ``k pi/2`` written as
    ``k pi/2`` to 17 digits (what the snapping rule means, independently of its code)."""
    def one(a):
        k = round(float(a) / (np.pi / 2))
        return repr(k * (np.pi / 2)) if abs(float(a) - k * np.pi / 2) <= tol else a

    return re.sub(r'rpy="([^"]*)"', lambda m: 'rpy="' + " ".join(one(a) for a in m.group(1).split()) + '"', text)
