"""Closed-form statics: every number here is derived by hand in the docstrings.

Sign convention under test (the seed report's): tau_eq is what the motors apply
to hold the pose, tau_eq = -J^T W_ext with W_ext = [moment; force] the load the
environment applies ON the arm.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from eqcheck.analysis.kinematics import forward_kinematics, point_jacobian
from eqcheck.analysis.singularity import analyse
from eqcheck.analysis.statics import forward_statics, tau_eq_jacobian, tau_eq_recursive
from eqcheck.analysis.wrench import (
    Load,
    LoadBatch,
    fm_to_mf,
    mf_to_fm,
    resolve_load,
    shift_wrench,
    shifting_matrix,
    twist_shifting_matrix,
)
from eqcheck.models.arm import ArmModel, Body, Joint, PartFrame
from eqcheck.models.transforms import skew

I3 = ((1e-3, 0.0, 0.0), (0.0, 1e-3, 0.0), (0.0, 0.0, 1e-3))
G = 9.81
S2 = 1.0 / np.sqrt(2.0)


def body(name, parent, pos=(0, 0, 0), quat=(1, 0, 0, 0), joints=(), mass=0.0, com=(0, 0, 0), parts=()):
    return Body(name=name, parent=parent, pos=pos, quat=quat, mass=mass, com=com, inertia=I3,
                joints=tuple(joints), parts=tuple(parts))


def both(arm, q, loads=(), gravity=True):
    """tau_eq by both methods, asserted equal, returned once."""
    t1 = tau_eq_jacobian(arm, q, loads, gravity=gravity)
    t2 = tau_eq_recursive(arm, q, loads, gravity=gravity).tau
    np.testing.assert_allclose(t1, t2, rtol=1e-12, atol=1e-14)
    return t1


def planar(l1=0.254, l2=0.305, m1=0.0, m2=0.0, gravity=(0.0, -G, 0.0)):
    """Two hinges about z; link i along its body x axis (the lecture's limb)."""
    return ArmModel(
        name="planar",
        bodies=(
            body("link1", -1, joints=[Joint("q1", "revolute", (0, 0, 1))], mass=m1, com=(l1 / 2, 0, 0)),
            body("link2", 0, pos=(l1, 0, 0), joints=[Joint("q2", "revolute", (0, 0, 1))], mass=m2, com=(l2 / 2, 0, 0)),
        ),
        gravity=gravity,
    )


# ----------------------------------------------------------------------------- lecture example
def test_lecture_worked_example_endpoint_force():
    """Lecture notes: l1 = 0.254 m, l2 = 0.305 m, q = (135 deg, -120 deg); to push the
    environment with f = (0, -1, 0) N the joints need tau = J^T f = [-0.115, -0.295] N m.

    The lecture's f is the force the ARM applies to the environment. By Newton's third
    law the environment applies W_ext = -f = (0, +1, 0) N on the arm's endpoint, and the
    report's tau_eq = -J^T W_ext = -J^T (-f) = J^T f: the same numbers, same signs.
    Closed form: J^T f = [-(l1 c1 + l2 c12), -l2 c12] for f = -y.
    """
    l1, l2 = 0.254, 0.305
    arm = planar(l1, l2)
    q = np.radians([135.0, -120.0])
    f_arm_on_env = np.array([0.0, -1.0, 0.0])
    w_ext = Load(body=1, point=(l2, 0, 0), force=-f_arm_on_env)
    tau = both(arm, q, [w_ext], gravity=False)
    np.testing.assert_allclose(tau, [-0.115, -0.295], atol=6e-4)  # the lecture's 3 digits
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    np.testing.assert_allclose(tau, [-(l1 * c1 + l2 * c12), -l2 * c12], rtol=1e-14)
    # and literally tau = J^T f with the lecture's Jacobian
    jac = point_jacobian(arm, q, 1, (l2, 0, 0))
    np.testing.assert_allclose(tau, jac[3:].T @ f_arm_on_env, rtol=1e-14)


# ----------------------------------------------------------------------------- pendulum
@pytest.mark.parametrize("theta_deg", [0.0, 17.0, 45.0, 90.0, 135.0, -60.0, 180.0])
def test_inverted_pendulum_holding_torque(theta_deg):
    """A rod of mass m, length l, hinged at its base about +y, at angle theta from the
    upward vertical (theta > 0 tips it towards +x). Lecture: at rest
    T_A = m g (l/2) sin(theta), T_A opposing the fall. With c = (l/2)(sin t, 0, cos t)
    and g = (0, 0, -g) the weight's moment about the hinge is c x m g =
    (0, +m g (l/2) sin t, 0) (it increases theta), so the motor holds with
    tau_eq = -m g (l/2) sin(theta) about +y (= -T_A in the theta-positive sense).
    """
    m, l = 2.5, 0.8
    theta = np.radians(theta_deg)
    arm = ArmModel("pendulum", (body("rod", -1, joints=[Joint("hinge", "revolute", (0, 1, 0))], mass=m, com=(0, 0, l / 2)),),
                   gravity=(0.0, 0.0, -G))
    tau = both(arm, [theta])
    np.testing.assert_allclose(tau, [-m * G * (l / 2) * np.sin(theta)], rtol=1e-13, atol=1e-13)
    # the gravity torque is conservative: tau_eq = +dV/dtheta, V = -m g . c = m g (l/2) cos(theta)
    h = 1e-6
    potential = [-m * np.dot(arm.gravity, forward_kinematics(arm, [theta + s * h]).coms[0]) for s in (1, -1)]
    np.testing.assert_allclose(tau, [(potential[0] - potential[1]) / (2 * h)], atol=1e-8)


# ----------------------------------------------------------------------------- prismatic
def test_prismatic_joint_load_along_and_across_its_axis():
    """A slider inclined at alpha = 30 deg in the x-z plane, axis z = (cos a, 0, sin a),
    carrying a block of mass m and an external force F at a point off the axis.

    Only the component of a force along the axis needs motor force: tau = -z . F_total.
    Weight: -z . (0, 0, -m g) = +m g sin(a) (the motor pushes up the slope).
    F along the axis (5 N uphill): -5 N. F across the axis (any point, any magnitude): 0.
    A couple on a slider body: 0 (the joint's structure carries every moment).
    """
    a = np.radians(30.0)
    z = np.array([np.cos(a), 0.0, np.sin(a)])
    m = 3.0
    arm = ArmModel("slope", (body("block", -1, joints=[Joint("slide", "prismatic", tuple(z))], mass=m, com=(0.05, 0.1, 0.0)),),
                   gravity=(0.0, 0.0, -G))
    q = [0.4]
    np.testing.assert_allclose(both(arm, q), [m * G * np.sin(a)], rtol=1e-14)
    along = Load(0, point=(0.3, -0.2, 0.1), force=5.0 * z)
    np.testing.assert_allclose(both(arm, q, [along], gravity=False), [-5.0], rtol=1e-14)
    across = np.cross(z, [0.3, 1.0, -0.2])
    assert abs(across @ z) < 1e-15
    np.testing.assert_allclose(both(arm, q, [Load(0, (0.5, 0.5, 0.5), force=40 * across)], gravity=False), [0.0], atol=1e-13)
    np.testing.assert_allclose(both(arm, q, [Load(0, (0.1, 0, 0), moment=(3.0, -2.0, 7.0))], gravity=False), [0.0], atol=0)
    # all together: superposition
    total = both(arm, q, [along, Load(0, (0.5, 0.5, 0.5), force=40 * across)])
    np.testing.assert_allclose(total, [m * G * np.sin(a) - 5.0], rtol=1e-13)
    # the across-axis force is carried by the joint structure: it appears in the reaction
    rec = tau_eq_recursive(arm, q, [Load(0, (0.5, 0.5, 0.5), force=40 * across)], gravity=False)
    np.testing.assert_allclose(rec.reaction_force[0], -40 * across, atol=1e-13)
    np.testing.assert_allclose(rec.constraint_force[0], -40 * across, atol=1e-13)


# ----------------------------------------------------------------------------- pure moment
def test_pure_moment_on_a_link():
    """A free couple M about +z on link 2 of the planar arm needs tau_eq = [-M, -M]
    whatever its point and pose (both hinges are about z and both carry link 2);
    on link 1, [-M, 0]; a couple about x (normal to the hinges): [0, 0]."""
    arm = planar()
    q = [0.4, 1.1]
    M = 1.2
    for point in [(0, 0, 0), (0.3, -0.7, 2.0)]:
        np.testing.assert_allclose(both(arm, q, [Load(1, point, moment=(0, 0, M))], gravity=False), [-M, -M], rtol=1e-15)
    np.testing.assert_allclose(both(arm, q, [Load(0, (0.1, 0, 0), moment=(0, 0, M))], gravity=False), [-M, 0.0], rtol=1e-15)
    np.testing.assert_allclose(both(arm, q, [Load(1, (0.1, 0, 0), moment=(M, 0, 0))], gravity=False), [0.0, 0.0], atol=0)


# ----------------------------------------------------------------------------- force through an axis
def test_force_through_a_joint_axis_needs_no_torque_there():
    """Planar arm: a force on link 2 whose line of action passes through joint 2's
    anchor (l1 c1, l1 s1) needs tau_2 = 0, and tau_1 = -(p1 x F)_z with p1 the anchor
    (slide the force along its line to the anchor). A force parallel to a hinge axis
    (here z) needs no torque from any hinge."""
    l1, l2 = 0.254, 0.305
    arm = planar(l1, l2)
    q = np.array([0.6, -0.9])
    kin = forward_kinematics(arm, q)
    anchor2 = kin.joint_anchors[1]
    tip_local = np.array([l2, 0.0, 0.0])
    tip = kin.point(1, tip_local)
    force = 3.0 * (tip - anchor2) / np.linalg.norm(tip - anchor2)  # along the link, through joint 2
    tau = both(arm, q, [Load(1, tip_local, force)], gravity=False)
    assert abs(tau[1]) < 1e-15
    np.testing.assert_allclose(tau[0], -np.cross(anchor2, force)[2], rtol=1e-13)
    np.testing.assert_allclose(both(arm, q, [Load(1, (0.2, 0.1, 0), (0, 0, 4.0))], gravity=False), [0, 0], atol=0)


# ----------------------------------------------------------------------------- 3D skew chain
def skew_chain():
    """Body 0 at (0, 0, 0.5), hinge about z; body 1 at (0.4, 0, 0) in body 0, hinge
    about u = (0, 1, 1)/sqrt2 through its origin; body 2 at (0.2, 0, 0) in body 1,
    slider along w = (1, 0, 1)/sqrt2."""
    return ArmModel(
        name="skew",
        bodies=(
            body("b0", -1, pos=(0, 0, 0.5), joints=[Joint("j1", "revolute", (0, 0, 1))]),
            body("b1", 0, pos=(0.4, 0, 0), joints=[Joint("j2", "revolute", (0, 1, 1))]),
            body("b2", 1, pos=(0.2, 0, 0), joints=[Joint("j3", "prismatic", (1, 0, 1))]),
        ),
    )


def test_3d_chain_with_skew_axes_hand_computed():
    """q = (pi/2, pi, 0.1), load F = (1, 2, 3) N and couple M = (0.5, 0, 0) N m at
    (0.1, 0, 0) in body 2; s = 1/sqrt2. By hand:

    R0 = Rz(90): x -> y, y -> -x. z1 = (0, 0, 1), a1 = (0, 0, 0.5).
    Body 1 origin a2 = (0, 0.4, 0.5); z2 = R0 u = s(-1, 0, 1).
    Rotation by pi about u is 2uu^T - I = [[-1,0,0],[0,0,1],[0,1,0]], so
    R1 = R0 (2uu^T - I) = [[0,0,-1],[-1,0,0],[0,1,0]].
    Body 2 before the slide: (0, 0.4, 0.5) + R1 (0.2, 0, 0) = (0, 0.2, 0.5);
    z3 = R1 w = s(-1, -1, 0); after: o2 = (-0.1 s, 0.2 - 0.1 s, 0.5).
    Point p = o2 + R1 (0.1, 0, 0) = (-0.1 s, 0.1 - 0.1 s, 0.5).
    tau1 = -z1.((p - a1) x F) = -((-0.1 s) 2 - (0.1 - 0.1 s) 1) = 0.1 + 0.1 s
    tau2 = -z2.(M + (p - a2) x F); p - a2 = (-0.1 s, -0.3 - 0.1 s, 0),
           (p - a2) x F = (-0.9 - 0.3 s, 0.3 s, 0.3 - 0.1 s),
           z2.(...) = s (0.9 + 0.3 s + 0.3 - 0.1 s) = 1.2 s + 0.1, z2.M = -0.5 s
           tau2 = -(0.7 s + 0.1)
    tau3 = -z3.F = 3 s
    """
    arm = skew_chain()
    q = [np.pi / 2, np.pi, 0.1]
    load = Load(2, (0.1, 0, 0), force=(1, 2, 3), moment=(0.5, 0, 0))
    expect = [0.1 + 0.1 * S2, -(0.7 * S2 + 0.1), 3 * S2]
    np.testing.assert_allclose(both(arm, q, [load], gravity=False), expect, rtol=1e-14)
    kin = forward_kinematics(arm, q)
    np.testing.assert_allclose(kin.point(2, (0.1, 0, 0)), [-0.1 * S2, 0.1 - 0.1 * S2, 0.5], atol=1e-15)
    np.testing.assert_allclose(kin.joint_axes, [[0, 0, 1], [-S2, 0, S2], [-S2, -S2, 0]], atol=1e-15)


def test_3d_chain_gravity_hand_computed():
    """The skew chain with a 2 kg point mass at body 2's origin, g = (0, 0, -9.81):
    tau1 = -z1.((o2 - a1) x m g) = 0 (vertical weight, vertical axis);
    tau2 = -z2.((o2 - a2) x m g), o2 - a2 = (-0.1 s, -0.2 - 0.1 s, 0),
           (o2 - a2) x (0, 0, -m g) = m g (0.2 + 0.1 s, -0.1 s, 0), z2. = -s m g (0.2 + 0.1 s)
           tau2 = s m g (0.2 + 0.1 s);
    tau3 = -z3.(m g) = 0 (horizontal slider)."""
    base = skew_chain()
    b2 = base.bodies[2]
    arm = ArmModel("skew-heavy", base.bodies[:2] + (Body(b2.name, b2.parent, b2.pos, b2.quat, 2.0, (0, 0, 0), I3, b2.joints),),
                   gravity=(0, 0, -G))
    tau = both(arm, [np.pi / 2, np.pi, 0.1])
    np.testing.assert_allclose(tau, [0.0, S2 * 2.0 * G * (0.2 + 0.1 * S2), 0.0], atol=1e-14)


# ----------------------------------------------------------------------------- shifting law and S
def test_shifting_law_and_orders():
    """n_c = n_p + (p - c) x f; force unchanged; matrix and function agree; the chapter's
    example: a force f through p has zero moment about any point on its line."""
    rng = np.random.default_rng(0)
    w = rng.normal(size=6)
    r = rng.normal(size=3)
    shifted = shift_wrench(w, r)
    np.testing.assert_allclose(shifted[:3], w[:3] + np.cross(r, w[3:]), rtol=1e-15)
    np.testing.assert_allclose(shifted[3:], w[3:], rtol=0)
    np.testing.assert_allclose(shifting_matrix(r) @ w, shifted, rtol=1e-14)
    np.testing.assert_allclose(twist_shifting_matrix(r), shifting_matrix(r).T, rtol=0)
    np.testing.assert_allclose(shifting_matrix(r) @ shifting_matrix(-r), np.eye(6), atol=1e-15)
    f = np.array([1.0, 2.0, -1.0])
    assert np.allclose(shift_wrench(np.r_[0, 0, 0, f], 2.5 * f)[:3], 0)  # shift along the line
    np.testing.assert_allclose(mf_to_fm(w), np.r_[w[3:], w[:3]], rtol=0)
    np.testing.assert_allclose(fm_to_mf(mf_to_fm(w)), w, rtol=0)
    # power is invariant: (X W_p) . T_c = W_p . (X^T T_c)
    t = rng.normal(size=6)
    assert abs((shifting_matrix(r) @ w) @ t - w @ (twist_shifting_matrix(r) @ t)) < 1e-12


def test_report_S_matrix_is_the_twist_form_and_loses_the_moment():
    """The seed report's S = [[I, 0], [-[r_p/c x], I]], coded as [[I, 0], [[v x], I]] with
    v = c - p, is twist_shifting_matrix(p - c) = shifting_matrix(p - c)^T. Applied to a
    force [0; f] off the centre of mass it returns [0; f]: the moment (p - c) x f is lost.
    One link, hinge z at the origin, c = (0.1, 0, 0), f = (0, -1, 0) N at p = (0.2, 0, 0):
    correct tau_eq = -(p x f)_z = +0.2 N m; with the report's S: +0.1 N m (as if at c).
    A couple M = (0, 0, 1) N m at p gains a spurious 'force' (c - p) x M = (0, 0.1, 0)."""
    c, p = np.array([0.1, 0, 0]), np.array([0.2, 0, 0])
    s_report = np.block([[np.eye(3), np.zeros((3, 3))], [skew(c - p), np.eye(3)]])
    np.testing.assert_allclose(s_report, twist_shifting_matrix(p - c), rtol=0)
    w = np.r_[0, 0, 0, 0, -1.0, 0]
    np.testing.assert_allclose(s_report @ w, w, rtol=0)  # moment lost
    np.testing.assert_allclose(shifting_matrix(p - c) @ w, [0, 0, -0.1, 0, -1, 0], atol=1e-17)
    arm = ArmModel("one", (body("link", -1, joints=[Joint("j", "revolute", (0, 0, 1))], mass=1.0, com=tuple(c)),))
    jc = point_jacobian(arm, [0.0], 0, c)
    assert np.isclose((-jc.T @ (s_report @ w))[0], 0.1)
    np.testing.assert_allclose(both(arm, [0.0], [Load(0, p, (0, -1, 0))], gravity=False), [0.2], rtol=1e-15)
    np.testing.assert_allclose(s_report @ np.r_[0, 0, 1.0, 0, 0, 0], [0, 0, 1, 0, 0.1, 0], atol=1e-17)


# ----------------------------------------------------------------------------- reactions
def test_reactions_of_a_planar_arm_by_hand():
    """Planar arm, link masses m1, m2 at mid-link, q = (0, 0) (stretched along x), g = -y.
    Joint 2 carries link 2: force m2 g up, moment about its anchor m2 g l2/2 (+z);
    joint 1 carries both: force (m1 + m2) g, moment m1 g l1/2 + m2 g (l1 + l2/2).
    tau = z . moment (the whole moment is motor torque here; no constraint moment)."""
    l1, l2, m1, m2 = 0.3, 0.2, 1.5, 0.8
    arm = planar(l1, l2, m1, m2)
    rec = tau_eq_recursive(arm, [0.0, 0.0])
    np.testing.assert_allclose(rec.reaction_force, [[0, (m1 + m2) * G, 0], [0, m2 * G, 0]], rtol=1e-15)
    m_1 = m1 * G * l1 / 2 + m2 * G * (l1 + l2 / 2)
    m_2 = m2 * G * l2 / 2
    np.testing.assert_allclose(rec.reaction_moment, [[0, 0, m_1], [0, 0, m_2]], rtol=1e-15)
    np.testing.assert_allclose(rec.tau, [m_1, m_2], rtol=1e-15)
    np.testing.assert_allclose(rec.constraint_moment, 0, atol=1e-15)
    np.testing.assert_allclose(rec.joint_anchors, [[0, 0, 0], [l1, 0, 0]], atol=0)
    np.testing.assert_allclose(tau_eq_jacobian(arm, [0.0, 0.0]), [m_1, m_2], rtol=1e-15)


# ----------------------------------------------------------------------------- batching API
def test_pose_by_payload_sweep_without_loops():
    """q (npose x 1 x nq) with per-payload forces (npayload x nload x 3) gives
    (npose x npayload x nq), equal to the loops over both."""
    arm = planar(0.3, 0.25, 1.0, 0.7)
    rng = np.random.default_rng(5)
    qs = rng.uniform(-np.pi, np.pi, size=(6, 2))
    masses = np.array([0.0, 0.5, 1.0, 2.0])
    forces = masses[:, None, None] * np.array([[0.0, -G, 0.0]])[None]  # 4 x 1 x 3
    batch = LoadBatch(bodies=[1], points=[[0.25, 0, 0]], forces=forces, moments=np.zeros((1, 3)))
    t1 = tau_eq_jacobian(arm, qs[:, None, :], batch)
    t2 = tau_eq_recursive(arm, qs[:, None, :], batch).tau
    assert t1.shape == t2.shape == (6, 4, 2)
    for i in range(6):
        for k in range(4):
            single = tau_eq_jacobian(arm, qs[i], [Load(1, (0.25, 0, 0), forces[k, 0])])
            np.testing.assert_allclose(t1[i, k], single, rtol=1e-14, atol=1e-14)
            np.testing.assert_allclose(t2[i, k], single, rtol=1e-13, atol=1e-14)
    # a payload at the tip is like a heavier link 2: linear in the payload mass
    np.testing.assert_allclose(t1[:, 3] - t1[:, 0], 2 * (t1[:, 2] - t1[:, 0]), atol=1e-12)


def test_gravity_override_and_off():
    arm = planar(0.3, 0.25, 1.0, 0.7)
    q = [0.3, 0.4]
    np.testing.assert_allclose(tau_eq_jacobian(arm, q, gravity=(0, -G, 0)), tau_eq_jacobian(arm, q), rtol=0)
    np.testing.assert_allclose(tau_eq_jacobian(arm, q, gravity=False), 0, atol=0)
    gs = np.array([[0, -G, 0], [0, G, 0], [0, 0, -G]])
    t = tau_eq_jacobian(arm, q, gravity=gs)
    np.testing.assert_allclose(t[1], -t[0], rtol=1e-15)
    np.testing.assert_allclose(t[2], 0, atol=1e-15)  # gravity along the hinge axes


# ----------------------------------------------------------------------------- forward statics
def six_r_arm():
    """An elbow arm with a spherical wrist (Puma-like, no offsets): hinges z, y, y at
    heights 0, 0.3, 0.8 and a wrist z, y, z intersecting at 1.2 m at q = 0."""
    return ArmModel(
        name="6R",
        bodies=(
            body("base", -1, joints=[Joint("j1", "revolute", (0, 0, 1))]),
            body("shoulder", 0, pos=(0, 0, 0.3), joints=[Joint("j2", "revolute", (0, 1, 0))]),
            body("elbow", 1, pos=(0, 0, 0.5), joints=[Joint("j3", "revolute", (0, 1, 0))]),
            body("w1", 2, pos=(0, 0, 0.4), joints=[Joint("j4", "revolute", (0, 0, 1))]),
            body("w2", 3, joints=[Joint("j5", "revolute", (0, 1, 0))]),
            body("w3", 4, joints=[Joint("j6", "revolute", (0, 0, 1))]),
        ),
    )


def test_forward_statics_round_trip_and_sign():
    """tau = tau_eq(W) => forward_statics(tau) = W (rank 6), including the weights."""
    base = six_r_arm()
    arm = ArmModel(base.name, tuple(Body(b.name, b.parent, b.pos, b.quat, 1.0 + i, (0.01, 0.02, 0.05), I3, b.joints)
                                    for i, b in enumerate(base.bodies)))
    q = np.array([0.3, 0.4, 0.9, -0.5, 1.0, 0.2])
    w = np.array([0.3, -0.2, 0.5, 4.0, -1.0, 2.0])  # [moment; force] at the point
    point = (0.05, 0.0, 0.1)
    tau = tau_eq_jacobian(arm, q, [Load(5, point, force=w[3:], moment=w[:3])])
    fs = forward_statics(arm, q, tau, body=5, point=point)
    assert fs.rank == 6 and fs.unique and fs.consistent
    np.testing.assert_allclose(fs.wrench, w, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(fs.force, w[3:], rtol=1e-9)
    # without the weight torques the same tau means a different (heavier-looking) load
    fs0 = forward_statics(arm, q, tau, body=5, point=point, gravity=False)
    assert not np.allclose(fs0.wrench, w)
    # batched
    fsb = forward_statics(arm, np.stack([q, q]), np.stack([tau, tau]), body="w3", point=point)
    np.testing.assert_allclose(fsb.wrench, [w, w], rtol=1e-9, atol=1e-10)


def test_forward_statics_underdetermined_and_inconsistent():
    """nq = 2 < 6: J^T W = -tau has a 4-dim family; we get the minimum-norm member,
    exact. A 7-joint chain (nq > 6) with an arbitrary tau is inconsistent: residual > 0."""
    arm = planar()
    q = [0.5, 0.7]
    tau = np.array([0.3, -0.2])
    fs = forward_statics(arm, q, tau, body=1, point=(0.305, 0, 0), gravity=False)
    assert fs.rank == 2 and not fs.unique and fs.consistent and fs.residual < 1e-14
    jac = point_jacobian(arm, q, 1, (0.305, 0, 0))
    np.testing.assert_allclose(-jac.T @ fs.wrench, tau, atol=1e-14)
    base = six_r_arm()
    seven = ArmModel("7R", base.bodies + (body("w4", 5, pos=(0.1, 0, 0), joints=[Joint("j7", "revolute", (1, 0, 0))]),))
    fs7 = forward_statics(seven, np.full(7, 0.3), np.arange(1.0, 8.0), body=6, point=(0, 0, 0), gravity=False)
    assert fs7.rank == 6 and fs7.unique and not fs7.consistent and fs7.residual > 1e-3


# ----------------------------------------------------------------------------- singularities
def test_extended_elbow_singularity_and_its_reciprocal_wrench():
    """The 6R arm with the elbow straight (q3 = 0), leaning (q2 = 0.5), wrist bent
    (q5 = pi/2): o2, o3 and the wrist centre o5 are collinear, so rank J(o5) = 5 and
    the reciprocal wrench is a pure force along the arm through o5 (it meets all six
    axes: statics chapter, case ii). It needs no joint torque at all. With q3 = 0.4
    the pose is regular."""
    arm = six_r_arm()
    q = np.array([0.2, 0.5, 0.0, 0.3, np.pi / 2, -0.4])
    rep = analyse(arm, q, body=5, point=(0, 0, 0))
    assert rep.rank == 5 and rep.singular and rep.reciprocal_wrenches.shape == (6, 1)
    assert rep.flag.startswith("SINGULAR")
    recip = rep.reciprocal_wrenches[:, 0]
    kin = forward_kinematics(arm, q)
    direction = kin.origins[5] - kin.origins[1]
    direction /= np.linalg.norm(direction)
    np.testing.assert_allclose(np.abs(recip), np.abs(np.r_[0, 0, 0, direction]), atol=1e-12)
    assert "pure force" in rep.descriptions[0]
    np.testing.assert_allclose(rep.jacobian.T @ recip, 0, atol=1e-12)
    load = Load(5, (0, 0, 0), force=7.0 * recip[3:], moment=7.0 * recip[:3])
    np.testing.assert_allclose(tau_eq_jacobian(arm, q, [load], gravity=False), 0, atol=1e-12)
    regular = analyse(arm, q + np.array([0, 0, 0.4, 0, 0, 0]), body=5, point=(0, 0, 0))
    assert regular.rank == 6 and not regular.singular and regular.reciprocal_wrenches.shape == (6, 0)
    assert np.isfinite(regular.condition_number) and regular.flag.startswith("regular")
    assert np.isinf(rep.condition_number) or rep.condition_number > 1e12


def test_few_joints_are_regular_but_have_reciprocal_wrenches():
    """The planar arm: rank 2 = min(6, 2), regular, and 4 reciprocal wrenches (the
    plane's normal force, the in-plane couples, and a force through both hinges)."""
    arm = planar()
    rep = analyse(arm, [0.4, 0.8], body=1, point=(0.305, 0, 0))
    assert rep.rank == 2 and not rep.singular and rep.reciprocal_wrenches.shape == (6, 4)
    np.testing.assert_allclose(rep.reciprocal_wrenches.T @ rep.reciprocal_wrenches, np.eye(4), atol=1e-14)
    np.testing.assert_allclose(rep.jacobian.T @ rep.reciprocal_wrenches, 0, atol=1e-15)
    stretched = analyse(arm, [0.4, 0.0], body=1, point=(0.305, 0, 0))
    assert stretched.rank == 2  # the 6 x 2 J keeps rank 2 (angular rows); the planar 2 x 2 part is singular
    with pytest.raises(ValueError, match="q: analyse takes one configuration"):
        analyse(arm, np.zeros((2, 2)), body=1, point=(0, 0, 0))
    # a point on the first link is moved by one joint only: rank 1 = min(6, 1) is regular, not singular
    first = analyse(arm, [0.4, 0.8], body=0, point=(0.1, 0, 0))
    assert first.rank == 1 and not first.singular and "1 joints moving" in first.flag
    assert first.reciprocal_wrenches.shape == (6, 5)


def test_a_body_no_joint_moves_is_flagged_fixed_not_regular():
    """A body welded to the ground (no joint moves it): a load on it changes no torque, and the flag says so
    (it said 'regular: rank 0 ... condition number inf'); negative control: the moving link is regular."""
    arm = ArmModel(name="grounded", bodies=(
        body("plinth", -1, mass=2.0, com=(0, 0, 0.1)),
        body("link", 0, pos=(0, 0, 0.2), joints=[Joint("q1", "revolute", (0, 1, 0))], mass=1.0, com=(0.3, 0, 0))),
        gravity=(0.0, 0.0, -G))
    rep = analyse(arm, [0.3], body=0, point=(0.05, 0, 0))
    assert rep.rank == 0 and not rep.singular and rep.flag.startswith("fixed: no joint moves this body"), rep.flag
    load = Load(0, (0.05, 0, 0), force=(3.0, -2.0, 5.0), moment=(0.1, 0.2, 0.3))
    np.testing.assert_allclose(both(arm, [0.3], [load], gravity=False), 0, atol=0)
    moving = analyse(arm, [0.3], body=1, point=(0.3, 0, 0))
    assert moving.flag.startswith("regular") and moving.rank == 1


# ----------------------------------------------------------------------------- loads API
def test_resolve_load_from_body_and_part_names():
    """A part named 'tool' sits at (0.1, 0, 0) in body 'link2', rotated 90 deg about z:
    part point (0.05, 0, 0) is body point (0.1, 0.05, 0). No point: the tool's own centre of mass, or its
    origin while it has no mass (never the body's combined com); the body's own com for the body's name."""
    tool = PartFrame("tool", pos=(0.1, 0, 0), quat=(np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)))
    base = planar(m1=1.0, m2=1.0)
    b2 = base.bodies[1]
    arm = ArmModel(base.name, (base.bodies[0], Body(b2.name, b2.parent, b2.pos, b2.quat, b2.mass, b2.com, I3, b2.joints, parts=(tool,))))
    ld = resolve_load(arm, body_or_part="tool", point=(0.05, 0, 0), force=(1, 2, 3), moment=(0, 0, 1))
    assert ld.body == 1
    np.testing.assert_allclose(ld.point, (0.1, 0.05, 0.0), atol=1e-16)
    assert ld.force == (1.0, 2.0, 3.0) and ld.moment == (0.0, 0.0, 1.0)
    np.testing.assert_allclose(resolve_load(arm, body_or_part="tool", force=(0, 1, 0)).point, (0.1, 0, 0), atol=0)
    np.testing.assert_allclose(resolve_load(arm, body_or_part=b2.name, force=(0, 1, 0)).point, b2.com, atol=0)
    heavy = dataclasses.replace(tool, mass=0.2, com=(0.02, 0.0, 0.0))  # its own com, in its own (turned) frame
    arm2 = dataclasses.replace(arm, bodies=(arm.bodies[0], dataclasses.replace(arm.bodies[1], parts=(heavy,))))
    np.testing.assert_allclose(resolve_load(arm2, body_or_part="tool", force=(0, 1, 0)).point, (0.1, 0.02, 0),
                               atol=1e-16)
    np.testing.assert_allclose(resolve_load(arm, body_or_part="link1", point=(0.2, 0, 0), force=(0, 1, 0)).point, (0.2, 0, 0))
    with pytest.raises(ValueError, match="unknown body or part 'nope'"):
        resolve_load(arm, body_or_part="nope", force=(0, 0, 0))


def test_bad_inputs_name_the_argument_and_sizes():
    arm = planar()
    with pytest.raises(ValueError, match=r"q: expected shape .* nq = 2, got shape \(3,\)"):
        tau_eq_jacobian(arm, [0, 0, 0])
    with pytest.raises(ValueError, match=r"loads\[0\].body: index 4 out of range for 2 bodies"):
        tau_eq_recursive(arm, [0, 0], [Load(4, force=(1, 0, 0))])
    with pytest.raises(ValueError, match="force: expected 3 components, got shape"):
        Load(0, force=(1, 0))
    with pytest.raises(ValueError, match=r"forces: expected shape \(\.\.\. x nload x 3\) with nload = 1"):
        LoadBatch(bodies=[0], points=np.zeros((1, 3)), forces=np.zeros((2, 3)), moments=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="batch shapes do not broadcast"):
        tau_eq_jacobian(arm, np.zeros((3, 2)), LoadBatch([0], np.zeros((1, 3)), np.zeros((4, 1, 3)), np.zeros((1, 3))))
    with pytest.raises(ValueError, match="gravity: expected"):
        tau_eq_jacobian(arm, [0, 0], gravity=(0, 1))
    with pytest.raises(ValueError, match=r"tau: expected shape .* nq = 2, got shape \(1,\)"):
        forward_statics(arm, [0, 0], [1.0], body=1, point=(0, 0, 0))
    with pytest.raises(ValueError, match="loads: expected a Load"):
        tau_eq_jacobian(arm, [0, 0], 3.0)


def test_analysis_never_imports_mujoco():
    """The engine is the independent side of the cross-check: importing and running it
    must not load MuJoCo (checked in a fresh interpreter)."""
    import os
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from eqcheck.analysis import kinematics, statics, singularity, wrench\n"
        "from eqcheck.models.arm import ArmModel, Body, Joint\n"
        "arm = ArmModel('a', (Body('b', -1, (0, 0, 0), (1, 0, 0, 0), 1.0, (0.1, 0, 0), "
        "((1e-3, 0, 0), (0, 1e-3, 0), (0, 0, 1e-3)), (Joint('j', 'revolute', (0, 1, 0)),)),))\n"
        "statics.tau_eq_recursive(arm, [0.3]); statics.tau_eq_jacobian(arm, [0.3])\n"
        "singularity.analyse(arm, [0.3], body=0, point=(0, 0, 0))\n"
        "assert 'mujoco' not in sys.modules, 'analysis imported mujoco'\n"
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, "-P", "-c", code], cwd=root, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
