"""MJCF semantics for statics: one model per feature, each against MuJoCo's own inverse dynamics
(the user's MJCF simulated as written) and, where its MJCF parser applies, Pinocchio (test-only).

Features: joint ``ref`` (qpos0: the XML geometry is the pose q = ref), the gravity flag and
``option gravity``, ``compiler angle``, inertias inferred from geoms, childclass/defaults, frames
(quat, axisangle, euler, xyaxes, zaxis, ``<frame>``), missing mesh files. What a tree of
one-dof joints cannot represent is refused with a message saying what and where.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import load_arm
from eqcheck.models.scenario import CaseSpec, LoadSpec
from eqcheck.sim.check import prepare_cases, run_prepared
from eqcheck.sim.model import prepare

G = 9.81


def write(d: Path, name: str, text: str) -> Path:
    p = d / name
    p.write_text(textwrap.dedent(text))
    return p


def statics(path: Path, poses, loads=(), *, simulate=False, gravity=True):
    """Prepared cases (tau_eq, tau_recursive, tau_mujoco) at ``poses``; with ``simulate``, the check's results
    with the exact torques and a +1 % claim."""
    arm = load_arm(path)
    cm = prepare(arm, path=path)
    specs = [CaseSpec(name=f"p{k}", model_path=path, q=tuple(map(float, q)), gravity=gravity, loads=tuple(loads),
                      tau_claimed=None, duration=1.0, timestep=0.001, tolerance=1e-6) for k, q in enumerate(poses)]
    items = prepare_cases(specs, arm, cm)
    for it in items:
        # relative to the torque scale (sum of the magnitudes of the terms), with a 1e-12 N m floor for a pose
        # whose every lever is round-off (a pendulum hanging straight down)
        assert np.all(np.abs(it.tau_eq - it.tau_mujoco) <= 1e-9 * it.tau_scale + 1e-12), \
            (path.name, it.case.q, it.tau_eq, it.tau_mujoco)
        np.testing.assert_allclose(it.tau_rec, it.tau_eq, rtol=1e-10, atol=1e-12 * max(1.0, np.max(it.tau_scale)))
    if not simulate:
        return arm, items
    specs = [dataclasses.replace(c, tau_claimed=tuple(1.01 * it.tau_eq)) for c, it in zip(specs, items)]
    results = run_prepared(prepare_cases(specs, arm, cm))
    for r in results:
        assert r.passed, (path.name, r.case.q, r.analytic.verdict.reasons)
        assert not r.claimed.passed, (path.name, r.case.q)
    return arm, results


def assert_pinocchio(path: Path, arm, q, tau, *, rtol, atol) -> None:
    """``tau`` equals Pinocchio's generalized gravity torque (its own MJCF parser); nothing when Pinocchio
    (PyPI 'pin', in the test extra) is not installed: the MuJoCo comparison of `statics` still ran."""
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        return
    np.testing.assert_allclose(pinocchio_gravity(path, arm, q), tau, rtol=rtol, atol=atol)


def pinocchio_gravity(path: Path, arm, q) -> np.ndarray:
    """Pinocchio's generalized gravity torque from its own MJCF parser, in the arm's joint order (by name)."""
    import pinocchio as pin

    model = pin.buildModelFromMJCF(str(path))
    model.gravity.linear = np.asarray(arm.gravity, float)  # its MJCF parser keeps its own default gravity
    data = model.createData()
    qp = np.zeros(model.nq)
    for name, x in zip(arm.joint_names, q):
        qp[model.joints[model.getJointId(name)].idx_q] = x
    g = pin.computeGeneralizedGravity(model, data, qp)
    return np.array([g[model.joints[model.getJointId(n)].idx_v] for n in arm.joint_names])


# -- joint ref ---------------------------------------------------------------------------------------------

REF = """
<mujoco model="ref">
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="a" pos="0 0 1">
      <joint name="h" axis="0 1 0" ref="0.5"/>
      <inertial pos="0 0 -0.4" mass="2" diaginertia="0.01 0.02 0.03"/>
      <body name="b" pos="0.3 0 -0.4" euler="0 0.3 0">
        <joint name="s" type="slide" axis="1 0 0" ref="0.2"/>
        <inertial pos="0.1 0 0.05" mass="1.5" diaginertia="0.01 0.01 0.01"/>
        <body name="c" pos="0.2 0 0">
          <joint name="h2" axis="0 1 0" ref="-0.7" pos="0 0 0.1"/>
          <inertial pos="0.25 0.05 0" mass="0.8" diaginertia="0.004 0.005 0.006"/>
          <body name="d" pos="0.3 0 0">
            <joint name="h3" axis="1 0 0" ref="0.3" pos="0 0.05 0"/>
            <joint name="h4" axis="0 0 1"/>
            <inertial pos="0.1 0.05 0.02" mass="0.4" diaginertia="0.004 0.005 0.006"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

PENDULUM_REF = """
<mujoco model="pendulum-ref">
  <compiler angle="radian"/>
  <worldbody>
    <body name="a" pos="0 0 1">
      <joint name="h" axis="0 1 0" ref="0.5"/>
      <inertial pos="0 0 -0.4" mass="2" diaginertia="0.01 0.01 0.01"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_ref_pendulum_is_m_g_l_sin_q_minus_ref(tmp_path):
    path = write(tmp_path, "pendulum.xml", PENDULUM_REF)
    qs = [[0.0], [0.5], [1.3], [-2.0]]
    arm, items = statics(path, qs)
    for q, it in zip(qs, items):
        assert it.tau_eq[0] == pytest.approx(2 * G * 0.4 * math.sin(q[0] - 0.5), rel=1e-12, abs=1e-14)
        assert abs(it.tau_eq[0] - 2 * G * 0.4 * math.sin(q[0])) > 0.1 or q[0] == 0.5  # not the ref-blind torque
        assert_pinocchio(path, arm, q, it.tau_eq, rtol=1e-12, atol=1e-12)
    assert any("reference position 0.5" in n for n in arm.notes)


def test_ref_on_hinges_and_a_slide_in_a_chain_holds(tmp_path):
    path = write(tmp_path, "ref.xml", REF)
    # body d has two joints, the first with a reference (folded into d's frame), the second without
    qs = [[0.5, 0.2, -0.7, 0.3, 0.0], [1.1, -0.3, 0.4, 0.8, -0.5], [-0.4, 0.5, 2.0, -1.0, 1.2]]
    loads = (LoadSpec("c", (0.3, 0.0, 0.0), (1.0, -2.0, -3.0), (0.0, 0.2, 0.0)),
             LoadSpec("d", (0.1, 0.1, 0.0), (0.0, 1.0, -1.0), (0.0, 0.0, 0.0)))
    arm, results = statics(path, qs, loads, simulate=True)
    # Pinocchio (its MJCF parser honours ref) on the chain without the two-joint body
    single = write(tmp_path, "single.xml", REF.split("<body name=\"d\"")[0] + "</body></body></body></worldbody></mujoco>")
    arm1 = load_arm(single)
    for q in qs:
        _, (it,) = statics(single, [q[:3]])
        assert_pinocchio(single, arm1, q[:3], it.tau_eq, rtol=1e-10,
                                   atol=1e-10 * np.max(it.tau_scale))


def test_ref_on_a_second_joint_of_a_body_is_refused(tmp_path):
    path = write(tmp_path, "ref2.xml", REF.replace('<joint name="h4" axis="0 0 1"/>',
                                                   '<joint name="h4" axis="0 0 1" ref="0.1"/>'))
    with pytest.raises(InputError, match=r"joint 'h4' \(body 'd'\).*ref = 0.1 rad on the body's joint number 2"):
        load_arm(path)


# -- gravity: the flag and option gravity ------------------------------------------------------------------

GRAVITY = """
<mujoco model="gravity">
  <compiler angle="radian"/>
  <option gravity="{g}">{flag}</option>
  <worldbody>
    <body name="a">
      <joint name="j1" axis="0 0 1"/>
      <inertial pos="0.2 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <body name="b" pos="0.4 0 0">
        <joint name="j2" axis="0 1 0"/>
        <inertial pos="0.2 0 0.1" mass="0.5" diaginertia="0.01 0.01 0.01"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_gravity_flag_disable_removes_gravity_from_tau_eq(tmp_path):
    on = write(tmp_path, "on.xml", GRAVITY.format(g="3 -2 -9.81", flag=""))
    off = write(tmp_path, "off.xml", GRAVITY.format(g="3 -2 -9.81", flag='<flag gravity="disable"/>'))
    load = (LoadSpec("b", (0.3, 0.0, 0.0), (0.0, 0.0, -2.0), (0.0, 0.0, 0.0)),)
    qs = [[0.3, 0.7], [-1.0, -0.4]]
    arm_off, items_off = statics(off, qs, load)
    arm_on, items_on = statics(on, qs, load)
    assert arm_off.gravity == (0.0, 0.0, 0.0) and arm_on.gravity == (3.0, -2.0, -9.81)
    assert any("gravity is disabled" in n for n in arm_off.notes)
    _, loads_only = statics(on, qs, load, gravity=False)
    for a, b, c in zip(items_off, items_on, loads_only):
        np.testing.assert_allclose(a.tau_eq, c.tau_eq, rtol=1e-12, atol=1e-14)  # only the load
        assert np.max(np.abs(a.tau_eq - b.tau_eq)) > 0.5  # gravity would matter
    statics(off, qs, load, simulate=True)
    statics(on, qs, load, simulate=True)


def test_option_gravity_sideways_agrees_with_pinocchio(tmp_path):
    path = write(tmp_path, "side.xml", GRAVITY.format(g="4 1 -2", flag=""))
    arm, items = statics(path, [[0.3, 0.7]])
    assert_pinocchio(path, arm, [0.3, 0.7], items[0].tau_eq, rtol=1e-12, atol=1e-12)


# -- compiler angle, frames, defaults ----------------------------------------------------------------------

ORIENTED = """
<mujoco model="oriented">
  <compiler angle="{angle}"/>
  <default>
    <default class="arm">
      <joint axis="0 1 0" range="{lo} {hi}"/>
    </default>
  </default>
  <worldbody>
    <body name="a" pos="0 0 0.5" childclass="arm">
      <joint name="j1"/>
      <inertial pos="0.2 0.03 0" mass="1" diaginertia="0.01 0.02 0.03"/>
      <body name="b" pos="0.4 0 0" {orient}>
        <joint name="j2" axis="1 0 0"/>
        <inertial pos="0.1 0.05 0.2" mass="0.7" diaginertia="0.004 0.005 0.006"/>
        {inner}
      </body>
    </body>
  </worldbody>
</mujoco>
"""
# one rotation, written in every orientation form MJCF has: 60 deg about (1, 1, 1)/sqrt(3)
_AXIS = np.ones(3) / math.sqrt(3.0)
_ANG = math.radians(60.0)
_QUAT = (math.cos(_ANG / 2), *(math.sin(_ANG / 2) * _AXIS))


def _rot():
    from eqcheck.models.transforms import axis_angle_to_mat

    return axis_angle_to_mat(_AXIS, _ANG)


def _euler_xyz_deg():
    R = _rot()  # intrinsic x-y-z (MuJoCo's default eulerseq "xyz"): R = Rx(a) Ry(b) Rz(c)
    b = math.asin(R[0, 2])
    a = math.atan2(-R[1, 2], R[2, 2])
    c = math.atan2(-R[0, 1], R[0, 0])
    return [math.degrees(x) for x in (a, b, c)]


def _orientations():
    R = _rot()
    deg = _euler_xyz_deg()
    return {
        "quat": f'quat="{" ".join(repr(float(x)) for x in _QUAT)}"',
        "axisangle": 'axisangle="1 1 1 {a}"',
        "euler": 'euler="{e}"',
        "xyaxes": f'xyaxes="{" ".join(repr(float(x)) for x in np.concatenate([R[:, 0], R[:, 1]]))}"',
        "zaxis": None,  # a z axis alone fixes the rotation only up to a spin: tested on its own below
    }, deg


@pytest.mark.parametrize("form", ["quat", "axisangle", "euler", "xyaxes"])
@pytest.mark.parametrize("angle", ["degree", "radian"])
def test_orientation_forms_and_compiler_angle_agree(tmp_path, form, angle):
    forms, deg = _orientations()
    scale = 1.0 if angle == "degree" else math.pi / 180
    orient = forms[form].format(a=repr(60.0 * scale), e=" ".join(repr(x * scale) for x in deg))
    text = ORIENTED.format(angle=angle, lo=-120 * scale, hi=120 * scale, orient=orient, inner="")
    path = write(tmp_path, f"{form}-{angle}.xml", text)
    ref = write(tmp_path, "ref.xml", ORIENTED.format(angle="radian", lo=-120 * math.pi / 180, hi=120 * math.pi / 180,
                                                     orient=forms["quat"], inner=""))
    qs = [[0.3, -0.9], [1.5, 2.0]]
    arm, items = statics(path, qs)
    _, ref_items = statics(ref, qs)
    assert arm.joints[0].range == pytest.approx((-2 * math.pi / 3, 2 * math.pi / 3), rel=1e-12)
    assert arm.joints[0].axis == (0.0, 1.0, 0.0)  # from the childclass default
    for a, b in zip(items, ref_items):
        np.testing.assert_allclose(a.tau_eq, b.tau_eq, rtol=1e-9, atol=1e-12)
    if form != "axisangle":  # Pinocchio's MJCF parser reads axisangle otherwise (MuJoCo and the quat form agree)
        assert_pinocchio(path, arm, qs[1], items[1].tau_eq, rtol=1e-9, atol=1e-12)


def test_zaxis_and_frame_element(tmp_path):
    # zaxis: the smallest rotation taking z to the given axis; <frame>: a frame between body and child
    R_zaxis = "zaxis=\"0 1 1\""
    inner = ('<frame pos="0.1 0 0" euler="0 0 90"><body name="c" pos="0.2 0 0"><joint name="j3" axis="0 0 1"/>'
             '<inertial pos="0.1 0 0" mass="0.3" diaginertia="0.001 0.001 0.001"/></body></frame>')
    path = write(tmp_path, "z.xml", ORIENTED.format(angle="degree", lo=-120, hi=120, orient=R_zaxis, inner=inner))
    c = math.cos(math.pi / 8)  # rotation by 45 deg about x takes z to (0, 1, 1)/sqrt(2)... with the minus sign
    quat = f'quat="{c} {-math.sin(math.pi / 8)} 0 0"'
    inner_ref = ('<body name="c" pos="0.1 0.2 0" quat="0.7071067811865476 0 0 0.7071067811865476"><joint name="j3" '
                 'axis="0 0 1"/><inertial pos="0.1 0 0" mass="0.3" diaginertia="0.001 0.001 0.001"/></body>')
    ref = write(tmp_path, "zref.xml", ORIENTED.format(angle="degree", lo=-120, hi=120, orient=quat, inner=inner_ref))
    qs = [[0.3, -0.9, 0.4], [1.5, 2.0, -1.0]]
    arm, items = statics(path, qs, simulate=True)
    _, ref_items = statics(ref, qs)
    for a, b in zip(items, ref_items):
        np.testing.assert_allclose(a.tau_eq, b.tau_eq, rtol=1e-12, atol=1e-12)


DEFAULTS = """
<mujoco model="defaults">
  <compiler angle="radian"/>
  <default>
    <geom density="800"/>
    <default class="link">
      <joint type="hinge" axis="0 1 0"/>
      <geom type="capsule" size="0.03"/>
      <default class="heavy"><geom density="2500"/></default>
    </default>
  </default>
  <worldbody>
    <body name="a" childclass="link">
      <joint name="j1"/>
      <geom fromto="0 0 0 0.4 0 0"/>
      <body name="b" pos="0.4 0 0">
        <joint name="j2" axis="0 0 1"/>
        <geom class="heavy" fromto="0 0 0 0.3 0 0.1"/>
        <geom type="box" size="0.05 0.04 0.03" pos="0.3 0 0.1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_inertia_from_geoms_and_defaults(tmp_path):
    path = write(tmp_path, "defaults.xml", DEFAULTS)
    arm, items = statics(path, [[0.4, -1.2], [-0.3, 0.5]], simulate=True)
    # the box of body b: density 800 from the top default (not the capsule's class), 0.1 x 0.08 x 0.06 m
    r, L = 0.03, 0.4
    m_a = 800 * (math.pi * r * r * L + 4 / 3 * math.pi * r ** 3)
    assert arm.bodies[0].mass == pytest.approx(m_a, rel=1e-12)
    m_box = 800 * 0.1 * 0.08 * 0.06
    L2 = math.hypot(0.3, 0.1)
    m_cap = 2500 * (math.pi * r * r * L2 + 4 / 3 * math.pi * r ** 3)
    assert arm.bodies[1].mass == pytest.approx(m_box + m_cap, rel=1e-12)
    assert arm.joints[1].axis == (0.0, 0.0, 1.0) and arm.joints[0].axis == (0.0, 1.0, 0.0)
    # gravity only (-z): joint 1 about y holds the total first moment about its axis
    it = items[0]
    assert_pinocchio(path, arm, it.case.q, it.tau_eq, rtol=1e-9, atol=1e-12)


# -- missing meshes ----------------------------------------------------------------------------------------

MESHES = """
<mujoco model="meshes">
  <compiler angle="radian" meshdir="meshes"/>
  <asset>
    <mesh name="link_mesh" file="link.stl"/>
    <texture name="skin" type="2d" file="skin.png"/>
    <material name="painted" texture="skin"/>
  </asset>
  <worldbody>
    <geom type="mesh" mesh="link_mesh"/>
    <body name="a">
      <joint name="j1" axis="0 1 0"/>
      <inertial pos="0.2 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <geom type="mesh" mesh="link_mesh" material="painted"/>
      <body name="b" pos="0.4 0 0">
        <joint name="j2" axis="0 1 0"/>
        {b}
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_missing_meshes_dropped_when_every_inertial_is_explicit(tmp_path):
    b = '<inertial pos="0.1 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/><geom type="mesh" mesh="link_mesh"/>'
    path = write(tmp_path, "m.xml", MESHES.format(b=b))
    arm, results = statics(path, [[0.3, 0.6]], simulate=True)
    note = next(n for n in arm.notes if "mesh files not found" in n)
    assert "link.stl" in note and "3 mesh geoms dropped" in note
    assert any("texture" in n for n in arm.notes)
    assert any("mesh files not found" in n for n in results[0].notes)  # the check's notes say so too
    # a massless visual mesh on a body without <inertial> adds nothing either
    b2 = ('<geom type="sphere" size="0.05" pos="0.1 0 0"/>'
          '<geom type="mesh" mesh="link_mesh" mass="0"/><geom type="mesh" mesh="link_mesh" density="0"/>')
    statics(write(tmp_path, "m2.xml", MESHES.format(b=b2)), [[0.3, 0.6]])


def test_inertia_from_a_missing_mesh_is_a_clear_error(tmp_path):
    b = '<geom name="shell" type="mesh" mesh="link_mesh"/>'
    path = write(tmp_path, "m.xml", MESHES.format(b=b))
    with pytest.raises(InputError, match=r"body 'b' geom 'shell': mesh 'link_mesh': file .*link.stl not found, and "
                                         r"the body's mass and inertia are computed from this mesh"):
        load_arm(path)


# -- refused: what a tree of one-dof joints cannot represent ----------------------------------------------

BASE = """
<mujoco model="refused">
  <compiler angle="radian"/>
  {option}
  <worldbody>
    <body name="a">
      <joint name="j1" axis="0 1 0"/>
      <inertial pos="0.2 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <body name="b" pos="0.4 0 0">
        {joint}
        <inertial pos="0.1 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
        <site name="tip" pos="0.2 0 0"/>
      </body>
    </body>
    <body name="c" pos="0 1 0">{free}
      <inertial pos="0.1 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/></body>
  </worldbody>
  {extra}
</mujoco>
"""
HINGE = '<joint name="j2" axis="0 1 0"/>'
HINGE3 = '<joint name="j3" axis="0 1 0"/>'
REFUSED = [
    ("ball", dict(joint='<joint name="j2" type="ball"/>'), r"joint 'j2' \(body 'b'\): unsupported joint type 'ball'"),
    ("free", dict(free='<freejoint name="jf"/>', ), r"joint 'jf' \(body 'c'\): unsupported joint type 'free'"),
    ("joint coupling", dict(extra='<equality><joint name="mimic" joint1="j3" joint2="j1"/></equality>'),
     r"equality 'mimic': joint constraint between 'j3' and 'j1' couples joints"),
    ("loop closure", dict(extra='<equality><connect name="loop" body1="b" body2="c" anchor="0.2 0 0"/></equality>'),
     r"equality 'loop': connect constraint between 'b' and 'c' closes a kinematic loop"),
    ("tendon actuator", dict(extra='<tendon><fixed name="t"><joint joint="j1" coef="1"/><joint joint="j3" '
                                   'coef="-1"/></fixed></tendon><actuator><motor name="tm" tendon="t"/></actuator>'),
     r"actuator 'tm': drives tendon 't', which couples joints"),
    ("tendon equality", dict(extra='<tendon><fixed name="t"><joint joint="j1" coef="1"/><joint joint="j3" '
                                   'coef="-1"/></fixed></tendon><equality><tendon name="te" tendon1="t"/></equality>'),
     r"equality 'te': tendon constraint between 't' couples joints"),
    ("buoyancy", dict(option='<option density="1.2"/>'), r"option density: \[1.2\]: fluid forces act at rest"),
    ("wind", dict(option='<option wind="1 0 0"/>'), r"option wind: \[1.0, 0.0, 0.0\]"),
]


@pytest.mark.parametrize("what, parts, message", REFUSED, ids=[r[0] for r in REFUSED])
def test_unrepresentable_models_are_refused_saying_what_and_where(tmp_path, what, parts, message):
    text = BASE.format(option=parts.get("option", ""), joint=parts.get("joint", HINGE), extra=parts.get("extra", ""),
                       free=parts.get("free", HINGE3))
    path = write(tmp_path, "r.xml", text)
    with pytest.raises(InputError, match=message):
        load_arm(path)


def test_refusal_on_the_cli_is_one_line_exit_2(tmp_path):
    import subprocess
    import sys

    path = write(tmp_path, "r.xml", BASE.format(option="", joint=HINGE, extra=REFUSED[2][1]["extra"], free=HINGE3))
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "build", str(path), "-o", str(tmp_path / "o.xml")], capture_output=True,
                         text=True, cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "equality 'mimic'" in lines[0] and "Traceback" not in res.stderr


def test_an_inactive_equality_and_disabled_actuation_are_fine(tmp_path):
    extra = '<equality><connect name="loop" body1="b" body2="c" anchor="0.2 0 0" active="false"/></equality>'
    path = write(tmp_path, "ok.xml", BASE.format(option='<option><flag actuation="disable"/></option>', joint=HINGE,
                                                 extra=extra, free=HINGE3))
    arm, results = statics(path, [[0.3, 0.6, -0.2]], simulate=True)
    assert any("disables actuation" in n for n in results[0].notes)
