"""MuJoCo as the independent cross-check of the analytic engine (analysis/ never
calls MuJoCo; this test does).

For random trees and loads: analytic tau_eq == qfrc_inverse - J^T w_ext, where
qfrc_inverse comes from mj_inverse at the pose with zero velocity and acceleration
(so it is the gravity load the actuators must supply), J from mj_jac at every load
point, w_ext = (force, moment) the loads; the minus sign because the actuators must
cancel what the loads contribute (tau + J^T w_ext = qfrc_inverse). Also the
kinematics (xpos, xmat, xipos, xanchor, xaxis) and Jacobians against MuJoCo's.

The model comes from a tiny local MjSpec builder (bodies, explicit inertials,
hinge/slide joints, nothing else), and, when `models.mjcf.build_model` imports,
from that too. Passive forces, contacts and constraints are switched off; bodies
and joints are matched by name, dofs through ``jnt_dofadr``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

mujoco = pytest.importorskip("mujoco")

from eqcheck.analysis.kinematics import forward_kinematics, point_jacobian  # noqa: E402
from eqcheck.analysis.statics import tau_eq_jacobian, tau_eq_recursive  # noqa: E402
from chains import cases, tau_scale  # noqa: E402
from eqcheck.models.arm import REVOLUTE, ArmModel  # noqa: E402


def local_model(arm: ArmModel) -> mujoco.MjModel:
    """Bodies with pos/quat and explicit inertials, hinge/slide joints with axis and
    anchor: the ArmModel conventions one to one."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.gravity = list(arm.gravity)
    made = []
    for b in arm.bodies:
        parent = spec.worldbody if b.parent < 0 else made[b.parent]
        sb = parent.add_body(name=b.name, pos=list(b.pos), quat=list(b.quat))
        sb.explicitinertial = True
        sb.mass = b.mass
        sb.ipos = list(b.com)
        i = np.asarray(b.inertia)
        sb.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
        for j in b.joints:
            sb.add_joint(
                name=j.name,
                type=mujoco.mjtJoint.mjJNT_HINGE if j.kind == REVOLUTE else mujoco.mjtJoint.mjJNT_SLIDE,
                axis=list(j.axis),
                pos=list(j.anchor),
            )
        made.append(sb)
    return spec.compile()


def project_model(arm: ArmModel) -> mujoco.MjModel:
    from eqcheck.models.mjcf import build_model

    return build_model(arm)


BUILDERS = [pytest.param(local_model, id="local-mjspec"), pytest.param(project_model, id="models.mjcf")]


def quiet(model: mujoco.MjModel) -> mujoco.MjModel:
    d = mujoco.mjtDisableBit
    model.opt.disableflags |= int(d.mjDSBL_CONTACT | d.mjDSBL_CONSTRAINT | d.mjDSBL_SPRING | d.mjDSBL_DAMPER
                                  | d.mjDSBL_ACTUATION | d.mjDSBL_FRICTIONLOSS | d.mjDSBL_LIMIT)
    model.body_gravcomp[:] = 0.0
    return model


def mujoco_pose(model, arm, q):
    """MjData at q (qpos by joint name), zero velocity/acceleration, after mj_inverse."""
    data = mujoco.MjData(model)
    for j, joint in enumerate(arm.joints):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint.name)
        data.qpos[model.jnt_qposadr[jid]] = q[j]
    data.qvel[:] = 0.0
    data.qacc[:] = 0.0
    mujoco.mj_inverse(model, data)
    return data


def dof_index(model, arm):
    """For every ArmModel joint, its dof index in the MuJoCo model."""
    return np.array([model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j.name)] for j in arm.joints])


def body_ids(model, arm):
    return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b.name) for b in arm.bodies]


SETTINGS = settings(max_examples=60, deadline=None)


@pytest.mark.parametrize("builder", BUILDERS)
@SETTINGS
@given(case=cases())
def test_tau_eq_equals_mujoco_inverse_dynamics(builder, case):
    arm, q, loads = case.arm, case.q, case.loads
    model = quiet(builder(arm))
    assert model.nv == arm.nq
    data = mujoco_pose(model, arm, q)
    dofs = dof_index(model, arm)
    bids = body_ids(model, arm)
    kin = forward_kinematics(arm, q)
    tau_mj = data.qfrc_inverse[dofs].copy()
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    for ld in loads:
        p = kin.point(ld.body, ld.point)
        mujoco.mj_jac(model, data, jacp, jacr, p, bids[ld.body])
        tau_mj -= (jacp.T @ np.asarray(ld.force) + jacr.T @ np.asarray(ld.moment))[dofs]
    scale = tau_scale(arm, q, loads)
    np.testing.assert_array_less(np.abs(tau_eq_jacobian(arm, q, loads) - tau_mj), 1e-9 * scale)
    np.testing.assert_array_less(np.abs(tau_eq_recursive(arm, q, loads).tau - tau_mj), 1e-9 * scale)


@SETTINGS
@given(case=cases())
def test_kinematics_and_jacobians_equal_mujoco(case):
    arm, q = case.arm, case.q
    model = quiet(local_model(arm))
    data = mujoco_pose(model, arm, q)
    kin = forward_kinematics(arm, q)
    bids = body_ids(model, arm)
    dofs = dof_index(model, arm)
    np.testing.assert_allclose(kin.origins, data.xpos[bids], atol=1e-12)
    np.testing.assert_allclose(kin.rotations, data.xmat[bids].reshape(-1, 3, 3), atol=1e-12)
    np.testing.assert_allclose(kin.coms, data.xipos[bids], atol=1e-12)
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j.name) for j in arm.joints]
    np.testing.assert_allclose(kin.joint_anchors, data.xanchor[jids], atol=1e-12)
    np.testing.assert_allclose(kin.joint_axes, data.xaxis[jids], atol=1e-12)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    rng = np.random.default_rng(case.seed)
    for i in range(len(arm.bodies)):
        point = rng.uniform(-0.4, 0.4, size=3)
        mujoco.mj_jac(model, data, jacp, jacr, kin.point(i, point), bids[i])
        jac = point_jacobian(arm, q, i, point)
        np.testing.assert_allclose(jac[:3], jacr[:, dofs], atol=1e-12)
        np.testing.assert_allclose(jac[3:], jacp[:, dofs], atol=1e-12)
