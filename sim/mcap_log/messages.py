"""The messages of one run: per-case context (what does not change over a run) and the per-step topics."""

from __future__ import annotations

import numpy as np
from eqcheck.analysis import drift_log as L
from eqcheck.analysis.kinematics import forward_kinematics
from eqcheck.analysis.sweep_summary import sorted_unique

from .scene import quat_from_x, quat_xyzw
from .steps import TF_STILL
from .text import int_texts, json_bytes, lit, optional, qf, render, texts_batch

INTEGRATORS = {"EULER": "Euler", "RK4": "RK4", "IMPLICIT": "implicit", "IMPLICITFAST": "implicitfast"}


# --------------------------------------------------------------------------------------
# per-case context: what does not change over a run
# --------------------------------------------------------------------------------------


class CaseContext:
    """What the runs of one case share: frames, the loads' xfrc_applied (as the check applied them), poses.

    Everything comes from the `CaseResult`: the xfrc_applied rows are the check's
    own (``load_xfrc``), and arm body i is MuJoCo body ``r.mujoco_bodies[i]`` (by name), so no model is
    compiled here. Two steps: the constructor says which configurations it needs
    the kinematics of (``fk_rows``: q0 and the tf rows of every run that leaves
    q0), and `set_kinematics` takes them, so that the cases of one arm share one
    batched FK (`case_kinematics`).
    """

    def __init__(self, r, prefix: str, tf_rows: dict):
        """``tf_rows``: {run label: q at its candidate tf steps (m x nq)}."""
        arm = r.arm
        self.r = r
        self.prefix = prefix
        self.integrator = INTEGRATORS.get(r.integrator, r.integrator)
        self.xfrc = np.asarray(r.load_xfrc, float).reshape(len(r.loads), 6)
        total: dict[int, np.ndarray] = {}
        for ld, x in zip(r.loads, self.xfrc):  # summed in load order, as sim.wrenches.xfrc_applied does
            b = r.mujoco_bodies[ld.body]
            total[b] = (total[b] if b in total else np.zeros(6)) + x
        self.xfrc_total = {b: total[b] for b in sorted(total) if np.any(total[b])}
        self.body_names = [b.name for b in arm.bodies]
        self.joint_keys = ['{"name":' + qf(name) for name in arm.joint_names]
        # the frame of a load: at its point, x along the force (along the moment for a pure couple)
        self.load_rot = [quat_from_x(ld.force if np.any(ld.force) else ld.moment) for ld in r.loads]
        self._scene = None
        self._frames: dict = {}
        # q0, then the tf rows of every run that leaves q0 (non-finite rows computed at q0, then left out)
        q0 = np.asarray(r.case.q, float)
        self._tf_rows = tf_rows
        blocks, self._where = [q0[None, :]], {}
        start = 1
        for label, qt in tf_rows.items():
            if not np.array_equal(qt.view(np.int64), np.broadcast_to(q0.view(np.int64), qt.shape)):
                finite = np.all(np.isfinite(qt), axis=1)
                self._where[label] = (start, len(qt), finite)
                blocks.append(np.where(finite[:, None], qt, q0[None, :]))
                start += len(qt)
        self.fk_rows = np.concatenate(blocks)

    def set_kinematics(self, origins, rotations, quats, coms) -> None:
        """Body origins (R x nb x 3), rotations (R x nb x 3 x 3), their quaternions (R x nb x 4) and centres of
        mass of ``fk_rows``: the poses of every tf frame, the reach, the wrenches message."""
        r = self.r
        arm = r.arm
        R = len(self.fk_rows)
        nb, nl = len(arm.bodies), len(r.loads)
        pts = np.zeros((R, nl, 3))
        for i, ld in enumerate(r.loads):
            pts[:, i] = origins[:, ld.body] + rotations[:, ld.body] @ np.asarray(ld.point, float)
        # the tf columns: body origins, body quaternions, load points, load rotations
        pose = np.concatenate([origins.reshape(R, 3 * nb), quats.reshape(R, 4 * nb), pts.reshape(R, 3 * nl)]
                              + [np.broadcast_to(x, (R, 4)) for x in self.load_rot], axis=1)
        self.pose0 = pose[0]
        self.load_points0 = pts[0]
        reach = float(np.max(np.linalg.norm(np.concatenate([origins[0], coms[0], pts[0]]), axis=-1), initial=0.0))
        self.reach = max(reach, 0.1)
        # per run: the tf rows to publish and their poses. A run whose every frame stays within TF_STILL of its
        # pose at q0 (a holding arm: invisible in 3D) needs its transforms only at the first and the last step.
        scale = np.ones(pose.shape[1])
        scale[:3 * nb] = scale[7 * nb:7 * nb + 3 * nl] = self.reach
        self.poses = {}
        for label, qt in self._tf_rows.items():
            m = len(qt)
            if label in self._where:
                a, _, finite = self._where[label]
                P = pose[a:a + m]
                if not (finite.all() and np.all(np.abs(P - self.pose0) <= TF_STILL * scale)):
                    keep = np.flatnonzero(finite)  # a pose that is not finite (diverged) is not published
                    self.poses[label] = (keep, P[keep])
                    continue
            keep = np.array([0, m - 1] if m > 1 else [0])
            self.poses[label] = (keep, np.broadcast_to(self.pose0, (len(keep), pose.shape[1])))
        # the one wrenches message of the case (the same loads in every run)
        self.wrenches = json_bytes({"timestamp": {"sec": 0, "nsec": 0}, "loads": [
            {"body": arm.bodies[ld.body].name, "mujoco_body": r.mujoco_bodies[ld.body], "point_body": list(ld.point),
             "point_world": p.tolist(), "force": list(ld.force), "moment": list(ld.moment),
             "xfrc_applied": {"force": x[:3].tolist(), "torque": x[3:].tolist()}, "kind": s.kind, "mass": s.mass}
            for s, ld, x, p in zip(r.case.loads, r.loads, self.xfrc, self.load_points0)]})


    def frame_columns(self, label: str) -> list:
        """Per tf frame: (its JSON text from the timestamp to translation.x, its translation and rotation columns
        in the pose table)."""
        nb, nl = len(self.body_names), len(self.r.loads)
        if label in self._frames:
            return self._frames[label]
        frames = [(L.frame_id(self.prefix, label, b), [3 * i, 3 * i + 1, 3 * i + 2],
                   [3 * nb + 4 * i + c for c in range(4)]) for i, b in enumerate(self.body_names)]
        frames += [(L.frame_id(self.prefix, label, f"load{i}"), [7 * nb + 3 * i + c for c in range(3)],
                    [7 * nb + 3 * nl + 4 * i + c for c in range(4)]) for i in range(nl)]
        world = qf(L.WORLD_FRAME)
        out = self._frames[label] = [
            ('},"parent_frame_id":' + world + ',"child_frame_id":' + qf(fid) + ',"translation":{"x":', ip, ir)
            for fid, ip, ir in frames]
        return out

    def load_json(self) -> list[dict]:
        arm, r = self.r.arm, self.r
        return [{"body": arm.bodies[ld.body].name, "body_index": ld.body, "mujoco_body": r.mujoco_bodies[ld.body],
                 "point_body": list(ld.point), "point_world_q0": p.tolist(),
                 "force": list(ld.force), "moment": list(ld.moment),
                 "xfrc_applied": {"force": x[:3].tolist(), "torque": x[3:].tolist()}, "kind": s.kind, "mass": s.mass}
                for s, ld, x, p in zip(r.case.loads, r.loads, self.xfrc, self.load_points0)]


def case_kinematics(contexts) -> None:
    """One FK per arm for the ``fk_rows`` of all its cases, handed to each `CaseContext`."""
    by_arm: dict[int, list] = {}
    for c in contexts:
        by_arm.setdefault(id(c.r.arm), []).append(c)
    for group in by_arm.values():
        fk = forward_kinematics(group[0].r.arm, np.concatenate([c.fk_rows for c in group]))
        origins, rotations, coms = np.asarray(fk.origins), np.asarray(fk.rotations), np.asarray(fk.coms)
        quats = quat_xyzw(rotations)
        a = 0
        for c in group:
            b = a + len(c.fk_rows)
            c.set_kinematics(origins[a:b], rotations[a:b], quats[a:b], coms[a:b])
            a = b


# --------------------------------------------------------------------------------------
# messages of one run
# --------------------------------------------------------------------------------------
def _drift_maxima(items: list, time: np.ndarray, steps: np.ndarray):
    """The maxima of |drift| over every simulated step of the runs of ``items`` (same time grid, nt states):

    * the messages' running max at the logged ``steps`` (R x n x nq), NaN (a diverged step) skipped;
    * that max over the whole run (R x nq), the last drift message's even if the last step were not logged;
    * per run, the max over the steps up to its verdict's horizon (nq,), NaN once diverged; None when the
      horizon is before the first state.

    One pass: the max of each stretch of steps between consecutive ends (every logged step, every horizon, the
    last step), NaN skipped and NaN kept (``reduceat``), then running maxima over the few stretches. A max is
    exact, so this equals the running maxima over every step, bit for bit (tests/test_mcap_log.py).
    """
    A = np.stack([np.asarray(run.drift, float) for _, run, _, _, _ in items])  # R x nt x nq
    np.abs(A, out=A)
    nt = A.shape[1]
    khs = [int(np.searchsorted(time, run.verdict.horizon + 1e-12, side="right")) for _, run, _, _, _ in items]
    ends = sorted_unique(np.r_[steps, [k - 1 for k in khs if k > 0], nt - 1].astype(np.int64))  # inclusive ends
    starts = np.r_[0, ends[:-1] + 1]
    skip = np.fmax.accumulate(np.fmax.reduceat(A, starts, axis=1), axis=1)  # R x len(ends) x nq
    keep = np.maximum.accumulate(np.maximum.reduceat(A, starts, axis=1), axis=1)
    at = np.searchsorted(ends, steps)
    max_h = [keep[i, np.searchsorted(ends, k - 1)] if k > 0 else None for i, k in enumerate(khs)]
    return skip[:, at], skip[:, -1], max_h


def run_messages(items: list) -> list:
    """Messages of many runs: ``items`` [(ctx, run, label, steps, tf)], all with the same steps, tf steps, time
    grid and number of joints. Returns per item ({kind: (log times ns, sequences, [bytes])}, the max of |drift|
    over every step skipping NaN (nq,: the last drift message's), and the max of |drift| over the steps up to the
    verdict's horizon, NaN once diverged (nq,; None when the horizon is before the first state)).

    joint_states and drift at every logged step, tf at those of the steps ``tf``
    (a subset of them) that `CaseContext` keeps; sequence = simulation step.
    Every number of all the runs is formatted in a few vectorised passes.
    """
    ctx0, run0, _, steps, tf_all = items[0]
    nq = len(ctx0.r.arm.joint_names)
    n = len(steps)
    time_all = np.asarray(run0.time, float)
    tns = np.rint(time_all[steps] * 1e9).astype(np.int64)
    dr = np.stack([np.asarray(run.drift, float)[steps] for _, run, _, _, _ in items])
    rm, runmax_last, max_h = _drift_maxima(items, time_all, steps)
    # q, qdot, effort, time, drift of every run: R x n x (4 nq + 1)
    V = np.concatenate([np.stack([np.asarray(run.q, float)[steps] for _, run, _, _, _ in items]),
                        np.stack([np.asarray(run.qdot, float)[steps] for _, run, _, _, _ in items]),
                        np.stack([np.asarray(run.effort, float)[steps] for _, run, _, _, _ in items]),
                        np.broadcast_to(time_all[steps][None, :, None], (len(items), n, 1)), dr], axis=2)
    texts = texts_batch(V)
    rts = texts_batch(rm)
    sec, nsec, stp = int_texts(tns // 1_000_000_000, tns % 1_000_000_000, steps)
    stamp = ['{"timestamp":{"sec":', sec, ',"nsec":', nsec, "}"]
    jmax = np.argmax(np.where(np.isnan(rm), -np.inf, rm), axis=2) if nq else None  # R x n
    within = time_all[steps][None, :] <= np.array([run.verdict.horizon for _, run, _, _, _ in items])[:, None] + 1e-12
    # transforms: the rows each case keeps, formatted together per shape (rows kept, frames)
    poses = [ctx.poses[label] for ctx, _, label, _, _ in items]
    tf_texts: list = [None] * len(items)
    by_rows: dict[tuple, list] = {}
    for i, (keep, P) in enumerate(poses):
        by_rows.setdefault(P.shape, []).append(i)
    for idx in by_rows.values():
        for i, t in zip(idx, texts_batch(np.stack([poses[i][1] for i in idx]))):
            tf_texts[i] = t
    tf_stamps: dict = {}
    out = []
    for i, (ctx, run, label, _, _) in enumerate(items):
        v = texts[i]
        pos, vel, eff, tt, dt = v[:nq], v[nq:2 * nq], v[2 * nq:3 * nq], v[3 * nq], v[3 * nq + 1:]
        rt = rts[i]
        msgs = {}
        # joint states (Foxglove)
        pieces = stamp + [',"joints":[']
        for j, key in enumerate(ctx.joint_keys):
            pieces += [("," if j else "") + key, *optional(',"position":', pos[j]),
                       *optional(',"velocity":', vel[j]), *optional(',"effort":', eff[j]), "}"]
        msgs[L.JOINT_STATES] = (tns, steps, render(pieces + ["]}"], n))
        # drift
        pieces = stamp + [',"time":', tt, ',"step":', stp, ',"joints":[']
        for j, key in enumerate(ctx.joint_keys):
            pieces += [("," if j else "") + key + ',"drift":', dt[j], ',"max_abs":', rt[j], "}"]
        pieces.append('],"max_abs":')
        if nq == 0:
            pieces.append("0.0")
        else:
            jm = jmax[i]
            if np.all(jm == jm[0]) or all(isinstance(c, str) for c in rt):
                pieces.append(rt[int(jm[0])])
            else:
                cols = [c if not isinstance(c, str) else [c] * n for c in rt]
                pieces.append([cols[j][k] for k, j in enumerate(jm.tolist())])
        w = within[i]
        pieces += [',"tolerance":' + lit(ctx.r.case.tolerance) + ',"within_horizon":',
                   "true" if w.all() else "false" if not w.any() else ["true" if x else "false" for x in w.tolist()],
                   "}"]
        msgs[L.DRIFT] = (tns, steps, render(pieces, n))
        # body and load frames at the tf steps
        keep = poses[i][0]
        m = len(keep)
        kept = keep.tobytes()
        if kept not in tf_stamps:
            tf = tf_all[keep]
            if m == n:
                tf_stamps[kept] = (tf, tns, sec, nsec)
            else:
                tf_ns = np.rint(time_all[tf] * 1e9).astype(np.int64)
                tf_stamps[kept] = (tf, tf_ns) + tuple(int_texts(tf_ns // 1_000_000_000, tf_ns % 1_000_000_000))
        tf, tf_ns, tsec, tnsec = tf_stamps[kept]
        pt = tf_texts[i]
        pieces = ['{"transforms":[']
        for k, (head, ip, ir) in enumerate(ctx.frame_columns(label)):
            pieces += [("," if k else "") + '{"timestamp":{"sec":', tsec, ',"nsec":', tnsec, head,
                       pt[ip[0]], ',"y":', pt[ip[1]], ',"z":', pt[ip[2]], '},"rotation":{"x":', pt[ir[0]], ',"y":',
                       pt[ir[1]], ',"z":', pt[ir[2]], ',"w":', pt[ir[3]], "}}"]
        msgs[L.TRANSFORMS] = (tf_ns, tf, render(pieces + ["]}"], m))
        out.append((msgs, runmax_last[i], max_h[i]))
    return out
