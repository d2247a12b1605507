"""URDF as a model format: parsed with xml.etree (never executed), the analytic model from the URDF's
own numbers, checked against MuJoCo's own URDF importer (an independent parser), Pinocchio's (test
extra) and closed forms; everywhere a model is accepted; bad URDFs are one line naming the element.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import load_arm
from eqcheck.models.scenario import load_scenario
from eqcheck.models.urdf import read_urdf, rpy_to_mat
from eqcheck.sim.check import analytic_only, check_scenario

# A branching arm: base (fixed to a "world" link) -> l1 (revolute) -> {l2 (continuous) -> l4 (fixed, a
# tool with mass), l3 (prismatic branch) -> l5 (revolute, effort 0)}; inertial origins with rpy, full
# tensors, joint origins with rpy, skew axes, mesh visuals (package:// and a missing file), a box visual.
ARM = """
<?xml version="1.0"?>
<robot name="branchy">
  <link name="world"/>
  <joint name="mount" type="fixed"><parent link="world"/><child link="base"/>
    <origin xyz="0.1 -0.2 0.05" rpy="0 0 0.3"/></joint>
  <link name="base">
    <inertial><mass value="3"/><inertia ixx="0.02" iyy="0.02" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://branchy/meshes/base.dae"/></geometry></visual>
  </link>
  <link name="l1">
    <inertial><origin xyz="0.05 0.02 0.2" rpy="0.3 -0.2 0.5"/><mass value="2"/>
      <inertia ixx="0.03" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" izz="0.05"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.4"/></geometry><origin xyz="0 0 0.2"/></visual>
    <collision><geometry><mesh filename="meshes/missing_l1.stl"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="80" velocity="2"/><dynamics damping="0.5" friction="0.1"/></joint>
  <link name="l2">
    <inertial><origin xyz="0.15 0 0.01" rpy="0 0.4 0"/><mass value="1.5"/>
      <inertia ixx="0.01" ixy="0.0005" ixz="0" iyy="0.02" iyz="-0.001" izz="0.02"/></inertial>
  </link>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.05 0.4" rpy="-0.4 0 0.2"/><axis xyz="0 1 0.2"/><limit effort="40" velocity="2"/></joint>
  <link name="tool">
    <inertial><origin xyz="0.02 0 0" rpy="0.2 0.1 0"/><mass value="0.7"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/></inertial>
  </link>
  <joint name="tool_mount" type="fixed"><parent link="l2"/><child link="tool"/>
    <origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/></joint>
  <link name="l3">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.8"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="s3" type="prismatic"><parent link="l1"/><child link="l3"/>
    <origin xyz="0.1 0 0.2" rpy="0 0.3 0"/><axis xyz="0.6 0 0.8"/><limit lower="-0.1" upper="0.3" effort="0" velocity="1"/></joint>
  <link name="l5">
    <inertial><origin xyz="0.1 0.01 0" rpy="0.1 0.2 0.3"/><mass value="0.4"/>
      <inertia ixx="0.001" ixy="0.0001" ixz="0.0002" iyy="0.002" iyz="0" izz="0.0025"/></inertial>
  </link>
  <joint name="j5" type="revolute"><parent link="l3"/><child link="l5"/>
    <origin xyz="0 0 0.1"/><axis xyz="1 0 0"/><limit lower="-1.5" upper="1.5" effort="0" velocity="1"/></joint>
  <gazebo reference="l1"><material>Gazebo/Grey</material></gazebo>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type></transmission>
</robot>
"""
JOINTS = ("j1", "j2", "s3", "j5")


def write(d: Path, name: str, text: str) -> Path:
    p = d / name
    p.write_text(textwrap.dedent(text).lstrip())
    return p


def random_poses(arm, n, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.array([j.range[0] if j.range else -math.pi for j in arm.joints])
    hi = np.array([j.range[1] if j.range else math.pi for j in arm.joints])
    return lo + (hi - lo) * rng.uniform(0.02, 0.98, size=(n, arm.nq))


def mujoco_importer_torques(path: Path, arm, q, loads=(), *, inertia=False):
    """tau = qfrc_inverse - J^T w from MuJoCo's OWN URDF importer (fusestatic, its own parser), by name;
    with ``inertia``, also its joint-space inertia M (nq x nq, arm order): statics never sees the inertia
    tensors, M does.

    ``loads``: (link name, point in that link's frame, force, moment), world axes."""
    import xml.etree.ElementTree as ET

    tree = ET.parse(path)  # MuJoCo's importer opens collision meshes: give it the inertial skeleton only
    for link in tree.getroot().iter("link"):
        for el in link.findall("collision") + link.findall("visual"):
            link.remove(el)
    bare = path.with_name(path.stem + ".bare.urdf")
    tree.write(bare)
    model = mujoco.MjModel.from_xml_path(str(bare))
    data = mujoco.MjData(model)
    for name, x in zip(arm.joint_names, q):
        data.qpos[model.joint(name).qposadr[0]] = x
    mujoco.mj_inverse(model, data)
    tau = data.qfrc_inverse.copy()
    for link, point, force, moment in loads:
        bid = model.body(link).id  # links on fixed joints are fused by MuJoCo: load bodies must be moving links
        p = data.xpos[bid] + data.xmat[bid].reshape(3, 3) @ np.asarray(point)
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jp, jr, p, bid)
        tau -= jp.T @ np.asarray(force) + jr.T @ np.asarray(moment)
    dofs = [model.joint(n).dofadr[0] for n in arm.joint_names]
    if not inertia:
        return tau[dofs]
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return tau[dofs], M[np.ix_(dofs, dofs)]


def scenario_text(model: str, poses, claimed=None, loads=""):
    out = [f'model = "{model}"', "[check]", "duration = 0.5"]
    for k, q in enumerate(poses):
        out += ["[[case]]", f'name = "p{k}"', f"q = {[float(x) for x in q]}"]
        if claimed is not None:
            out.append(f"tau_claimed = {[float(x) for x in claimed[k]]}")
        out.append(loads)
    return "\n".join(out) + "\n"


LOADS = """
[[case.load]]
body = "tool"
point = [0.05, 0.02, 0.01]
force = [3, -2, -10]
moment = [0, 0.5, 0]
[[case.load]]
body = "l5"
point = [0.2, 0, 0]
force = [0, 1, -4]
"""


def test_structure_from_the_urdf_numbers(tmp_path):
    arm = read_urdf(write(tmp_path, "arm.urdf", ARM))
    assert arm.joint_names == JOINTS  # depth-first: l1, l2 (+tool), l3, l5
    assert [b.name for b in arm.bodies] == ["base", "l1", "l2", "l3", "l5"]  # "world" is MuJoCo's world
    assert arm.gravity == (0.0, 0.0, -9.81)
    base = arm.bodies[0]
    assert base.parent == -1 and base.pos == pytest.approx((0.1, -0.2, 0.05))
    l2 = arm.bodies[2]
    assert l2.mass == pytest.approx(1.5 + 0.7, rel=1e-15)
    assert [p.name for p in l2.parts] == ["l2", "tool"]  # every link of the body, its own mass and CoM kept
    # the tool's centre of mass, in l2's frame: origin (0.3, 0, 0), rotated by pi/2 about y, com (0.02, 0, 0)
    com_tool = np.array([0.3, 0, 0]) + rpy_to_mat((0, math.pi / 2, 0)) @ np.array([0.02, 0, 0])
    com_l2 = rpy_to_mat((0, 0.4, 0)) @ np.zeros(3) + np.array([0.15, 0, 0.01])
    np.testing.assert_allclose(l2.com, (1.5 * com_l2 + 0.7 * com_tool) / 2.2, rtol=1e-14)
    kinds = {j.name: (j.kind, j.range) for j in arm.joints}
    assert kinds["j2"] == ("revolute", None) and kinds["s3"] == ("prismatic", (-0.1, 0.3))
    ratings = {m.joint: m.rating for m in arm.motors}
    assert ratings == {"j1": 80.0, "j2": 40.0, "s3": None, "j5": None}  # effort 0: unrated
    no_effort = read_urdf(write(tmp_path, "b.urdf", ARM.replace('effort="40" ', '')))
    assert {m.joint: m.rating for m in no_effort.motors}["j2"] is None  # missing: unrated
    assert arm.joints[0].damping == 0.5 and arm.joints[0].frictionloss == 0.1
    notes = " ".join(arm.notes)
    assert "mesh" in notes and "package://" in notes and "merged" in notes
    assert "unrated" in notes and "'s3', 'j5'" in notes


def test_rpy_is_fixed_axis_roll_pitch_yaw():
    r, p, y = 0.3, -0.7, 1.1
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(rpy_to_mat((r, p, y)), rz @ ry @ rx, atol=1e-15)


PENDULUM = """
<robot name="pendulum">
  <link name="base"/>
  <link name="bob"><inertial><origin xyz="0 0 -0.5" rpy="0.4 0.2 0.1"/><mass value="2"/>
    <inertia ixx="0.01" iyy="0.02" izz="0.025" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="bob"/>
    <origin xyz="0 0 1" rpy="0 0 0.7"/><axis xyz="0 -1 0"/><limit lower="-3" upper="3" effort="12"/></joint>
</robot>
"""


def test_pendulum_closed_form_and_rated_motor(tmp_path):
    path = write(tmp_path, "pendulum.urdf", PENDULUM)
    arm = load_arm(path)
    for q in (-1.0, 0.3, 2.0):
        from eqcheck.analysis.statics import tau_eq_jacobian

        # hanging 0.5 m below the axis (-y in the joint frame): gravity's torque about -y is -m g l sin(q)
        assert float(tau_eq_jacobian(arm, np.array([q]))[0]) == pytest.approx(2 * 9.81 * 0.5 * math.sin(q),
                                                                               rel=1e-12)
    assert arm.motors[0].rating == 12.0


def test_agrees_with_mujoco_urdf_importer_and_pinocchio_at_random_poses(tmp_path):
    path = write(tmp_path, "arm.urdf", ARM)
    arm = load_arm(path)
    sc = write(tmp_path, "s.toml", scenario_text("arm.urdf", random_poses(arm, 6), loads=LOADS))
    results = analytic_only(load_scenario(sc))
    loads = [("l2", None, (3, -2, -10), (0, 0.5, 0)), ("l5", (0.2, 0, 0), (0, 1, -4), (0, 0, 0))]
    # in l2's frame, the tool point is tool_origin + R_tool @ (0.05, 0.02, 0.01)
    tool_point = np.array([0.3, 0, 0]) + rpy_to_mat((0, math.pi / 2, 0)) @ np.array([0.05, 0.02, 0.01])
    loads[0] = ("l2", tool_point, loads[0][2], loads[0][3])
    for r in results:
        scale = np.asarray(r.tau_scale)
        assert r.mujoco_difference < 1e-9
        np.testing.assert_allclose(r.tau_recursive, r.tau_eq, rtol=0, atol=1e-10 * scale.max())
        mj, M = mujoco_importer_torques(path, arm, r.case.q, loads, inertia=True)
        assert np.all(np.abs(mj - np.asarray(r.tau_eq)) <= 1e-9 * scale), (mj, r.tau_eq)
        np.testing.assert_allclose(r.M, M, rtol=1e-9, atol=1e-12 * np.max(np.abs(M)))  # inertias, rotated
        pin = pinocchio_torques(path, arm, r.case.q, [("tool", (0.05, 0.02, 0.01), (3, -2, -10), (0, 0.5, 0)),
                                                      ("l5", (0.2, 0, 0), (0, 1, -4), (0, 0, 0))])
        if pin is not None:
            assert np.all(np.abs(pin - np.asarray(r.tau_eq)) <= 1e-9 * scale), (pin, r.tau_eq)


def pinocchio_torques(path: Path, arm, q, loads):
    """Pinocchio from the same URDF: g(q) - sum J^T [f; m] (its own Jacobian at each load point); None if absent.

    ``loads``: (link, point in the link frame, force, moment) in world axes."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    model = pin.buildModelFromUrdf(str(path))
    qp = pin.neutral(model)
    for name, x in zip(arm.joint_names, q):
        jm = model.joints[model.getJointId(name)]
        if jm.nq == 2:  # continuous: (cos, sin)
            qp[jm.idx_q:jm.idx_q + 2] = (math.cos(x), math.sin(x))
        else:
            qp[jm.idx_q] = x
    for k, (link, point, _f, _m) in enumerate(loads):
        f = model.frames[model.getFrameId(link)]
        model.addFrame(pin.Frame(f"load{k}", f.parentJoint, model.getFrameId(link),
                                 f.placement * pin.SE3(np.eye(3), np.asarray(point, float)), pin.FrameType.OP_FRAME))
    data = model.createData()
    tau = pin.computeGeneralizedGravity(model, data, qp).copy()
    pin.computeJointJacobians(model, data, qp)
    pin.updateFramePlacements(model, data)
    for k, (_link, _p, force, moment) in enumerate(loads):
        J = pin.getFrameJacobian(model, data, model.getFrameId(f"load{k}"), pin.LOCAL_WORLD_ALIGNED)
        tau -= J[:3].T @ np.asarray(force, float) + J[3:].T @ np.asarray(moment, float)
    return np.array([tau[model.joints[model.getJointId(n)].idx_v] for n in arm.joint_names])


def test_scenario_with_a_urdf_model_exact_holds_one_percent_fails(tmp_path):
    path = write(tmp_path, "arm.urdf", ARM)
    arm = load_arm(path)
    poses = random_poses(arm, 2, seed=3)
    sc = write(tmp_path, "s.toml", scenario_text("arm.urdf", poses, loads=LOADS))
    exact = [r.tau_eq for r in analytic_only(load_scenario(sc))]
    write(tmp_path, "s.toml", scenario_text("arm.urdf", poses, claimed=[1.01 * np.asarray(t) for t in exact],
                                            loads=LOADS))
    results = check_scenario(load_scenario(sc))
    for r in results:
        assert r.passed, r.analytic.verdict.reasons
        assert not r.claimed.passed
        assert any("mesh" in n for n in r.notes)  # the notes say the visuals were dropped
        assert any("damping" in n for n in r.notes)  # URDF dynamics: switched off, said so


def run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-P", "-m", "eqcheck", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


def test_every_command_accepts_a_urdf(tmp_path):
    path = write(tmp_path, "arm.urdf", ARM)
    arm = load_arm(path)
    sc = write(tmp_path, "s.toml", scenario_text("arm.urdf", random_poses(arm, 1, seed=5), loads=LOADS))
    res = run_cli("build", path, "-o", tmp_path / "arm.xml", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "4 joints" in res.stdout
    built = load_arm(tmp_path / "arm.xml")
    assert built.joint_names == JOINTS
    res = run_cli("torques", sc, "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    case = json.loads(res.stdout)["cases"][0]
    assert case["mujoco_difference"] < 1e-9 and case["joints"] == list(JOINTS)
    res = run_cli("run", sc, "--no-log", "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr + res.stdout
    res = run_cli("sweep", path, "-o", tmp_path / "sw", "--samples", "200", "--verify", "1", cwd=tmp_path)
    assert res.returncode in (0, 1), res.stderr
    assert (tmp_path / "sw" / "sweep.npz").is_file()
    # an .xml whose root element is <robot> is read as URDF
    (tmp_path / "robot.xml").write_text(path.read_text())
    assert load_arm(tmp_path / "robot.xml").joint_names == JOINTS


def _edit(old, new, count=1):
    def f(text):
        assert text.count(old) >= 1, old
        return text.replace(old, new, count)
    return f


CYCLE = """
<link name="a"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1"/></inertial></link>
<link name="b"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1"/></inertial></link>
<joint name="ab" type="revolute"><parent link="a"/><child link="b"/></joint>
<joint name="ba" type="revolute"><parent link="b"/><child link="a"/></joint>
"""

BAD = [
    ("two roots", _edit('<link name="l5">', '<link name="loose"/><link name="l5">'), "robot", "2 root links"),
    ("cycle", _edit('<gazebo reference="l1">', CYCLE + '<gazebo reference="l1">'), "joint[", "form a cycle"),
    ("unknown joint type", _edit('name="j5" type="revolute"', 'name="j5" type="hinge"'), "joint[5] 'j5'",
     "unknown joint type 'hinge'"),
    ("floating", _edit('name="j5" type="revolute"', 'name="j5" type="floating"'), "joint[5] 'j5'", "floating joint"),
    ("planar", _edit('name="j5" type="revolute"', 'name="j5" type="planar"'), "joint[5] 'j5'", "planar joint"),
    ("mimic", _edit('<axis xyz="1 0 0"/><limit lower="-1.5"', '<mimic joint="j1" multiplier="2"/><axis xyz="1 0 0"/>'
                    '<limit lower="-1.5"'), "joint[5] 'j5'", "mimics joint 'j1'"),
    ("NaN inertia", _edit('ixx="0.001" ixy="0.0001"', 'ixx="nan" ixy="0.0001"'), "link 'l5' inertial inertia ixx",
     "must be finite"),
    ("non-physical inertia", _edit('ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.002"',
                                   'ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.009"'),
     "link 'l3' inertial inertia", "triangle inequality"),
    ("not positive semi-definite", _edit('ixx="0.004" ixy="0" ixz="0"', 'ixx="-0.004" ixy="0" ixz="0"'),
     "link 'l3' inertial inertia", "positive semi-definite"),
    ("point mass moving alone", _edit('ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.002"',
                                      'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"'),
     "link 'l3' inertial.inertia", "moved by joint"),
    ("negative mass", _edit('<mass value="0.8"/>', '<mass value="-0.8"/>'), "link 'l3' inertial mass", "negative"),
    ("missing mass", _edit('<mass value="0.8"/>', ''), "link 'l3' inertial", "has no <mass>"),
    ("missing parent link", _edit('<parent link="l3"/><child link="l5"/>', '<parent link="l33"/><child link="l5"/>'),
     "joint[5] 'j5' parent", "unknown link 'l33'"),
    ("missing child element", _edit('<child link="l5"/>', ''), "joint[5] 'j5'", "has no <child link"),
    ("duplicate link", _edit('<link name="l5">', '<link name="l3"/><link name="l5">'), "link 'l3'", "duplicate"),
    ("massless moving link", lambda t: re.sub(r'(<link name="l5">)\s*<inertial>.*?</inertial>', r"\1", t, flags=re.S),
     "link 'l5'", "no mass"),
    ("xacro", _edit('xyz="0 0 0.1"/><axis xyz="1 0 0"/>', 'xyz="0 0 ${h}"/><axis xyz="1 0 0"/>'),
     "joint[5] 'j5' origin xyz", "xacro"),
    ("zero axis", _edit('<axis xyz="1 0 0"/>', '<axis xyz="0 0 0"/>'), "joint[5] 'j5' axis", "zero length"),
    ("limits reversed", _edit('lower="-1.5" upper="1.5"', 'lower="1.5" upper="-1.5"'), "joint[5] 'j5' limit",
     "above upper"),
    ("not XML", lambda t: t[:200], "", "not well-formed XML"),
    ("not a robot", lambda t: "<mujoco/>", "mujoco", "<robot>"),
]


@pytest.mark.parametrize("label, edit, field, message", BAD, ids=[b[0] for b in BAD])
def test_bad_urdf_is_one_input_error_naming_the_element(tmp_path, label, edit, field, message):
    text = edit(textwrap.dedent(ARM).lstrip())
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        read_urdf(path)
    assert message in e.value.message, str(e.value)
    if field:
        assert e.value.field.startswith(field), str(e.value)


def test_bad_urdf_on_the_cli_one_line_exit_2(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text(textwrap.dedent(ARM).lstrip().replace('name="j5" type="revolute"', 'name="j5" type="floating"'))
    res = run_cli("build", path, "-o", tmp_path / "x.xml", cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "j5" in lines[0] and "floating" in lines[0]
    assert not (tmp_path / "x.xml").exists()


def test_gravity_convention_note_only_for_cases_with_gravity(tmp_path):
    """URDF's implied gravity (ROS convention) is a note of the cases that have gravity; a case with
    gravity = false says nothing of it (QA: it said 'gravity [0, 0, -9.81] ... along the root link's z axis')."""
    write(tmp_path, "arm.urdf", ARM)
    sc = write(tmp_path, "sc.toml", """
        model = "arm.urdf"
        [[case]]
        name = "off"
        q = [0.1, 0.2, 0.05, 0.3]
        gravity = false
        [[case]]
        name = "on"
        q = [0.1, 0.2, 0.05, 0.3]
        """)
    off, on = analytic_only(load_scenario(sc))
    assert not [n for n in off.notes if "gravity" in n and "ROS" in n], off.notes
    assert [n for n in on.notes if "ROS convention" in n and "-9.81" in n], on.notes  # negative control
    # the other notes stay, in the same order
    assert [n for n in on.notes if "ROS" not in n] == list(off.notes)
