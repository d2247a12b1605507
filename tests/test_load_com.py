"""A load or payload "at its centre of mass" on a CAD part or URDF link merged into a body acts at THAT part's or
link's own centre of mass, not at the combined body's; a body name without mass of its own (or an MJCF body) has
the body's; a frame without mass (a site, a massless part) has none: its origin. The tables and JSON say which.

Oracles: the CAD arm's part centre of mass written out by hand from the file's transforms, with MuJoCo's own
point Jacobian (mj_jac) of the built model; the URDF arm against Pinocchio built from the same file, at the point
given in the tool link's frame as the URDF states it. Negative controls: the combined body centre of mass (the
old reading) gives other torques, by far more than the tolerance.
"""

from __future__ import annotations

import json
import math
import textwrap

import mujoco
import numpy as np
import pytest

from eqcheck.cli.main import main
from eqcheck.models.arm import BODY_COM, FRAME_ORIGIN, OWN_COM
from eqcheck.models.mjcf import build_model, load_arm
from eqcheck.models.scenario import load_scenario, pose_scenario
from eqcheck.report.tables import load_lines
from eqcheck.sim.check import analytic_only
from test_urdf import pinocchio_torques

# a CAD arm (mm, g, deg): L1 (joint j1) with M2 welded to it; L2 on a slider j2; L3 on j3
CAD = """
name = "cad1"
ground = "base"
gravity = [0, 0, -9.81]
[units]
length = "mm"
mass = "g"
angle = "deg"
[[part]]
name = "base"
mass = 5000
inertia = [1e7, 1e7, 1e7]
[[part]]
name = "L1"
mass = 2000
com = [200, 10, 5]
inertia = [2e6, 3e7, 3e7]
products = [1e5, -2e5, 3e5]
[[part]]
name = "M2"
mass = 300
com = [0, 0, 5]
inertia = [3e4, 3e4, 2e4]
[[part]]
name = "L2"
mass = 1000
com = [150, -5, 0]
inertia = [1e6, 8e6, 8e6]
[[part]]
name = "L3"
mass = 500
com = [0, 80, 10]
inertia = [1e6, 2e5, 1e6]
[[part]]
name = "ref"
mass = 0
inertia = [0, 0, 0]
[[joint]]
name = "j1"
type = "revolute"
parent = "base"
child = "L1"
translation = [0, 0, 100]
rotation = { axis = [1, 0, 0], angle = 90 }
axis = [0, 0, 1]
anchor = [10, 0, 0]
[[weld]]
parent = "L1"
child = "M2"
translation = [400, 0, 0]
rotation = { axis = [0, 0, 1], angle = 30 }
[[weld]]
parent = "M2"
child = "ref"
translation = [30, 0, 0]
[[joint]]
name = "j2"
type = "prismatic"
parent = "M2"
child = "L2"
translation = [20, 0, 0]
axis = [1, 1, 0]
lower = -100
upper = 100
[[joint]]
name = "j3"
type = "revolute"
parent = "L2"
child = "L3"
translation = [300, 0, 0]
rotation = { axis = [1, 1, 1], angle = 40 }
axis = [0, 1, 0]
anchor = [0, 0, 15]
"""
Q = [30, 20, -45]  # deg, mm, deg
# M2's centre of mass in L1's (its body's) frame, by hand from the file: translation (400, 0, 0) mm, then
# Rz(30 deg) applied to M2's com (0, 0, 5) mm, which lies on the rotation axis: (400, 0, 5) mm
M2_COM_IN_L1 = np.array([0.400, 0.0, 0.005])
L1_COM_IN_L1 = np.array([0.200, 0.010, 0.005])  # L1's own (its frame is the body frame)


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def mujoco_load_torques(arm, q, body: str, point_body, force) -> np.ndarray:
    """-J^T F (model joint order) from MuJoCo's point Jacobian of the built model at ``point_body`` (m, body
    frame of ``body``), force F (N, world): the torques that hold that load alone."""
    model = build_model(arm)
    data = mujoco.MjData(model)
    for name, x in zip(arm.joint_names, q):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = x
    mujoco.mj_fwdPosition(model, data)  # kinematics and cdof, which mj_jac uses
    bid = model.body(body).id
    p = data.xpos[bid] + data.xmat[bid].reshape(3, 3) @ np.asarray(point_body, float)
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jacp, None, p, bid)
    tau = -jacp.T @ np.asarray(force, float)
    return np.array([tau[model.jnt_dofadr[model.joint(n).id]] for n in arm.joint_names])


def tau_of(sc) -> np.ndarray:
    return np.asarray(analytic_only(sc)[0].tau_eq)


def test_cad_part_com_is_the_parts_own_not_the_bodys(tmp_path):
    model = write(tmp_path, "cad1.toml", CAD)
    arm = load_arm(model)
    assert arm.body_index("L1") == arm.locate("M2")[0]  # M2 is welded into body L1
    force = (0.0, 0.0, -10.0)
    base = pose_scenario(model, q=Q)
    q = base.cases[0].q
    for part, own in (("M2", M2_COM_IN_L1), ("L1", L1_COM_IN_L1)):
        com = arm.default_point(part)
        assert com.of == OWN_COM and arm.bodies[com.body].name == "L1"
        np.testing.assert_allclose(com.point, own, rtol=0, atol=1e-15)
        loaded = pose_scenario(model, q=Q, loads=[(part, None, force, (0, 0, 0))])
        expected = mujoco_load_torques(arm, q, "L1", own, force)
        got = tau_of(loaded) - tau_of(base)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
        # negative control: the body's combined centre of mass (the old reading) is another load
        combined = mujoco_load_torques(arm, q, "L1", arm.bodies[com.body].com, force)
        assert np.max(np.abs(combined - expected)) > 0.1 * np.max(np.abs(expected))
    # a com off the weld's rotation axis is turned with the part: M2's (10, 0, 5) mm, turned 30 deg about z
    off = load_arm(write(tmp_path, "off.toml", CAD.replace("com = [0, 0, 5]", "com = [10, 0, 5]")))
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    np.testing.assert_allclose(off.default_point("M2").point, (0.400 + 0.010 * c, 0.010 * s, 0.005), rtol=0,
                               atol=1e-15)
    # the QA figure: j1 = 13.74 N*m at M2's own centre of mass (12.19 at the combined one)
    loaded = pose_scenario(model, q=Q, loads=[("M2", None, force, (0, 0, 0))])
    assert tau_of(loaded)[0] == pytest.approx(tau_of(pose_scenario(model, q=Q, loads=[
        ("M2", (0, 0, 5), force, (0, 0, 0))]))[0], rel=1e-14)


def test_scenario_default_point_and_payload_are_the_parts_own_com(tmp_path):
    write(tmp_path, "cad1.toml", CAD)
    sc = write(tmp_path, "sc.toml", """
        model = "cad1.toml"
        [units]
        length = "mm"
        angle = "deg"
        [[case]]
        name = "default"
        q = [30, 20, -45]
        [[case.load]]
        body = "M2"
        force = [0, 0, -10]
        [[case.payload]]
        body = "M2"
        mass = 1
        [[case]]
        name = "explicit"
        q = [30, 20, -45]
        [[case.load]]
        body = "M2"
        point = [0, 0, 5]
        force = [0, 0, -10]
        [[case.payload]]
        body = "M2"
        point = [0, 0, 5]
        mass = 1
        """)
    scenario = load_scenario(sc)
    default, explicit = analytic_only(scenario)
    np.testing.assert_array_equal(default.tau_eq, explicit.tau_eq)
    for ld in default.loads:
        np.testing.assert_allclose(ld.point, M2_COM_IN_L1, rtol=0, atol=1e-15)
    # the table and the JSON say which centre of mass
    lines = load_lines(scenario, default)
    assert all("M2" in s and "its own centre of mass" in s and "body L1" in s for s in lines), lines
    js = default.to_json(simulation=False)["loads"]
    assert [(d["on"], d["body"], d["at"]) for d in js] == [("M2", "L1", OWN_COM)] * 2
    assert [d["at"] for d in explicit.to_json(simulation=False)["loads"]] == ["point", "point"]


def test_massless_part_has_no_com_its_origin_and_a_massless_body_root_has_the_bodys(tmp_path):
    model = write(tmp_path, "cad1.toml", CAD)
    arm = load_arm(model)
    at = arm.default_point("ref")  # ref: massless, welded 30 mm along M2's x (M2 at 400 mm, turned 30 deg)
    assert at.of == FRAME_ORIGIN and arm.bodies[at.body].name == "L1"
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    np.testing.assert_allclose(at.point, (0.400 + 0.030 * c, 0.030 * s, 0.0), rtol=0, atol=1e-15)
    default = pose_scenario(model, q=Q, loads=[("ref", None, (0, 0, -1), (0, 0, 0))])
    origin = pose_scenario(model, q=Q, loads=[("ref", (0, 0, 0), (0, 0, -1), (0, 0, 0))])
    np.testing.assert_array_equal(tau_of(default), tau_of(origin))
    (r,) = analytic_only(default)
    assert "its origin" in load_lines(default, r)[0] and r.to_json(simulation=False)["loads"][0]["at"] == FRAME_ORIGIN
    # a body whose own (first) part is massless: the combined centre of mass of the body
    text = CAD.replace('child = "L1"\ntranslation = [0, 0, 100]', 'child = "hub"\ntranslation = [0, 0, 100]')
    text = text.replace('[[weld]]\nparent = "L1"\nchild = "M2"', '[[weld]]\nparent = "hub"\nchild = "L1"\n'
                                                                 '[[weld]]\nparent = "L1"\nchild = "M2"')
    text += '[[part]]\nname = "hub"\nmass = 0\ninertia = [0, 0, 0]\n'
    arm = load_arm(write(tmp_path, "hub.toml", text))
    com = arm.default_point("hub")
    assert com.of == BODY_COM and arm.bodies[com.body].name == "hub"
    np.testing.assert_allclose(com.point, arm.bodies[com.body].com, rtol=0, atol=0)
    assert arm.default_point("M2").of == OWN_COM


def test_cli_load_com_on_a_part(tmp_path, capsys):
    model = write(tmp_path, "cad1.toml", CAD)
    args = ["torques", str(model), "--q", "30,20,-45", "--json"]
    assert main(args + ["--load", "M2:com:0,0,-10"]) == 0
    com = json.loads(capsys.readouterr().out)["cases"][0]
    assert main(args + ["--load", "M2:0,0,5:0,0,-10"]) == 0
    point = json.loads(capsys.readouterr().out)["cases"][0]
    assert com["tau_eq"] == pytest.approx(point["tau_eq"], rel=1e-14)
    assert com["tau_eq"][0] == pytest.approx(13.7399, rel=1e-4)  # N*m in the JSON (SI): not 12.19
    assert com["loads"][0]["at"] == OWN_COM and point["loads"][0]["at"] == "point"
    assert main(["torques", str(model), "--q", "30,20,-45", "--payload", "M2:2"]) == 0
    assert "payload 2 kg on M2 at its own centre of mass (not body L1's" in capsys.readouterr().out


URDF = """<?xml version="1.0"?>
<robot name="arm3p">
  <link name="base_link"/>
  <link name="l1">
    <inertial><origin xyz="0.2 0.01 0.0" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0.001" ixz="0.0" iyy="0.02" iyz="0.0005" izz="0.025"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0.15 0 0.02" rpy="0 0 0.5"/><mass value="1.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.012"/></inertial>
  </link>
  <link name="l3">
    <inertial><origin xyz="0.05 0.0 0.01" rpy="0.3 0 0"/><mass value="0.8"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0001" iyy="0.003" iyz="0" izz="0.004"/></inertial>
  </link>
  <link name="tool">
    <inertial><origin xyz="0.0 0.02 0.03" rpy="0 0 0"/><mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="flange"/>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="1"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.4 0 0" rpy="0 0.3 0.2"/>
    <axis xyz="1 0 0"/><limit lower="-0.2" upper="0.3" effort="200" velocity="1"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0.01 0" rpy="0.2 -0.1 0.4"/>
    <axis xyz="0 0.6 0.8"/><limit lower="-3" upper="3" effort="50" velocity="1"/>
  </joint>
  <joint name="jt" type="fixed">
    <parent link="l3"/><child link="tool"/>
    <origin xyz="0.1 0 0" rpy="0.5 0.4 0.3"/>
  </joint>
  <joint name="jf" type="fixed">
    <parent link="tool"/><child link="flange"/>
    <origin xyz="0 0 0.05"/>
  </joint>
</robot>
"""


def test_urdf_fixed_link_com_is_the_links_own_pinocchio(tmp_path):
    pytest.importorskip("pinocchio")
    path = write(tmp_path, "arm3p.urdf", URDF)
    arm = load_arm(path)
    q = [0.3, 0.1, -0.7]
    force, moment = (1.0, -2.0, -10.0), (0.0, 0.0, 0.0)
    # the <inertial> origins of tool and l3, in their own link frames, as the URDF states them
    for link, own in (("tool", (0.0, 0.02, 0.03)), ("l3", (0.05, 0.0, 0.01))):
        assert arm.default_point(link).of == OWN_COM
        sc = pose_scenario(path, q=q, loads=[(link, None, force, moment)], payloads=[(link, None, 2.0)])
        tau = tau_of(sc)
        weight = tuple(2.0 * g for g in arm.gravity)
        pin_tau = pinocchio_torques(path, arm, q, [(link, own, force, moment), (link, own, weight, moment)])
        np.testing.assert_allclose(tau, pin_tau, rtol=1e-10, atol=1e-10 * np.max(np.abs(pin_tau)))
        # negative control: at the combined body's centre of mass (l3 + tool) Pinocchio says otherwise
        b = arm.bodies[arm.default_point(link).body]
        wrong = pinocchio_torques(path, arm, q, [(b.name, b.com, force, moment), (b.name, b.com, weight, moment)])
        assert np.max(np.abs(wrong - pin_tau)) > 1e-2 * np.max(np.abs(pin_tau))
    # a massless link (a tool flange) has no centre of mass: a payload on it hangs at its origin
    assert arm.default_point("flange").of == FRAME_ORIGIN
    sc = pose_scenario(path, q=q, payloads=[("flange", None, 1.0)])
    weight = tuple(1.0 * g for g in arm.gravity)
    np.testing.assert_allclose(tau_of(sc), pinocchio_torques(path, arm, q, [("flange", (0, 0, 0), weight, moment)]),
                               rtol=1e-10)


MJCF = """
<mujoco>
  <worldbody>
    <body name="upper" pos="0 0 1">
      <joint name="h" type="hinge" axis="0 1 0"/>
      <inertial pos="0.2 0 0.05" mass="1.5" diaginertia="0.01 0.02 0.02"/>
      <site name="tip" pos="0.5 0 0"/>
      <body name="clamp" pos="0.5 0 0">
        <inertial pos="0.03 0 0" mass="0.4" diaginertia="0.001 0.001 0.001"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_mjcf_body_has_its_own_com_and_a_site_its_origin(tmp_path):
    path = write(tmp_path, "m.xml", MJCF)
    arm = load_arm(path)
    com = arm.default_point("upper")
    assert com.of == BODY_COM and com.point == pytest.approx((0.2, 0.0, 0.05), abs=1e-15)
    # a site has no mass: a load on it acts at the site, m g x with x = 0.5 cos q (closed form)
    assert arm.default_point("tip").of == FRAME_ORIGIN
    sc = pose_scenario(path, q=[0.4], gravity=False, loads=[("tip", None, (0, 0, -10.0), (0, 0, 0))])
    assert tau_of(sc)[0] == pytest.approx(-10.0 * 0.5 * math.cos(0.4), rel=1e-12)
    # a weight at the body's centre of mass: m g x (closed form), the hinge about y at the body origin
    sc = pose_scenario(path, q=[0.4], gravity=False, loads=[("clamp", None, (0, 0, -10.0), (0, 0, 0))])
    x = 0.5 * math.cos(0.4) + 0.03 * math.cos(0.4)  # clamp's com, 0.53 m along the rotated x axis
    assert tau_of(sc)[0] == pytest.approx(-10.0 * x, rel=1e-12)  # holds -F x about +y: tau = -(r x F)_y
    assert tau_of(sc)[0] != pytest.approx(-10.0 * 0.5 * math.cos(0.4), rel=1e-3)  # negative control: its origin


WRIST = """<?xml version="1.0"?>
<robot name="wrist">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.2 0 0"/><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial></link>
  <link name="w1"/>
  <link name="w1_mark"/>
  <link name="w2"><inertial><origin xyz="0.05 0.01 0"/><mass value="0.5"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial></link>
  <link name="tcp"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="w1"/><origin xyz="0.4 0 0" rpy="0 0 0.3"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="jm" type="fixed"><parent link="w1"/><child link="w1_mark"/><origin xyz="0.01 0 0"/></joint>
  <joint name="j3" type="revolute"><parent link="w1"/><child link="w2"/><origin xyz="0.02 0 0.01" rpy="0.2 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="jt" type="fixed"><parent link="w2"/><child link="tcp"/><origin xyz="0.1 0 0"/></joint>
</robot>
"""


def test_load_on_a_merged_massless_moving_link_says_why_it_cannot(tmp_path, capsys):
    """w1 is massless between j2 and j3: simulated as j2 of w2's body, so its points move with j3 in that body;
    a load on it is refused with the reason (one line, exit 2), a load on w2 or tcp agrees with Pinocchio."""
    pytest.importorskip("pinocchio")
    path = write(tmp_path, "wrist.urdf", WRIST)
    q = "0.4,0.7,-0.5"
    for name, extra in (("w1", ""), ("w1_mark", "a frame fixed to link 'w1'")):
        code = main(["torques", str(path), "--q", q, "--load", f"{name}:0,0,0:1,0,0"])
        err = capsys.readouterr().err
        assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
        assert f"'{name}' cannot carry loads" in err and "merged into 'w2'" in err and "'j2'" in err
        assert "unknown" not in err and extra in err
    arm = load_arm(path)
    qv = [0.4, 0.7, -0.5]
    for link, p in (("tcp", (0.0, 0.01, 0.02)), ("w2", (0.1, 0.0, 0.0))):  # negative control: these can
        sc = pose_scenario(path, q=qv, loads=[(link, p, (1.0, 0.0, -2.0), (0.0, 0.3, 0.0))])
        np.testing.assert_allclose(tau_of(sc), pinocchio_torques(path, arm, qv, [
            (link, p, (1.0, 0.0, -2.0), (0.0, 0.3, 0.0))]), rtol=1e-10, atol=1e-12)


def test_sweep_load_and_payload_com_on_a_part(tmp_path, capsys):
    """The sweep resolves 'com' and a payload without a point the same way (its JSON says which)."""
    model = write(tmp_path, "cad1.toml", CAD)
    code = main(["sweep", str(model), "--grid", "j1=30:30:1", "--payload", "M2:1", "--load", "M2:com:0,0,-10",
                 "--load", "L2:0,0,-1@0,0,0", "--verify", "0", "--json", "-o", str(tmp_path / "out")])
    out = json.loads(capsys.readouterr().out)
    assert code in (0, 1)
    assert out["payload"]["point"] == pytest.approx(list(M2_COM_IN_L1), abs=1e-15) and out["payload"]["at"] == OWN_COM
    assert [ld["at"] for ld in out["loads"]] == [OWN_COM, "point"]


def test_a_chain_of_merged_massless_links_points_to_a_link_that_can_carry_loads(tmp_path):
    text = WRIST.replace('<link name="w1"/>', '<link name="w0"/><link name="w1"/>').replace(
        '<joint name="j2" type="revolute"><parent link="l1"/><child link="w1"/>',
        '<joint name="j2a" type="revolute"><parent link="l1"/><child link="w0"/><origin xyz="0.4 0 0"/>'
        '<axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="10" velocity="1"/></joint>'
        '<joint name="j2" type="revolute"><parent link="w0"/><child link="w1"/>')
    arm = load_arm(write(tmp_path, "wrist2.urdf", text))
    assert [j.name for j in arm.bodies[arm.body_index("w2")].joints] == ["j2a", "j2", "j3"]
    for name, joint in (("w0", "j2a"), ("w1", "j2")):
        with pytest.raises(ValueError) as e:
            arm.locate(name)
        assert f"its joint '{joint}'" in str(e.value) and "load 'w2' or 'l1' instead" in str(e.value)
