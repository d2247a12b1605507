"""Static singularities and reciprocal wrenches at an end-effector point (no MuJoCo).

Statics chapter, section 4.6: the 6 x nq Jacobian J of a point is singular when
rank J < min(6, n), n the number of joints that move the body. The null space of J^T, of dimension 6 - rank J, is spanned by
the reciprocal wrenches: loads W = [moment; force] at the point that need no joint
effort, J^T W = 0 (the joint structure carries them). There are 6 - rank of them
even at a regular pose when nq < 6.

Units: J mixes rad/s and m/s rows (and unit columns per joint kind), so singular
values and the condition number depend on the length unit (here m); the rank, with
a relative tolerance, and the reciprocal wrench subspace do not (up to that
tolerance).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eqcheck.analysis.kinematics import (
    _check_body,
    _check_point,
    _fk_flat,
    _rotate,
    as_configurations,
    jacobian_at,
    topology,
)
from eqcheck.models.arm import ArmModel

__all__ = ["SingularityReport", "analyse", "describe_wrench", "first_singular_inertia", "singular_inertia"]


@dataclass(frozen=True, eq=False)
class SingularityReport:
    """Rank analysis of the Jacobian of one point at one configuration.

    ``jacobian`` (6 x nq) [angular; linear], world axes; ``singular_values``
    (min(6, nq),) descending; ``rank``; ``condition_number`` s_max / s_min over the
    min(6, nq) singular values (inf when the smallest is zero, or nq == 0);
    ``singular`` rank < min(6, n), n = number of joints that move the body;
    ``reciprocal_wrenches`` (6 x (6 - rank)): orthonormal columns [moment (N m);
    force (N)] about the point, world axes, with J^T W = 0 (up to ``tol``);
    ``point_world`` (3,) m; ``flag`` a one-line summary; ``descriptions`` one line
    per reciprocal wrench (couple / pure force with its line / general wrench with
    its pitch).
    """

    rank: int
    nq: int
    singular_values: np.ndarray
    condition_number: float
    singular: bool
    reciprocal_wrenches: np.ndarray
    jacobian: np.ndarray
    point_world: np.ndarray
    flag: str
    descriptions: tuple[str, ...]


def describe_wrench(w, point_world, *, tol: float = 1e-9) -> str:
    """A short description of a wrench [moment about point; force] (6,) at ``point_world``.

    A couple (f = 0), a pure force (pitch 0: f . n = 0) with a point of its line of
    action, or a wrench on a screw of pitch h = f . n / |f|^2 (m).
    """
    w = np.asarray(w, float)
    n, f = w[:3], w[3:]
    scale = max(np.linalg.norm(w), 1e-300)
    fn = np.linalg.norm(f)
    if fn <= tol * scale:
        return f"couple: moment direction {np.round(n / max(np.linalg.norm(n), 1e-300), 4).tolist()}"
    axis_point = np.asarray(point_world, float) + np.cross(f, n) / fn**2
    pitch = float(np.dot(f, n) / fn**2)
    direction = np.round(f / fn, 4).tolist()
    where = np.round(axis_point, 4).tolist()
    if abs(pitch) * fn <= tol * scale:
        return f"pure force along {direction} through {where} m"
    return f"wrench of pitch {pitch:.4g} m along {direction} through {where} m"


def analyse(arm: ArmModel, q, *, body, point, tol: float = 1e-9) -> SingularityReport:
    """Rank, singular values, conditioning and reciprocal wrenches of a point's Jacobian.

    ``q`` (nq,) rad / m, one configuration; ``body`` index or name; ``point`` (3,)
    m in the body frame. A singular value counts as zero when below
    ``tol * max(1, s_max)`` (relative for large J, absolute below 1). The
    reciprocal wrenches are the left singular vectors beyond the rank (an
    orthonormal basis of null(J^T), [moment; force] about the point).
    """
    topo = topology(arm)
    q = as_configurations(topo, q)
    if q.ndim != 1:
        raise ValueError(f"q: analyse takes one configuration (nq,) with nq = {topo.nq}, got shape {q.shape}")
    b = _check_body(topo, arm, body)
    point = _check_point(point, ())
    if point.ndim != 1:
        raise ValueError(f"point: expected shape (3,), got {point.shape}")
    if not tol > 0:
        raise ValueError(f"tol: must be positive, got {tol}")
    rots, origins, _, zs, anchors = _fk_flat(topo, q[None])
    p_world = (origins[b] + _rotate(rots[b], point))[0]
    jac = jacobian_at(topo, zs, anchors, b, p_world[None])[0]
    # only the joints that move the body can act on its points: judge rank against them
    nmove = int(np.sum(topo.ancestor_joints[b]))
    k = min(6, nmove)
    if topo.nq:
        u, s, _ = np.linalg.svd(jac, full_matrices=True)
        s = s[:k]
    else:
        u, s = np.eye(6), np.zeros(0)
    threshold = tol * max(1.0, float(s[0]) if s.size else 0.0)
    rank = int(np.sum(s > threshold))
    if k == 0 or s[-1] <= 0.0:
        cond = float("inf")
    else:
        cond = float(s[0] / s[-1])
    singular = rank < k
    recip = np.ascontiguousarray(u[:, rank:])
    descriptions = tuple(describe_wrench(recip[:, c], p_world, tol=max(tol, 1e-12)) for c in range(recip.shape[1]))
    nrec = recip.shape[1]
    if singular:
        flag = (f"SINGULAR: rank {rank} < min(6, n) = {k} (n = {nmove} joints move this body); "
                f"smallest singular value {s[-1]:.3g}; "
                f"{nrec} reciprocal wrench{'es' if nrec != 1 else ''}")
    elif nmove == 0:  # the ground or a body welded to it: no joint moves it, a load on it acts on no joint
        flag = "fixed: no joint moves this body, so a load on it changes no joint torque (it is carried by the ground)"
    else:
        flag = f"regular: rank {rank} = min(6, n) with n = {nmove} joints moving this body, condition number {cond:.3g}"
        if nrec:
            flag += f"; {nrec} reciprocal wrench{'es' if nrec != 1 else ''} (fewer than 6 joints move it)"
    for name, arr in (("s", s), ("u", recip), ("jac", jac), ("p", p_world)):
        arr.setflags(write=False)
    return SingularityReport(
        rank=rank,
        nq=topo.nq,
        singular_values=s,
        condition_number=cond,
        singular=singular,
        reciprocal_wrenches=recip,
        jacobian=jac,
        point_world=p_world,
        flag=flag,
        descriptions=descriptions,
    )


def singular_inertia(M: np.ndarray, joint_names) -> str | None:
    """Why the joint-space inertia M (nq x nq, kg m^2 | kg) is singular at a pose, or None.

    Only a body with several joints can make it so (its joints aligned at this pose, e.g.
    a wrist merged from massless links at a gimbal lock): some motion then moves no mass,
    and the drift along it is undetermined. Singular: smallest eigenvalue <= 1e-12 x largest.
    """
    lam, vec = np.linalg.eigh(np.asarray(M, float))
    if lam.size and lam[0] > 1e-12 * lam[-1]:
        return None
    v = np.abs(vec[:, 0])
    joints = [n for n, x in zip(joint_names, v) if x >= 0.1 * v.max()]
    return (f"the joint-space inertia matrix is singular at this pose (eigenvalues {lam[0]:.3g} to {lam[-1]:.3g}): "
            f"a motion of joints {joints} moves no mass (a body's joints aligned, e.g. massless wrist links at a "
            "gimbal lock), so the drift is undetermined; check a pose away from it")


def first_singular_inertia(Ms: np.ndarray, joint_names) -> tuple[int, str] | None:
    """(index, `singular_inertia` message) of the first singular matrix of a stack Ms (n x nq x nq), or None.

    One eigen-decomposition of the whole stack (numpy runs the same LAPACK routine on each
    matrix: the same eigenvalues as one at a time); the message of a singular one is
    `singular_inertia`'s own.
    """
    Ms = np.asarray(Ms, float)
    if not len(Ms):
        return None
    if not Ms.shape[-1]:
        return None
    lam = np.linalg.eigh(Ms)[0]
    for k in np.flatnonzero(~(lam[:, 0] > 1e-12 * lam[:, -1])):
        text = singular_inertia(Ms[k], joint_names)
        if text:
            return int(k), text
    return None

