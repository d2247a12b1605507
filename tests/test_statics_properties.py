"""Physics properties of tau_eq on random trees (tests/chains.py): 1..8 joints,
revolute and prismatic mixed, skew axes, random anchors, welded bodies, random loads.

* the two methods (Jacobian transpose, recursive reverse statics) agree;
* virtual work: tau_eq . dq = -sum_i (f_i . dp_i + n_i . dtheta_i), the load
  points' displacements taken from forward kinematics (not from J);
* gravity: tau_eq = +dV/dq, V = -sum_i m_i g . c_i (finite differences);
* batch == single;
* reactions: every joint's reaction balances the external wrench on the subtree it
  carries (summed by brute force), and tau_j is its projection on the axis.
Tolerances are relative to `chains.tau_scale` (the sum of the magnitudes of the
terms), i.e. relative to what rounding can actually reach.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings

from eqcheck.analysis.kinematics import forward_kinematics
from eqcheck.analysis.statics import tau_eq_jacobian, tau_eq_recursive
from eqcheck.analysis.wrench import Load, LoadBatch
from chains import cases, random_loads, random_q, tau_scale
from eqcheck.models.arm import REVOLUTE
from eqcheck.models.transforms import rot_to_rotvec

SETTINGS = settings(max_examples=100, deadline=None)


@SETTINGS
@given(cases())
def test_jacobian_method_equals_recursive_method(case):
    arm, q, loads = case.arm, case.q, case.loads
    t1 = tau_eq_jacobian(arm, q, loads)
    t2 = tau_eq_recursive(arm, q, loads).tau
    np.testing.assert_array_less(np.abs(t1 - t2), 1e-10 * tau_scale(arm, q, loads))
    # and with loads only (no weights)
    t1 = tau_eq_jacobian(arm, q, loads, gravity=False)
    t2 = tau_eq_recursive(arm, q, loads, gravity=False).tau
    np.testing.assert_array_less(np.abs(t1 - t2), 1e-10 * tau_scale(arm, q, loads, gravity=False))


def _displacements(arm, q, dq, loads):
    """Central-difference displacement of every load point and rotation of its body."""
    kp = forward_kinematics(arm, q + dq)
    km = forward_kinematics(arm, q - dq)
    out = []
    for ld in loads:
        dp = (kp.point(ld.body, ld.point) - km.point(ld.body, ld.point)) / 2
        dth = rot_to_rotvec(kp.rotations[ld.body] @ km.rotations[ld.body].T) / 2
        out.append((dp, dth))
    return out


@SETTINGS
@given(cases())
def test_virtual_work_fixes_the_sign(case):
    """tau_eq . dq + (virtual work of the loads) = 0 for a small random dq: the
    motors' work cancels the loads' work (tau_eq = -J^T W_ext, not +J^T W_ext)."""
    arm, q = case.arm, case.q
    rng = np.random.default_rng(case.seed + 11)
    loads = case.loads + random_loads(rng, arm, 2)
    tau = tau_eq_recursive(arm, q, loads, gravity=False).tau
    for _ in range(3):
        dq = rng.normal(size=arm.nq) * 1e-5
        work = sum(np.dot(ld.force, dp) + np.dot(ld.moment, dth) for ld, (dp, dth) in zip(loads, _displacements(arm, q, dq, loads)))
        bound = np.abs(dq) @ tau_scale(arm, q, loads, gravity=False)
        assert abs(tau @ dq + work) <= 1e-7 * bound + 1e-15, (tau @ dq, -work)


@SETTINGS
@given(cases())
def test_gravity_torque_is_the_gradient_of_the_potential(case):
    """tau_eq (gravity only) = +dV/dq with V(q) = -sum_i m_i g . c_i(q)."""
    arm, q = case.arm, case.q
    g = np.asarray(arm.gravity)
    masses = np.array([b.mass for b in arm.bodies])
    h = 1e-6
    grad = np.zeros(arm.nq)
    for j in range(arm.nq):
        dq = np.zeros(arm.nq)
        dq[j] = h
        vp = -np.sum(masses * (forward_kinematics(arm, q + dq).coms @ g))
        vm = -np.sum(masses * (forward_kinematics(arm, q - dq).coms @ g))
        grad[j] = (vp - vm) / (2 * h)
    tau = tau_eq_jacobian(arm, q)
    # central differences: truncation ~ h^2, round-off of V ~ eps * sum |m g . c| / h
    v_abs = np.sum(np.abs(masses * (forward_kinematics(arm, q).coms @ g)))
    fd_noise = 10 * np.finfo(float).eps * v_abs / h
    np.testing.assert_array_less(np.abs(tau - grad), 1e-7 * tau_scale(arm, q, ()) + fd_noise + 1e-12)
    np.testing.assert_allclose(tau_eq_recursive(arm, q).tau, tau, rtol=0, atol=1e-10 * tau_scale(arm, q, ()).max())


@settings(max_examples=40, deadline=None)
@given(cases())
def test_batch_path_equals_single_path(case):
    """q (nbatch x nq) with shared loads, and per-configuration LoadBatch arrays,
    give the single-configuration answers to 1e-14 relative."""
    arm = case.arm
    rng = np.random.default_rng(case.seed + 3)
    nbatch = 7
    qs = random_q(rng, arm, nbatch)
    loads = case.loads
    t1 = tau_eq_jacobian(arm, qs, loads)
    r2 = tau_eq_recursive(arm, qs, loads)
    assert t1.shape == (nbatch, arm.nq) and r2.reaction_force.shape == (nbatch, arm.nq, 3)
    nl = len(loads)
    forces = rng.normal(scale=5.0, size=(nbatch, nl, 3))
    points = rng.uniform(-0.3, 0.3, size=(nbatch, nl, 3))
    per = LoadBatch(bodies=[ld.body for ld in loads], points=points, forces=forces,
                    moments=np.array([ld.moment for ld in loads]).reshape(nl, 3))
    t3 = tau_eq_jacobian(arm, qs, per)
    t4 = tau_eq_recursive(arm, qs, per).tau
    for k in range(nbatch):
        scale = tau_scale(arm, qs[k], loads)
        np.testing.assert_array_less(np.abs(t1[k] - tau_eq_jacobian(arm, qs[k], loads)), 1e-14 * scale)
        single = tau_eq_recursive(arm, qs[k], loads)
        np.testing.assert_array_less(np.abs(r2.tau[k] - single.tau), 1e-14 * scale)
        np.testing.assert_allclose(r2.reaction_force[k], single.reaction_force, rtol=1e-14, atol=1e-13)
        mine = [Load(ld.body, points[k, i], forces[k, i], ld.moment) for i, ld in enumerate(loads)]
        scale = tau_scale(arm, qs[k], mine)
        np.testing.assert_array_less(np.abs(t3[k] - tau_eq_jacobian(arm, qs[k], mine)), 1e-14 * scale)
        np.testing.assert_array_less(np.abs(t4[k] - tau_eq_recursive(arm, qs[k], mine).tau), 1e-14 * scale)


def _subtree(arm, root):
    inside = {root}
    for i in range(root + 1, len(arm.bodies)):
        if arm.bodies[i].parent in inside:
            inside.add(i)
    return inside


@SETTINGS
@given(cases())
def test_reactions_balance_the_external_wrench_on_each_subtree(case):
    """For joint j of body b: reaction (parent on child, about the anchor) + every
    weight and load on b's subtree (about the same anchor) = 0; and tau_j = z . n
    (revolute) or z . f (prismatic). For a root joint this is the statement that
    the base reaction balances the total external wrench."""
    arm, q, loads = case.arm, case.q, case.loads
    rec = tau_eq_recursive(arm, q, loads)
    kin = forward_kinematics(arm, q)
    g = np.asarray(arm.gravity)
    bodies_of_joint = arm.joint_bodies
    for j, joint in enumerate(arm.joints):
        sub = _subtree(arm, bodies_of_joint[j])
        a = kin.joint_anchors[j]
        f_ext = np.zeros(3)
        n_ext = np.zeros(3)
        size = 0.0
        for i in sub:
            w = arm.bodies[i].mass * g
            f_ext += w
            n_ext += np.cross(kin.coms[i] - a, w)
            size += np.linalg.norm(w) * (1 + np.linalg.norm(kin.coms[i] - a))
        for ld in loads:
            if ld.body in sub:
                p = kin.point(ld.body, ld.point)
                f_ext += ld.force
                n_ext += np.asarray(ld.moment) + np.cross(p - a, ld.force)
                size += np.linalg.norm(ld.force) * (1 + np.linalg.norm(p - a)) + np.linalg.norm(ld.moment)
        tol = 1e-12 * (size + 1.0)
        np.testing.assert_allclose(rec.reaction_force[j] + f_ext, 0, atol=tol)
        np.testing.assert_allclose(rec.reaction_moment[j] + n_ext, 0, atol=tol)
        z = kin.joint_axes[j]
        proj = rec.reaction_moment[j] if joint.kind == REVOLUTE else rec.reaction_force[j]
        assert abs(rec.tau[j] - z @ proj) <= tol
        # the constraint part is orthogonal to the motor's direction
        cpart = rec.constraint_moment[j] if joint.kind == REVOLUTE else rec.constraint_force[j]
        assert abs(z @ cpart) <= tol
