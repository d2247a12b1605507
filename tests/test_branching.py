"""Branching trees: the arm description and MuJoCo are matched by NAME, never by position.

MuJoCo compiles bodies depth-first; an `ArmModel` may list them in any topological
order (breadth-first here). A tree base -> L1 -> {L2 -> L4, L3 (prismatic) -> L5}
with loads on every branch: exact torques hold, MuJoCo's inverse dynamics agrees to
round-off, a 1 % error fails. The same for the CAD file format, for the MJCF the
project writes of it, for a user's MJCF (unnamed body, prismatic joint in a branch)
and for random trees whose body order is arbitrary.
"""

from __future__ import annotations

import dataclasses
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from chains import make_case
from eqcheck.models.arm import PRISMATIC, REVOLUTE, ArmModel, Body, Joint
from eqcheck.models.mjcf import load_arm, write_mjcf
from eqcheck.models.scenario import CaseSpec, LoadSpec, load_scenario
from eqcheck.sim.check import check_scenario, prepare_cases, run_prepared
from eqcheck.sim.model import name_map, prepare

I = ((0.01, 0.0, 0.0), (0.0, 0.02, 0.0), (0.0, 0.0, 0.015))


def body(name, parent, pos, joint=None, mass=1.0, com=(0.1, 0.0, 0.02)):
    return Body(name=name, parent=parent, pos=pos, quat=(1.0, 0.0, 0.0, 0.0), mass=mass, com=com, inertia=I,
                joints=() if joint is None else (joint,))


def bfs_tree() -> ArmModel:
    """base -> L1 -> {L2 -> L4, L3 (slides along z) -> L5}, listed breadth-first (MuJoCo: depth-first)."""
    y, z = (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
    return ArmModel(name="tree", gravity=(0.0, 0.0, -9.81), bodies=(
        body("base", -1, (0.0, 0.0, 0.0), mass=2.0, com=(0.0, 0.0, 0.0)),
        body("L1", 0, (0.0, 0.0, 0.1), Joint("j1", REVOLUTE, z)),
        body("L2", 1, (0.3, 0.1, 0.0), Joint("j2", REVOLUTE, y)),
        body("L3", 1, (0.0, -0.1, 0.2), Joint("s3", PRISMATIC, (0.0, 0.6, 0.8))),
        body("L4", 2, (0.4, 0.0, 0.0), Joint("j4", REVOLUTE, (1.0, 0.0, 0.0), anchor=(0.0, 0.0, 0.05))),
        body("L5", 3, (0.0, 0.0, 0.3), Joint("j5", REVOLUTE, y), mass=0.5),
    ))


LOADS = (
    LoadSpec("L2", (0.2, 0.0, 0.0), (0.0, 3.0, -5.0), (0.0, 0.0, 0.0)),
    LoadSpec("L3", (0.0, 0.05, 0.1), (2.0, 0.0, -1.0), (0.1, 0.0, 0.3)),
    LoadSpec("L4", (0.15, 0.02, 0.0), (0.0, 0.0, -4.0), (0.0, 0.2, 0.0)),
    LoadSpec("L5", None, (1.0, -1.0, 0.0), (0.0, 0.0, 0.0)),
)
POSES = ((0.3, -0.7, 0.05, 1.1, 0.4), (-1.2, 0.5, -0.1, -0.6, 2.0))


def cases(model_path, poses=POSES, loads=LOADS, claimed=None):
    return [CaseSpec(name=f"c{k}", model_path=Path(model_path), q=tuple(q), gravity=True, loads=loads,
                     tau_claimed=None if claimed is None else tuple(claimed[k]), duration=1.0, timestep=0.001,
                     tolerance=1e-6) for k, q in enumerate(poses)]


def assert_holds_and_one_percent_fails(arm, cm, specs):
    items = prepare_cases(specs, arm, cm)
    claimed = [tuple(1.01 * it.tau_eq) for it in items]
    specs = [dataclasses.replace(c, tau_claimed=t) for c, t in zip(specs, claimed)]
    results = run_prepared(prepare_cases(specs, arm, cm))
    for r in results:
        assert r.mujoco_difference < 1e-9, (r.case.name, r.tau_eq, r.tau_mujoco)
        np.testing.assert_allclose(r.tau_recursive, r.tau_eq, rtol=1e-10, atol=1e-12)
        assert r.passed, (r.case.name, r.analytic.verdict.reasons)
        assert not r.claimed.passed, (r.case.name, r.claimed.verdict)
        assert max(abs(x) for x in r.tau_eq) > 1.0  # the loads and gravity matter
    return results


def test_name_map_is_not_positional_for_a_breadth_first_tree():
    arm = bfs_tree()
    cm = prepare(arm)
    m, names = cm.model, cm.names
    # MuJoCo's order is depth-first: L4 (joint j4) comes before L3 (s3)
    assert [m.body(i).name for i in range(m.nbody)] == ["world", "base", "L1", "L2", "L4", "L3", "L5"]
    assert list(names.body_id) == [1, 2, 3, 5, 4, 6]
    assert list(names.qpos_adr) == [0, 1, 3, 2, 4]
    for j, jid in zip(arm.joints, names.joint_id):
        assert m.joint(int(jid)).name == j.name
    q = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    qpos = names.qpos(q)
    for j, x in zip(arm.joints, q):
        assert qpos[m.joint(j.name).qposadr[0]] == x
    np.testing.assert_array_equal(names.joint_q(qpos), q)
    np.testing.assert_array_equal(names.qpos(np.stack([q, 2 * q]))[1], names.qpos(2 * q))
    # actuators drive the joint of their name
    for j, a in zip(arm.joints, cm.drive):
        assert m.joint(int(m.actuator_trnid[a, 0])).name == j.name


def test_breadth_first_tree_holds_agrees_with_mujoco_and_one_percent_fails():
    arm = bfs_tree()
    cm = prepare(arm)
    results = assert_holds_and_one_percent_fails(arm, cm, cases("tree"))
    r = results[0]
    # M in arm order: its (j, k) entry is MuJoCo's for the dofs of those names
    data = mujoco.MjData(cm.model)
    data.qpos[:] = cm.names.qpos(r.case.q)
    mujoco.mj_forward(cm.model, data)
    M = np.zeros((cm.model.nv, cm.model.nv))
    mujoco.mj_fullM(cm.model, data, M)
    for j, a in enumerate(arm.joint_names):
        for k, b in enumerate(arm.joint_names):
            assert r.M[j, k] == M[cm.model.joint(a).dofadr[0], cm.model.joint(b).dofadr[0]]
    # the logged bodies of the loads are the MuJoCo bodies of their names
    assert [cm.model.body(r.mujoco_bodies[ld.body]).name for ld in r.loads] == ["L2", "L3", "L4", "L5"]


def test_mismatched_model_is_refused_by_name():
    arm = bfs_tree()
    other = dataclasses.replace(arm, bodies=arm.bodies[:5] + (dataclasses.replace(arm.bodies[5], name="L6"),))
    with pytest.raises(ValueError, match="no body named 'L6'"):
        name_map(prepare(arm).model, other)
    flipped = dataclasses.replace(arm, bodies=arm.bodies[:3] + (
        dataclasses.replace(arm.bodies[3], joints=(Joint("s3", REVOLUTE, (0.0, 0.6, 0.8)),)),) + arm.bodies[4:])
    with pytest.raises(ValueError, match="joint 's3'"):
        name_map(prepare(arm).model, flipped)
    fewer = dataclasses.replace(arm, bodies=arm.bodies[:5])
    with pytest.raises(ValueError, match=r"degrees of freedom the arm description lacks: joints \['j5'\]"):
        name_map(prepare(arm).model, fewer)


CAD_TREE = """
name = "cadtree"
ground = "base"
gravity = [0, 0, -9.81]
[[part]]
name = "base"
mass = 2
inertia = [0.01, 0.02, 0.015]
{parts}
[[joint]]
name = "j1"
type = "revolute"
parent = "base"
child = "L1"
translation = [0, 0, 0.1]
axis = [0, 0, 1]
[[joint]]
name = "j2"
type = "revolute"
parent = "L1"
child = "L2"
translation = [0.3, 0.1, 0]
axis = [0, 1, 0]
[[joint]]
name = "s3"
type = "prismatic"
parent = "L1"
child = "L3"
translation = [0, -0.1, 0.2]
axis = [0, 0.6, 0.8]
[[joint]]
name = "j4"
type = "revolute"
parent = "L2"
child = "L4"
translation = [0.4, 0, 0]
axis = [1, 0, 0]
anchor = [0, 0, 0.05]
[[joint]]
name = "j5"
type = "revolute"
parent = "L3"
child = "L5"
translation = [0, 0, 0.3]
axis = [0, 1, 0]
[[weld]]
parent = "L4"
child = "tool"
translation = [0.2, 0, 0]
"""

POSES_BY_NAME = ({"j1": 0.3, "j2": -0.7, "s3": 0.05, "j4": 1.1, "j5": 0.4},
                 {"j1": -1.2, "j2": 0.5, "s3": -0.1, "j4": -0.6, "j5": 2.0})

LOAD_TEXT = """
[[case.load]]
body = "L2"
point = [0.2, 0, 0]
force = [0, 3, -5]
[[case.load]]
body = "L3"
point = [0, 0.05, 0.1]
force = [2, 0, -1]
moment = [0.1, 0, 0.3]
[[case.load]]
{tool}
force = [0, 0, -4]
[[case.load]]
body = "L5"
force = [1, -1, 0]
"""
ON_TOOL = 'body = "tool"\npoint = [0.05, 0.02, 0]'


def write_cad_tree(d: Path) -> Path:
    parts = "".join(f'[[part]]\nname = "{n}"\nmass = {m}\ncom = [0.1, 0, 0.02]\ninertia = [0.01, 0.02, 0.015]\n'
                    for n, m in (("L1", 1), ("L2", 1), ("L3", 1), ("L4", 1), ("L5", 0.5), ("tool", 0.3)))
    p = d / "tree.toml"
    p.write_text(CAD_TREE.format(parts=parts))
    return p


def check_file(d: Path, model: Path, joint_order, tool=ON_TOOL) -> list:
    """check_scenario of two poses with loads on every branch; exact torques hold, +1 % claimed fails."""
    arm = load_arm(model)
    assert tuple(arm.joint_names) == tuple(joint_order)

    def text(claimed=None):
        out = [f'model = "{model.name}"']
        for k, pose in enumerate(POSES_BY_NAME):
            out += ["[[case]]", f'name = "c{k}"', f"q = {[pose[n] for n in arm.joint_names]}"]
            if claimed is not None:
                out.append(f"tau_claimed = {claimed[k]}")
            out.append(LOAD_TEXT.format(tool=tool))
        return "\n".join(out) + "\n"

    sc_path = d / f"{model.stem}.scenario.toml"
    sc_path.write_text(text())
    first = check_scenario(load_scenario(sc_path))
    sc_path.write_text(text([[1.01 * t for t in r.tau_eq] for r in first]))
    results = check_scenario(load_scenario(sc_path))
    for r in results:
        assert r.mujoco_difference < 1e-9, (model.name, r.case.name, r.tau_eq, r.tau_mujoco)
        assert r.passed, (model.name, r.case.name, r.analytic.verdict.reasons)
        assert not r.claimed.passed, (model.name, r.case.name)
        assert max(abs(x) for x in r.tau_eq) > 1.0
    return results


def test_cad_tree_and_its_mjcf_hold_by_name(tmp_path):
    cad = write_cad_tree(tmp_path)
    # the CAD reader orders depth-first (MuJoCo's order); the check would be right in any order
    from_cad = check_file(tmp_path, cad, ("j1", "j2", "j4", "s3", "j5"))
    xml = write_mjcf(load_arm(cad), tmp_path / "tree.xml")
    # the written MJCF has no part frames: the tool point is given in L4's frame (tool frame at x = 0.2)
    from_xml = check_file(tmp_path, xml, ("j1", "j2", "j4", "s3", "j5"), tool='body = "L4"\npoint = [0.25, 0.02, 0]')
    for a, b in zip(from_cad, from_xml):
        np.testing.assert_allclose(a.tau_eq, b.tau_eq, rtol=1e-12, atol=1e-12)


USER_MJCF = """
<mujoco model="user-tree">
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="L1" pos="0 0 0.1">
      <joint name="j1" axis="0 0 1"/>
      <inertial pos="0.1 0 0.02" mass="1" diaginertia="0.01 0.02 0.015"/>
      <body name="L2" pos="0.3 0.1 0">
        <joint name="j2" axis="0 1 0"/>
        <inertial pos="0.1 0 0.02" mass="1" diaginertia="0.01 0.02 0.015"/>
        <body pos="0.4 0 0">
          <joint name="j4" axis="1 0 0" pos="0 0 0.05"/>
          <inertial pos="0.1 0 0.02" mass="1" diaginertia="0.01 0.02 0.015"/>
          <site name="tool" pos="0.2 0 0"/>
        </body>
      </body>
      <body name="L3" pos="0 -0.1 0.2">
        <joint name="s3" type="slide" axis="0 0.6 0.8"/>
        <inertial pos="0.1 0 0.02" mass="1" diaginertia="0.01 0.02 0.015"/>
        <body name="L5" pos="0 0 0.3">
          <joint name="j5" axis="0 1 0"/>
          <inertial pos="0.1 0 0.02" mass="0.5" diaginertia="0.01 0.02 0.015"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_user_mjcf_tree_with_an_unnamed_body_holds_by_name(tmp_path):
    xml = tmp_path / "user.xml"
    xml.write_text(textwrap.dedent(USER_MJCF))
    arm = load_arm(xml)
    assert [b.name for b in arm.bodies] == ["L1", "L2", "body3", "L3", "L5"]  # the unnamed body gets MuJoCo's id
    check_file(tmp_path, xml, ("j1", "j2", "j4", "s3", "j5"), tool='body = "tool"\npoint = [0.05, 0.02, 0]')


@pytest.mark.parametrize("seed", range(12))
def test_random_trees_in_any_body_order_agree_with_mujoco(seed):
    """chains.random_arm lists bodies in random topological order (several roots, welded bodies, two-joint bodies)."""
    case = make_case(1000 + seed, tree=True)
    arm = case.arm
    cm = prepare(arm)
    loads = tuple(LoadSpec(arm.bodies[ld.body].name, tuple(ld.point), tuple(ld.force), tuple(ld.moment))
                  for ld in case.loads)
    spec = CaseSpec(name="r", model_path=Path("random"), q=tuple(case.q), gravity=True, loads=loads,
                    tau_claimed=None, duration=0.01, timestep=0.001, tolerance=1e-6)
    (it,) = prepare_cases([spec], arm, cm)
    scale = np.maximum(it.tau_scale, 1e-12 * np.max(it.tau_scale))
    assert np.max(np.abs(it.tau_eq - it.tau_mujoco) / scale) < 1e-9, (case, it.tau_eq, it.tau_mujoco)
