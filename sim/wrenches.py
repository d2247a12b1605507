"""External loads into MuJoCo's ``xfrc_applied``.

``data.xfrc_applied[b]`` is [force (3); torque (3)] in world axes, applied at the
body's centre of mass ``xipos``. A force acting at another point p adds the
moment ``(p - xipos) x f``; a free couple is added as it is.
"""

from __future__ import annotations

import mujoco
import numpy as np

from eqcheck.analysis.wrench import Load


def xfrc_applied(model: mujoco.MjModel, data: mujoco.MjData, loads: tuple[Load, ...]) -> np.ndarray:
    """The ``xfrc_applied`` array (nbody x 6) for ``loads`` at the pose in ``data``.

    ``data`` must hold kinematics of that pose (``mj_kinematics`` or
    ``mj_forward`` done). Body index i of the arm is MuJoCo body i + 1 (the
    builder and the MJCF reader keep MuJoCo's body order).
    """
    out = np.zeros((model.nbody, 6))
    for ld in loads:
        b = ld.body + 1
        p_world = data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.asarray(ld.point)
        f = np.asarray(ld.force)
        out[b, :3] += f
        out[b, 3:] += np.cross(p_world - data.xipos[b], f) + np.asarray(ld.moment)
    return out


def load_points_world(model: mujoco.MjModel, data: mujoco.MjData, loads: tuple[Load, ...]) -> np.ndarray:
    """World positions (nload x 3) of the loads' points at the pose in ``data``."""
    return np.array([data.xpos[ld.body + 1] + data.xmat[ld.body + 1].reshape(3, 3) @ np.asarray(ld.point)
                     for ld in loads]).reshape(len(loads), 3)


def generalized_load(model: mujoco.MjModel, data: mujoco.MjData, loads: tuple[Load, ...]) -> np.ndarray:
    """J^T w of the loads (nv,), from MuJoCo's own Jacobians at the loads' points (mj_jac)."""
    out = np.zeros(model.nv)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    for ld, p in zip(loads, load_points_world(model, data, loads)):
        mujoco.mj_jac(model, data, jacp, jacr, p, ld.body + 1)
        out += jacp.T @ np.asarray(ld.force) + jacr.T @ np.asarray(ld.moment)
    return out
