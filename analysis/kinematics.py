"""Forward kinematics and geometric Jacobians of an `ArmModel`, plain numpy (no MuJoCo).

Conventions (those of `models.arm`, which are MuJoCo's):

* A body's frame is placed in its parent's frame by ``pos``/``quat`` at q = 0;
  then its joints are applied in order. A revolute joint rotates the body frame
  by q (rad) about ``axis`` through ``anchor`` (both in the body frame, right-hand
  rule); a prismatic joint translates it by q (m) along ``axis``.
* The world anchor of a joint is taken *before* that joint's own displacement
  (MuJoCo's ``xanchor``); for a revolute joint that point is fixed anyway, for a
  prismatic joint it is the point on the parent side of the slide.
* Twists and Jacobians are ordered [angular (3); linear (3)], world axes, so that
  for a wrench W = [moment; force] (world axes, about the same point) the
  generalised force is tau = J^T W (the order of the seed report and chapter).

Batching: every function takes ``q`` of shape ``(nq,)`` or ``(... x nq)`` and is
vectorised over the leading (batch) dimensions. The only Python loops are over
bodies and joints, never over configurations.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from eqcheck.models.arm import PRISMATIC, REVOLUTE, ArmModel
from eqcheck.models.transforms import quat_to_mat, skew

__all__ = [
    "Kinematics",
    "Topology",
    "topology",
    "forward_kinematics",
    "point_jacobian",
    "as_configurations",
    "cross",
]


# --------------------------------------------------------------------------------------
# small array helpers
# --------------------------------------------------------------------------------------
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (size 3), broadcasting the leading axes."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    return np.stack(
        (
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ),
        axis=-1,
    )


def _rotate(rot: np.ndarray, v: np.ndarray) -> np.ndarray:
    """rot @ v for stacks: rot (... x 3 x 3), v (... x 3) or (3,) -> (... x 3)."""
    return np.matmul(rot, np.asarray(v, float)[..., None])[..., 0]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------------------
# topology: the constant part of an ArmModel, as arrays, cached per model object
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Topology:
    """The constant data of an arm as arrays (SI units), derived once per `ArmModel`.

    ``joint_revolute`` (nq,) bool; ``joint_axes`` (nq x 3) unit axes in their body
    frame; ``joint_anchors`` (nq x 3) m, body frame; ``joint_body`` (nq,) int;
    ``body_joints`` the global joint indices of every body, in application order;
    ``ancestor_joints`` (nbody x nq) bool: joint j moves body b (j's body is b or an
    ancestor of b); ``children`` the child body indices of every body.
    """

    nbody: int
    nq: int
    parents: tuple[int, ...]
    children: tuple[tuple[int, ...], ...]
    body_pos: np.ndarray
    body_rot: np.ndarray
    body_com: np.ndarray
    body_mass: np.ndarray
    body_joints: tuple[tuple[int, ...], ...]
    joint_body: np.ndarray
    joint_revolute: np.ndarray
    joint_axes: np.ndarray
    joint_anchors: np.ndarray
    ancestor_joints: np.ndarray
    joint_skew: np.ndarray  # (nq x 3 x 3) [axis x]
    joint_skew2: np.ndarray  # (nq x 3 x 3) [axis x]^2
    revolute_columns: tuple[np.ndarray, ...]  # per body: revolute joints that move it
    prismatic_columns: tuple[np.ndarray, ...]  # per body: prismatic joints that move it


def _build_topology(arm: ArmModel) -> Topology:
    nbody = len(arm.bodies)
    parents = []
    body_joints = []
    kinds, axes, anchors, jbody = [], [], [], []
    for i, b in enumerate(arm.bodies):
        if not -1 <= b.parent < i:
            raise ValueError(
                f"arm.bodies[{i}].parent: {b.parent} must be -1 (world) or the index of an earlier "
                f"body (0..{i - 1}); bodies must be in topological order"
            )
        parents.append(b.parent)
        ids = []
        for j in b.joints:
            if j.kind not in (REVOLUTE, PRISMATIC):
                raise ValueError(f"joint {j.name!r}: kind {j.kind!r} is not one of {(REVOLUTE, PRISMATIC)}")
            ax = np.asarray(j.axis, float)
            if ax.shape != (3,):
                raise ValueError(f"joint {j.name!r}: axis must have 3 components, got shape {ax.shape}")
            n = np.linalg.norm(ax)
            if not n > 0.0 or not np.isfinite(n):
                raise ValueError(f"joint {j.name!r}: axis {tuple(ax)} must be a nonzero finite vector")
            ids.append(len(kinds))
            kinds.append(j.kind == REVOLUTE)
            axes.append(ax / n)
            anchors.append(np.asarray(j.anchor, float))
            jbody.append(i)
        body_joints.append(tuple(ids))
    nq = len(kinds)
    children = tuple(tuple(c for c in range(nbody) if parents[c] == i) for i in range(nbody))
    ancestor = np.zeros((nbody, nq), bool)
    for i in range(nbody):
        if parents[i] >= 0:
            ancestor[i] = ancestor[parents[i]]
        ancestor[i, list(body_joints[i])] = True
    kinds_arr = np.array(kinds, bool).reshape(nq)
    skews = np.array([skew(a) for a in axes]).reshape(nq, 3, 3)
    cols = [np.flatnonzero(ancestor[i]) for i in range(nbody)]
    return Topology(
        nbody=nbody,
        nq=nq,
        parents=tuple(parents),
        children=children,
        body_pos=_readonly(np.array([b.pos for b in arm.bodies], float).reshape(nbody, 3)),
        body_rot=_readonly(np.array([quat_to_mat(b.quat) for b in arm.bodies]).reshape(nbody, 3, 3)),
        body_com=_readonly(np.array([b.com for b in arm.bodies], float).reshape(nbody, 3)),
        body_mass=_readonly(np.array([b.mass for b in arm.bodies], float).reshape(nbody)),
        body_joints=tuple(body_joints),
        joint_body=_readonly(np.array(jbody, int).reshape(nq)),
        joint_revolute=_readonly(np.array(kinds, bool).reshape(nq)),
        joint_axes=_readonly(np.array(axes, float).reshape(nq, 3)),
        joint_anchors=_readonly(np.array(anchors, float).reshape(nq, 3)),
        ancestor_joints=_readonly(ancestor),
        joint_skew=_readonly(skews),
        joint_skew2=_readonly(skews @ skews),
        revolute_columns=tuple(_readonly(c[kinds_arr[c]]) for c in cols),
        prismatic_columns=tuple(_readonly(c[~kinds_arr[c]]) for c in cols),
    )


_TOPOLOGY_CACHE: dict[int, tuple[weakref.ref, Topology]] = {}


def topology(arm: ArmModel) -> Topology:
    """The arrays of ``arm`` (cached per model object; ArmModel is immutable)."""
    key = id(arm)
    hit = _TOPOLOGY_CACHE.get(key)
    if hit is not None and hit[0]() is arm:
        return hit[1]
    topo = _build_topology(arm)
    try:
        ref = weakref.ref(arm, lambda _r, k=key: _TOPOLOGY_CACHE.pop(k, None))
    except TypeError:  # not weak-referenceable: do not cache
        return topo
    _TOPOLOGY_CACHE[key] = (ref, topo)
    return topo


def as_configurations(arm_or_topo, q, name: str = "q") -> np.ndarray:
    """``q`` as a float array of shape (... x nq); ValueError naming ``name`` otherwise."""
    topo = arm_or_topo if isinstance(arm_or_topo, Topology) else topology(arm_or_topo)
    a = np.asarray(q, dtype=float)
    if a.ndim == 0 and topo.nq == 0:
        a = a.reshape(0)
    if a.ndim == 0 or a.shape[-1] != topo.nq:
        raise ValueError(
            f"{name}: expected shape (nq,) or (nbatch x nq) with nq = {topo.nq}, got shape {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains non-finite values (shape {a.shape})")
    return a


# --------------------------------------------------------------------------------------
# forward kinematics
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Kinematics:
    """World poses of an arm at one or a batch of configurations (read-only arrays).

    ``rotations`` (... x nbody x 3 x 3): body frame -> world (columns = body axes);
    ``origins`` (... x nbody x 3) m: body frame origins;
    ``coms`` (... x nbody x 3) m: centres of mass;
    ``joint_axes`` (... x nq x 3): unit joint axes, world axes;
    ``joint_anchors`` (... x nq x 3) m: joint anchors (before the joint's own
    displacement, as MuJoCo's ``xanchor``). ``...`` is the batch shape of ``q``.
    """

    q: np.ndarray
    rotations: np.ndarray
    origins: np.ndarray
    coms: np.ndarray
    joint_axes: np.ndarray
    joint_anchors: np.ndarray

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.q.shape[:-1]

    def point(self, body: int, point) -> np.ndarray:
        """World position (... x 3) m of ``point`` ((3,) or (... x 3), body frame, m)."""
        return self.origins[..., body, :] + _rotate(self.rotations[..., body, :, :], point)


_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


def _axis_angle_stack(k: np.ndarray, k2: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues' formula I + sin(a) K + (1 - cos(a)) K^2 for K = [axis x] (3 x 3),
    its square ``k2``, and angles (N,) -> (N x 3 x 3)."""
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return _EYE3 + s * k + (1.0 - c) * k2


def _fk_flat(topo: Topology, q: np.ndarray):
    """FK for q (N x nq): per-body lists of R (N x 3 x 3), o, c (N x 3); joint z, a (N x nq x 3)."""
    n = q.shape[0]
    rots, origins, coms = [], [], []
    zs = np.empty((n, topo.nq, 3))
    anchors = np.empty((n, topo.nq, 3))
    for i in range(topo.nbody):
        p = topo.parents[i]
        if p < 0:
            rot = np.broadcast_to(topo.body_rot[i], (n, 3, 3)).copy()
            org = np.broadcast_to(topo.body_pos[i], (n, 3)).copy()
        else:
            rot = np.matmul(rots[p], topo.body_rot[i])
            org = origins[p] + _rotate(rots[p], topo.body_pos[i])
        for j in topo.body_joints[i]:
            axis = topo.joint_axes[j]
            anchor_local = topo.joint_anchors[j]
            zs[:, j] = _rotate(rot, axis)
            anchors[:, j] = org + _rotate(rot, anchor_local)
            if topo.joint_revolute[j]:
                rot = np.matmul(rot, _axis_angle_stack(topo.joint_skew[j], topo.joint_skew2[j], q[:, j]))
                org = anchors[:, j] - _rotate(rot, anchor_local)
            else:
                org = org + zs[:, j] * q[:, j, None]
        rots.append(rot)
        origins.append(org)
        coms.append(org + _rotate(rot, topo.body_com[i]))
    return rots, origins, coms, zs, anchors


def forward_kinematics(arm: ArmModel, q) -> Kinematics:
    """Body poses, centres of mass and joint axes in the world frame.

    ``q``: joint coordinates (nq,) or (... x nq), rad / m, model (qpos) order.
    Returns a `Kinematics` whose arrays have q's batch shape in front.
    """
    topo = topology(arm)
    q = as_configurations(topo, q)
    batch = q.shape[:-1]
    flat = q.reshape(-1, topo.nq)
    rots, origins, coms, zs, anchors = _fk_flat(topo, flat)
    n = flat.shape[0]

    def stack(items, tail):
        if not items:
            return np.zeros(batch + (0,) + tail)
        return np.stack(items, axis=1).reshape(batch + (len(items),) + tail)

    return Kinematics(
        q=_readonly(q.copy()),
        rotations=_readonly(stack(rots, (3, 3))),
        origins=_readonly(stack(origins, (3,))),
        coms=_readonly(stack(coms, (3,))),
        joint_axes=_readonly(zs.reshape(batch + (topo.nq, 3)) if n else np.zeros(batch + (topo.nq, 3))),
        joint_anchors=_readonly(anchors.reshape(batch + (topo.nq, 3)) if n else np.zeros(batch + (topo.nq, 3))),
    )


# --------------------------------------------------------------------------------------
# Jacobians
# --------------------------------------------------------------------------------------
def jacobian_at(topo: Topology, zs: np.ndarray, anchors: np.ndarray, body: int, p_world: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (N x 6 x nq) of the world point ``p_world`` (N x 3) fixed to ``body``.

    ``zs``/``anchors`` (N x nq x 3) are the world joint axes/anchors (from FK).
    Column j: revolute [z_j; z_j x (p - a_j)], prismatic [0; z_j], zero unless joint
    j moves ``body``. Rows [angular; linear].
    """
    n = p_world.shape[0]
    jac = np.zeros((n, 6, topo.nq))
    rev = topo.revolute_columns[body]
    pri = topo.prismatic_columns[body]
    if rev.size:
        z = zs[:, rev]  # N x k x 3
        jac[:, 0:3, rev] = np.swapaxes(z, 1, 2)
        jac[:, 3:6, rev] = np.swapaxes(cross(z, p_world[:, None, :] - anchors[:, rev]), 1, 2)
    if pri.size:
        jac[:, 3:6, pri] = np.swapaxes(zs[:, pri], 1, 2)
    return jac


def _check_body(topo: Topology, arm: ArmModel, body, name: str = "body") -> int:
    if isinstance(body, str):
        return arm.body_index(body)
    if isinstance(body, (bool, np.bool_)) or not isinstance(body, (int, np.integer)):
        raise ValueError(f"{name}: expected a body index (int) or name (str), got {body!r}")
    if not 0 <= int(body) < topo.nbody:
        raise ValueError(f"{name}: index {body} out of range for {topo.nbody} bodies")
    return int(body)


def _check_point(point, batch: tuple[int, ...], name: str = "point") -> np.ndarray:
    p = np.asarray(point, float)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ValueError(f"{name}: expected shape (3,) or (nbatch x 3), got shape {p.shape}")
    try:
        np.broadcast_shapes(p.shape[:-1], batch)
    except ValueError:
        raise ValueError(
            f"{name}: batch shape {p.shape[:-1]} does not broadcast with the batch shape {batch} of q"
        ) from None
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: contains non-finite values")
    return p


def point_jacobian(arm: ArmModel, q, body, point) -> np.ndarray:
    """Geometric Jacobian (... x 6 x nq) of a point fixed to ``body``.

    ``q`` (nq,) or (... x nq) rad / m; ``body`` index (or name); ``point`` (3,) or
    (... x 3) m in the body frame. Rows [angular (rad/s per unit qdot); linear
    (m/s per unit qdot)], world axes: [omega; v_point] = J qdot, and for a wrench
    W = [moment about the point; force] (world axes, N m; N) tau = J^T W.
    Revolute column [z_j; z_j x (p - a_j)], prismatic [0; z_j]; a column is zero
    unless joint j moves the body (its body is the body or an ancestor).
    """
    topo = topology(arm)
    q = as_configurations(topo, q)
    b = _check_body(topo, arm, body)
    batch = q.shape[:-1]
    point = _check_point(point, batch)
    full = np.broadcast_shapes(batch, point.shape[:-1])
    flat_q = np.broadcast_to(q, full + (topo.nq,)).reshape(-1, topo.nq)
    flat_p = np.broadcast_to(point, full + (3,)).reshape(-1, 3)
    rots, origins, _, zs, anchors = _fk_flat(topo, flat_q)
    p_world = origins[b] + _rotate(rots[b], flat_p)
    return jacobian_at(topo, zs, anchors, b, p_world).reshape(full + (6, topo.nq))
