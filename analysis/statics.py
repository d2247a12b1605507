"""Static equilibrium torques of an arm, two independent ways, plus forward statics.

Sign convention (the seed report's): ``tau_eq`` is the generalised force (N m for
a revolute joint, N for a prismatic one) that the MOTORS must apply to hold the
arm still against gravity and the external loads W_ext that the environment
applies ON the arm:

    tau_eq = -sum_i J_ci^T  S_{p_i/c_i}  W_i,

J_ci the geometric Jacobian ([angular; linear], world axes) of body i's centre of
mass, S the wrench shifting matrix (`analysis.wrench.shifting_matrix`) and W_i =
[moment; force] (world axes) the loads on body i, its weight m_i g acting at c_i.
Then tau_eq . dq = -(virtual work of the loads) for every virtual dq, and for
gravity alone tau_eq = +dV/dq with V = -sum m_i g . c_i. (The lecture's
tau = J^T f, with f the force the arm exerts on the environment, is the same
thing with W_ext = -f.) In MuJoCo terms: tau_eq = qfrc_inverse - J^T w_ext at zero
velocity and acceleration.

* `tau_eq_jacobian`: the Jacobian-transpose sum above (method 1).
* `tau_eq_recursive`: the statics chapter's recursive reverse static analysis
  (algorithms 33/34), tip to base with the shifting law, trees included; no
  Jacobian (method 2). Also returns every joint's reaction wrench.
* `forward_statics`: the end-effector wrench that given torques hold.

Batching: ``q`` (nq,) or (... x nq); ``loads`` a sequence of `Load` (shared by the
batch) or a `LoadBatch` whose arrays carry their own leading batch dimensions;
``gravity`` True (arm.gravity), False, or an acceleration (3,) / (... x 3) m/s^2.
All leading shapes broadcast together. Work is vectorised over the batch (in
blocks of `CHUNK` configurations, for cache locality); Python loops run only over
bodies, joints and blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eqcheck.analysis.kinematics import (
    Topology,
    _check_body,
    _check_point,
    _fk_flat,
    _rotate,
    as_configurations,
    jacobian_at,
    topology,
)
from eqcheck.analysis.wrench import LoadBatch, as_load_batch, shift_moment, shift_wrench
from eqcheck.models.arm import ArmModel

__all__ = [
    "CHUNK",
    "RecursiveStatics",
    "ForwardStatics",
    "tau_eq_jacobian",
    "tau_eq_recursive",
    "forward_statics",
]

#: configurations processed per vectorised block (memory ~ CHUNK x nbody x 100 floats)
CHUNK = 4096


# --------------------------------------------------------------------------------------
# input preparation: broadcast q, loads and gravity to one flat batch
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _Problem:
    topo: Topology
    shape: tuple[int, ...]  # full batch shape
    n: int  # prod(shape)
    q: np.ndarray  # (1 or n) x nq
    gravity: np.ndarray | None  # (1 or n) x 3
    bodies: np.ndarray  # (nload,)
    points: np.ndarray  # (1 or n) x nload x 3
    forces: np.ndarray
    moments: np.ndarray
    loads_of_body: tuple[np.ndarray, ...]  # load indices on each body


def _flatten(a: np.ndarray, own: tuple[int, ...], full: tuple[int, ...], n: int, tail: tuple[int, ...]):
    """a (own + tail) -> (1 x tail) when it has no batch extent, else (n x tail)."""
    if own == full or all(d == 1 for d in own):
        return a.reshape((n if own == full else 1,) + tail)
    return np.broadcast_to(a, full + tail).reshape((n,) + tail)


_NO_LOADS = np.zeros(0, int)
_NO_LOADS.setflags(write=False)


def _loads_of_body(bodies: np.ndarray, nbody: int) -> tuple[np.ndarray, ...]:
    """For every body, the indices of the loads acting on it."""
    if bodies.size == 0:
        return (_NO_LOADS,) * nbody
    lists: list[list[int]] = [[] for _ in range(nbody)]
    for k, b in enumerate(bodies.tolist()):
        lists[b].append(k)
    return tuple(np.array(ix, int) if ix else _NO_LOADS for ix in lists)


def _gravity_vector(arm: ArmModel, gravity) -> np.ndarray | None:
    if gravity is True:
        return np.asarray(arm.gravity, float).reshape(3)
    if gravity is False or gravity is None:
        return None
    g = np.asarray(gravity, float)
    if g.ndim == 0 or g.shape[-1] != 3:
        raise ValueError(f"gravity: expected True, False or an acceleration (3,) / (nbatch x 3) m/s^2, got shape {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ValueError("gravity: contains non-finite values")
    return g


def _prepare(arm: ArmModel, q, loads, gravity, extra_shapes=()) -> _Problem:
    topo = topology(arm)
    q = as_configurations(topo, q)
    lb: LoadBatch = as_load_batch(loads, topo.nbody)
    g = _gravity_vector(arm, gravity)
    shapes = {"q": q.shape[:-1], "loads": lb.batch_shape}
    if g is not None:
        shapes["gravity"] = g.shape[:-1]
    shapes.update(extra_shapes)
    try:
        full = np.broadcast_shapes(*shapes.values())
    except ValueError:
        raise ValueError(f"batch shapes do not broadcast: {shapes}") from None
    n = 1
    for d in full:
        n *= d
    nl = lb.nload
    return _Problem(
        topo=topo,
        shape=full,
        n=n,
        q=_flatten(q, q.shape[:-1], full, n, (topo.nq,)),
        gravity=None if g is None else _flatten(g, g.shape[:-1], full, n, (3,)),
        bodies=lb.bodies,
        points=_flatten(lb.points, lb.points.shape[:-2], full, n, (nl, 3)),
        forces=_flatten(lb.forces, lb.forces.shape[:-2], full, n, (nl, 3)),
        moments=_flatten(lb.moments, lb.moments.shape[:-2], full, n, (nl, 3)),
        loads_of_body=_loads_of_body(lb.bodies, topo.nbody),
    )


def _blocks(n: int):
    for start in range(0, max(n, 1), CHUNK):
        yield slice(start, min(start + CHUNK, n)) if n else slice(0, 0)


def _take(a: np.ndarray | None, sl: slice) -> np.ndarray | None:
    """The block ``sl`` of a (1 or n) x ... array (a size-1 batch is shared)."""
    if a is None or a.shape[0] == 1:
        return a
    return a[sl]


# --------------------------------------------------------------------------------------
# method 1: Jacobian transpose
# --------------------------------------------------------------------------------------
def _body_wrench_at_com(pb: _Problem, sl, i, rot, org, com):
    """[moment about c_i; force] (m x 6) of gravity + loads on body i, or None if none."""
    topo = pb.topo
    parts = []
    g = _take(pb.gravity, sl)
    if g is not None and topo.body_mass[i] != 0.0:
        weight = topo.body_mass[i] * g  # acts at the centre of mass: no shift
        parts.append(np.concatenate((np.zeros_like(weight), weight), axis=-1))
    idx = pb.loads_of_body[i]
    if idx.size:
        pts = _take(pb.points, sl)[:, idx]  # m x k x 3, body frame
        p_world = org[:, None, :] + np.matmul(rot[:, None], pts[..., None])[..., 0]
        mk, fk = np.broadcast_arrays(_take(pb.moments, sl)[:, idx], _take(pb.forces, sl)[:, idx])
        w_p = np.concatenate((mk, fk), axis=-1)
        w_c = shift_wrench(w_p, p_world - com[:, None, :])  # S_{p/c} W: n + (p - c) x f
        parts.append(w_c.sum(axis=1))
    if not parts:
        return None
    total = parts[0]
    for extra in parts[1:]:
        total = total + extra
    return total


def _tau_jacobian_block(pb: _Problem, sl: slice) -> np.ndarray:
    topo = pb.topo
    qb = _take(pb.q, sl)
    rots, origins, coms, zs, anchors = _fk_flat(topo, qb)
    m = sl.stop - sl.start if pb.n != 1 else 1
    tau = np.zeros((m, topo.nq))
    for i in range(topo.nbody):
        if not topo.ancestor_joints[i].any():
            continue  # welded to the world: the ground carries it
        w_c = _body_wrench_at_com(pb, sl, i, rots[i], origins[i], coms[i])
        if w_c is None:
            continue
        jac = jacobian_at(topo, zs, anchors, i, coms[i])  # (1 or m) x 6 x nq
        tau = tau - np.matmul(np.swapaxes(jac, -1, -2), w_c[..., None])[..., 0]
    return tau


def tau_eq_jacobian(arm: ArmModel, q, loads=(), *, gravity=True) -> np.ndarray:
    """Equilibrium generalised forces (... x nq) by the Jacobian transpose (method 1).

    tau_eq = -sum_i J_ci^T S_{p_i/c_i} W_i: every body's weight m_i g (``gravity``)
    at its centre of mass c_i and every external load shifted from its point p to
    c_i with the shifting law, mapped by the transpose of c_i's Jacobian.

    ``q`` (nq,) or (... x nq) rad / m. ``loads``: `Load` objects (shared by the
    batch) or a `LoadBatch` (per-configuration points (... x nload x 3) m body
    frame, forces N, moments N m world axes). ``gravity``: True (arm.gravity),
    False, or an acceleration (3,) / (... x 3) m/s^2. Returns N m (revolute) / N
    (prismatic): what the motors apply to hold the pose (sign: see module doc).
    """
    pb = _prepare(arm, q, loads, gravity)
    nq = pb.topo.nq
    if pb.n == 1:
        return _tau_jacobian_block(pb, slice(0, 1)).reshape(pb.shape + (nq,))
    out = np.empty((pb.n, nq))
    for sl in _blocks(pb.n):
        out[sl] = _tau_jacobian_block(pb, sl)
    return out.reshape(pb.shape + (nq,))


# --------------------------------------------------------------------------------------
# method 2: recursive reverse static analysis (tip to base, shifting law, trees)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RecursiveStatics:
    """Result of the recursive reverse static analysis (arrays, world axes).

    ``tau`` (... x nq): equilibrium generalised forces, N m / N (as tau_eq_jacobian).
    ``reaction_force`` (... x nq x 3) N and ``reaction_moment`` (... x nq x 3) N m:
    for every joint j, the total wrench that the parent side exerts on the child
    side THROUGH the joint (constraint reaction plus the motor's action), the moment
    taken about the joint's world anchor ``joint_anchors`` (... x nq x 3) m (for a
    prismatic joint: the anchor before its slide, MuJoCo's xanchor). It
    balances every external action (weights and loads) on the subtree of bodies
    that joint j carries: reaction + sum(external about the anchor) = 0. For a body
    with several joints, each joint carries the same force (the frames in between
    are massless), moments about their own anchors. The motor's part is the
    couple z_j tau_j (revolute, tau_j = z_j . reaction_moment) or the force z_j tau_j
    (prismatic, tau_j = z_j . reaction_force), ``joint_axes`` (... x nq x 3) the
    world axes z_j; the rest is the constraint reaction (`constraint_force`,
    `constraint_moment`), orthogonal to the motor's part.
    """

    tau: np.ndarray
    reaction_force: np.ndarray
    reaction_moment: np.ndarray
    joint_anchors: np.ndarray
    joint_axes: np.ndarray
    revolute: np.ndarray

    @property
    def motor_moment(self) -> np.ndarray:
        """(... x nq x 3) N m: z_j tau_j for revolute joints, 0 for prismatic ones."""
        return self.joint_axes * (self.tau * self.revolute)[..., None]

    @property
    def motor_force(self) -> np.ndarray:
        """(... x nq x 3) N: z_j tau_j for prismatic joints, 0 for revolute ones."""
        return self.joint_axes * (self.tau * ~self.revolute)[..., None]

    @property
    def constraint_force(self) -> np.ndarray:
        """(... x nq x 3) N: the part of the reaction force the joint structure carries."""
        return self.reaction_force - self.motor_force

    @property
    def constraint_moment(self) -> np.ndarray:
        """(... x nq x 3) N m about the anchor: the part the joint structure carries."""
        return self.reaction_moment - self.motor_moment


def _recursive_block(pb: _Problem, sl: slice):
    topo = pb.topo
    qb = _take(pb.q, sl)
    rots, origins, coms, zs, anchors = _fk_flat(topo, qb)
    m = sl.stop - sl.start if pb.n != 1 else 1
    # external wrench on the subtree of body i, moment about the body origin o_i
    sub_n: list[np.ndarray | None] = [None] * topo.nbody
    sub_f: list[np.ndarray | None] = [None] * topo.nbody
    tau = np.zeros((m, topo.nq))
    react_f = np.zeros((m, topo.nq, 3))
    react_n = np.zeros((m, topo.nq, 3))
    g = _take(pb.gravity, sl)
    for i in reversed(range(topo.nbody)):
        n_i = np.zeros((m, 3))
        f_i = np.zeros((m, 3))
        o_i = origins[i]
        if g is not None and topo.body_mass[i] != 0.0:
            weight = topo.body_mass[i] * g
            f_i = f_i + weight
            n_i = shift_moment(n_i, weight, coms[i] - o_i)  # weight acts at c_i
        idx = pb.loads_of_body[i]
        if idx.size:
            pts = _take(pb.points, sl)[:, idx]
            p_world = o_i[:, None, :] + np.matmul(rots[i][:, None], pts[..., None])[..., 0]
            fk = _take(pb.forces, sl)[:, idx]
            nk = _take(pb.moments, sl)[:, idx]
            n_i = n_i + shift_moment(nk, fk, p_world - o_i[:, None, :]).sum(axis=1)
            f_i = f_i + fk.sum(axis=1)
        for ch in topo.children[i]:
            # what the child's subtree receives from outside is carried to body i
            # through the child's joints (or its weld): shift it from o_ch to o_i
            n_i = n_i + shift_moment(sub_n[ch], sub_f[ch], origins[ch] - o_i)
            f_i = f_i + sub_f[ch]
        sub_n[i], sub_f[i] = n_i, f_i
        for j in topo.body_joints[i]:
            # equilibrium of the subtree: W_joint + W_ext = 0 about the anchor a_j
            n_a = shift_moment(n_i, f_i, o_i - anchors[:, j])
            react_f[:, j] = -f_i
            react_n[:, j] = -n_a
            z = zs[:, j]
            if topo.joint_revolute[j]:
                tau[:, j] = -np.einsum("ij,ij->i", np.broadcast_to(z, n_a.shape), n_a)
            else:
                tau[:, j] = -np.einsum("ij,ij->i", np.broadcast_to(z, f_i.shape), f_i)
        # drop what the children no longer need
        for ch in topo.children[i]:
            sub_n[ch] = sub_f[ch] = None
    zb = np.broadcast_to(zs, (m, topo.nq, 3))
    ab = np.broadcast_to(anchors, (m, topo.nq, 3))
    return tau, react_f, react_n, ab, zb


def tau_eq_recursive(arm: ArmModel, q, loads=(), *, gravity=True) -> RecursiveStatics:
    """Equilibrium generalised forces and joint reactions by recursion (method 2).

    The statics chapter's recursive reverse static analysis (algorithm 33, in world
    coordinates): from the leaves to the root, the external wrench on each body's
    subtree (its weight at its centre of mass, its loads at their points, and what
    its children's subtrees pass on) is accumulated at the body origin with the
    shifting law n(o) = n(p) + (p - o) x f; at each joint the parent exerts
    W_j = -W_subtree about the anchor a_j, and tau_j = z_j . n_j(a_j) (revolute)
    or z_j . f_j (prismatic). No Jacobian is formed. Arguments as for
    `tau_eq_jacobian`; returns a `RecursiveStatics` (see there for the reactions).
    """
    pb = _prepare(arm, q, loads, gravity)
    nq = pb.topo.nq
    shape = pb.shape
    if pb.n == 1:
        parts = _recursive_block(pb, slice(0, 1))
    else:
        outs = [np.empty((pb.n, nq)), np.empty((pb.n, nq, 3)), np.empty((pb.n, nq, 3)),
                np.empty((pb.n, nq, 3)), np.empty((pb.n, nq, 3))]
        for sl in _blocks(pb.n):
            for dst, src in zip(outs, _recursive_block(pb, sl)):
                dst[sl] = src
        parts = outs
    tau, rf, rn, anc, axes = parts

    def ro(a, tail):
        a = np.ascontiguousarray(a).reshape(shape + tail)
        a.setflags(write=False)
        return a

    rev = pb.topo.joint_revolute.copy()
    rev.setflags(write=False)
    return RecursiveStatics(
        tau=ro(tau, (nq,)),
        reaction_force=ro(rf, (nq, 3)),
        reaction_moment=ro(rn, (nq, 3)),
        joint_anchors=ro(anc, (nq, 3)),
        joint_axes=ro(axes, (nq, 3)),
        revolute=rev,
    )


# --------------------------------------------------------------------------------------
# forward statics
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ForwardStatics:
    """The end-effector wrench that given joint torques hold (least squares).

    ``wrench`` (... x 6) [moment (N m); force (N)], world axes, moment about the
    end-effector point: the wrench W that the ENVIRONMENT applies on the arm at
    that point and that tau balances, tau_ext = -J^T W (tau_ext = tau minus the
    weight-holding torques when gravity is on). When J^T W = -tau_ext has many
    solutions (rank < 6) this is the minimum-norm one in the [N m; N] Euclidean
    metric (unit dependent!); any reciprocal wrench (null space of J^T) can be added.
    When it has none (tau_ext not in the range of J^T, e.g. nq > rank), it is the
    least-squares one and ``residual`` (... , N m / N mixed) = |J^T W + tau_ext| > 0.
    ``rank`` (...) rank of J; ``unique`` (...) rank == 6; ``consistent`` (...) the
    residual is below ``rtol * |tau_ext|`` (rtol of the call, plus a tiny floor).
    """

    wrench: np.ndarray
    residual: np.ndarray
    rank: np.ndarray
    unique: np.ndarray
    consistent: np.ndarray

    @property
    def moment(self) -> np.ndarray:
        return self.wrench[..., 0:3]

    @property
    def force(self) -> np.ndarray:
        return self.wrench[..., 3:6]


def forward_statics(arm: ArmModel, q, tau, *, body, point, gravity=True, rcond: float = 1e-10,
                    rtol: float = 1e-8) -> ForwardStatics:
    """The wrench at a point of ``body`` that the joint efforts ``tau`` hold.

    ``q`` (nq,) or (... x nq) rad / m; ``tau`` (nq,) or (... x nq) N m / N, the
    motor efforts (same sign as tau_eq); ``body`` index or name; ``point`` (3,) m
    in the body frame. With ``gravity`` (True: arm.gravity, or an acceleration) the
    torques that hold the arm's own weight are subtracted first, so that
    ``forward_statics(arm, q, tau_eq_jacobian(arm, q, [Load(body, point, f, n)]), ...)``
    returns W = [n; f] whenever it is determined (rank 6). Solves J^T W = -tau_ext
    by SVD (singular values below ``rcond * max`` count as zero). See
    `ForwardStatics` for the residual, rank and sign convention.
    """
    topo = topology(arm)
    q = as_configurations(topo, q)
    t = as_configurations(topo, tau, name="tau")
    b = _check_body(topo, arm, body)
    point = _check_point(point, ())
    if gravity is not False and gravity is not None:
        t = t - tau_eq_jacobian(arm, q, (), gravity=gravity)
    try:
        full = np.broadcast_shapes(q.shape[:-1], t.shape[:-1], point.shape[:-1])
    except ValueError:
        raise ValueError(f"q, tau: batch shapes {q.shape[:-1]} and {t.shape[:-1]} do not broadcast") from None
    qf = np.broadcast_to(q, full + (topo.nq,)).reshape(-1, topo.nq)
    tf = np.broadcast_to(t, full + (topo.nq,)).reshape(-1, topo.nq)
    pf = np.broadcast_to(point, full + (3,)).reshape(-1, 3)
    rots, origins, _, zs, anchors = _fk_flat(topo, qf)
    jac = jacobian_at(topo, zs, anchors, b, origins[b] + _rotate(rots[b], pf))  # N x 6 x nq
    n = jac.shape[0]
    if topo.nq == 0:
        w = np.zeros((n, 6))
        rank = np.zeros(n, int)
    else:
        u, s, vh = np.linalg.svd(jac, full_matrices=False)  # jac = u s vh
        smax = s[:, :1]
        keep = s > rcond * np.maximum(smax, np.finfo(float).tiny)
        inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        # J^T W = -t, J^T = vh^T s u^T  =>  W = u s^+ vh (-t)
        coeff = inv * np.einsum("nkj,nj->nk", vh, -tf)
        w = np.einsum("nik,nk->ni", u, coeff)
        rank = keep.sum(axis=1)
    resid_vec = np.einsum("nij,ni->nj", jac, w) + tf
    residual = np.linalg.norm(resid_vec, axis=-1)
    scale = np.linalg.norm(tf, axis=-1)
    consistent = residual <= rtol * scale + 1e-300

    def ro(a, tail):
        a = np.ascontiguousarray(a).reshape(full + tail)
        a.setflags(write=False)
        return a

    return ForwardStatics(
        wrench=ro(w, (6,)),
        residual=ro(residual, ()),
        rank=ro(rank, ()),
        unique=ro(rank == 6, ()),
        consistent=ro(consistent, ()),
    )
