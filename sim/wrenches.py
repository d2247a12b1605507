"""External loads into MuJoCo's ``xfrc_applied``.

``data.xfrc_applied[b]`` is [force (3); torque (3)] in world axes, applied at the
body's centre of mass ``xipos``. A force acting at another point p adds the
moment ``(p - xipos) x f``; a free couple is added as it is.

A `Load` names an arm body by its index in ``arm.bodies``; ``body_id`` (one MuJoCo
body id per arm body, `sim.model.NameMap.body_id`) says which MuJoCo body that is.
"""

from __future__ import annotations

import mujoco
import numpy as np

from eqcheck.analysis.wrench import Load

__all__ = ["xfrc_applied", "load_points_world", "generalized_load"]


def xfrc_applied(model: mujoco.MjModel, data: mujoco.MjData, loads: tuple[Load, ...], *, body_id) -> np.ndarray:
    """The ``xfrc_applied`` array (nbody x 6) for ``loads`` at the pose in ``data``.

    ``data`` must hold kinematics of that pose (``mj_kinematics`` or
    ``mj_forward`` done). ``body_id[i]`` is the MuJoCo body of arm body i.
    """
    out = np.zeros((model.nbody, 6))
    for ld, p_world in zip(loads, load_points_world(model, data, loads, body_id=body_id)):
        b = int(body_id[ld.body])
        out[b, :3] += ld.force
        out[b, 3:] += _cross(p_world - data.xipos[b], ld.force) + np.asarray(ld.moment)
    return out


def _cross(a, b) -> np.ndarray:
    """a x b of two 3-vectors: `numpy.cross`'s arithmetic (each product rounded, then the difference), without
    its overhead for one pair."""
    a0, a1, a2 = a.tolist() if isinstance(a, np.ndarray) else a
    b0, b1, b2 = b.tolist() if isinstance(b, np.ndarray) else b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def load_points_world(model: mujoco.MjModel, data: mujoco.MjData, loads: tuple[Load, ...], *, body_id
                      ) -> np.ndarray:
    """World positions (nload x 3) of the loads' points at the pose in ``data``."""
    bs = [int(body_id[ld.body]) for ld in loads]
    return np.array([data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.asarray(ld.point)
                     for ld, b in zip(loads, bs)]).reshape(len(loads), 3)


def generalized_load(model: mujoco.MjModel, data: mujoco.MjData, loads: tuple[Load, ...], *, body_id
                     ) -> np.ndarray:
    """J^T w of the loads (nv,) in MuJoCo's dof order, from MuJoCo's own Jacobians at the loads' points (mj_jac)."""
    out = np.zeros(model.nv)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    for ld, p in zip(loads, load_points_world(model, data, loads, body_id=body_id)):
        mujoco.mj_jac(model, data, jacp, jacr, p, int(body_id[ld.body]))
        out += jacp.T @ np.asarray(ld.force) + jacr.T @ np.asarray(ld.moment)
    return out
