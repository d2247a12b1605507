"""Point masses and rods: a positive semi-definite inertia (all zero, or one zero principal moment) satisfying the
triangle inequality is physical. It is accepted where the simulated body is fine (merged into a moving body whose
combined inertia is positive definite, or on a fixed body), and refused, one line naming the link or part, only
where the moving body MuJoCo compiles would have no valid inertia (a point mass or a rod moving alone).

Oracles: Pinocchio from the same URDF; the parallel-axis theorem in closed form; MuJoCo's inverse dynamics of the
compiled model. Negative controls: the refusals, and a torque 1 % off that fails in MuJoCo.
"""

from __future__ import annotations

import dataclasses
import textwrap

import numpy as np
import pytest

from eqcheck.cli.main import main
from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import build_model, load_arm
from eqcheck.models.scenario import pose_scenario
from eqcheck.sim.check import analytic_only, prepare_cases, run_prepared
from eqcheck.sim.model import prepare
from test_urdf import pinocchio_torques

ZERO = 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"'
URDF = f"""<?xml version="1.0"?>
<robot name="pm">
  <link name="base"><inertial><mass value="3"/><inertia {ZERO}/></inertial></link>
  <link name="l1"><inertial><origin xyz="0.2 0 0.01"/><mass value="2"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial></link>
  <link name="ft"><inertial><origin xyz="0.01 0.02 0"/><mass value="0.3"/><inertia {ZERO}/></inertial></link>
  <link name="rod"><inertial><origin xyz="0 0 0.05" rpy="0 0.4 0"/><mass value="0.5"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0004"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="100" velocity="1"/></joint>
  <joint name="jft" type="fixed"><parent link="l1"/><child link="ft"/><origin xyz="0.4 0 0" rpy="0.3 0 0"/></joint>
  <joint name="jrod" type="fixed"><parent link="l1"/><child link="rod"/><origin xyz="0.1 0 0.02"/></joint>
  <joint name="j2" type="revolute"><parent link="ft"/><child link="l2"/><origin xyz="0.05 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="1"/></joint>
</robot>
"""
Q = [0.4, -0.8]


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_urdf_point_mass_and_rod_merged_into_a_moving_link_agree_with_pinocchio(tmp_path):
    pytest.importorskip("pinocchio")
    path = write(tmp_path, "pm.urdf", URDF)
    arm = load_arm(path)
    assert [b.name for b in arm.bodies] == ["base", "l1", "l2"]
    # the combined inertia of l1 (parallel axis in closed form): l1, the point mass ft, the rod turned 0.4 about y
    items = [(2.0, np.array([0.2, 0, 0.01]), np.diag([0.002, 0.03, 0.03])),
             (0.3, np.array([0.4, 0, 0]) + np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)],
                                                     [0, np.sin(0.3), np.cos(0.3)]]) @ [0.01, 0.02, 0], np.zeros((3, 3))),
             (0.5, np.array([0.1, 0, 0.07]), (lambda R: R @ np.diag([0, 4e-4, 4e-4]) @ R.T)(
                 np.array([[np.cos(0.4), 0, np.sin(0.4)], [0, 1, 0], [-np.sin(0.4), 0, np.cos(0.4)]])))]
    m = sum(x[0] for x in items)
    c = sum(x[0] * x[1] for x in items) / m
    inertia = sum(i + mi * ((ci - c) @ (ci - c) * np.eye(3) - np.outer(ci - c, ci - c)) for mi, ci, i in items)
    l1 = arm.bodies[1]
    assert l1.mass == pytest.approx(m, rel=1e-15)
    np.testing.assert_allclose(l1.com, c, rtol=0, atol=1e-15)
    np.testing.assert_allclose(l1.inertia, inertia, rtol=0, atol=1e-15)
    force, moment = (1.0, -2.0, -5.0), (0.0, 0.2, 0.1)
    sc = pose_scenario(path, q=Q, loads=[("ft", (0.0, 0.0, 0.01), force, moment)])
    (r,) = analytic_only(sc)  # MuJoCo compiled it: the fixed base's point mass too
    ref = pinocchio_torques(path, arm, Q, [("ft", (0.0, 0.0, 0.01), force, moment)])
    for tau in (r.tau_eq, r.tau_recursive, r.tau_mujoco):
        np.testing.assert_allclose(tau, ref, rtol=1e-12, atol=1e-12)
    build_model(arm)  # the fixed base (mass 3 kg, zero inertia) compiles: its principal form, not fullinertia


def test_exact_holds_and_one_percent_fails_in_mujoco(tmp_path):
    path = write(tmp_path, "pm.urdf", URDF)
    arm = load_arm(path)
    case = pose_scenario(path, q=Q, duration=0.3).cases[0]
    cm = prepare(arm, path=path)
    (it,) = prepare_cases([case], arm, cm)
    claim = dataclasses.replace(case, tau_claimed=tuple(1.01 * it.tau_eq))
    (r,) = run_prepared(prepare_cases([claim], arm, cm))
    assert r.passed and not r.claimed.passed


@pytest.mark.parametrize("edit,field,words", [
    # a point mass moving alone: MuJoCo cannot simulate it (principal moments below mjMINVAL)
    (lambda t: t.replace('<inertia ixx="0.001" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/>', f"<inertia {ZERO}/>"),
     "link 'l2' inertial.inertia", "moved by joint 'j2'"),
    # a rod (one zero moment) moving alone about nothing else: still no valid moving body
    (lambda t: t.replace('<inertia ixx="0.001" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/>',
                         '<inertia ixx="0" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/>'),
     "link 'l2' inertial.inertia", "mjMINVAL"),
    # semi-definite but not a mass distribution: the triangle inequality
    (lambda t: t.replace('iyy="0.0004" iyz="0" izz="0.0004"', 'iyy="0" iyz="0" izz="0.0004"'),
     "link 'rod' inertial inertia", "triangle inequality"),
    (lambda t: t.replace('<inertia ixx="0" ixy="0" ixz="0" iyy="0.0004"', '<inertia ixx="-1e-6" ixy="0" ixz="0" '
                                                                            'iyy="0.0004"'),
     "link 'rod' inertial inertia", "not positive semi-definite"),
])
def test_refused_only_where_the_moving_body_has_no_valid_inertia(tmp_path, capsys, edit, field, words):
    path = write(tmp_path, "bad.urdf", edit(URDF))
    with pytest.raises(InputError) as e:
        load_arm(path)
    assert field in str(e.value) and words in str(e.value), str(e.value)
    assert main(["torques", str(path), "--q", "0.4,-0.8"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "Traceback" not in err and field in err


CAD = """
name = "pm"
ground = "base"
gravity = [0, 0, -9.81]
[units]
length = "mm"
mass = "g"
angle = "deg"
[[part]]
name = "base"
mass = 1000
inertia = [0, 0, 0]
[[part]]
name = "arm"
mass = 500
com = [150, 0, 0]
inertia = [1e3, 4e6, 4e6]
[[part]]
name = "weight"
mass = 200
com = [10, 0, 0]
inertia = [0, 0, 0]
[[joint]]
name = "j1"
type = "revolute"
parent = "base"
child = "arm"
translation = [0, 0, 100]
axis = [0, 1, 0]
[[weld]]
parent = "arm"
child = "weight"
translation = [300, 0, 0]
"""


def test_cad_point_mass_welded_to_a_moving_part(tmp_path):
    path = write(tmp_path, "pm.toml", CAD)
    arm = load_arm(path)
    body = arm.bodies[arm.body_index("arm")]
    assert body.mass == pytest.approx(0.7, rel=1e-15)
    # parallel axis: the arm's own 4e6 g mm^2 = 4e-3 kg m^2 plus both masses about the combined com x = 0.2143 m
    c = (0.5 * 0.15 + 0.2 * 0.31) / 0.7
    iyy = 4e-3 + 0.5 * (0.15 - c) ** 2 + 0.2 * (0.31 - c) ** 2
    assert body.com[0] == pytest.approx(c, rel=1e-14) and body.inertia[1][1] == pytest.approx(iyy, rel=1e-12)
    (r,) = analytic_only(pose_scenario(path, q=[30]))
    tau = 9.81 * 0.7 * c * np.cos(np.radians(30))  # holds the weight: hinge about +y, gravity -z, com at +x turned
    assert r.tau_eq[0] == pytest.approx(-tau, rel=1e-12) and r.tau_mujoco[0] == pytest.approx(r.tau_eq[0], rel=1e-12)
    # the same point mass moving alone is refused, naming its part
    alone = CAD.replace('[[weld]]\nparent = "arm"\nchild = "weight"\ntranslation = [300, 0, 0]',
                        '[[joint]]\nname = "j2"\ntype = "revolute"\nparent = "arm"\nchild = "weight"\n'
                        'translation = [300, 0, 0]\naxis = [0, 1, 0]')
    with pytest.raises(InputError, match=r"part\[2\]\.inertia.*'weight'.*mjMINVAL"):
        load_arm(write(tmp_path, "alone.toml", alone))


def test_simscape_point_mass_solid_welded_to_a_link(tmp_path):
    """A Simscape solid with mass and MoI = PoI = 0 (a point mass) welded to a moving link is imported; its body
    gets the mass at the point (parallel axis), and a load 'at its centre of mass' is at the solid's own."""
    from pathlib import Path

    from eqcheck.models.simscape import write_import

    data = Path(__file__).resolve().parent / "data" / "simscape" / "reference_parts_DataFile.m"
    text = data.read_text(encoding="utf-8")
    plain = tmp_path / "plain_DataFile.m"
    plain.write_text(text, encoding="utf-8")
    text = text.replace("smiData.Solid(4).mass = 0;  % kg\nsmiData.Solid(4).CoM = [0 0 0];  % mm",
                        "smiData.Solid(4).mass = 0.2;  % kg\nsmiData.Solid(4).CoM = [10 0 0];  % mm")
    p = tmp_path / "pm_DataFile.m"
    p.write_text(text, encoding="utf-8")
    write_import(p, out_toml=tmp_path / "pm.toml")
    write_import(plain, out_toml=tmp_path / "plain.toml")
    arm, ref = load_arm(tmp_path / "pm.toml"), load_arm(tmp_path / "plain.toml")
    marker = next(p.name for b in arm.bodies for p in b.parts if "Marker" in p.name)
    at = arm.default_point(marker)
    body, before = arm.bodies[at.body], ref.bodies[at.body]
    assert body.mass == pytest.approx(before.mass + 0.2, rel=1e-14)
    # the marker's own centre of mass: 10 mm along its frame's x, wherever that frame sits in the body
    _, pos, rot = arm.locate(marker)
    np.testing.assert_allclose(at.point, pos + rot @ [0.010, 0, 0], rtol=0, atol=1e-15)
    m0, c0 = before.mass, np.asarray(before.com)
    np.testing.assert_allclose(body.com, (m0 * c0 + 0.2 * np.asarray(at.point)) / (m0 + 0.2), rtol=1e-13, atol=1e-16)
