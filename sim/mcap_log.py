"""MCAP trajectory logs of equilibrium checks, for Foxglove and for `analysis.drift_log`.

``write_log(results, scenario=sc, log_dir=Path("logs"), decimate=1)`` writes
one MCAP file for every case of a scenario run and returns its path. The file
is chunked, indexed, zstd-compressed, with a summary and CRCs; it is written
as ``.<name>.partial`` and renamed only once complete, so an interrupted run
never leaves a file that looks whole.

Per case (``<case>`` is the case name made topic-safe) and per run (the
analytic torques, and the claimed ones under ``<case>/claimed``):

=========================  ==========================  ======================================
topic                      schema                      content
=========================  ==========================  ======================================
/<case>/joint_states       foxglove.JointStates        name, position, velocity, effort
/<case>/drift              eqcheck.Drift               q(t) - q0 and running max |q - q0|
/<case>/tf                 foxglove.FrameTransforms    world -> every body, world -> every load
/<case>/wrenches           eqcheck.Wrenches            per load: body, world point, force,
                                                       moment, the xfrc_applied it became
/<case>/scene              foxglove.SceneUpdate        once at t = 0: the arm as lines and the
                                                       load arrows, frame-locked to the tf frames
=========================  ==========================  ======================================

Times are simulated time in integer nanoseconds, t = 0 == 0 ns (the Unix
epoch), never the wall clock (`analysis.drift_log.TIME_EPOCH`). Messages are
JSON (floats written with ``repr``, so they read back bit for bit; non-finite
values as ``null``); schemas are JSON Schema. Metadata records ``eqcheck.run``
and ``eqcheck.case`` (JSON strings) hold everything `analysis.drift_log` needs
to redo the linear analysis without MuJoCo; the scenario and model files are
attached.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import mujoco
import numpy as np

from analysis import drift_log as L
from analysis.kinematics import forward_kinematics

CHUNK_SIZE = 1024 * 1024  # uncompressed bytes per chunk (~150 KiB zstd): small enough that a truncated log keeps most of its chunks
_T = {"type": "object", "title": "time",
      "properties": {"sec": {"type": "integer", "minimum": 0},
                     "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_NUM = {"type": "number"}
_NUMN = {"type": ["number", "null"]}


def _xyz(title, keys="xyz"):
    return {"title": title, "type": "object", "properties": {k: _NUM for k in keys}, "required": list(keys)}


_VEC3, _QUAT, _COLOR = _xyz("foxglove.Vector3"), _xyz("foxglove.Quaternion", "xyzw"), _xyz("foxglove.Color", "rgba")
_POSE = {"title": "foxglove.Pose", "type": "object", "properties": {"position": _VEC3, "orientation": _QUAT},
         "required": ["position", "orientation"]}
_ARRAY3N = {"type": "array", "items": _NUMN, "minItems": 3, "maxItems": 3}

SCHEMAS = {
    "foxglove.JointStates": {
        "title": "foxglove.JointStates", "description": "The state of a set of joints at a given time.",
        "type": "object",
        "properties": {
            "timestamp": _T,
            "joints": {"type": "array", "items": {
                "title": "foxglove.JointState", "type": "object",
                "properties": {"name": {"type": "string"}, "position": _NUM, "velocity": _NUM,
                               "acceleration": _NUM, "effort": _NUM},
                "required": ["name"]}},
        },
        "required": ["timestamp", "joints"],
    },
    "foxglove.FrameTransforms": {
        "title": "foxglove.FrameTransforms", "type": "object",
        "properties": {"transforms": {"type": "array", "items": {
            "title": "foxglove.FrameTransform", "type": "object",
            "properties": {"timestamp": _T, "parent_frame_id": {"type": "string"},
                           "child_frame_id": {"type": "string"}, "translation": _VEC3, "rotation": _QUAT},
            "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]}}},
        "required": ["transforms"],
    },
    "foxglove.SceneUpdate": {
        "title": "foxglove.SceneUpdate", "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {
                "title": "foxglove.SceneEntityDeletion", "type": "object",
                "properties": {"timestamp": _T, "type": {"type": "integer"}, "id": {"type": "string"}},
                "required": ["timestamp", "type", "id"]}},
            "entities": {"type": "array", "items": {
                "title": "foxglove.SceneEntity", "type": "object",
                "properties": {
                    "timestamp": _T, "frame_id": {"type": "string"}, "id": {"type": "string"},
                    "lifetime": {"type": "object", "title": "duration",
                                 "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                    "frame_locked": {"type": "boolean"},
                    "metadata": {"type": "array", "items": {
                        "title": "foxglove.KeyValuePair", "type": "object",
                        "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
                        "required": ["key", "value"]}},
                    "arrows": {"type": "array", "items": {
                        "title": "foxglove.ArrowPrimitive", "type": "object",
                        "properties": {"pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM,
                                       "head_length": _NUM, "head_diameter": _NUM, "color": _COLOR},
                        "required": ["pose", "shaft_length", "shaft_diameter", "head_length", "head_diameter",
                                     "color"]}},
                    "spheres": {"type": "array", "items": {
                        "title": "foxglove.SpherePrimitive", "type": "object",
                        "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR},
                        "required": ["pose", "size", "color"]}},
                    "lines": {"type": "array", "items": {
                        "title": "foxglove.LinePrimitive", "type": "object",
                        "properties": {"type": {"type": "integer"}, "pose": _POSE, "thickness": _NUM,
                                       "scale_invariant": {"type": "boolean"},
                                       "points": {"type": "array", "items": _xyz("foxglove.Point3")},
                                       "color": _COLOR, "colors": {"type": "array", "items": _COLOR},
                                       "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}},
                        "required": ["type", "pose", "thickness", "scale_invariant", "points", "color", "colors",
                                     "indices"]}},
                    "texts": {"type": "array", "items": {
                        "title": "foxglove.TextPrimitive", "type": "object",
                        "properties": {"pose": _POSE, "billboard": {"type": "boolean"}, "font_size": _NUM,
                                       "scale_invariant": {"type": "boolean"}, "color": _COLOR,
                                       "text": {"type": "string"}},
                        "required": ["pose", "billboard", "font_size", "scale_invariant", "color", "text"]}},
                    "cubes": {"type": "array", "items": {"title": "foxglove.CubePrimitive", "type": "object"}},
                    "cylinders": {"type": "array", "items": {"title": "foxglove.CylinderPrimitive",
                                                             "type": "object"}},
                    "triangles": {"type": "array", "items": {"title": "foxglove.TriangleListPrimitive",
                                                             "type": "object"}},
                    "models": {"type": "array", "items": {"title": "foxglove.ModelPrimitive", "type": "object"}},
                },
                "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows",
                             "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"]}},
        },
        "required": ["deletions", "entities"],
    },
    "eqcheck.Drift": {
        "title": "eqcheck.Drift",
        "description": "q(t) - q0 per joint (rad|m) and the running maximum of |q - q0| over every simulated "
                       "step so far; null = not finite (diverged)",
        "type": "object",
        "properties": {
            "timestamp": _T,
            "time": {"type": "number", "description": "simulated time, s (exact)"},
            "step": {"type": "integer", "description": "simulation step index"},
            "joints": {"type": "array", "items": {
                "type": "object",
                "properties": {"name": {"type": "string"}, "drift": _NUMN, "max_abs": _NUMN},
                "required": ["name", "drift", "max_abs"]}},
            "max_abs": dict(_NUMN, description="running max over joints and steps of |q - q0|"),
            "tolerance": _NUM,
            "within_horizon": {"type": "boolean", "description": "t is within the judged horizon"},
        },
        "required": ["timestamp", "time", "step", "joints", "max_abs", "tolerance", "within_horizon"],
    },
    "eqcheck.Wrenches": {
        "title": "eqcheck.Wrenches",
        "description": "The external loads: force (N) through a body point, free moment (N m), world axes; "
                       "and the MuJoCo xfrc_applied contribution ([force; torque] at the body's centre of mass, "
                       "computed at q0 and held constant during the run)",
        "type": "object",
        "properties": {
            "timestamp": _T,
            "loads": {"type": "array", "items": {
                "type": "object",
                "properties": {
                    "body": {"type": "string"}, "mujoco_body": {"type": "integer"},
                    "point_body": _ARRAY3N, "point_world": _ARRAY3N, "force": _ARRAY3N, "moment": _ARRAY3N,
                    "xfrc_applied": {"type": "object", "properties": {"force": _ARRAY3N, "torque": _ARRAY3N}},
                },
                "required": ["body", "point_world", "force", "moment", "xfrc_applied"]}},
        },
        "required": ["timestamp", "loads"],
    },
}

INTEGRATORS = {"mjINT_EULER": "Euler", "mjINT_RK4": "RK4", "mjINT_IMPLICIT": "implicit",
               "mjINT_IMPLICITFAST": "implicitfast"}


# --------------------------------------------------------------------------------------
# fast JSON: byte templates with %r for floats (repr round-trips exactly)
# --------------------------------------------------------------------------------------
def _q(s: str) -> str:
    """A JSON string literal, ASCII only, safe inside a %-template."""
    return json.dumps(s, ensure_ascii=True).replace("%", "%%")


def _lit(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "null"


class _Template:
    """A JSON message as literal pieces and per-step columns, formatted with one ``%`` per message.

    Columns constant over the run (bit for bit) are written into the template
    as literals, so only what changes is formatted per step.
    """

    def __init__(self):
        self.parts: list[str] = []
        self.cols: list[np.ndarray] = []
        self.kinds: list[str] = []

    def lit(self, s: str):
        self.parts.append(s.replace("%", "%%") if "%" in s else s)
        return self

    def raw(self, s: str):  # already escaped
        self.parts.append(s)
        return self

    def num(self, col):
        col = np.asarray(col, float)
        if col.ndim == 0 or (col.size and np.all(col.view(np.int64) == col.view(np.int64)[0])):
            self.parts.append(_lit(float(col.flat[0])))
        else:
            self.parts.append("%r")
            self.cols.append(col)
            self.kinds.append("r")
        return self

    def int(self, col):
        col = np.asarray(col)
        if col.ndim == 0:
            self.parts.append(str(int(col)))
        else:
            self.parts.append("%d")
            self.cols.append(col.astype(float))
            self.kinds.append("d")
        return self

    def vec(self, cols):
        """[a, b, c] of three columns."""
        self.lit("[")
        for i, c in enumerate(cols):
            if i:
                self.lit(",")
            self.num(c)
        return self.lit("]")

    def render(self, n: int) -> list[bytes]:
        fmt = "".join(self.parts)
        if not self.cols:
            b = (fmt % ()).encode()
            return [b] * n
        V = np.column_stack(self.cols)
        fb = fmt.encode()
        rows = V.tolist()
        finite = np.isfinite(V).all(axis=1)
        if finite.all():
            return [fb % tuple(r) for r in rows]
        fs = "".join("%s" if p == "%r" else p for p in self.parts).encode()
        out = []
        for r, ok in zip(rows, finite.tolist()):
            if ok:
                out.append(fb % tuple(r))
            else:
                out.append(fs % tuple((_lit(x).encode() if k == "r" else x) for x, k in zip(r, self.kinds)))
        return out


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Quaternions (... x 4) in Foxglove's x, y, z, w order of rotation matrices (... x 3 x 3); w >= 0."""
    R = np.asarray(R, float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], axis=-1)
    which = np.argmax(cand, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))  # w x y z
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.sqrt(np.maximum(1.0 + np.where(which == 0, tr, 2 * np.take_along_axis(
            cand, which[..., None], -1)[..., 0] - tr), 0.0)) * 2
        r21, r12 = R[..., 2, 1], R[..., 1, 2]
        r02, r20 = R[..., 0, 2], R[..., 2, 0]
        r10, r01 = R[..., 1, 0], R[..., 0, 1]
        w = np.select([which == 0, which == 1, which == 2], [0.25 * s, (r21 - r12) / s, (r02 - r20) / s],
                      (r10 - r01) / s)
        x = np.select([which == 0, which == 1, which == 2], [(r21 - r12) / s, 0.25 * s, (r01 + r10) / s],
                      (r02 + r20) / s)
        y = np.select([which == 0, which == 1, which == 2], [(r02 - r20) / s, (r01 + r10) / s, 0.25 * s],
                      (r12 + r21) / s)
        z = np.select([which == 0, which == 1, which == 2], [(r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s],
                      0.25 * s)
        q[..., 0], q[..., 1], q[..., 2], q[..., 3] = w, x, y, z
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0, -q, q)
    return q[..., [1, 2, 3, 0]]


def _quat_from_x(v) -> np.ndarray:
    """x, y, z, w of the rotation taking +x onto the direction of v (identity for v = 0)."""
    v = np.asarray(v, float)
    n = np.linalg.norm(v)
    if not n > 0:
        return np.array([0.0, 0.0, 0.0, 1.0])
    u = v / n
    c = u[0]  # cos of the angle to +x
    if c < -1 + 1e-12:
        return np.array([0.0, 0.0, 1.0, 0.0])  # half turn about z
    axis = np.cross([1.0, 0.0, 0.0], u)
    q = np.array([axis[0], axis[1], axis[2], 1.0 + c])
    return q / np.linalg.norm(q)


def _qmul(a, b):
    """Hamilton product of x, y, z, w quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


# --------------------------------------------------------------------------------------
# per-case context: what does not change over a run
# --------------------------------------------------------------------------------------
def _sha256(path, cache: dict | None = None) -> str | None:
    key = str(path)
    if cache is not None and key in cache:
        return cache[key]
    try:
        h = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        h = None
    if cache is not None:
        cache[key] = h
    return h


def _simulated_stiffness(r, xfrc) -> np.ndarray:
    """d tau / dq (nq x nq) of gravity and the loads *as simulated*.

    MuJoCo gets each load as a constant ``xfrc_applied``: the force at the body's
    centre of mass and a couple fixed in world axes (both computed at q0). At q0
    that is the same generalised force as the force through its body point, but
    away from q0 it is not, so the drift follows this stiffness rather than
    ``CaseResult.K`` (the analytic d tau_eq / dq of the load at its point) when a
    force acts off the centre of mass.
    """
    from analysis.wrench import Load
    from sim.check import stiffness

    arm = r.arm
    eq = tuple(Load(ld.body, arm.bodies[ld.body].com, tuple(map(float, x[:3])), tuple(map(float, x[3:])))
               for ld, x in zip(r.loads, xfrc))
    if arm.nq == 0:
        return np.zeros((0, 0))
    return stiffness(arm, np.asarray(r.case.q, float), eq, gravity=r.case.gravity)


class _CaseContext:
    """Model facts for one case: integrator, MuJoCo body ids, xfrc_applied per load, frame names."""

    def __init__(self, r, prefix: str, model_cache: dict):
        from sim.model import prepare
        from sim.wrenches import xfrc_applied

        case, arm = r.case, r.arm
        key = (case.model_path, case.timestep)
        if key not in model_cache:
            model_cache[key] = prepare(arm, path=case.model_path, timestep=case.timestep)
        cm = model_cache[key]
        self.model = cm.model
        data = mujoco.MjData(self.model)
        data.qpos[:] = case.q
        mujoco.mj_kinematics(self.model, data)
        self.integrator = INTEGRATORS.get(mujoco.mjtIntegrator(self.model.opt.integrator).name,
                                          str(self.model.opt.integrator))
        self.xfrc = [xfrc_applied(self.model, data, (ld,))[ld.body + 1] for ld in r.loads]
        self.xfrc_total = xfrc_applied(self.model, data, r.loads)
        self.K_simulated = _simulated_stiffness(r, self.xfrc)
        self.prefix = prefix
        self.r = r
        self.body_names = [b.name for b in arm.bodies]
        self.fk0 = fk0 = forward_kinematics(arm, np.asarray(case.q, float))
        pts = [fk0.origins, fk0.coms] + [fk0.point(ld.body, ld.point)[None] for ld in r.loads]
        reach = float(np.max(np.linalg.norm(np.concatenate(pts), axis=-1), initial=0.0))
        self.reach = max(reach, 0.1)

    def load_json(self) -> list[dict]:
        arm, r, fk0 = self.r.arm, self.r, self.fk0
        return [{"body": arm.bodies[ld.body].name, "body_index": ld.body, "mujoco_body": ld.body + 1,
                 "point_body": list(ld.point), "point_world_q0": fk0.point(ld.body, ld.point).tolist(),
                 "force": list(ld.force), "moment": list(ld.moment),
                 "xfrc_applied": {"force": x[:3].tolist(), "torque": x[3:].tolist()}}
                for ld, x in zip(r.loads, self.xfrc)]


# --------------------------------------------------------------------------------------
# messages of one run
# --------------------------------------------------------------------------------------
def _log_indices(nt: int, decimate: int) -> np.ndarray:
    """Every ``decimate``-th step, the first and the last always included."""
    idx = np.arange(0, nt, decimate)
    if idx[-1] != nt - 1:
        idx = np.append(idx, nt - 1)
    return idx


def _run_messages(ctx: _CaseContext, run, label: str, idx: np.ndarray, tns: np.ndarray, horizon: float):
    """{kind: [bytes per logged step]} for the per-step topics of one run."""
    r = ctx.r
    arm = r.arm
    n = len(idx)
    names = list(arm.joint_names)
    nq = len(names)
    sec = (tns // 1_000_000_000).astype(np.int64)
    nsec = (tns % 1_000_000_000).astype(np.int64)
    q = np.asarray(run.q, float)[idx]
    qd = np.asarray(run.qdot, float)[idx]
    ef = np.asarray(run.effort, float)[idx]
    dr = np.asarray(run.drift, float)[idx]
    with np.errstate(invalid="ignore"):
        runmax_full = np.fmax.accumulate(np.abs(np.asarray(run.drift, float)), axis=0) if nq else \
            np.zeros((len(run.time), 0))
    rm = runmax_full[idx]
    rm_all = np.max(rm, axis=1, initial=0.0) if nq else np.zeros(n)
    time = np.asarray(run.time, float)[idx]
    ts = lambda t: t.lit('{"sec":').int(sec).lit(',"nsec":').int(nsec).lit("}")  # noqa: E731

    out = {}
    # joint states (Foxglove)
    t = _Template().lit('{"timestamp":')
    ts(t).lit(',"joints":[')
    for j, name in enumerate(names):
        if j:
            t.lit(",")
        t.raw('{"name":' + _q(name)).lit(',"position":').num(q[:, j]).lit(',"velocity":').num(qd[:, j])
        t.lit(',"effort":').num(ef[:, j]).lit("}")
    t.lit("]}")
    out[L.JOINT_STATES] = t.render(n)

    # drift
    within = time <= horizon + 1e-12
    parts = []
    for flag in (True, False):
        sel = np.flatnonzero(within == flag)
        if not sel.size:
            continue
        t = _Template().lit('{"timestamp":{"sec":').int(sec[sel]).lit(',"nsec":').int(nsec[sel]).lit("}")
        t.lit(',"time":').num(time[sel]).lit(',"step":').int(idx[sel]).lit(',"joints":[')
        for j, name in enumerate(names):
            if j:
                t.lit(",")
            t.raw('{"name":' + _q(name)).lit(',"drift":').num(dr[sel, j]).lit(',"max_abs":').num(rm[sel, j])
            t.lit("}")
        t.lit('],"max_abs":').num(rm_all[sel]).lit(',"tolerance":' + _lit(r.case.tolerance))
        t.lit(',"within_horizon":' + ("true" if flag else "false") + "}")
        parts.append((sel, t.render(len(sel))))
    msgs = [b""] * n
    for sel, rendered in parts:
        for k, m in zip(sel.tolist(), rendered):
            msgs[k] = m
    out[L.DRIFT] = msgs

    # body poses (batched FK on the logged, finite rows)
    finite = np.all(np.isfinite(q), axis=1)
    qf = np.where(finite[:, None], q, np.asarray(r.case.q, float)[None, :])
    fk = forward_kinematics(arm, qf)
    org = np.array(fk.origins, float)
    quat = _quat_xyzw(fk.rotations)
    org[~finite] = np.nan
    quat[~finite] = np.nan
    load_pts = np.array([fk.point(ld.body, ld.point) for ld in r.loads]).reshape(len(r.loads), n, 3)
    load_pts[:, ~finite] = np.nan

    t = _Template().lit('{"transforms":[')
    first = True
    frames = [(L.frame_id(ctx.prefix, label, b), org[:, i], quat[:, i]) for i, b in enumerate(ctx.body_names)]
    for i, ld in enumerate(r.loads):
        rot = np.broadcast_to(_quat_from_x(ld.force if np.any(ld.force) else ld.moment), (n, 4))
        frames.append((L.frame_id(ctx.prefix, label, f"load{i}"), load_pts[i], rot))
    for fid, p, rq in frames:
        if not first:
            t.lit(",")
        first = False
        t.lit('{"timestamp":')
        ts(t).lit(',"parent_frame_id":' + _q(L.WORLD_FRAME) + ',"child_frame_id":').raw(_q(fid))
        t.lit(',"translation":{"x":').num(p[:, 0]).lit(',"y":').num(p[:, 1]).lit(',"z":').num(p[:, 2])
        t.lit('},"rotation":{"x":').num(rq[:, 0]).lit(',"y":').num(rq[:, 1]).lit(',"z":').num(rq[:, 2])
        t.lit(',"w":').num(rq[:, 3]).lit("}}")
    t.lit("]}")
    out[L.TRANSFORMS] = t.render(n)

    # wrenches
    t = _Template().lit('{"timestamp":')
    ts(t).lit(',"loads":[')
    for i, (ld, x) in enumerate(zip(r.loads, ctx.xfrc)):
        if i:
            t.lit(",")
        t.raw('{"body":' + _q(arm.bodies[ld.body].name)).lit(f',"mujoco_body":{ld.body + 1},"point_body":')
        t.vec(ld.point).lit(',"point_world":').vec([load_pts[i][:, k] for k in range(3)])
        t.lit(',"force":').vec(ld.force).lit(',"moment":').vec(ld.moment)
        t.lit(',"xfrc_applied":{"force":').vec(x[:3]).lit(',"torque":').vec(x[3:]).lit("}}")
    t.lit("]}")
    out[L.WRENCHES] = t.render(n)
    return out, runmax_full


def _color(r, g, b, a=1.0):
    return {"r": r, "g": g, "b": b, "a": a}


_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
_ZERO_T = {"sec": 0, "nsec": 0}


def _entity(frame: str, eid: str, meta: dict, **prims) -> dict:
    e = {"timestamp": _ZERO_T, "frame_id": frame, "id": eid, "lifetime": {"sec": 0, "nsec": 0},
         "frame_locked": True, "metadata": [{"key": k, "value": str(v)} for k, v in meta.items()]}
    for k in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[k] = prims.get(k, [])
    return e


def _scene(ctx: _CaseContext, label: str) -> bytes:
    """The once-only SceneUpdate: every body as lines (frame-locked to its tf frame), load arrows."""
    r = ctx.r
    arm = r.arm
    L0 = ctx.reach
    claimed = label == "claimed"
    link = _color(0.95, 0.55, 0.15) if claimed else _color(0.55, 0.6, 0.7)
    entities = []
    children = {i: [c for c, b in enumerate(arm.bodies) if b.parent == i] for i in range(len(arm.bodies))}
    for i, b in enumerate(arm.bodies):
        segs = []
        for c in children[i]:
            segs += [(0.0, 0.0, 0.0), tuple(arm.bodies[c].pos)]
        if b.mass > 0 and np.any(b.com):
            segs += [(0.0, 0.0, 0.0), tuple(b.com)]
        for g in b.geoms:
            if g.fromto is not None:
                segs += [tuple(g.fromto[:3]), tuple(g.fromto[3:])]
        lines = []
        if segs:
            lines.append({"type": 2, "pose": _IDENTITY, "thickness": 0.012 * L0, "scale_invariant": False,
                          "points": [{"x": p[0], "y": p[1], "z": p[2]} for p in segs], "color": link,
                          "colors": [], "indices": []})
        spheres = []
        if b.mass > 0:
            spheres.append({"pose": {"position": dict(zip("xyz", map(float, b.com))),
                                     "orientation": _IDENTITY["orientation"]},
                            "size": {"x": 0.035 * L0, "y": 0.035 * L0, "z": 0.035 * L0},
                            "color": _color(0.2, 0.2, 0.25, 0.9)})
        entities.append(_entity(L.frame_id(ctx.prefix, label, b.name), f"body/{b.name}",
                                {"case": r.case.name, "run": label, "body": b.name, "mass_kg": b.mass},
                                lines=lines, spheres=spheres))
    fmax = max([float(np.linalg.norm(ld.force)) for ld in r.loads] + [1e-300])
    mmax = max([float(np.linalg.norm(ld.moment)) for ld in r.loads] + [1e-300])
    for i, ld in enumerate(r.loads):
        f = float(np.linalg.norm(ld.force))
        m = float(np.linalg.norm(ld.moment))
        arrows, texts = [], []
        qf = _quat_from_x(ld.force if f > 0 else ld.moment)
        if f > 0:
            length = 0.35 * L0 * f / fmax
            arrows.append({"pose": _IDENTITY, "shaft_length": 0.75 * length, "shaft_diameter": 0.015 * L0,
                           "head_length": 0.25 * length, "head_diameter": 0.04 * L0,
                           "color": _color(0.85, 0.1, 0.1)})
        if m > 0:
            rel = _qmul(qf * np.array([-1, -1, -1, 1.0]), _quat_from_x(ld.moment))
            length = 0.25 * L0 * m / mmax
            arrows.append({"pose": {"position": _IDENTITY["position"],
                                    "orientation": dict(zip("xyzw", map(float, rel)))},
                           "shaft_length": 0.7 * length, "shaft_diameter": 0.01 * L0, "head_length": 0.3 * length,
                           "head_diameter": 0.03 * L0, "color": _color(0.5, 0.2, 0.8)})
        texts.append({"pose": _IDENTITY, "billboard": True, "font_size": 14.0, "scale_invariant": True,
                      "color": _color(0.85, 0.1, 0.1),
                      "text": f"load {i} on {arm.bodies[ld.body].name}: |F| = {f:.4g} N, |M| = {m:.4g} N m"})
        entities.append(_entity(L.frame_id(ctx.prefix, label, f"load{i}"), f"load{i}",
                                {"case": r.case.name, "run": label, "body": arm.bodies[ld.body].name,
                                 "force_N": list(ld.force), "moment_Nm": list(ld.moment)},
                                arrows=arrows, texts=texts))
    return json.dumps({"deletions": [], "entities": entities}, allow_nan=False, separators=(",", ":")).encode()


# --------------------------------------------------------------------------------------
# metadata
# --------------------------------------------------------------------------------------
def _verdict_json(v) -> dict:
    return {"passed": v.passed, "max_drift": v.max_drift, "max_drift_full": v.max_drift_full,
            "final_drift": list(v.final_drift), "horizon": v.horizon, "method": v.method,
            "resolution": list(v.resolution), "implied_error": list(v.implied_error), "reasons": list(v.reasons)}


def _meta_strings(d: dict) -> dict[str, str]:
    """MCAP metadata values are strings: every value JSON-encoded (non-finite -> null)."""
    return {k: json.dumps(L.jsonable(v), allow_nan=False, separators=(",", ":")) for k, v in d.items()}


def _version(pkg: str) -> str:
    try:
        return version(pkg)
    except PackageNotFoundError:
        return "unknown"


# --------------------------------------------------------------------------------------
# the file
# --------------------------------------------------------------------------------------
def log_name(scenario, now: _dt.datetime | None = None) -> str:
    """``<scenario stem>-<UTC wall-clock stamp>.mcap`` (the stamp names the file only, never a message time)."""
    now = now or _dt.datetime.now(_dt.timezone.utc)
    return f"{Path(scenario.path).stem}-{now.strftime('%Y%m%dT%H%M%S.%fZ')}.mcap"


def write_log(results, *, scenario, log_dir, decimate: int = 1, claimed: bool = True, name: str | None = None,
              chunk_size: int = CHUNK_SIZE) -> Path:
    """Write one MCAP log of every case in ``results`` (from one scenario run); return its path.

    ``decimate``: log every N-th simulation step (the first and the last always);
    ``claimed``: also log the trajectories of the claimed torques (under
    ``/<case>/claimed/...``). The file appears under its final name only when
    complete: it is written as ``.<name>.partial`` in ``log_dir`` and renamed;
    on any exception the partial file is removed and the exception re-raised.
    """
    from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
        raise ValueError(f"decimate: must be an integer >= 1, got {decimate!r}")
    decimate = int(decimate)
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    fname = name or log_name(scenario)
    final = log_dir / fname
    k = 1
    while final.exists():
        k += 1
        final = log_dir / f"{Path(fname).stem}-{k}.mcap"
    partial = log_dir / f".{final.name}.partial"

    scenario_path = Path(scenario.path)
    _HASHES.clear()
    run_meta = {
        "format": L.FORMAT,
        "time_epoch": L.TIME_EPOCH,
        "scenario_file": str(scenario_path.resolve()) if scenario_path.exists() else str(scenario_path),
        "scenario_sha256": _sha256(scenario_path),
        "mujoco_version": mujoco.__version__,
        "mcap_version": _version("mcap"),
        "eqcheck_version": _version("eqcheck"),
        "decimate": decimate,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "cases": [r.case.name for r in results],
        "null_means": "a non-finite number (NaN or Infinity) in a message or metadata value",
    }

    f = open(partial, "wb")
    try:
        w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_crcs=True,
                   enable_data_crcs=True)
        w.start(profile="", library=f"eqcheck {run_meta['eqcheck_version']}; {LIBRARY_IDENTIFIER}")
        schema_ids = {kind: w.register_schema(SCHEMAS[sname]["title"], "jsonschema",
                                              json.dumps(SCHEMAS[sname], separators=(",", ":")).encode())
                      for kind, sname in L.SCHEMA_NAMES.items()}
        w.add_metadata(L.RUN_METADATA, _meta_strings(run_meta))
        for p, media in _attachments(scenario_path, results):
            w.add_attachment(create_time=0, log_time=0, name=p.name, media_type=media, data=p.read_bytes())

        events = []  # (log_time ns, serial, channel id, sequence, data)
        serial = 0
        taken: set[str] = set()
        models: dict = {}
        for r in results:
            prefix = L.topic_prefix(r.case.name, taken)
            ctx = _CaseContext(r, prefix, models)
            runs_meta = {}
            for label, run in (("analytic", r.analytic), ("claimed", r.claimed)):
                if run is None or (label == "claimed" and not claimed):
                    continue
                nt = len(run.time)
                idx = _log_indices(nt, decimate)
                tns = np.rint(np.asarray(run.time, float)[idx] * 1e9).astype(np.int64)
                msgs, runmax = _run_messages(ctx, run, label, idx, tns, run.verdict.horizon)
                topics = {}
                chan = {}
                for kind in L.PER_STEP + (L.SCENE,):
                    tp = L.topic(prefix, label, kind)
                    topics[kind] = tp
                    chan[kind] = w.register_channel(tp, "json", schema_ids[kind],
                                                    {"case": r.case.name, "run": label})
                events.append((0, serial, chan[L.SCENE], 0, _scene(ctx, label)))
                serial += 1
                tl = tns.tolist()
                steps = idx.tolist()
                for kk, (t_ns, step) in enumerate(zip(tl, steps)):
                    for kind in L.PER_STEP:
                        events.append((t_ns, serial, chan[kind], step, msgs[kind][kk]))
                        serial += 1
                horizon_mask = np.asarray(run.time) <= run.verdict.horizon + 1e-12
                runs_meta[label] = {
                    "tau": list(run.tau), "ctrl": list(run.ctrl), "saturated": list(run.saturated),
                    "verdict": _verdict_json(run.verdict), "topics": topics, "nt": nt,
                    "steps_logged": len(idx), "decimate": decimate,
                    "frames": {b: L.frame_id(prefix, label, b) for b in ctx.body_names},
                    "max_drift_per_joint": (np.max(np.abs(np.asarray(run.drift)[horizon_mask]), axis=0)
                                            if r.arm.nq and np.any(horizon_mask) else []),
                    "max_drift_per_joint_full": runmax[-1] if r.arm.nq else [],
                }
            w.add_metadata(L.CASE_METADATA, _meta_strings(_case_meta(r, ctx, prefix, decimate, runs_meta,
                                                                      run_meta)))
        events.sort()
        add = w.add_message
        for t_ns, _, ch, seq, data in events:
            add(ch, t_ns, data, t_ns, seq)
        w.finish()
        f.flush()
        os.fsync(f.fileno())
        f.close()
        os.replace(partial, final)
    except BaseException:
        f.close()
        try:
            partial.unlink()
        except OSError:
            pass
        raise
    return final


def _attachments(scenario_path: Path, results):
    seen = set()
    out = []
    for p in [scenario_path] + [Path(r.case.model_path) for r in results]:
        try:
            rp = p.resolve()
        except OSError:
            continue
        if rp in seen or not rp.is_file():
            continue
        seen.add(rp)
        media = {".toml": "application/toml", ".xml": "application/xml", ".mjcf": "application/xml"}.get(
            rp.suffix.lower(), "application/octet-stream")
        out.append((rp, media))
    return out


_HASHES: dict = {}  # per write_log call (cleared there): model files are hashed once


def _case_meta(r, ctx: _CaseContext, prefix: str, decimate: int, runs_meta: dict, run_meta: dict) -> dict:
    case, arm = r.case, r.arm
    v = r.analytic.verdict if r.analytic is not None else None
    st = r.stability
    return {
        "name": case.name,
        "topic_prefix": prefix,
        "description": case.description,
        "model_file": str(case.model_path),
        "model_sha256": _sha256(case.model_path, _HASHES),
        "scenario_file": run_meta["scenario_file"],
        "scenario_sha256": run_meta["scenario_sha256"],
        "mujoco_version": mujoco.__version__,
        "integrator": ctx.integrator,
        "timestep": case.timestep,
        "duration": case.duration,
        "tolerance": case.tolerance,
        "gravity": case.gravity,
        "gravity_vector": list(arm.gravity),
        "joints": list(arm.joint_names),
        "joint_types": [j.kind for j in arm.joints],
        "bodies": ctx.body_names,
        "q0": list(case.q),
        "tau_eq": list(r.tau_eq),
        "tau_recursive": list(r.tau_recursive),
        "tau_mujoco": list(r.tau_mujoco),
        "mujoco_difference": r.mujoco_difference,
        "tau_scale": list(r.tau_scale),
        "tau_claimed": None if case.tau_claimed is None else list(case.tau_claimed),
        "M": np.asarray(r.M, float).tolist(),
        "K": np.asarray(r.K, float).tolist(),
        "K_simulated": np.asarray(ctx.K_simulated, float).tolist(),
        "stability": {"kind": st.kind, "growth_rate": st.growth_rate,
                      "eigenvalues": [[complex(e).real, complex(e).imag] for e in st.eigenvalues]},
        "passed": r.passed if r.analytic is not None else None,
        "verdict": _verdict_json(v) if v is not None else None,
        "resolution": list(v.resolution) if v is not None else None,
        "horizon": v.horizon if v is not None else None,
        "claimed": (None if r.claimed is None else {
            "tau": list(r.claimed.tau), "error": [a - b for a, b in zip(r.claimed.tau, r.tau_eq)],
            "verdict": _verdict_json(r.claimed.verdict)}),
        "loads": ctx.load_json(),
        "xfrc_applied": {str(b): row.tolist() for b, row in enumerate(ctx.xfrc_total) if np.any(row)},
        "notes": list(r.notes),
        "decimate": decimate,
        "runs": runs_meta,
        "time_epoch": L.TIME_EPOCH,
    }
