"""Forward kinematics and point Jacobians of `analysis.kinematics` (no MuJoCo here).

Closed forms (planar two-link, a slider, the order of two joints on one body, an
off-origin anchor) and properties on random trees: Jacobian columns equal central
finite differences of forward kinematics, batch == single, tree sparsity.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from eqcheck.analysis.kinematics import forward_kinematics, point_jacobian
from eqcheck.analysis.wrench import twist_shifting_matrix
from chains import cases, make_case, random_q
from eqcheck.models.arm import ArmModel, Body, Joint
from eqcheck.models.transforms import axis_angle_to_mat, rot_to_rotvec

I3 = ((1e-3, 0.0, 0.0), (0.0, 1e-3, 0.0), (0.0, 0.0, 1e-3))
SETTINGS = settings(max_examples=60, deadline=None)


def body(name, parent, pos=(0, 0, 0), quat=(1, 0, 0, 0), joints=(), mass=1.0, com=(0, 0, 0)):
    return Body(name=name, parent=parent, pos=pos, quat=quat, mass=mass, com=com, inertia=I3, joints=tuple(joints))


def planar_two_link(l1=0.254, l2=0.305) -> ArmModel:
    return ArmModel(
        name="planar",
        bodies=(
            body("link1", -1, joints=[Joint("q1", "revolute", (0, 0, 1))], com=(l1 / 2, 0, 0)),
            body("link2", 0, pos=(l1, 0, 0), joints=[Joint("q2", "revolute", (0, 0, 1))], com=(l2 / 2, 0, 0)),
        ),
    )


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


# ----------------------------------------------------------------------------- closed forms
def test_planar_two_link_forward_kinematics_and_jacobian_closed_form():
    """The lecture's G(q) = (l1 c1 + l2 c12, l1 s1 + l2 s12, q1 + q2) and its Jacobian."""
    l1, l2 = 0.254, 0.305
    arm = planar_two_link(l1, l2)
    q1, q2 = np.radians([135.0, -120.0])
    kin = forward_kinematics(arm, [q1, q2])
    tip = kin.point(1, (l2, 0, 0))
    expect = [l1 * np.cos(q1) + l2 * np.cos(q1 + q2), l1 * np.sin(q1) + l2 * np.sin(q1 + q2), 0.0]
    np.testing.assert_allclose(tip, expect, atol=1e-15)
    np.testing.assert_allclose(kin.rotations[1], rz(q1 + q2), atol=1e-15)
    np.testing.assert_allclose(kin.origins[1], [l1 * np.cos(q1), l1 * np.sin(q1), 0], atol=1e-15)
    np.testing.assert_allclose(kin.coms[0], [l1 / 2 * np.cos(q1), l1 / 2 * np.sin(q1), 0], atol=1e-15)
    jac = point_jacobian(arm, [q1, q2], 1, (l2, 0, 0))
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    lin = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12], [0, 0]])
    np.testing.assert_allclose(jac[3:], lin, atol=1e-15)
    np.testing.assert_allclose(jac[:3], [[0, 0], [0, 0], [1, 1]], atol=0)
    # the lecture's printed numbers (3 digits): J^T = [[-0.259, 0.115], [-0.0787, 0.295]]
    np.testing.assert_allclose(jac[3:5].T, [[-0.259, 0.115], [-0.0787, 0.295]], atol=6e-4)


def test_prismatic_joint_translates_along_its_world_axis():
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    quat = (np.cos(0.3), 0.0, 0.0, np.sin(0.3))  # body rotated 0.6 rad about z
    arm = ArmModel("slider", (body("s", -1, pos=(0.1, 0.2, 0.3), quat=quat, joints=[Joint("d", "prismatic", tuple(axis), anchor=(0.5, -0.5, 0.1))]),))
    kin = forward_kinematics(arm, [0.25])
    z = rz(0.6) @ axis
    np.testing.assert_allclose(kin.joint_axes[0], z, atol=1e-15)
    np.testing.assert_allclose(kin.origins[0], np.array([0.1, 0.2, 0.3]) + 0.25 * z, atol=1e-15)
    np.testing.assert_allclose(kin.rotations[0], rz(0.6), atol=1e-15)
    # the anchor is taken before the slide (MuJoCo's xanchor)
    np.testing.assert_allclose(kin.joint_anchors[0], np.array([0.1, 0.2, 0.3]) + rz(0.6) @ [0.5, -0.5, 0.1], atol=1e-15)
    jac = point_jacobian(arm, [0.25], 0, (0.3, 0.1, 0.2))
    np.testing.assert_allclose(jac[:, 0], np.r_[0, 0, 0, z], atol=1e-15)


def test_joints_of_one_body_apply_in_order():
    """Two hinges on one body, x then y: R = Rx(q1) Ry(q2) (not Ry Rx)."""
    arm = ArmModel("gimbal", (body("g", -1, joints=[Joint("a", "revolute", (1, 0, 0)), Joint("b", "revolute", (0, 1, 0))]),))
    q = [0.7, -0.4]
    kin = forward_kinematics(arm, q)
    expect = axis_angle_to_mat((1, 0, 0), 0.7) @ axis_angle_to_mat((0, 1, 0), -0.4)
    np.testing.assert_allclose(kin.rotations[0], expect, atol=1e-15)
    assert not np.allclose(expect, axis_angle_to_mat((0, 1, 0), -0.4) @ axis_angle_to_mat((1, 0, 0), 0.7))
    # the second axis is carried by the first rotation
    np.testing.assert_allclose(kin.joint_axes[1], axis_angle_to_mat((1, 0, 0), 0.7) @ [0, 1, 0], atol=1e-15)


def test_revolute_joint_turns_about_its_anchor():
    """A hinge about z through anchor (0.2, 0, 0): the anchor stays put, the origin circles it."""
    arm = ArmModel("offset", (body("b", -1, pos=(1.0, 0, 0), joints=[Joint("h", "revolute", (0, 0, 1), anchor=(0.2, 0, 0))]),))
    kin = forward_kinematics(arm, [np.pi / 2])
    np.testing.assert_allclose(kin.joint_anchors[0], [1.2, 0, 0], atol=1e-15)
    np.testing.assert_allclose(kin.origins[0], [1.2, -0.2, 0], atol=1e-15)
    np.testing.assert_allclose(kin.point(0, (0.2, 0, 0)), [1.2, 0, 0], atol=1e-15)


def test_tree_jacobian_columns_vanish_for_other_branches():
    """Two branches on one root: a point on branch A does not move with branch B's joint."""
    arm = ArmModel(
        "tree",
        (
            body("root", -1, joints=[Joint("j0", "revolute", (0, 0, 1))]),
            body("a", 0, pos=(0.3, 0, 0), joints=[Joint("ja", "revolute", (0, 1, 0))]),
            body("b", 0, pos=(0, 0.3, 0), joints=[Joint("jb", "prismatic", (1, 0, 0))]),
        ),
    )
    q = [0.3, -0.2, 0.1]
    ja = point_jacobian(arm, q, "a", (0.1, 0.2, 0.3))
    jb = point_jacobian(arm, q, 2, (0.1, 0.2, 0.3))
    assert np.all(ja[:, 2] == 0) and np.any(ja[:, 1] != 0) and np.any(ja[:, 0] != 0)
    assert np.all(jb[:, 1] == 0) and np.any(jb[:, 2] != 0)
    assert np.all(point_jacobian(arm, q, 0, (1, 1, 1))[:, 1:] == 0)


# ----------------------------------------------------------------------------- properties
def _fd_jacobian(arm, q, body_index, point, h=1e-6):
    """Central differences of forward kinematics: linear from point positions,
    angular from the rotation difference R(q + h e_j) R(q - h e_j)^T."""
    nq = len(q)
    jac = np.zeros((6, nq))
    for j in range(nq):
        dq = np.zeros(nq)
        dq[j] = h
        kp = forward_kinematics(arm, q + dq)
        km = forward_kinematics(arm, q - dq)
        jac[3:, j] = (kp.point(body_index, point) - km.point(body_index, point)) / (2 * h)
        drot = kp.rotations[body_index] @ km.rotations[body_index].T
        jac[:3, j] = rot_to_rotvec(drot) / (2 * h)
    return jac


@SETTINGS
@given(cases())
def test_jacobian_columns_equal_finite_differences(case):
    rng = np.random.default_rng(case.seed + 1)
    arm = case.arm
    for b in rng.choice(len(arm.bodies), size=min(3, len(arm.bodies)), replace=False):
        point = rng.uniform(-0.5, 0.5, size=3)
        jac = point_jacobian(arm, case.q, int(b), point)
        fd = _fd_jacobian(arm, case.q, int(b), point)
        # truncation O(h^2) ~ 1e-12, rounding ~ 1e-16 / 1e-6 = 1e-10
        np.testing.assert_allclose(jac, fd, rtol=0, atol=2e-8 * (1 + np.abs(jac).max()))


@SETTINGS
@given(cases())
def test_batched_kinematics_equal_single_configurations(case):
    rng = np.random.default_rng(case.seed + 2)
    arm = case.arm
    qs = random_q(rng, arm, nbatch=5)
    batch = forward_kinematics(arm, qs)
    point = rng.uniform(-0.3, 0.3, size=3)
    b = int(rng.integers(len(arm.bodies)))
    jb = point_jacobian(arm, qs, b, point)
    assert jb.shape == (5, 6, arm.nq)
    assert batch.rotations.shape == (5, len(arm.bodies), 3, 3)
    assert batch.joint_anchors.shape == (5, arm.nq, 3)
    for k in range(5):
        single = forward_kinematics(arm, qs[k])
        for name in ("rotations", "origins", "coms", "joint_axes", "joint_anchors"):
            np.testing.assert_allclose(getattr(batch, name)[k], getattr(single, name), rtol=0, atol=1e-14)
        np.testing.assert_allclose(jb[k], point_jacobian(arm, qs[k], b, point), rtol=0, atol=1e-14)
    # two batch dimensions
    j2 = point_jacobian(arm, qs.reshape(5, 1, arm.nq), b, point)
    assert j2.shape == (5, 1, 6, arm.nq)
    np.testing.assert_allclose(j2[:, 0], jb, rtol=0, atol=1e-14)


@SETTINGS
@given(cases())
def test_rotations_are_proper_and_jacobian_shifts_like_a_twist(case):
    """R^T R = I, det R = 1; J at p = twist_shifting_matrix(p - c) @ J at c."""
    arm, q = case.arm, case.q
    kin = forward_kinematics(arm, q)
    for r in kin.rotations:
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert abs(np.linalg.det(r) - 1) < 1e-12
    np.testing.assert_allclose(np.linalg.norm(kin.joint_axes, axis=-1), 1.0, atol=1e-14)
    b = len(arm.bodies) - 1
    c_local, p_local = np.array(arm.bodies[b].com), np.array([0.3, -0.1, 0.2])
    jc = point_jacobian(arm, q, b, c_local)
    jp = point_jacobian(arm, q, b, p_local)
    r = kin.point(b, p_local) - kin.point(b, c_local)
    np.testing.assert_allclose(jp, twist_shifting_matrix(r) @ jc, atol=1e-13)


def test_kinematics_is_immutable():
    case = make_case(3, 4)
    kin = forward_kinematics(case.arm, case.q)
    with pytest.raises(ValueError):
        kin.origins[0, 0] = 1.0
    with pytest.raises(Exception):
        kin.origins = None


# ----------------------------------------------------------------------------- bad input
def test_bad_q_shape_names_argument_and_sizes():
    arm = planar_two_link()
    with pytest.raises(ValueError, match=r"q: expected shape \(nq,\) or \(nbatch x nq\) with nq = 2, got shape \(3,\)"):
        forward_kinematics(arm, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"q:.*\(4, 1\)"):
        point_jacobian(arm, np.zeros((4, 1)), 0, (0, 0, 0))
    with pytest.raises(ValueError, match="point: expected shape"):
        point_jacobian(arm, [0, 0], 0, (0, 0))
    with pytest.raises(ValueError, match="body: index 5 out of range for 2 bodies"):
        point_jacobian(arm, [0, 0], 5, (0, 0, 0))
    with pytest.raises(ValueError, match="q: contains non-finite"):
        forward_kinematics(arm, [np.nan, 0])


def test_zero_axis_is_rejected():
    arm = ArmModel("bad", (body("b", -1, joints=[Joint("z", "revolute", (0, 0, 0))]),))
    with pytest.raises(ValueError, match="joint 'z': axis"):
        forward_kinematics(arm, [0.0])
