"""Quaternions and the `foxglove.SceneUpdate` of a case: the arm as lines and spheres, the loads as arrows."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from eqcheck.analysis import drift_log as L

from .schemas import LINE_TYPE
from .text import json_text

if TYPE_CHECKING:
    from .messages import CaseContext


def quat_xyzw(R: np.ndarray) -> np.ndarray:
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
    """`quat_xyzw` of one rotation matrix given as 9 floats (row major), in plain Python."""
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


def quat_from_x(v) -> np.ndarray:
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


def scene_bytes(ctx: CaseContext, label: str, cache: dict) -> bytes:
    """The once-only SceneUpdate of one run: every body as lines (frame-locked to its tf frame), load arrows.

    The runs of a case differ only in their frames, label and link colour, and the
    bodies of the cases of one arm only in their case name: the text is built once
    per arm (``cache``) and case with placeholders for them.
    """
    if ctx._scene is None:
        ctx._scene = _scene_text(ctx, cache)
    color = json_text(_color(*_LINK_COLORS.get(label, _LINK_COLORS["claimed"])))
    text = ctx._scene.replace(json_text(_LINK_COLOR), color)
    text = text.replace(json_text(_RUN_PREFIX)[1:-1], json_text(L.run_prefix(ctx.prefix, label))[1:-1])
    return text.replace(json_text(_RUN_LABEL), json_text(label)).encode()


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
            lines.append({"type": LINE_TYPE["LINE_LIST"], "pose": _IDENTITY, "thickness": 0.012 * L0,
                          "scale_invariant": False,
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
    return json_text(entities)[1:-1]


def _scene_text(ctx: CaseContext, cache: dict) -> str:
    r = ctx.r
    arm = r.arm
    if id(arm) not in cache:
        L0 = _arm_scale(arm)
        cache[id(arm)] = (arm, L0, _body_entities(arm, L0))  # the arm is kept: its id is not reused meanwhile
    _, L0, bodies = cache[id(arm)]
    # the load entities depend on the arm and the loads only (the case name is a placeholder): the cases of a
    # scenario often share their loads. The key holds the loads' bits (-0.0 is not 0.0: its text differs)
    key = (id(arm), tuple((ld.body, np.array(ld.force + ld.moment, float).tobytes(), spec.kind, repr(spec.mass))
                          for ld, spec in zip(r.loads, r.case.loads)))
    if key not in cache:
        cache[key] = _load_entities(r, arm, L0)
    body_text = bodies.replace(json_text(_CASE_NAME), json_text(r.case.name))
    loads = cache[key].replace(json_text(_CASE_NAME), json_text(r.case.name))
    return '{"deletions":[],"entities":[' + body_text + ("," if body_text and loads else "") + loads + "]}"


def _load_entities(r, arm, L0: float) -> str:
    """The JSON text of the load entities of a case (placeholders for the case, run and frames)."""
    entities = []
    fmax = max([math.hypot(*ld.force) for ld in r.loads] + [1e-300])
    mmax = max([math.hypot(*ld.moment) for ld in r.loads] + [1e-300])
    for i, ld in enumerate(r.loads):
        f = math.hypot(*ld.force)
        m = math.hypot(*ld.moment)
        arrows, texts = [], []
        qf = quat_from_x(ld.force if f > 0 else ld.moment)
        if f > 0:
            length = float(f"{0.35 * L0 * f / fmax:.3g}")
            arrows.append({"pose": _IDENTITY, "shaft_length": 0.75 * length, "shaft_diameter": 0.015 * L0,
                           "head_length": 0.25 * length, "head_diameter": 0.04 * L0,
                           "color": _color(0.85, 0.1, 0.1)})
        if m > 0:
            rel = _qmul(qf * np.array([-1, -1, -1, 1.0]), quat_from_x(ld.moment))
            length = float(f"{0.25 * L0 * m / mmax:.3g}")
            arrows.append({"pose": {"position": _IDENTITY["position"],
                                    "orientation": dict(zip("xyzw", map(float, rel)))},
                           "shaft_length": 0.7 * length, "shaft_diameter": 0.01 * L0, "head_length": 0.3 * length,
                           "head_diameter": 0.03 * L0, "color": _color(0.5, 0.2, 0.8)})
        spec = r.case.loads[i]
        what = f"payload {spec.mass:.4g} kg" if spec.kind == "payload" else "load"
        texts.append({"pose": _IDENTITY, "billboard": True, "font_size": 14.0, "scale_invariant": True,
                      "color": _color(0.85, 0.1, 0.1),
                      "text": f"{what} {i} on {arm.bodies[ld.body].name}: |F| = {f:.4g} N, |M| = {m:.4g} N m"})
        meta = {"case": _CASE_NAME, "run": _RUN_LABEL, "body": arm.bodies[ld.body].name,
                "force_N": list(ld.force), "moment_Nm": list(ld.moment), "kind": spec.kind}
        if spec.kind == "payload":
            meta["mass_kg"] = spec.mass
        entities.append(_entity(f"{_RUN_PREFIX}/load{i}", f"load{i}", meta,
                                arrows=arrows, texts=texts))
    return json_text(entities)[1:-1]
