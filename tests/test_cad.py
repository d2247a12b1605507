"""CAD parameter files: assembly physics, validation messages, MJCF round trip, MJCF input."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from eqcheck.models.cad import read_cad
from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import arm_from_mjcf, build_model, load_arm, write_mjcf
from eqcheck.models.transforms import axis_angle_to_mat, quat_to_mat

REPO = Path(__file__).resolve().parent.parent

ARM = """
name = "test_arm"
ground = "base"
gravity = [0, -9.81, 0]
[units]
length = "mm"
mass = "g"
angle = "deg"
[[part]]
name = "base"
mass = 500
inertia = [1e5, 1e5, 1e5]
[[part]]
name = "motor1"
mass = 100
com = [0, 0, 10]
inertia = [2e4, 2e4, 1e4]
[[part]]
name = "link1"
mass = 200
com = [250, 0, 0]
inertia = [1e4, 4e6, 4e6]
products = [0, 0, 50]
[[part]]
name = "link2"
mass = 150
com = [200, 5, 0]
inertia = [1e4, 3e6, 3e6]
[[joint]]
name = "j1"
type = "revolute"
parent = "base"
child = "motor1"
translation = [0, 0, 30]
axis = [0, 0, 1]
lower = 0
upper = 180
[[weld]]
parent = "motor1"
child = "link1"
translation = [0, 0, 20]
rotation = { axis = [0, 0, 1], angle = 10 }
[[joint]]
name = "j2"
type = "revolute"
parent = "link1"
child = "link2"
translation = [500, 0, 0]
axis = [0, 0, 1]
lower = -90
upper = 90
[[motor]]
name = "m1"
joint = "j1"
gear = 2
rating = 5000
[[motor]]
name = "m2"
joint = "j2"
"""


def write(tmp_path: Path, text: str, name: str = "arm.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.fixture
def arm_file(tmp_path):
    return write(tmp_path, ARM)


def test_welded_parts_combine_by_parallel_axis_theorem(arm_file):
    arm = read_cad(arm_file)
    assert [b.name for b in arm.bodies] == ["base", "motor1", "link2"]
    body = arm.bodies[1]
    # hand computation in the motor1 frame (SI): motor at (0,0,0.01), 0.1 kg; link1 frame at (0,0,0.02)
    # rotated 10 deg about z, its com at 0.25 m along its x axis, 0.2 kg
    r = axis_angle_to_mat([0, 0, 1], np.radians(10))
    c_link = np.array([0, 0, 0.02]) + r @ np.array([0.25, 0, 0])
    c_motor = np.array([0, 0, 0.01])
    com = (0.1 * c_motor + 0.2 * c_link) / 0.3
    assert body.mass == pytest.approx(0.3, rel=1e-15)
    np.testing.assert_allclose(body.com, com, rtol=1e-14)
    i_link = np.array([[1e4, 50, 0], [50, 4e6, 0], [0, 0, 4e6]]) * 1e-9
    i_motor = np.diag([2e4, 2e4, 1e4]) * 1e-9

    def steiner(m, d):
        return m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))

    expected = r @ i_link @ r.T + steiner(0.2, c_link - com) + i_motor + steiner(0.1, c_motor - com)
    np.testing.assert_allclose(np.array(body.inertia), expected, rtol=1e-12, atol=1e-18)
    # the second joint's body sits at the link1 frame's (500, 0, 0) mm, rotated with the weld
    np.testing.assert_allclose(arm.bodies[2].pos, np.array([0, 0, 0.02]) + r @ [0.5, 0, 0], rtol=1e-14)


def test_compiled_model_mass_and_centre_of_mass_equal_sum_over_parts(arm_file):
    arm = read_cad(arm_file)
    model = build_model(arm)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert model.body_mass[1:].sum() == pytest.approx(0.5 + 0.1 + 0.2 + 0.15, rel=1e-14)
    # world centre of mass of the moving subtree at q = 0 against a direct sum over parts
    r = axis_angle_to_mat([0, 0, 1], np.radians(10))
    base = np.array([0, 0, 0.03])
    parts = [
        (0.1, base + [0, 0, 0.01]),
        (0.2, base + [0, 0, 0.02] + r @ [0.25, 0, 0]),
        (0.15, base + [0, 0, 0.02] + r @ [0.5, 0, 0] + r @ [0.2, 0.005, 0]),
    ]
    com = sum(m * c for m, c in parts) / sum(m for m, _ in parts)
    np.testing.assert_allclose(data.subtree_com[2], com, rtol=1e-12)


def test_joints_limits_and_actuators_as_in_file(arm_file):
    arm = read_cad(arm_file)
    model = build_model(arm)
    assert arm.joint_names == ("j1", "j2")
    np.testing.assert_allclose(model.jnt_range, np.radians([[0, 180], [-90, 90]]), rtol=1e-15)
    np.testing.assert_array_equal(model.jnt_axis, [[0, 0, 1], [0, 0, 1]])
    assert model.nu == 2
    assert model.actuator_gear[0, 0] == 2 and model.actuator_gear[1, 0] == 1
    # rating 5000 N*mm -> 5 N m at the motor; unrated motor -> no ctrl limit
    np.testing.assert_allclose(model.actuator_ctrlrange[0], [-5, 5], rtol=1e-15)
    assert model.actuator_ctrllimited[0] == 1 and model.actuator_ctrllimited[1] == 0
    # visual geoms never collide
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)}
    assert {"j1_frame", "j2_frame", "motor1_com"} <= names


def test_round_trip_params_mjcf_params(arm_file, tmp_path):
    arm = read_cad(arm_file)
    xml = write_mjcf(arm, tmp_path / "a.xml")
    plain = mujoco.MjModel.from_xml_path(str(xml))
    built = build_model(arm)
    np.testing.assert_array_equal(plain.body_mass, built.body_mass)
    np.testing.assert_allclose(plain.body_inertia, built.body_inertia, rtol=1e-13)
    np.testing.assert_allclose(plain.body_ipos, built.body_ipos, rtol=1e-14, atol=1e-17)
    np.testing.assert_allclose(plain.body_pos, built.body_pos, rtol=1e-15)
    back = arm_from_mjcf(xml)
    assert back.joint_names == arm.joint_names
    for a, b in zip(arm.bodies, back.bodies):
        assert a.name == b.name and a.parent == b.parent
        assert b.mass == pytest.approx(a.mass, rel=1e-15)
        np.testing.assert_allclose(b.com, a.com, rtol=1e-14, atol=1e-17)
        np.testing.assert_allclose(np.array(b.inertia), np.array(a.inertia), rtol=1e-10, atol=1e-16)
        np.testing.assert_allclose(b.pos, a.pos, atol=1e-16)
        np.testing.assert_allclose(quat_to_mat(b.quat), quat_to_mat(a.quat), atol=1e-15)
        assert [(j.kind, j.range) for j in a.joints] == [(j.kind, j.range) for j in b.joints]
    assert [(m.name, m.joint, m.gear, m.rating) for m in back.motors] == [
        ("m1", "j1", 2.0, 5.0)] + ([("m2", "j2", 1.0, None)])


THREE_LINK = """
<mujoco model="three_link">
  <compiler angle="degree"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="l1" pos="0 0 0.1">
      <joint name="a" type="hinge" axis="0 1 0" range="-90 90"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1.2"/>
      <body name="l2" pos="0.3 0 0" euler="0 0 20">
        <joint name="b" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.02" mass="0.8"/>
        <body name="l3" pos="0.25 0 0">
          <joint name="c" type="slide" axis="1 0 0" range="0 0.1"/>
          <inertial pos="0.05 0 0.01" mass="0.3" diaginertia="0.001 0.002 0.0025"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="ma" joint="a" gear="10" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
"""


def test_mjcf_input_of_hand_written_three_link_arm(tmp_path):
    path = write(tmp_path, THREE_LINK, "three.xml")
    arm = load_arm(path)
    model = mujoco.MjModel.from_xml_path(str(path))
    assert arm.joint_names == ("a", "b", "c")
    assert [j.kind for j in arm.joints] == ["revolute", "revolute", "prismatic"]
    np.testing.assert_allclose(arm.joints[0].range, np.radians([-90, 90]))
    assert arm.joints[2].range == (0.0, 0.1)
    np.testing.assert_allclose([b.mass for b in arm.bodies], model.body_mass[1:])
    assert arm.total_mass == pytest.approx(2.3)
    assert [(m.name, m.joint, m.gear, m.rating) for m in arm.motors] == [("ma", "a", 10.0, 5.0)]
    np.testing.assert_allclose(arm.gravity, [0, 0, -9.81])
    # rebuilding from the derived description gives the same compiled physics
    rebuilt = build_model(arm)
    np.testing.assert_allclose(rebuilt.body_mass, model.body_mass)
    from eqcheck.models.mjcf import arm_from_mjmodel

    for a, b in zip(arm.bodies, arm_from_mjmodel(rebuilt).bodies):  # principal axes may be reordered
        np.testing.assert_allclose(np.array(b.inertia), np.array(a.inertia), rtol=1e-10, atol=1e-15)
    d1, d2 = mujoco.MjData(model), mujoco.MjData(rebuilt)
    for d, m in ((d1, model), (d2, rebuilt)):
        d.qpos[:] = [0.3, -0.4, 0.05]
        mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d1.xipos, d2.xipos, atol=1e-14)
    np.testing.assert_allclose(d1.qfrc_bias, d2.qfrc_bias, rtol=1e-12)


def test_mjcf_with_free_joint_is_rejected(tmp_path):
    path = write(tmp_path, """
    <mujoco><worldbody><body name="b"><freejoint name="f"/><geom size="0.1"/></body></worldbody></mujoco>
    """, "free.xml")
    with pytest.raises(InputError, match="unsupported joint type 'free'"):
        load_arm(path)


# -- malformed parameter files: each one rejected with its own message naming the field ---------------

def _mutate(old: str, new: str) -> str:
    assert old in ARM, old
    return ARM.replace(old, new, 1)


MALFORMED = [
    ("negative mass", _mutate("mass = 200", "mass = -200"), "part[2].mass", "must not be negative"),
    ("zero mass with an inertia", _mutate("mass = 200", "mass = 0"), "part[2].inertia", "massless part"),
    ("massless moving body", _mutate("mass = 150\ncom = [200, 5, 0]\ninertia = [1e4, 3e6, 3e6]",
                                     "mass = 0\ninertia = [0, 0, 0]"), "part[3].mass", "mjMINVAL"),
    ("nan mass", _mutate("mass = 200", "mass = nan"), "part[2].mass", "finite"),
    ("inf com", _mutate("com = [250, 0, 0]", "com = [inf, 0, 0]"), "part[2].com[0]", "finite"),
    ("not positive semi-definite", _mutate("inertia = [1e4, 4e6, 4e6]", "inertia = [-1e4, 4e6, 4e6]"),
     "part[2].inertia", "positive semi-definite"),
    ("point mass moving alone", _mutate("inertia = [1e4, 3e6, 3e6]", "inertia = [0, 0, 0]"),
     "part[3].inertia", "mjMINVAL"),  # a point mass is physical, but a moving body needs a positive definite one
    ("triangle inequality", _mutate("inertia = [1e4, 4e6, 4e6]", "inertia = [1e4, 1e4, 4e6]"),
     "part[2].inertia", "triangle inequality"),
    ("duplicate part", _mutate('name = "link2"', 'name = "link1"'), "part[3].name", "duplicate part"),
    ("unknown parent", _mutate('parent = "link1"', 'parent = "link9"'), "joint[1].parent", "unknown part 'link9'"),
    ("unknown joint type", _mutate('type = "revolute"', 'type = "spherical"'), "joint[0].type",
     "unsupported joint type"),
    ("zero axis", _mutate("axis = [0, 0, 1]", "axis = [0, 0, 0]"), "joint[0].axis", "zero vector"),
    ("limits reversed", _mutate("lower = 0\nupper = 180", "lower = 180\nupper = 0"), "joint[0].lower",
     "above upper"),
    ("unknown length unit", _mutate('length = "mm"', 'length = "furlong"'), "units.length",
     "unknown length unit"),
    ("unknown mass unit", _mutate('mass = "g"', 'mass = "stone"'), "units.mass", "unknown mass unit"),
    ("bad inertia unit", _mutate('angle = "deg"', 'angle = "deg"\ninertia = "kg*parsec^2"'), "units.inertia",
     "unknown inertia unit"),
    ("part reached twice", ARM + '[[weld]]\nparent = "base"\nchild = "link2"\n', "weld[1].child",
     "reached twice"),
    ("part not connected", ARM + '[[part]]\nname = "orphan"\nmass = 1\ninertia = [1, 1, 1]\n', "part",
     "not connected to the ground"),
    ("unknown motor joint", _mutate('joint = "j2"', 'joint = "j7"'), "motor[1].joint", "unknown joint 'j7'"),
    ("two motors one joint", _mutate('joint = "j2"', 'joint = "j1"'), "motor[1].joint", "already has a motor"),
    ("zero gear", _mutate("gear = 2", "gear = 0"), "motor[0].gear", "nonzero"),
    ("negative rating", _mutate("rating = 5000", "rating = -5"), "motor[0].rating", "must be positive"),
    ("non-numeric com", _mutate("com = [250, 0, 0]", 'com = ["a", 0, 0]'), "part[2].com[0]", "must be a number"),
    ("short com", _mutate("com = [250, 0, 0]", "com = [250, 0]"), "part[2].com", "must have 3 values"),
    ("typo key", _mutate("mass = 200", "mas = 200"), "part[2].mas", "unknown key"),
    ("missing mass", _mutate("mass = 200\n", ""), "part[2].mass", "missing"),
    ("only lower limit", _mutate("lower = -90\nupper = 90", "lower = -90"), "joint[1].upper", "give both"),
    ("bad toml", ARM + "\n[[part]\n", "", "not valid TOML"),
    ("ground unknown", _mutate('ground = "base"', 'ground = "floor"'), "ground", "unknown part 'floor'"),
    ("loop", _mutate('parent = "base"', 'parent = "link2"'), "parent", "form a loop"),
    ("ground is a child", ARM + '[[weld]]\nparent = "link2"\nchild = "base"\n', "weld[1].child", "ground part"),
]


@pytest.mark.parametrize("label,text,field,message", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_parameter_file_is_rejected_naming_the_field(tmp_path, label, text, field, message):
    path = write(tmp_path, text)
    with pytest.raises(InputError) as err:
        read_cad(path)
    text_of = str(err.value)
    assert "\n" not in text_of
    assert text_of.startswith(str(path))
    assert field in text_of, text_of
    assert message in text_of, text_of


def test_messages_are_distinct():
    assert len({m[0] for m in MALFORMED}) == len(MALFORMED) >= 15


def _cli(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-P", "-m", "eqcheck", *args], capture_output=True, text=True, cwd=cwd)


def test_cli_build_writes_loadable_mjcf(arm_file, tmp_path):
    out = tmp_path / "out.xml"
    res = _cli("build", str(arm_file), "-o", str(out))
    assert res.returncode == 0, res.stderr
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.njnt == 2 and model.nu == 2


def test_cli_build_bad_file_exit_2_one_line_no_traceback(tmp_path):
    bad = write(tmp_path, _mutate("mass = 200", "mass = -1"))
    out = tmp_path / "never.xml"
    res = _cli("build", str(bad), "-o", str(out))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert res.stderr.count("\n") == 1 and "part[2].mass" in res.stderr
    assert not out.exists() and not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize("cmd", ["build", "run", "torques"])
def test_every_subcommand_has_help(cmd):
    res = _cli(cmd, "--help")
    assert res.returncode == 0 and "usage" in res.stdout


def test_massless_reference_part_adds_nothing_and_is_a_load_frame(tmp_path):
    """A part with mass 0 and zero inertia (a reference frame, a part without material) changes no torque."""
    from eqcheck.analysis.statics import tau_eq_jacobian
    from eqcheck.analysis.wrench import resolve_load

    extra = ('[[part]]\nname = "marker"\nmass = 0\ncom = [5, 0, 0]\ninertia = [0, 0, 0]\n'
             '[[weld]]\nparent = "link2"\nchild = "marker"\ntranslation = [300, 0, 0]\n')
    plain = tmp_path / "plain.toml"
    plain.write_text(ARM)
    marked = tmp_path / "marked.toml"
    marked.write_text(ARM.replace("[[motor]]", extra + "[[motor]]", 1))
    a, b = read_cad(plain), read_cad(marked)
    assert a.bodies[2].mass == b.bodies[2].mass and a.bodies[2].com == b.bodies[2].com
    q = np.radians([30.0, -50.0])
    np.testing.assert_array_equal(tau_eq_jacobian(a, q), tau_eq_jacobian(b, q))
    on_marker = resolve_load(b, body_or_part="marker", point=(0, 0, 0), force=(0, -2.0, 0))
    on_link2 = resolve_load(a, body_or_part="link2", point=(0.3, 0, 0), force=(0, -2.0, 0))
    np.testing.assert_allclose(tau_eq_jacobian(b, q, [on_marker]), tau_eq_jacobian(a, q, [on_link2]), rtol=1e-14)
