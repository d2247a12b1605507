"""URDF links without mass (no <inertial>, or mass 0), as published URDFs have them: a fixed `base_link` or
`world`, tool and camera frames on fixed joints (they add nothing), and massless links between two joints (a
wrist's intermediate links: merged into the one link they move, the joint becoming that body's first joint).
Checked against Pinocchio built from the same URDF (which keeps the massless links as they are), MuJoCo's inverse
dynamics of the simulated model, and the check itself (exact torques pass, +1 % fails); what is not well-posed
(a moving link that carries no mass, a massless link moving two links, joints that move the body the same way)
is one line naming the link.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import load_arm, write_mjcf
from eqcheck.models.scenario import load_scenario
from eqcheck.models.urdf import read_urdf
from eqcheck.sim.check import analytic_only, check_scenario
from test_urdf import pinocchio_torques, random_poses, scenario_text, write

INERTIA = 'ixx="{a}" ixy="0.0001" ixz="-0.0002" iyy="{b}" iyz="0.0003" izz="{c}"'


def inertial(mass, xyz, rpy="0.1 0.2 0.3", a=0.01, b=0.012, c=0.015):
    return (f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{mass}"/>'
            f'<inertia {INERTIA.format(a=a * mass, b=b * mass, c=c * mass)}/></inertial>')


# base_link without <inertial> (the root) -> l1 -> l2 -> w1 (massless) -> w2 (massless, with a massless camera
# frame on a fixed joint) -> hand -> tool (massless, fixed): a spherical wrist whose two intermediate links have
# no mass, skew axes and offsets everywhere.
WRIST = f"""
<robot name="wrist">
  <link name="base_link"/>
  <link name="l1">{inertial(4.0, "0.01 0.02 0.15")}</link>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="200" velocity="2"/></joint>
  <link name="l2">{inertial(3.0, "0.2 0.01 0.02", "0.3 -0.1 0.2")}</link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.05 0.3" rpy="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="200" velocity="2"/></joint>
  <link name="w1"/>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="w1"/>
    <origin xyz="0.4 0.01 0" rpy="0.2 0.3 -0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <link name="w2"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <joint name="j4" type="revolute"><parent link="w1"/><child link="w2"/>
    <origin xyz="0.02 -0.01 0.06" rpy="-0.4 0.1 0.3"/><axis xyz="0 1 0.1"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <link name="camera"/>
  <joint name="cam" type="fixed"><parent link="w2"/><child link="camera"/><origin xyz="0 0.03 0"/></joint>
  <link name="hand">{inertial(1.2, "0.03 0.01 0.05", "0.5 0.1 -0.2")}</link>
  <joint name="j5" type="revolute"><parent link="w2"/><child link="hand"/>
    <origin xyz="0.01 0.02 0.04" rpy="0.3 -0.2 0.6"/><axis xyz="1 0.2 -0.1"/>
    <limit lower="-3" upper="3" effort="20" velocity="2"/></joint>
  <link name="tool"/>
  <joint name="tool_mount" type="fixed"><parent link="hand"/><child link="tool"/>
    <origin xyz="0.1 0 0.02" rpy="0 0.5 0"/></joint>
</robot>
"""
JOINTS = ("j1", "j2", "j3", "j4", "j5")
LOADS = """
[[case.load]]
body = "tool"
point = [0.02, 0.01, 0.03]
force = [3, -2, -10]
moment = [0, 0.5, 0.2]
[[case.load]]
body = "l2"
point = [0.3, 0, 0]
force = [0, 1, -4]
"""
PIN_LOADS = [("tool", (0.02, 0.01, 0.03), (3, -2, -10), (0, 0.5, 0.2)), ("l2", (0.3, 0, 0), (0, 1, -4), (0, 0, 0))]

# a one-joint arm on an inertia-less base, three ways: the root itself, under a `world` link, a zero-mass inertial
ONE = """
<robot name="one">
  {head}
  <link name="l1"><inertial><origin xyz="0.2 0 0.01"/><mass value="1.5"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
</robot>
"""
BASES = {
    "root base_link": '<link name="base_link"/>',
    "world, fixed base_link": '<link name="world"/><link name="base_link"/><joint name="mount" type="fixed">'
                              '<parent link="world"/><child link="base_link"/><origin xyz="0.1 0 0.2"/></joint>',
    "zero-mass inertial": '<link name="base_link"><inertial><origin xyz="0.1 0 0"/><mass value="0"/></inertial>'
                          '</link>',
}


@pytest.mark.parametrize("base", BASES)
def test_an_inertia_less_base_link_adds_nothing(tmp_path, base):
    """It used to give MuJoCo's traceback "inertia must have positive eigenvalues" (the zero tensor as
    fullinertia). Exact torques pass, +1 % fails; the written MJCF loads in plain MuJoCo."""
    path = write(tmp_path, "one.urdf", ONE.format(head=BASES[base]))
    arm = read_urdf(path)
    assert next(b for b in arm.bodies if b.name == "base_link").mass == 0.0
    q = 0.7
    sc = write(tmp_path, "s.toml", scenario_text("one.urdf", [[q]]))
    (r,) = analytic_only(load_scenario(sc))
    # closed form: 1.5 kg, centre of mass 0.2 m out along x and 0.01 m up, rotating about y
    want = -1.5 * 9.81 * (0.2 * math.cos(q) + 0.01 * math.sin(q))
    assert float(r.tau_eq[0]) == pytest.approx(want, rel=1e-12)
    write(tmp_path, "s.toml", scenario_text("one.urdf", [[q]], claimed=[[1.01 * want]]))
    (r,) = check_scenario(load_scenario(sc))
    assert r.passed and r.mujoco_difference < 1e-12, r.analytic.verdict.reasons
    assert not r.claimed.passed
    m = mujoco.MjModel.from_xml_path(str(write_mjcf(arm, tmp_path / "one.xml")))
    assert m.body("base_link").mass[0] == 0.0 and m.nv == 1
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "run", str(path), "--q", str(q), "--no-log"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr


def _pinocchio_M(path: Path, arm, q):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    qp = pin.neutral(model)
    for name, x in zip(arm.joint_names, q):
        qp[model.joints[model.getJointId(name)].idx_q] = x
    M = pin.crba(model, data, qp)
    M = np.triu(M) + np.triu(M, 1).T
    idx = [model.joints[model.getJointId(n)].idx_v for n in arm.joint_names]
    return M[np.ix_(idx, idx)]


def test_massless_wrist_links_merged_agree_with_pinocchio(tmp_path):
    """Statics and the joint-space inertia of the merged model equal Pinocchio's of the URDF as written (massless
    links kept), at random poses with loads on a massless tool frame; MuJoCo's inverse dynamics agrees."""
    pytest.importorskip("pinocchio")
    path = write(tmp_path, "wrist.urdf", WRIST)
    arm = load_arm(path)
    assert arm.joint_names == JOINTS
    assert [b.name for b in arm.bodies] == ["base_link", "l1", "l2", "hand"]
    hand = arm.bodies[-1]
    assert [j.name for j in hand.joints] == ["j3", "j4", "j5"], "w1's and w2's joints are the hand body's first"
    assert any("'w1'" in n and "'hand'" in n for n in arm.notes)
    assert any("'camera'" in n for n in arm.notes), "the frames that are gone are named"
    sc = write(tmp_path, "s.toml", scenario_text("wrist.urdf", random_poses(arm, 6, seed=4), loads=LOADS))
    for r in analytic_only(load_scenario(sc)):
        scale = np.asarray(r.tau_scale)
        assert r.mujoco_difference < 1e-9
        pin = pinocchio_torques(path, arm, r.case.q, PIN_LOADS)
        assert np.all(np.abs(pin - np.asarray(r.tau_eq)) <= 1e-9 * scale), (pin, r.tau_eq)
        M = _pinocchio_M(path, arm, r.case.q)
        np.testing.assert_allclose(r.M, M, rtol=1e-9, atol=1e-12 * np.max(np.abs(M)))


def test_massless_wrist_exact_holds_one_percent_fails(tmp_path):
    path = write(tmp_path, "wrist.urdf", WRIST)
    arm = load_arm(path)
    poses = random_poses(arm, 2, seed=8)
    sc = write(tmp_path, "s.toml", scenario_text("wrist.urdf", poses, loads=LOADS))
    exact = [np.asarray(r.tau_eq) for r in analytic_only(load_scenario(sc))]
    write(tmp_path, "s.toml", scenario_text("wrist.urdf", poses, claimed=[1.01 * t for t in exact], loads=LOADS))
    for r in check_scenario(load_scenario(sc)):
        assert r.passed, r.analytic.verdict.reasons
        assert not r.claimed.passed


def _wrist(edit) -> str:
    text = textwrap.dedent(WRIST)
    out = edit(text)
    assert out != text, "the edit applies"
    return out


REFUSED = [
    ("moves nothing with mass", lambda t: t.replace(inertial(1.2, "0.03 0.01 0.05", "0.5 0.1 -0.2"), ""),
     "link 'w1'", "has no mass, nor has any link it carries"),
    ("a massless leaf on a joint", lambda t: t.replace('type="fixed"><parent link="hand"/>',
                                                       'type="revolute"><parent link="hand"/>'),
     "link 'tool'", "has no mass, nor has any link it carries"),
    ("moves two links", lambda t: t.replace("</robot>", f'<link name="side">{inertial(0.5, "0.1 0 0")}</link>'
                                            '<joint name="j6" type="revolute"><parent link="w1"/><child link="side"/>'
                                            '<axis xyz="1 0 0"/></joint></robot>'),
     "link 'w1'", "moves 2 links"),
    ("collinear axes", lambda t: t.replace('<origin xyz="0.02 -0.01 0.06" rpy="-0.4 0.1 0.3"/><axis xyz="0 1 0.1"/>\n',
                                           '<origin xyz="0 0 0.06"/><axis xyz="0 0 1"/>'),
     "link 'w1'", "dependent directions"),
]


@pytest.mark.parametrize("label, edit, field, message", REFUSED, ids=[x[0] for x in REFUSED])
def test_what_is_not_well_posed_is_one_line_naming_the_link(tmp_path, label, edit, field, message):
    path = write(tmp_path, "bad.urdf", _wrist(edit))
    with pytest.raises(InputError) as e:
        read_urdf(path)
    assert e.value.field == field and message in e.value.message, str(e.value)
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "build", str(path), "-o", str(tmp_path / "x.xml")],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and message in res.stderr


def test_parallel_offset_axes_are_independent(tmp_path):
    """Negative control of the collinear refusal: the same axis direction 2 cm off the line moves the hand
    differently (M positive definite), so it is accepted and agrees with Pinocchio."""
    pytest.importorskip("pinocchio")
    path = write(tmp_path, "par.urdf", _wrist(lambda t: t.replace(
        '<origin xyz="0.02 -0.01 0.06" rpy="-0.4 0.1 0.3"/><axis xyz="0 1 0.1"/>\n',
        '<origin xyz="0.02 0 0.06"/><axis xyz="0 0 1"/>')))
    arm = read_urdf(path)
    q = random_poses(arm, 1, seed=2)[0]
    sc = write(tmp_path, "s.toml", scenario_text("par.urdf", [q], loads=LOADS))
    (r,) = analytic_only(load_scenario(sc))
    assert np.linalg.eigvalsh(np.asarray(r.M))[0] > 0
    pin = pinocchio_torques(path, arm, q, PIN_LOADS)
    assert np.all(np.abs(pin - np.asarray(r.tau_eq)) <= 1e-9 * np.asarray(r.tau_scale))


# two massless links between l1 and the hand, axes x, y, x through one point: at q4 = 0 joints j3 and j5 are
# collinear (a gimbal lock), and q = 0 is such a pose too
GIMBAL = """
<robot name="g">
  <link name="base_link"/>
  <link name="l1"><inertial><origin xyz="0.2 0 0"/><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="l1"/><axis xyz="0 1 0"/></joint>
  <link name="w1"/>
  <joint name="j3" type="revolute"><parent link="l1"/><child link="w1"/><origin xyz="0.4 0 0"/><axis xyz="1 0 0"/></joint>
  <link name="w2"/>
  <joint name="j4" type="revolute"><parent link="w1"/><child link="w2"/><axis xyz="0 1 0"/></joint>
  <link name="hand"><inertial><origin xyz="0.05 0.01 0.02"/><mass value="0.5"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0025"/></inertial></link>
  <joint name="j5" type="revolute"><parent link="w2"/><child link="hand"/><axis xyz="1 0 0"/></joint>
</robot>
"""


@pytest.mark.parametrize("command", ["run", "torques"])
def test_a_pose_where_the_merged_joints_align_is_one_line(tmp_path, command):
    """At the gimbal lock the joint-space inertia is singular (j3 + j5 together move no mass): one line naming the
    case and the joints, exit 2, nothing else on stderr, no MUJOCO_LOG.TXT (it was a LinAlgError traceback);
    negative control: 0.4 rad away the same arm is checked and passes, MuJoCo's warning at q = 0 in the notes."""
    path = write(tmp_path, "g.urdf", GIMBAL)
    cmd = [sys.executable, "-P", "-m", "eqcheck", command, str(path), "--q"]
    res = subprocess.run(cmd + ["0.3,0.2,0,0.5"] + (["--no-log"] if command == "run" else []),
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "singular at this pose" in res.stderr and "['j3', 'j5']" in res.stderr and "g-pose" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.urdf"]
    res = subprocess.run(cmd + ["0.3,0.2,0.4,0.5"] + (["--no-log"] if command == "run" else []),
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0 and res.stderr == "", res.stderr
    assert "zero pose q = 0" in res.stdout and (command == "torques" or "PASS" in res.stdout)
