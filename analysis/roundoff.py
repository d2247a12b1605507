"""How large the round-off of a joint torque can be: magnitudes before cancellation. Pure numpy.

A joint's equilibrium torque is a sum of terms, one per weight and per load:
``z . ((p - a) x F)`` for a force F at p and a revolute joint at anchor a with
axis z, ``z . M`` for a couple, ``z . F`` for a prismatic joint. The total may
cancel to nothing (an arm straight up, a force through the axis), but the
round-off of computing it does not: it is a few eps of the *sizes* of the
terms, and of the absolute coordinates they were computed from. MuJoCo works in
world coordinates relative to the centre of mass of each tree (``subtree_com``
of the root body), so a lever arm |p - a| of 0.2 m computed at 1000 m from the
origin, or from a heavy base that moves that centre, carries eps x 1000 m of
error.

Measured (the check's own MuJoCo and analytic code, 1000 random serial chains of
1..7 joints, revolute and prismatic, loads, offsets up to 1e4 m, welded bases up
to 1e5 kg, and the straight-up and hanging-straight poses of the 2R arms): the
generalised force imbalance MuJoCo sees at t = 0 with the analytic torques
applied, |qfrc_smooth|, stays below 8.5 eps x `TorqueMagnitudes.absolute`
(median 0.4); the floor `ROUNDOFF` = 100 leaves a margin of 12.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eqcheck.analysis.kinematics import forward_kinematics, topology
from eqcheck.analysis.wrench import LoadBatch
from eqcheck.models.arm import ArmModel

__all__ = ["EPS", "ROUNDOFF", "TorqueMagnitudes", "torque_magnitudes", "relative_difference"]

EPS = float(np.finfo(float).eps)
ROUNDOFF = 25.0  # the round-off floor per joint of depth: ROUNDOFF x (nq + 3) x eps x the absolute magnitudes


@dataclass(frozen=True)
class TorqueMagnitudes:
    """Per joint, the sizes of the terms summed in its torque (n x nq; N m revolute, N prismatic).

    ``scale``: sum over weights and loads of |F| |p - a| + |M| (revolute) or |F|
    (prismatic): the torque scale, the reference of every relative figure.
    ``absolute``: the same with the lever arms taken from absolute coordinates,
    |F| (|p - a| + |p| + |a| + |c|) + |M| with c the centre of mass of the tree
    (MuJoCo's ``subtree_com`` of its root), and each load counted both as given
    and as MuJoCo gets it (force at the centre of mass plus the shifted couple):
    what the round-off of the two computations grows with.
    """

    scale: np.ndarray
    absolute: np.ndarray

    @property
    def floor(self) -> np.ndarray:
        """(n x nq) the round-off torque error per joint: `ROUNDOFF` x (nq + 3) x eps x ``absolute``."""
        return ROUNDOFF * (self.absolute.shape[-1] + 3) * EPS * self.absolute


def _roots(arm: ArmModel) -> np.ndarray:
    root = np.zeros(len(arm.bodies), int)
    for i, b in enumerate(arm.bodies):
        root[i] = i if b.parent < 0 else root[b.parent]
    return root


def torque_magnitudes(arm: ArmModel, Q: np.ndarray, loads: LoadBatch, *, gravity: bool) -> TorqueMagnitudes:
    """`TorqueMagnitudes` at poses Q (n x nq) with per-pose loads (``loads`` arrays n x nload x 3).

    Vectorised over poses and terms (no Python loop per pose).
    """
    Q = np.asarray(Q, float)
    n, nq = Q.shape
    if nq == 0:
        return TorqueMagnitudes(np.zeros((n, 0)), np.zeros((n, 0)))
    kin = forward_kinematics(arm, Q)
    topo = topology(arm)
    coms = np.asarray(kin.coms)  # (n x nb x 3)
    masses = np.array([b.mass for b in arm.bodies], float)
    root = _roots(arm)
    # the centre of mass of each body's tree, (n x nb x 3)
    onehot = (root[None, :] == np.arange(len(arm.bodies))[:, None]).astype(float)  # (tree x body)
    tree_mass = onehot @ masses
    with np.errstate(invalid="ignore", divide="ignore"):
        tree_com = np.einsum("rb,nbk->nrk", onehot * masses, coms) / np.where(tree_mass > 0, tree_mass, 1.0)[:, None]
    c_abs = np.linalg.norm(tree_com, axis=-1)[:, root]  # (n x nb): |c| of each body's tree

    bodies, points, force, couple, shifted = [], [], [], [], []  # per term: body, point (n x 3), |F|, |M| as given, as at com
    if gravity:
        g = float(np.linalg.norm(arm.gravity))
        for i, b in enumerate(arm.bodies):
            if b.mass > 0:
                bodies.append(i)
                points.append(coms[:, i])
                force.append(np.full(n, b.mass * g))
                couple.append(np.zeros(n))
                shifted.append(None)
    lp = np.asarray(loads.points, float)
    lf = np.asarray(loads.forces, float)
    lm = np.asarray(loads.moments, float)
    for t, b in enumerate(int(x) for x in loads.bodies):
        p = kin.point(b, np.broadcast_to(lp[..., t, :], (n, 3)))
        f = np.linalg.norm(np.broadcast_to(lf[..., t, :], (n, 3)), axis=-1)
        m = np.linalg.norm(np.broadcast_to(lm[..., t, :], (n, 3)), axis=-1)
        bodies.append(b)
        points.append(p)
        force.append(f)
        couple.append(m)
        shifted.append((coms[:, b], m + np.linalg.norm(p - coms[:, b], axis=-1) * f))
    if not bodies:
        return TorqueMagnitudes(np.zeros((n, nq)), np.zeros((n, nq)))
    a = np.asarray(kin.joint_anchors)  # (n x nq x 3)
    a_abs = np.linalg.norm(a, axis=-1)  # (n x nq)
    rev = np.asarray(topo.joint_revolute, bool)[None, :]
    mask = np.asarray(topo.ancestor_joints, bool)  # (nbody x nq): joint j moves body b
    scale = np.zeros((n, nq))
    absolute = np.zeros((n, nq))
    for b, p, f, m, sh in zip(bodies, points, force, couple, shifted):
        on = mask[b][None, :]
        lever = np.linalg.norm(p[:, None, :] - a, axis=-1)  # (n x nq)
        far = np.linalg.norm(p, axis=-1)[:, None] + a_abs + c_abs[:, b, None]
        fr, mr = f[:, None], m[:, None]
        scale += on * np.where(rev, fr * lever + mr, fr)
        absolute += on * np.where(rev, fr * (lever + far) + mr, fr)
        if sh is not None:  # the load as MuJoCo gets it: the force at the centre of mass, the couple shifted
            pc, mc = sh
            lever_c = np.linalg.norm(pc[:, None, :] - a, axis=-1)
            far_c = np.linalg.norm(pc, axis=-1)[:, None] + a_abs + c_abs[:, b, None]
            absolute += on * np.where(rev, fr * (lever_c + far_c) + mc[:, None], fr)
    return TorqueMagnitudes(scale, absolute)


def relative_difference(a, b, scale, *, floor=None, agreement: float = 1e-9) -> float:
    """max_j |a_j - b_j| / s_j: how far two torque vectors differ, relative to the torque scale.

    a, b, scale: (nq,) (N m | N per joint). ``s_j`` is ``scale_j``, raised, when ``floor`` (nq,)
    (N m | N: the round-off error either vector may carry, `torque_magnitudes`' absolute sizes) is
    given, to ``floor_j / agreement``: a difference within the round-off floor then reads at most
    ``agreement``, so that "relative difference <= agreement" means "agree to round-off" on every
    joint, also on a joint whose terms nearly cancel or that nothing acts on (a vertical wrist axis
    whose torque is 1e-16 N m of round-off against a scale of zero). A joint whose ``s_j`` is still
    zero is taken relative to the largest of the case (or 1e-300 when every one is zero: then any
    difference is enormous, and an exact zero is zero).
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    s = np.asarray(scale, float)
    if a.size == 0:
        return 0.0
    if floor is not None:
        f = np.asarray(floor, float)
        if f.size:
            s = np.maximum(s, f / agreement)
    least = max(float(np.max(s)) * 1e-12, 1e-300)
    return float(np.max(np.abs(a - b) / np.maximum(s, least)))
