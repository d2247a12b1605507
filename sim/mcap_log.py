"""MCAP trajectory logs of equilibrium checks, for Foxglove and for `analysis.drift_log`.

``write_log(results, scenario=sc, log_dir=Path("logs"), decimate="auto")`` writes
one MCAP file for every case of a scenario run and returns its path. The file
is chunked, indexed, zstd-compressed, with a summary and CRCs; it is written
as ``.<name>.partial`` and renamed only once complete, so an interrupted run
never leaves a file that looks whole.

Per case (``<case>`` is the case name made topic-safe) and per run (the
analytic torques, and the claimed ones under ``<case>/claimed``; the wrenches
are per case):

=========================  ==========================  ======================================
topic                      schema                      content
=========================  ==========================  ======================================
/<case>/joint_states       foxglove.JointStates        every logged step: name, position,
                                                       velocity, effort
/<case>/drift              eqcheck.Drift               every logged step: q(t) - q0 and the
                                                       running max |q - q0| over every step
/<case>/tf                 foxglove.FrameTransforms    logged steps at most 10 ms apart and the
                                                       last (first and last only for an arm that
                                                       does not visibly move): world -> every
                                                       body, world -> every load
/<case>/wrenches           eqcheck.Wrenches            once per case, at t = 0 (the loads are
                                                       constant): per load body, point, force,
                                                       moment, the xfrc_applied it became
/<case>/scene              foxglove.SceneUpdate        once at t = 0: the arm as lines and the
                                                       load arrows, frame-locked to the tf frames
=========================  ==========================  ======================================

Logged steps (`log_steps`): ``decimate="auto"`` (the default, and ``eqcheck run``'s)
about 25 evenly spaced frames per run plus the first steps at doubling spacing;
an integer N every N-th step (1: every step). Times are simulated time in integer
nanoseconds, t = 0 == 0 ns (the Unix epoch), never the wall clock
(`analysis.drift_log.TIME_EPOCH`). Messages are JSON (floats written with
``repr``, so they read back bit for bit; non-finite values as ``null``); schemas
are JSON Schema. Metadata records ``eqcheck.run`` and ``eqcheck.case`` (JSON
strings) hold everything `analysis.drift_log` needs to redo the linear analysis
without MuJoCo; the scenario and model files are attached. Nothing here compiles
or steps a MuJoCo model: every model fact comes from the `sim.check.CaseResult`.
"""

from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import itertools
import json
import math
import os
import struct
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
                       "computed at q0 and held constant during the run). Published once, at t = 0: the loads "
                       "are constant (point_world is the point at q0; where it is later: tf frame <case>/load<i>)",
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


INTEGRATORS = {"EULER": "Euler", "RK4": "RK4", "IMPLICIT": "implicit", "IMPLICITFAST": "implicitfast"}

AUTO = "auto"
AUTO_FRAMES = 25  # decimate="auto": about this many evenly spaced frames per run (see `log_steps`)
HEAD_RATIO = 2.0  # decimate="auto": the first steps at spacing doubling (1, 2, 4, 8, ...)
TF_PERIOD = 0.01  # s: transforms at most every 10 ms of simulated time (100 Hz; Foxglove interpolates them)
TF_STILL = 1e-6  # a run whose frames all stay this close to their q0 pose (x the reach; quaternion units) is still


# --------------------------------------------------------------------------------------
# which steps are logged
# --------------------------------------------------------------------------------------
def check_decimate(decimate):
    """``"auto"`` or an integer >= 1 (else ValueError)."""
    if decimate == AUTO:
        return AUTO
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
        raise ValueError(f"decimate: must be 'auto' or an integer >= 1, got {decimate!r}")
    return int(decimate)


def log_steps(nt: int, decimate) -> tuple[np.ndarray, int]:
    """The logged steps of a run of ``nt`` states (steps 0 .. nt - 1) and their even spacing.

    An integer ``decimate`` N: every N-th step, the last always. ``"auto"``: every
    d-th step with d = round((nt - 1) / AUTO_FRAMES) (about 25 frames per run,
    whatever its duration and timestep), plus the steps before d at doubling
    spacing (1, 2, 4, 8, 16, ...): a torque error first shows
    as a drift growing like t^2 from rest, and these early samples are the ones the
    residual-torque estimate (`analysis.drift_log.residual_torque`) can fit before
    the drift leaves the linear range, at any size of the error.

    Why 25 frames: the drift from a holding pose is smooth on the time scale of the
    fastest linear mode, 1/w with w^2 the largest |eigenvalue| of M^-1 K (0.2 to
    0.5 s for the seed arms), so 25 frames of a 2 s run (3 to 6 per 1/w) draw it,
    and Foxglove interpolates the transforms between them; what needs every step
    is exact whatever is logged (the running max of |drift| in each drift message,
    the verdict figures in the metadata). It keeps writing the log at about a
    quarter of the check's time (``benchmarks/bench_logging.py``).
    """
    if nt <= 0:
        return np.zeros(0, np.int64), 1
    if decimate == AUTO:
        d = max(1, int(round((nt - 1) / AUTO_FRAMES)))
        head, k = set(), 0
        while (s := int(round(HEAD_RATIO ** k))) < min(d, nt):
            head.add(s)
            k += 1
    else:
        d, head = int(decimate), set()
    return _grid(nt, d, sorted(head)), d


def _grid(nt: int, stride: int, head=()) -> np.ndarray:
    """0, stride, 2 stride, ... and the last step nt - 1, with the steps ``head`` (all < stride) after 0."""
    grid = list(range(0, nt, stride))
    if grid[-1] != nt - 1:
        grid.append(nt - 1)
    return np.array(grid[:1] + list(head) + grid[1:], np.int64)


def tf_steps(nt: int, d: int, timestep: float) -> np.ndarray:
    """The steps with a transform message: every multiple of ``d`` at most TF_PERIOD apart, and the last."""
    return _grid(nt, d * max(1, math.ceil(TF_PERIOD / (d * timestep) - 1e-9)))


# --------------------------------------------------------------------------------------
# fast JSON: one % template per message, columns formatted with repr (round-trips exactly)
# --------------------------------------------------------------------------------------
def _q(s: str) -> str:
    """A JSON string literal, ASCII only (so never a raw newline)."""
    return json.dumps(s, ensure_ascii=True)


def _lit(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "null"


def _texts_batch(V: np.ndarray) -> list:
    """JSON texts of the columns of each matrix of ``V`` (R x n x k): repr (exact), non-finite as null.

    Per matrix and column: one literal when the column is constant bit for bit
    (it goes into the template), else a list of n texts. A few numpy passes and one
    ``tolist`` for the whole stack; the per-value work is ``map(repr, ...)``.
    """
    V = np.ascontiguousarray(V, dtype=float)
    R, n, k = V.shape
    if n == 0:
        return [["null"] * k for _ in range(R)]
    bits = V.view(np.int64)
    const = (bits == bits[:, :1]).all(axis=1).tolist()
    first = V[:, 0].tolist()
    bad = ~np.isfinite(V)
    badcol = bad.any(axis=1).tolist()
    cols = V.transpose(0, 2, 1).tolist()
    out = []
    for r in range(R):
        row = []
        for j, (c, b) in enumerate(zip(const[r], badcol[r])):
            if c:
                row.append(_lit(first[r][j]))
                continue
            txt = list(map(repr, cols[r][j]))
            if b:
                for i in np.flatnonzero(bad[r, :, j]).tolist():
                    txt[i] = "null"
            row.append(txt)
        out.append(row)
    return out


def _texts(V: np.ndarray) -> list:
    """`_texts_batch` of one matrix (n x k)."""
    return _texts_batch(np.asarray(V, dtype=float)[None])[0]


def _int_texts(*cols: np.ndarray) -> list:
    """As `_texts` for integer columns (each (n,), n >= 1)."""
    out = []
    for c in cols:
        v = c.tolist()
        out.append(str(v[0]) if v[0] == v[-1] and (len(v) < 3 or np.all(c == v[0])) else list(map(str, v)))
    return out


def _abs_texts_batch(values: np.ndarray, signed: np.ndarray, signed_texts: list) -> list:
    """JSON texts of ``values`` (R x n x k, running maxima of |x|) reusing the texts of ``signed`` x.

    repr(|x|) is repr(x) without its sign, so a running maximum that is the current
    |x| (a growing drift) costs no float formatting, and one that has not changed
    since the previous row reuses that row's text; only the others are formatted.
    ``signed_texts``: per matrix, the `_texts_batch` of ``signed``.
    """
    values = np.ascontiguousarray(values, dtype=float)
    R, n, k = values.shape
    if n == 0:
        return [["null"] * k for _ in range(R)]
    bits = values.view(np.int64)
    const = (bits == bits[:, :1]).all(axis=1).tolist()
    same = ((values == np.abs(signed)) & np.isfinite(values)).transpose(0, 2, 1).tolist()
    cols = values.transpose(0, 2, 1).tolist()
    out = []
    for r in range(R):
        row = []
        for j, (c, col, st) in enumerate(zip(const[r], cols[r], signed_texts[r])):
            if c:
                row.append(_lit(col[0]))
                continue
            txt = []
            prev_v, prev_s = None, None
            for v, eq, s in zip(col, same[r][j], itertools.repeat(st) if isinstance(st, str) else st):
                if eq:
                    s = s[1:] if s[0] == "-" else s
                elif v == prev_v:
                    s = prev_s
                else:
                    s = _lit(v)
                txt.append(s)
                prev_v, prev_s = v, s
            row.append(txt)
        out.append(row)
    return out


def _render(pieces: list, n: int) -> list[bytes]:
    """``n`` JSON messages from ``pieces``: literal text (str, ``%`` escaped) and columns (lists of n texts).

    One ``%`` per message; literal pieces and constant columns are joined into the
    template once.
    """
    fmt = "".join([p if p.__class__ is str else "%s" for p in pieces])
    cols = [p for p in pieces if p.__class__ is not str]
    if not cols:
        return [(fmt % ()).encode()] * n
    # JSON text here never holds a raw newline: one encode for all messages, then split
    return "\n".join([fmt % t for t in zip(*cols)]).encode().split(b"\n")


def _qf(s: str) -> str:
    """`_q` for a %-template."""
    return _q(s).replace("%", "%%")


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Quaternions (... x 4) in Foxglove's x, y, z, w order of rotation matrices (... x 3 x 3); w >= 0.

    Every entry of the symmetric matrix below is 4 q_i q_j (w, x, y, z order); its
    column with the largest diagonal entry is q times 4 |q_i| >= 1, so it is
    normalised without loss of precision (Shepperd's method).
    """
    R = np.asarray(R, float)
    if R.size <= 9 * 16:  # a few matrices: plain floats are faster than numpy's per-call overhead
        return np.array([_quat_one(m) for m in R.reshape(-1, 9).tolist()]).reshape(R.shape[:-2] + (4,))
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    a, b, c, d = m21 - m12, m02 - m20, m10 - m01, m01 + m10
    e, f = m02 + m20, m12 + m21
    S = np.stack([1 + m00 + m11 + m22, a, b, c,
                  a, 1 + m00 - m11 - m22, d, e,
                  b, d, 1 - m00 + m11 - m22, f,
                  c, e, f, 1 - m00 - m11 + m22], axis=-1).reshape(R.shape[:-2] + (4, 4))
    k = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
    q = np.take_along_axis(S, k[..., None, None], axis=-1)[..., 0]  # the column k: w x y z
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0, -q, q)
    return q[..., [1, 2, 3, 0]]


def _quat_one(m) -> list:
    """`_quat_xyzw` of one rotation matrix given as 9 floats (row major), in plain Python."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    a, b, c, d, e, f = m21 - m12, m02 - m20, m10 - m01, m01 + m10, m02 + m20, m12 + m21
    S = ((1 + m00 + m11 + m22, a, b, c), (a, 1 + m00 - m11 - m22, d, e), (b, d, 1 - m00 + m11 - m22, f),
         (c, e, f, 1 - m00 - m11 + m22))
    k = max(range(4), key=lambda i: S[i][i])  # the first of equal maxima, as np.argmax
    w, x, y, z = S[k]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0:
        return [math.nan] * 4
    if w / n < 0:
        w, x, y, z = -w, -x, -y, -z
    return [x / n, y / n, z / n, w / n]


def _quat_from_x(v) -> np.ndarray:
    """x, y, z, w of the rotation taking +x onto the direction of v (identity for v = 0)."""
    vx, vy, vz = (float(c) for c in v)
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    if not n > 0:
        return np.array([0.0, 0.0, 0.0, 1.0])
    ux, uy, uz = vx / n, vy / n, vz / n
    if ux < -1 + 1e-12:
        return np.array([0.0, 0.0, 1.0, 0.0])  # half turn about z
    q = (0.0, -uz, uy, 1.0 + ux)  # axis (1, 0, 0) x u, and 1 + cos of the angle
    m = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return np.array([0.0, q[1] / m, q[2] / m, q[3] / m])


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


class _CaseContext:
    """What the runs of one case share: frames, the loads' xfrc_applied (as the check applied them), poses.

    Everything comes from the `CaseResult`: the xfrc_applied rows are the check's
    own (``load_xfrc``), and arm body i is MuJoCo body i + 1, so no model is
    compiled here. Two steps: the constructor says which configurations it needs
    the kinematics of (``fk_rows``: q0 and the tf rows of every run that leaves
    q0), and `set_kinematics` takes them, so that the cases of one arm share one
    batched FK (`_kinematics`).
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
            b = ld.body + 1
            total[b] = (total[b] if b in total else np.zeros(6)) + x
        self.xfrc_total = {b: total[b] for b in sorted(total) if np.any(total[b])}
        self.body_names = [b.name for b in arm.bodies]
        self.joint_keys = ['{"name":' + _qf(name) for name in arm.joint_names]
        # the frame of a load: at its point, x along the force (along the moment for a pure couple)
        self.load_rot = [_quat_from_x(ld.force if np.any(ld.force) else ld.moment) for ld in r.loads]
        self._scene = None
        self._frames: dict = {}
        # q0, then the tf rows of every run that leaves q0 (non-finite rows drawn at q0, then NaN)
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
                P = pose[a:a + m].copy()
                P[~finite] = np.nan
                if not np.all(np.abs(P - self.pose0) <= TF_STILL * scale):  # NaN: moving
                    self.poses[label] = (np.arange(m), P)
                    continue
            keep = np.array([0, m - 1] if m > 1 else [0])
            self.poses[label] = (keep, np.broadcast_to(self.pose0, (len(keep), pose.shape[1])))
        # the one wrenches message of the case (the same loads in every run)
        self.wrenches = _json_bytes({"timestamp": {"sec": 0, "nsec": 0}, "loads": [
            {"body": arm.bodies[ld.body].name, "mujoco_body": ld.body + 1, "point_body": list(ld.point),
             "point_world": p.tolist(), "force": list(ld.force), "moment": list(ld.moment),
             "xfrc_applied": {"force": x[:3].tolist(), "torque": x[3:].tolist()}}
            for ld, x, p in zip(r.loads, self.xfrc, self.load_points0)]})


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
        world = _qf(L.WORLD_FRAME)
        out = self._frames[label] = [
            ('},"parent_frame_id":' + world + ',"child_frame_id":' + _qf(fid) + ',"translation":{"x":', ip, ir)
            for fid, ip, ir in frames]
        return out

    def load_json(self) -> list[dict]:
        arm, r = self.r.arm, self.r
        return [{"body": arm.bodies[ld.body].name, "body_index": ld.body, "mujoco_body": ld.body + 1,
                 "point_body": list(ld.point), "point_world_q0": p.tolist(),
                 "force": list(ld.force), "moment": list(ld.moment),
                 "xfrc_applied": {"force": x[:3].tolist(), "torque": x[3:].tolist()}}
                for ld, x, p in zip(r.loads, self.xfrc, self.load_points0)]


def _kinematics(contexts) -> None:
    """One FK per arm for the ``fk_rows`` of all its cases, handed to each `_CaseContext`."""
    by_arm: dict[int, list] = {}
    for c in contexts:
        by_arm.setdefault(id(c.r.arm), []).append(c)
    for group in by_arm.values():
        fk = forward_kinematics(group[0].r.arm, np.concatenate([c.fk_rows for c in group]))
        origins, rotations, coms = np.asarray(fk.origins), np.asarray(fk.rotations), np.asarray(fk.coms)
        quats = _quat_xyzw(rotations)
        a = 0
        for c in group:
            b = a + len(c.fk_rows)
            c.set_kinematics(origins[a:b], rotations[a:b], quats[a:b], coms[a:b])
            a = b


# --------------------------------------------------------------------------------------
# messages of one run
# --------------------------------------------------------------------------------------
def _run_messages(items: list) -> list:
    """Messages of many runs: ``items`` [(ctx, run, label, steps, tf)], all with the same steps, tf steps, time
    grid and number of joints. Returns per item ({kind: (log times ns, sequences, [bytes])}, running max of |drift|
    (nt x nq) skipping NaN as in the messages, and propagating NaN as the metadata's max drift).

    joint_states and drift at every logged step, tf at those of the steps ``tf``
    (a subset of them) that `_CaseContext` keeps; sequence = simulation step.
    Every number of all the runs is formatted in a few vectorised passes.
    """
    ctx0, run0, _, steps, tf_all = items[0]
    nq = len(ctx0.r.arm.joint_names)
    n = len(steps)
    time_all = np.asarray(run0.time, float)
    tns = np.rint(time_all[steps] * 1e9).astype(np.int64)
    drift_full = np.abs(np.stack([np.asarray(run.drift, float) for _, run, _, _, _ in items]))  # R x nt x nq
    runmax_full = np.fmax.accumulate(drift_full, axis=1)  # the messages' running max: NaN (diverged) skipped
    maxabs = np.maximum.accumulate(drift_full, axis=1)  # the metadata's max |drift| so far: NaN once diverged
    dr = np.stack([np.asarray(run.drift, float)[steps] for _, run, _, _, _ in items])
    rm = runmax_full[:, steps]
    # q, qdot, effort, time, drift of every run: R x n x (4 nq + 1)
    V = np.concatenate([np.stack([np.asarray(run.q, float)[steps] for _, run, _, _, _ in items]),
                        np.stack([np.asarray(run.qdot, float)[steps] for _, run, _, _, _ in items]),
                        np.stack([np.asarray(run.effort, float)[steps] for _, run, _, _, _ in items]),
                        np.broadcast_to(time_all[steps][None, :, None], (len(items), n, 1)), dr], axis=2)
    texts = _texts_batch(V)
    rts = _abs_texts_batch(rm, dr, [t[3 * nq + 1:] for t in texts])
    sec, nsec, stp = _int_texts(tns // 1_000_000_000, tns % 1_000_000_000, steps)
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
        for i, t in zip(idx, _texts_batch(np.stack([poses[i][1] for i in idx]))):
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
            pieces += [("," if j else "") + key + ',"position":', pos[j], ',"velocity":', vel[j], ',"effort":',
                       eff[j], "}"]
        msgs[L.JOINT_STATES] = (tns, steps, _render(pieces + ["]}"], n))
        # drift: the running max texts reuse the drift's own (|x| is x without its sign)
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
        pieces += [',"tolerance":' + _lit(ctx.r.case.tolerance) + ',"within_horizon":',
                   "true" if w.all() else "false" if not w.any() else ["true" if x else "false" for x in w.tolist()],
                   "}"]
        msgs[L.DRIFT] = (tns, steps, _render(pieces, n))
        # body and load frames at the tf steps
        keep = poses[i][0]
        m = len(keep)
        if m not in tf_stamps:
            tf = tf_all[keep]
            if m == n:
                tf_stamps[m] = (tf, tns, sec, nsec)
            else:
                tf_ns = np.rint(time_all[tf] * 1e9).astype(np.int64)
                tf_stamps[m] = (tf, tf_ns) + tuple(_int_texts(tf_ns // 1_000_000_000, tf_ns % 1_000_000_000))
        tf, tf_ns, tsec, tnsec = tf_stamps[m]
        pt = tf_texts[i]
        pieces = ['{"transforms":[']
        for k, (head, ip, ir) in enumerate(ctx.frame_columns(label)):
            pieces += [("," if k else "") + '{"timestamp":{"sec":', tsec, ',"nsec":', tnsec, head,
                       pt[ip[0]], ',"y":', pt[ip[1]], ',"z":', pt[ip[2]], '},"rotation":{"x":', pt[ir[0]], ',"y":',
                       pt[ir[1]], ',"z":', pt[ir[2]], ',"w":', pt[ir[3]], "}}"]
        msgs[L.TRANSFORMS] = (tf_ns, tf, _render(pieces + ["]}"], m))
        out.append((msgs, runmax_full[i], maxabs[i]))
    return out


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


# placeholders in the scene text of a case, replaced per run (JSON escapes the control characters as \u00XX)
_RUN_PREFIX, _RUN_LABEL, _LINK_COLOR = "\x01prefix\x01", "\x01run\x01", "\x01link\x01"
_CASE_NAME = "\x01case\x01"
_LINK_COLORS = {"analytic": (0.55, 0.6, 0.7), "claimed": (0.95, 0.55, 0.15)}


_ENCODE = json.JSONEncoder(allow_nan=False, separators=(",", ":")).encode  # one encoder for every value


def _json_text(obj) -> str:
    try:  # plain values directly; numpy values, NaN and Infinity through L.jsonable (non-finite -> null)
        return _ENCODE(obj)
    except (TypeError, ValueError):
        return _ENCODE(L.jsonable(obj))


def _json_bytes(obj) -> bytes:
    return _json_text(obj).encode()


def _scene(ctx: _CaseContext, label: str, cache: dict) -> bytes:
    """The once-only SceneUpdate of one run: every body as lines (frame-locked to its tf frame), load arrows.

    The runs of a case differ only in their frames, label and link colour, and the
    bodies of the cases of one arm only in their case name: the text is built once
    per arm (``cache``) and case with placeholders for them.
    """
    if ctx._scene is None:
        ctx._scene = _scene_text(ctx, cache)
    color = _json_text(_color(*_LINK_COLORS.get(label, _LINK_COLORS["claimed"])))
    text = ctx._scene.replace(_json_text(_LINK_COLOR), color)
    text = text.replace(_json_text(_RUN_PREFIX)[1:-1], _json_text(L.run_prefix(ctx.prefix, label))[1:-1])
    return text.replace(_json_text(_RUN_LABEL), _json_text(label)).encode()


def _arm_scale(arm) -> float:
    """A display length for the arm (m, 3 digits): its links end to end and its farthest centre of mass."""
    size = sum(math.hypot(*b.pos) for b in arm.bodies) + max([math.hypot(*b.com) for b in arm.bodies] + [0.0])
    return float(f"{max(size, 0.1):.3g}")


def _body_entities(arm, L0: float) -> str:
    """The JSON text of the body entities of an arm (placeholders for the case, run, frames, link colour)."""
    entities = []
    children = {i: [c for c, b in enumerate(arm.bodies) if b.parent == i] for i in range(len(arm.bodies))}
    for i, b in enumerate(arm.bodies):
        segs = []
        for c in children[i]:
            segs += [(0.0, 0.0, 0.0), tuple(arm.bodies[c].pos)]
        if b.mass > 0 and any(b.com):
            segs += [(0.0, 0.0, 0.0), tuple(b.com)]
        for g in b.geoms:
            if g.fromto is not None:
                segs += [tuple(g.fromto[:3]), tuple(g.fromto[3:])]
        lines = []
        if segs:
            lines.append({"type": 2, "pose": _IDENTITY, "thickness": 0.012 * L0, "scale_invariant": False,
                          "points": [{"x": p[0], "y": p[1], "z": p[2]} for p in segs], "color": _LINK_COLOR,
                          "colors": [], "indices": []})
        spheres = []
        if b.mass > 0:
            spheres.append({"pose": {"position": dict(zip("xyz", map(float, b.com))),
                                     "orientation": _IDENTITY["orientation"]},
                            "size": {"x": 0.035 * L0, "y": 0.035 * L0, "z": 0.035 * L0},
                            "color": _color(0.2, 0.2, 0.25, 0.9)})
        entities.append(_entity(f"{_RUN_PREFIX}/{b.name}", f"body/{b.name}",
                                {"case": _CASE_NAME, "run": _RUN_LABEL, "body": b.name, "mass_kg": b.mass},
                                lines=lines, spheres=spheres))
    return _json_text(entities)[1:-1]


def _scene_text(ctx: _CaseContext, cache: dict) -> str:
    r = ctx.r
    arm = r.arm
    if id(arm) not in cache:
        L0 = _arm_scale(arm)
        cache[id(arm)] = (arm, L0, _body_entities(arm, L0))  # the arm is kept: its id is not reused meanwhile
    _, L0, bodies = cache[id(arm)]
    entities = []
    fmax = max([math.hypot(*ld.force) for ld in r.loads] + [1e-300])
    mmax = max([math.hypot(*ld.moment) for ld in r.loads] + [1e-300])
    for i, ld in enumerate(r.loads):
        f = math.hypot(*ld.force)
        m = math.hypot(*ld.moment)
        arrows, texts = [], []
        qf = _quat_from_x(ld.force if f > 0 else ld.moment)
        if f > 0:
            length = float(f"{0.35 * L0 * f / fmax:.3g}")
            arrows.append({"pose": _IDENTITY, "shaft_length": 0.75 * length, "shaft_diameter": 0.015 * L0,
                           "head_length": 0.25 * length, "head_diameter": 0.04 * L0,
                           "color": _color(0.85, 0.1, 0.1)})
        if m > 0:
            rel = _qmul(qf * np.array([-1, -1, -1, 1.0]), _quat_from_x(ld.moment))
            length = float(f"{0.25 * L0 * m / mmax:.3g}")
            arrows.append({"pose": {"position": _IDENTITY["position"],
                                    "orientation": dict(zip("xyzw", map(float, rel)))},
                           "shaft_length": 0.7 * length, "shaft_diameter": 0.01 * L0, "head_length": 0.3 * length,
                           "head_diameter": 0.03 * L0, "color": _color(0.5, 0.2, 0.8)})
        texts.append({"pose": _IDENTITY, "billboard": True, "font_size": 14.0, "scale_invariant": True,
                      "color": _color(0.85, 0.1, 0.1),
                      "text": f"load {i} on {arm.bodies[ld.body].name}: |F| = {f:.4g} N, |M| = {m:.4g} N m"})
        entities.append(_entity(f"{_RUN_PREFIX}/load{i}", f"load{i}",
                                {"case": r.case.name, "run": _RUN_LABEL, "body": arm.bodies[ld.body].name,
                                 "force_N": list(ld.force), "moment_Nm": list(ld.moment)},
                                arrows=arrows, texts=texts))
    loads = _json_text(entities)[1:-1]
    body_text = bodies.replace(_json_text(_CASE_NAME), _json_text(r.case.name))
    return '{"deletions":[],"entities":[' + body_text + ("," if body_text and loads else "") + loads + "]}"


# --------------------------------------------------------------------------------------
# metadata
# --------------------------------------------------------------------------------------
def _verdict_json(v) -> dict:
    return {"passed": v.passed, "max_drift": v.max_drift, "max_drift_full": v.max_drift_full,
            "final_drift": list(v.final_drift), "horizon": v.horizon, "method": v.method,
            "resolution": list(v.resolution), "implied_error": list(v.implied_error), "reasons": list(v.reasons)}


def _meta_strings(d: dict) -> dict[str, str]:
    """MCAP metadata values are strings: every value JSON-encoded (non-finite -> null)."""
    return {k: _json_text(v) for k, v in d.items()}


@functools.lru_cache(maxsize=None)
def _version(pkg: str) -> str:
    try:
        return version(pkg)
    except PackageNotFoundError:
        return "unknown"


# --------------------------------------------------------------------------------------
# the mcap Writer, fed pre-serialised messages
# --------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _mcap_writer_class():
    from mcap.opcode import Opcode
    from mcap.records import Channel, MessageIndex, MetadataIndex
    from mcap.writer import IndexType, Writer

    u32 = struct.Struct("<I").pack

    def prefixed(text: str) -> bytes:
        b = text.encode()
        return u32(len(b)) + b

    def string_map(d: dict) -> bytes:
        parts = []
        for k, v in d.items():
            kb, vb = k.encode(), v.encode()
            parts += (u32(len(kb)), kb, u32(len(vb)), vb)
        b = b"".join(parts)
        return u32(len(b)) + b

    def record(opcode, body: bytes) -> bytes:
        return struct.pack("<BQ", opcode, len(body)) + body

    class PackedChannel(Channel):
        """A Channel record serialised once, in one piece (the same bytes as its write)."""

        def write(self, stream):
            data = self.__dict__.get("_packed")
            if data is None:
                data = self._packed = record(Opcode.CHANNEL, struct.pack("<HH", self.id, self.schema_id)
                                             + prefixed(self.topic) + prefixed(self.message_encoding)
                                             + string_map(self.metadata))
            stream.write(data)

    class PackedMessageIndex(MessageIndex):
        """A MessageIndex record whose entries from `BatchWriter.add_messages` are kept packed.

        ``packed``: (log time, offset) pairs as little-endian uint64 bytes, in the
        order the messages were added; ``records`` (the base class's tuples) holds
        any added afterwards by `Writer.add_message`. ``write`` gives the bytes the
        base class would for all of them in that order.
        """

        def __init__(self, channel_id: int):
            super().__init__(channel_id=channel_id, records=[])
            self.packed: list[bytes] = []

        def write(self, stream):
            stream.start_record(Opcode.MESSAGE_INDEX)
            stream.write2(self.channel_id)
            stream.write4(sum(map(len, self.packed)) + len(self.records) * 16)
            for b in self.packed:
                stream.write(b)
            if self.records:
                stream.write(struct.pack(f"<{2 * len(self.records)}Q",
                                         *itertools.chain.from_iterable(self.records)))
            stream.finish_record()

    class BatchWriter(Writer):
        """`mcap.writer.Writer` with `add_messages`: many pre-serialised messages at once.

        The file is byte for byte what `Writer.add_message` once per message writes
        (the same Message records, chunk boundaries, message indexes and statistics;
        `tests/test_mcap_log.py` checks it): the Writer still compresses and indexes
        every chunk and writes the summary. Only the per-message Python work (a
        Message object, seven small writes into the chunk's buffer, the size check)
        is done in bulk; channel and metadata records are likewise serialised in one
        piece each (`register_channel`, `add_metadata`: the same bytes too). That
        needs the Writer's private attributes (mcap 1.x: chunk builder, statistics,
        channels, record builder, ...): without them every method falls back to the
        Writer's own.
        """

        _MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time

        def _private(self, *names):
            """The Writer's private attributes ``names`` (mcap 1.x; fixed after its __init__), or None when one
            is missing."""
            cache = self.__dict__.setdefault("_private_cache", {})
            if names not in cache:
                got = [getattr(self, "_Writer__" + n, None) for n in names]
                cache[names] = None if any(g is None for g in got) else got
            return cache[names]

        def register_channel(self, topic, message_encoding, schema_id, metadata={}):  # noqa: B006 (as Writer)
            """`Writer.register_channel`, with a channel record serialised in one piece (written twice)."""
            p = self._private("channels", "statistics", "chunk_builder", "maybe_finalize_chunk")
            if p is None:
                return super().register_channel(topic, message_encoding, schema_id, metadata)
            channels, stats, cb, maybe_finalize = p
            channel_id = len(channels) + 1
            channel = PackedChannel(id=channel_id, topic=topic, message_encoding=message_encoding,
                                    schema_id=schema_id, metadata=metadata)
            channels[channel_id] = channel
            stats.channel_count += 1
            cb.add_channel(channel)
            maybe_finalize()
            return channel_id

        def add_metadata(self, name, data):
            """`Writer.add_metadata`, with the record serialised in one piece."""
            p = self._private("flush", "stream", "record_builder", "statistics", "index_types", "metadata_indexes")
            if p is None:
                return super().add_metadata(name, data)
            flush, stream, builder, stats, index_types, indexes = p
            flush()
            offset = stream.tell()
            stats.metadata_count += 1
            builder.write(record(Opcode.METADATA, prefixed(name) + string_map(data)))
            if index_types & IndexType.METADATA:
                indexes.append(MetadataIndex(offset=offset, length=builder.count, name=name))
            flush()

        def add_messages(self, channels, times, sequences, datas) -> None:
            """Messages in order: channel ids, log (= publish) times ns, sequences (arrays) and payloads."""
            cb = getattr(self, "_Writer__chunk_builder", None)
            st = getattr(self, "_Writer__statistics", None)
            size = getattr(self, "_Writer__chunk_size", None)
            finalize = getattr(self, "_Writer__maybe_finalize_chunk", None)
            n = len(datas)
            ch = np.asarray(channels, np.int64)
            tt = np.asarray(times, np.int64)
            sq = np.asarray(sequences, np.int64)
            if n == 0:
                return
            if cb is None or st is None or size is None or finalize is None or not hasattr(cb, "record_writer"):
                for c, t, s, d in zip(ch.tolist(), tt.tolist(), sq.tolist(), datas):
                    self.add_message(c, t, d, t, s)
                return
            # statistics, as add_message keeps them (channel counts in order of first appearance)
            st.message_start_time = int(tt.min()) if st.message_count == 0 else min(st.message_start_time,
                                                                                     int(tt.min()))
            st.message_end_time = max(st.message_end_time, int(tt.max()))
            uniq, first, counts = np.unique(ch, return_index=True, return_counts=True)
            for k in np.argsort(first, kind="stable").tolist():
                st.channel_message_counts[int(uniq[k])] += int(counts[k])
            st.message_count += n
            # records: 31 header bytes + payload; a chunk is finished after the message that takes it past size
            lens = np.fromiter(map(len, datas), np.int64, n) + 31
            cum = np.cumsum(lens)
            pack = self._MESSAGE.pack
            i = 0
            while i < n:
                base = int(cum[i - 1]) if i else 0
                pos = cb.record_writer.count
                j = int(np.searchsorted(cum, size - pos + base, side="right"))
                j = min(max(j, i), n - 1)
                seg = slice(i, j + 1)
                c_seg, t_seg = ch[seg], tt[seg]
                t_list = t_seg.tolist()
                heads = list(map(pack, itertools.repeat(5), (lens[seg] - 9).tolist(), c_seg.tolist(),
                                 sq[seg].tolist(), t_list, t_list))
                buf = [None] * (2 * len(heads))
                buf[::2] = heads
                buf[1::2] = datas[seg]
                offsets = pos + cum[seg] - lens[seg] - base
                if cb.num_messages == 0:
                    cb.message_start_time = int(t_seg.min())
                else:
                    cb.message_start_time = min(cb.message_start_time, int(t_seg.min()))
                cb.message_end_time = max(cb.message_end_time, int(t_seg.max()))
                order = np.argsort(c_seg, kind="stable")
                cs = c_seg[order]
                bounds = np.flatnonzero(np.diff(cs)) + 1
                groups = np.split(order, bounds)
                groups.sort(key=lambda g: g[0])  # channels in order of first appearance, as add_message
                for g in groups:
                    c = int(c_seg[g[0]])
                    index = cb.message_indices.get(c)
                    if not index:
                        index = cb.message_indices[c] = PackedMessageIndex(c)
                    if isinstance(index, PackedMessageIndex) and not index.records:
                        index.packed.append(np.stack([t_seg[g], offsets[g]], axis=1).astype("<u8").tobytes())
                    else:  # entries from add_message come first: keep the order
                        index.records.extend(zip(t_seg[g].tolist(), offsets[g].tolist()))
                cb.num_messages += j + 1 - i
                cb.record_writer.write(b"".join(buf))
                finalize()
                i = j + 1

    return BatchWriter


# --------------------------------------------------------------------------------------
# the file
# --------------------------------------------------------------------------------------
def log_name(scenario, now: _dt.datetime | None = None) -> str:
    """``<scenario stem>-<UTC wall-clock stamp>.mcap`` (the stamp names the file only, never a message time)."""
    now = now or _dt.datetime.now(_dt.timezone.utc)
    return f"{Path(scenario.path).stem}-{now.strftime('%Y%m%dT%H%M%S.%fZ')}.mcap"


def write_log(results, *, scenario, log_dir, decimate=AUTO, claimed: bool = True, name: str | None = None,
              chunk_size: int = CHUNK_SIZE) -> Path:
    """Write one MCAP log of every case in ``results`` (from one scenario run); return its path.

    ``decimate``: ``"auto"`` (about `AUTO_FRAMES` frames per run and the first steps
    at growing spacing, see `log_steps`) or N: every N-th simulation step (the first
    and the last always); 1 logs every step. The running maximum of |drift| in every
    drift message, and the verdict figures in the metadata, are over every simulated
    step whatever is logged. ``claimed``: also log the trajectories of the claimed
    torques (under ``/<case>/claimed/...``). The file appears under its final name
    only when complete: it is written as ``.<name>.partial`` in ``log_dir`` and
    renamed; on any exception the partial file is removed and the exception re-raised.
    """
    from mcap.writer import LIBRARY_IDENTIFIER, CompressionType

    decimate = check_decimate(decimate)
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
    hashes: dict = {}
    run_meta = {
        "format": L.FORMAT,
        "time_epoch": L.TIME_EPOCH,
        "scenario_file": str(scenario_path.resolve()) if scenario_path.exists() else str(scenario_path),
        "scenario_sha256": _sha256(scenario_path, hashes),
        "mujoco_version": mujoco.__version__,
        "mcap_version": _version("mcap"),
        "eqcheck_version": _version("eqcheck"),
        "decimate": decimate,
        "auto_frames": AUTO_FRAMES if decimate == AUTO else None,
        "tf_period": TF_PERIOD,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "cases": [r.case.name for r in results],
        "null_means": "a non-finite number (NaN or Infinity) in a message or metadata value",
    }

    f = open(partial, "wb")
    try:
        w = _mcap_writer_class()(f, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_crcs=True,
                                 enable_data_crcs=True)
        w.start(profile="", library=f"eqcheck {run_meta['eqcheck_version']}; {LIBRARY_IDENTIFIER}")
        schema_ids = {kind: w.register_schema(SCHEMAS[sname]["title"], "jsonschema", _schema_bytes(sname))
                      for kind, sname in L.SCHEMA_NAMES.items()}
        w.add_metadata(L.RUN_METADATA, _meta_strings(run_meta))
        for p, media in _attachments(scenario_path, results):
            w.add_attachment(create_time=0, log_time=0, name=p.name, media_type=media, data=p.read_bytes())

        ev_t, ev_ch, ev_seq, ev_data = [], [], [], []  # per topic of every run, concatenated then time-sorted
        taken: set[str] = set()
        cases = []
        for r in results:
            prefix = L.topic_prefix(r.case.name, taken)
            plan = {}  # label: (run, logged steps, even spacing, tf steps)
            for label, run in (("analytic", r.analytic), ("claimed", r.claimed)):
                if run is None or (label == "claimed" and not claimed):
                    continue
                steps, d = log_steps(len(run.time), decimate)
                plan[label] = (run, steps, d, tf_steps(len(run.time), d, r.case.timestep))
            cases.append((r, prefix, plan, _CaseContext(r, prefix, {label: np.asarray(p[0].q, float)[p[3]]
                                                                    for label, p in plan.items()})))
        _kinematics([c[3] for c in cases])
        scenes: dict = {}  # the body entities of each arm
        # the messages of all runs, formatted together per logging schedule (same steps, time grid, joints)
        groups: dict[tuple, list] = {}
        for r, prefix, plan, ctx in cases:
            for label, (run, steps, d, tf) in plan.items():
                key = (len(run.time), d, r.case.timestep, r.arm.nq)
                groups.setdefault(key, []).append((ctx, run, label, steps, tf))
        messages = {}
        for items in groups.values():
            for (ctx, _, label, _, _), res in zip(items, _run_messages(items)):
                messages[id(ctx), label] = res
        for r, prefix, plan, ctx in cases:
            runs_meta = {}
            wrench_channel = None
            for label, (run, steps, d, tf) in plan.items():
                nt = len(run.time)
                msgs, runmax, maxabs = messages[id(ctx), label]
                topics = {L.WRENCHES: L.topic(prefix, "analytic", L.WRENCHES)}  # the loads: one topic per case
                for kind in (L.SCENE, L.WRENCHES) + L.PER_STEP + (L.TRANSFORMS,):
                    if kind == L.WRENCHES and wrench_channel is not None:
                        continue
                    tp = topics[kind] = L.topic(prefix, "analytic" if kind == L.WRENCHES else label, kind)
                    # no channel metadata: the topic names the case and run (and eqcheck.case "runs" maps them)
                    cid = w.register_channel(tp, "json", schema_ids[kind])
                    if kind == L.SCENE:
                        tns, seq, data = np.zeros(1, np.int64), np.zeros(1, np.int64), [_scene(ctx, label, scenes)]
                    elif kind == L.WRENCHES:
                        wrench_channel = cid
                        tns, seq, data = np.zeros(1, np.int64), np.zeros(1, np.int64), [ctx.wrenches]
                    else:
                        tns, seq, data = msgs[kind]
                    ev_t.append(tns)
                    ev_ch.append(np.full(len(data), cid, np.int64))
                    ev_seq.append(seq)
                    ev_data.extend(data)
                k_h = int(np.searchsorted(np.asarray(run.time), run.verdict.horizon + 1e-12, side="right"))
                runs_meta[label] = {
                    "tau": list(run.tau), "ctrl": list(run.ctrl), "saturated": list(run.saturated),
                    "verdict": _verdict_json(run.verdict), "topics": topics, "nt": nt,
                    "steps_logged": len(steps), "decimate": d, "tf_steps_logged": len(msgs[L.TRANSFORMS][2]),
                    "frames": {b: L.frame_id(prefix, label, b) for b in ctx.body_names},
                    "max_drift_per_joint": maxabs[k_h - 1].tolist() if r.arm.nq and k_h else [],
                    "max_drift_per_joint_full": runmax[-1].tolist() if r.arm.nq else [],
                }
            w.add_metadata(L.CASE_METADATA, _meta_strings(_case_meta(r, ctx, prefix, decimate, runs_meta,
                                                                      run_meta, hashes)))
        if ev_t:
            t_all = np.concatenate(ev_t)
            order = np.argsort(t_all, kind="stable")  # time order; ties keep run, then topic order
            w.add_messages(np.concatenate(ev_ch)[order], t_all[order], np.concatenate(ev_seq)[order],
                           [ev_data[k] for k in order.tolist()])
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


@functools.lru_cache(maxsize=None)
def _schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


def _attachments(scenario_path: Path, results):
    seen = set()
    out = []
    for p in dict.fromkeys([scenario_path] + [Path(r.case.model_path) for r in results]):  # each path once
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


def _case_meta(r, ctx: _CaseContext, prefix: str, decimate, runs_meta: dict, run_meta: dict, hashes: dict) -> dict:
    case, arm = r.case, r.arm
    v = r.analytic.verdict if r.analytic is not None else None
    st = r.stability
    return {
        "name": case.name,
        "topic_prefix": prefix,
        "description": case.description,
        "model_file": str(case.model_path),
        "model_sha256": _sha256(case.model_path, hashes),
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
        "K_simulated": np.asarray(r.K_simulated, float).tolist(),
        "stability": {"kind": st.kind, "growth_rate": st.growth_rate, "K": "K_simulated",
                      "eigenvalues": [[complex(e).real, complex(e).imag] for e in st.eigenvalues]},
        "passed": r.passed if r.analytic is not None else None,
        "verdict": _verdict_json(v) if v is not None else None,
        "resolution": list(v.resolution) if v is not None else None,
        "horizon": v.horizon if v is not None else None,
        "claimed": (None if r.claimed is None else {
            "tau": list(r.claimed.tau), "error": [a - b for a, b in zip(r.claimed.tau, r.tau_eq)],
            "verdict": _verdict_json(r.claimed.verdict)}),
        "loads": ctx.load_json(),
        "xfrc_applied": {str(b): row.tolist() for b, row in ctx.xfrc_total.items()},
        "notes": list(r.notes),
        "decimate": decimate,
        "runs": runs_meta,
        "time_epoch": L.TIME_EPOCH,
    }
