"""Workspace sweeps: tau_eq over a grid or random samples of the joint space and of payloads.

Pure numpy, no MuJoCo (the verification of the worst poses lives in `sim.sweep`).

What is swept. Every joint gets an `Axis`: a fixed value, a grid ``start:stop:step``
(both ends included when the step lands on ``stop``) or, in ``samples`` mode, a
uniform range ``[start, stop]``. A joint the user does not name is held at 0 (or
the nearest limit when 0 is outside its range) in grid mode and drawn over its
whole range in samples mode. Optionally one payload: a mass range (kg) at a point
of a body; its weight ``m * gravity`` is one more sweep dimension. Fixed loads
(`analysis.wrench.Load`) act in every pose.

How it is computed. Poses are produced in chunks (``chunk`` poses, default 1e5;
memory ~ chunk x npayload x nq x 8 bytes for the result plus a few dozen arrays of
``BLOCK`` floats for the work) and each chunk goes through `tau_chunk`, a
top-level function that takes plain data (an `ArmModel`, the pose chunk as a numpy
array, the loads, the payload masses) so that a Dask worker can run it
(`sweep(..., client=...)`). The torque of every payload mass is
``tau(q, m) = tau(q, 0) + m * tau_1kg(q)`` (statics is linear in the loads); both
terms come from one pass of `StaticKernel`.

`StaticKernel` is a third, independent implementation of tau_eq written for
throughput: the recursive reverse static analysis in each body's LOCAL frame on
structure-of-arrays data (one contiguous array per vector component, no stacked
3 x 3 matmuls, constant coefficients folded and zeros skipped when the kernel is
built). A forward pass rotates the few world vectors it needs (gravity, the load
forces and couples) into the joint frames; the backward pass accumulates the
subtree moment about each frame origin and reads tau_j off the joint axis. The
subtree force is never propagated: in any frame it is a constant combination of
the forward-rotated world vectors. Cost per pose is linear in the number of joints.
It agrees with `tau_eq_jacobian` to round-off (tests/test_sweep.py, random trees).

Units: SI everywhere (rad, m, kg, N, N m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from eqcheck.analysis.kinematics import topology
from eqcheck.analysis.sweep_summary import SHOWN_BINS, SweepSummary
from eqcheck.analysis.wrench import Load
from eqcheck.models.arm import PRISMATIC, ArmModel
from eqcheck.models.errors import InputError, fmt_bytes, fmt_count

__all__ = [
    "Axis",
    "Payload",
    "SweepSpec",
    "SweepResult",
    "StaticKernel",
    "make_spec",
    "poses",
    "tau_chunk",
    "sweep",
    "capacities",
    "DEFAULT_CHUNK",
    "check_remote_chunk",
    "MAX_POSES",
    "MAX_SWEEP_BYTES",
    "sweep_bytes",
]

DEFAULT_CHUNK = 100_000  # poses per chunk (one Dask task)
BLOCK = 8192  # poses per vectorised block inside the kernel (cache locality)
SAMPLE_BLOCK = 1 << 16  # random samples are drawn in blocks of this many: independent of the chunking
MAX_POSES = 50_000_000  # poses x payloads: above this a sweep is refused (memory of the map)
MAX_SWEEP_BYTES = 16 * 2**30  # memory of the map and what is derived from it: refused above this (24 GiB machine)
CHUNKS_IN_FLIGHT = 4  # chunks of poses and torques alive at once in a sweep that keeps no per-pose array
MAP_COPIES = 5  # arrays of the size of tau alive at the peak: tau, |tau|, headroom, utilisation, the score
LIMIT_SLACK = 1e-9
UNLIMITED_REVOLUTE = (-math.pi, math.pi)


# --------------------------------------------------------------------------------------
# what is swept
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Axis:
    """The values of one joint in a sweep (SI: rad or m).

    ``step`` None: a single value ``start`` (== ``stop``) in grid mode, or the uniform
    range [start, stop] in samples mode. Otherwise the grid start, start + step, ...
    up to stop (included when it lands on it within 1e-9 of a step).
    """

    joint: str
    start: float
    stop: float
    step: float | None = None

    @property
    def swept(self) -> bool:
        return self.stop > self.start

    @property
    def count(self) -> int:
        """How many values `values` has, computed without building them (a Python int, never overflows)."""
        if self.step is None or not self.swept:
            return 1
        n = (self.stop - self.start) / self.step
        if not math.isfinite(n):  # a step so small that the ratio overflows: more than any limit
            return 2**1024
        return int(math.floor(n + 1e-9)) + 1

    def values(self) -> np.ndarray:
        if self.step is None or not self.swept:
            return np.array([self.start])
        return self.start + self.step * np.arange(self.count)


@dataclass(frozen=True)
class Payload:
    """A payload mass range (kg) at ``point`` (body frame, m) of body index ``body``."""

    body: int
    point: tuple[float, float, float]
    masses: tuple[float, ...]
    label: str = ""


@dataclass(frozen=True)
class SweepSpec:
    """A sweep: ``mode`` 'grid' (cartesian product of the axes) or 'samples' (``nsamples``
    uniform draws from the axes' ranges, seeded by ``seed``); one `Axis` per joint in
    model order; fixed ``loads``; an optional ``payload``; ``gravity`` on or off."""

    mode: str
    axes: tuple[Axis, ...]
    nsamples: int = 0
    seed: int = 0
    loads: tuple[Load, ...] = ()
    payload: Payload | None = None
    gravity: bool = True

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(a.count for a in self.axes)

    @property
    def npose(self) -> int:
        """Poses of the sweep (exact Python int: a grid too big for int64 is still counted right)."""
        if self.mode == "samples":
            return self.nsamples
        return math.prod(self.grid_shape)

    @property
    def payload_masses(self) -> np.ndarray:
        return np.array(self.payload.masses if self.payload else (0.0,), float)

    @property
    def swept_joints(self) -> tuple[int, ...]:
        """Indices of the joints that vary."""
        return tuple(i for i, a in enumerate(self.axes) if a.swept)


def _limits(joint) -> tuple[float, float] | None:
    if joint.range is not None:
        return tuple(map(float, joint.range))
    if joint.kind != PRISMATIC:
        return UNLIMITED_REVOLUTE
    return None


def make_spec(arm: ArmModel, ranges: dict | None = None, *, samples: int | None = None, seed: int = 0,
              loads=(), payload: Payload | None = None, gravity: bool = True, file: str = "",
              max_poses: int = MAX_POSES, max_bytes: int = MAX_SWEEP_BYTES, keep_poses: bool = True) -> SweepSpec:
    """Validate and complete a sweep description; bad input raises `InputError`.

    ``keep_poses``: whether the sweep will keep every pose and torque (`sweep`), for the memory bound.

    ``ranges``: joint name -> (start, stop, step) SI, step None for a single value
    (start == stop) or, with ``samples``, for a sampled range. ``samples`` N: random
    mode with N poses; else grid mode. Every range must lie within the joint's limits
    (an unlimited revolute joint: [-pi, pi]; an unlimited prismatic joint must be
    given a range); step > 0; start <= stop.
    """
    ranges = dict(ranges or {})
    names = arm.joint_names
    if not names:
        raise InputError(file or arm.source, "model", f"{arm.name!r} has no joints: nothing to sweep")
    for name in ranges:
        if name not in names:
            raise InputError(file, "--grid", f"unknown joint {name!r}; the model's joints are {list(names)}")
    if samples is not None and samples < 1:
        raise InputError(file, "--samples", f"must be at least 1, got {samples}")
    axes = []
    for j in arm.joints:
        lim = _limits(j)
        unit = j.unit
        if j.name in ranges:
            start, stop, step = ranges[j.name]
            for v in (start, stop, step):
                if v is not None and not math.isfinite(v):
                    raise InputError(file, "--grid", f"joint {j.name!r}: values must be finite, got {v}")
            if samples is None and step is None and stop > start:
                raise InputError(file, "--grid", f"joint {j.name!r}: a grid range needs a step "
                                                 f"(START:STOP:STEP), or use --samples")
            if step is not None and not step > 0:
                raise InputError(file, "--grid", f"joint {j.name!r}: step must be > 0, got {step:.6g} {unit}")
            if stop < start:
                raise InputError(file, "--grid", f"joint {j.name!r}: stop {stop:.6g} {unit} is below start "
                                                 f"{start:.6g} {unit}")
            if lim is not None and (start < lim[0] - LIMIT_SLACK or stop > lim[1] + LIMIT_SLACK):
                raise InputError(file, "--grid", f"joint {j.name!r}: range [{start:.6g}, {stop:.6g}] {unit} is outside "
                                                 f"its limits [{lim[0]:.6g}, {lim[1]:.6g}] {unit}")
            if lim is not None:
                start, stop = max(start, lim[0]), min(stop, lim[1])
            if samples is not None:
                step = None
            axes.append(Axis(j.name, float(start), float(stop), None if step is None else float(step)))
        elif samples is not None:
            if lim is None:
                raise InputError(file, "--grid", f"prismatic joint {j.name!r} has no limits: give it a range "
                                                 f"'{j.name}=start:stop' (m) to sample")
            axes.append(Axis(j.name, lim[0], lim[1], None))
        else:
            v = 0.0 if lim is None else min(max(0.0, lim[0]), lim[1])
            axes.append(Axis(j.name, v, v, None))
    spec = SweepSpec("samples" if samples is not None else "grid", tuple(axes), int(samples or 0), int(seed),
                     tuple(loads), payload, bool(gravity))
    npay = len(payload.masses) if payload is not None else 1
    total = spec.npose * npay
    need = sweep_bytes(spec.npose, npay, arm.nq, keep_poses=keep_poses, grid=spec.mode == "grid")
    if total > max_poses or need > max_bytes:
        option = "--grid" if samples is None else "--samples"
        raise InputError(file, option, f"{fmt_count(spec.npose)} poses x {npay} payloads = {fmt_count(total)}: the "
                                       f"map would need {fmt_bytes(need)} of memory; this exceeds the limit "
                                       f"({max_poses:,} poses, {fmt_bytes(max_bytes)}): use coarser {option} steps, "
                                       "fewer samples or fewer payload masses")
    return spec


def sweep_bytes(npose: int, npayload: int, nq: int, *, keep_poses: bool = True, grid: bool = True) -> int:
    """Memory (bytes) a sweep of ``npose`` poses and ``npayload`` masses needs at its peak, estimated before
    anything is allocated. Keeping the poses (``keep_poses``): the poses (npose x nq) and `MAP_COPIES` arrays
    of the size of tau (npose x npayload x nq) float64. Else the map of a ``grid`` sweep (npose x nq, and
    arrays of its size while it is drawn and written: `MAP_COPIES` in all) and the chunks in flight."""
    if keep_poses:
        return 8 * nq * npose * (1 + MAP_COPIES * npayload)
    return 8 * nq * (npose * MAP_COPIES * grid + CHUNKS_IN_FLIGHT * DEFAULT_CHUNK * (1 + MAP_COPIES * npayload))


def poses(spec: SweepSpec, start: int, stop: int) -> np.ndarray:
    """Poses ``start..stop-1`` of the sweep (m x nq), SI. Independent of any chunking:
    grid poses by index (C order: the last joint varies fastest), random samples drawn
    in fixed blocks of `SAMPLE_BLOCK`, each from its own seeded generator."""
    nq = len(spec.axes)
    stop = min(stop, spec.npose)
    m = max(stop - start, 0)
    if spec.mode == "grid":
        vals = [a.values() for a in spec.axes]
        idx = np.unravel_index(np.arange(start, stop, dtype=np.int64), spec.grid_shape) if nq else ()
        out = np.empty((m, nq))
        for j in range(nq):
            out[:, j] = vals[j][idx[j]]
        return out
    lo = np.array([a.start for a in spec.axes])
    hi = np.array([a.stop for a in spec.axes])
    out = np.empty((m, nq))
    b0, b1 = start // SAMPLE_BLOCK, (stop - 1) // SAMPLE_BLOCK if m else -1
    for b in range(b0, b1 + 1):
        rng = np.random.default_rng([spec.seed, b])
        n_b = min(SAMPLE_BLOCK, spec.npose - b * SAMPLE_BLOCK)
        u = rng.random((n_b, nq))
        s0 = max(start, b * SAMPLE_BLOCK)
        s1 = min(stop, b * SAMPLE_BLOCK + n_b)
        out[s0 - start:s1 - start] = lo + (hi - lo) * u[s0 - b * SAMPLE_BLOCK:s1 - b * SAMPLE_BLOCK]
    return out


# --------------------------------------------------------------------------------------
# the structure-of-arrays kernel
# --------------------------------------------------------------------------------------
# A vector is a list of 3 components; a component is an ndarray (m,) or None (exact zero).
def _add(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def _sub(a, b):
    if b is None:
        return a
    if a is None:
        return -b
    return a - b


def _scale(k: float, a):
    if a is None or k == 0.0:
        return None
    if k == 1.0:
        return a
    if k == -1.0:
        return -a
    return k * a


def _mul(x, a):
    """array x times component a."""
    return None if a is None else x * a


def _vadd(u, v):
    if u is None:
        return v
    if v is None:
        return u
    return [_add(a, b) for a, b in zip(u, v)]


def _vsub(u, v):
    if v is None:
        return u
    if u is None:
        return [None if b is None else -b for b in v]
    return [_sub(a, b) for a, b in zip(u, v)]


def _vscale(k: float, v):
    if v is None or k == 0.0:
        return None
    return [_scale(k, a) for a in v]


def _vmul(x, v):
    return None if v is None else [_mul(x, a) for a in v]


def _none_if_zero(v):
    return None if v is None or all(a is None for a in v) else v


def _matvec(M: np.ndarray, v):
    """Constant 3 x 3 matrix times a vector (zeros skipped)."""
    if v is None:
        return None
    out = []
    for r in range(3):
        acc = None
        for c in range(3):
            acc = _add(acc, _scale(float(M[r, c]), v[c]))
        out.append(acc)
    return _none_if_zero(out)


def _cross_const(r: np.ndarray, v):
    """Constant r (3,) cross a vector."""
    if v is None or not np.any(r):
        return None
    x, y, z = (float(t) for t in r)
    return _none_if_zero([
        _sub(_scale(y, v[2]), _scale(z, v[1])),
        _sub(_scale(z, v[0]), _scale(x, v[2])),
        _sub(_scale(x, v[1]), _scale(y, v[0])),
    ])


def _dot_const(k: np.ndarray, v):
    if v is None:
        return None
    acc = None
    for c in range(3):
        acc = _add(acc, _scale(float(k[c]), v[c]))
    return acc


def _clean(a: np.ndarray, tol: float = 1e-15) -> np.ndarray:
    """Constant coefficients: exact 0 and +-1 where round-off left 1e-17 debris."""
    a = np.array(a, float)
    a[np.abs(a) < tol] = 0.0
    a[np.abs(a - 1.0) < tol] = 1.0
    a[np.abs(a + 1.0) < tol] = -1.0
    return a


@dataclass(frozen=True, eq=False)
class _Joint:
    index: int
    revolute: bool
    axis: np.ndarray
    anchor: np.ndarray
    axis_x_anchor: np.ndarray
    A0: np.ndarray  # k k^T
    A1: np.ndarray  # I - k k^T
    A2: np.ndarray  # [k x]
    aligned: bool  # the axis is along a frame axis


def _rotate(j: _Joint, trig, v, transpose: bool):
    """Rot(axis, q) v (transpose: Rot^T v). Axis along a frame axis: A0 v + c A1 v + s A2 v
    with the sparse constants A0 = k k^T, A1 = I - k k^T, A2 = [k x]; any other axis:
    Rodrigues, c v + s (k x v) + (1 - c) k (k . v)."""
    if v is None:
        return None
    c, s, omc, _, neg_s = trig
    if transpose:
        s = neg_s
    if j.aligned:
        a0 = _matvec(j.A0, v)
        a1 = _vmul(c, _matvec(j.A1, v))
        a2 = _vmul(s, _matvec(j.A2, v))
        return _none_if_zero(_vadd(_vadd(a0, a1), a2))
    kxv = _cross_const(j.axis, v)
    e = _mul(omc, _dot_const(j.axis, v))
    out = _vadd(_vmul(c, v), _vmul(s, kxv))
    return _none_if_zero(_vadd(out, None if e is None else [_scale(float(k), e) for k in j.axis]))


@dataclass(frozen=True, eq=False)
class _Column:
    """One load set whose tau the kernel returns: body weights (``gravity``) and loads
    as (body, point (3,), force vector id or None, force scale, moment vector id or None)."""

    gravity: bool
    loads: tuple


class StaticKernel:
    """tau_eq for many poses at once (see the module docstring), for fixed load sets.

    ``columns``: a sequence of (gravity: bool, loads: sequence of `Load`) pairs; the
    kernel returns tau (m x ncolumn x nq) for q (m x nq), one column per load set,
    the same quantity as ``tau_eq_jacobian(arm, q, loads, gravity=gravity)``.
    The gravity vector is ``arm.gravity``.
    """

    def __init__(self, arm: ArmModel, columns):
        topo = topology(arm)
        self.nq = topo.nq
        self.nbody = topo.nbody
        self.parents = topo.parents
        self.children = topo.children
        g = np.asarray(arm.gravity, float)
        # world vectors: 0 = gravity; then distinct load forces / couples
        vecs: list[np.ndarray] = [g]
        use: list[set] = [set()]

        def vec_id(v: np.ndarray, body: int) -> int | None:
            if not np.any(v):
                return None
            for k, w in enumerate(vecs):
                if np.array_equal(w, v):
                    use[k].add(body)
                    return k
            vecs.append(np.array(v, float))
            use.append({body})
            return len(vecs) - 1

        cols = []
        for grav, loads in columns:
            items = []
            for ld in loads:
                if not 0 <= ld.body < self.nbody:
                    raise ValueError(f"load body index {ld.body} out of range for {self.nbody} bodies")
                items.append((ld.body, np.asarray(ld.point, float), vec_id(np.asarray(ld.force, float), ld.body),
                              vec_id(np.asarray(ld.moment, float), ld.body)))
            if grav:
                use[0].update(i for i in range(self.nbody) if topo.body_mass[i] != 0.0)
            cols.append(_Column(bool(grav), tuple(items)))
        self.columns = tuple(cols)
        # which bodies need each world vector: every ancestor-or-self of a body using it
        need = []
        for users in use:
            s = set()
            for b in users:
                while b >= 0 and b not in s:
                    s.add(b)
                    b = self.parents[b]
            need.append(s)
        self.vectors = tuple(vecs)
        self.need = tuple(need)
        # per body: fixed placement (pos, R0) and its joints
        self.pos = [_clean(p) for p in topo.body_pos]
        self.R0 = [_clean(r) for r in topo.body_rot]
        self.R0T = [r.T.copy() for r in self.R0]
        self.mass = topo.body_mass
        self.com = [np.asarray(c, float) for c in topo.body_com]
        self.moves = [bool(topo.ancestor_joints[i].any()) for i in range(self.nbody)]
        joints = []
        for i in range(self.nbody):
            js = []
            for j in topo.body_joints[i]:
                k = _clean(topo.joint_axes[j])
                a = np.asarray(topo.joint_anchors[j], float)
                K = _clean(np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]]))
                kk = _clean(np.outer(k, k))
                js.append(_Joint(int(j), bool(topo.joint_revolute[j]), k, a, _clean(np.cross(k, a)), kk,
                                 _clean(np.eye(3) - kk), K, int(np.count_nonzero(k)) == 1))
            joints.append(tuple(js))
        self.joints = tuple(joints)
        # per column and body: the subtree's external force as coefficients of the world vectors
        sub_mass = np.array(topo.body_mass, float)
        for i in reversed(range(self.nbody)):
            p = self.parents[i]
            if p >= 0:
                sub_mass[p] += sub_mass[i]
        coefs = []
        for col in self.columns:
            per_body = [dict() for _ in range(self.nbody)]
            for i in range(self.nbody):
                if col.gravity and sub_mass[i] != 0.0:
                    per_body[i][0] = float(sub_mass[i])
            for body, _, fid, _ in col.loads:
                if fid is None:
                    continue
                b = body
                while b >= 0:
                    per_body[b][fid] = per_body[b].get(fid, 0.0) + 1.0
                    b = self.parents[b]
            coefs.append(per_body)
        self.coefs = coefs

    # -- evaluation ---------------------------------------------------------------------
    def __call__(self, q: np.ndarray, block: int = BLOCK) -> np.ndarray:
        q = np.asarray(q, float)
        if q.ndim != 2 or q.shape[1] != self.nq:
            raise ValueError(f"q: expected shape (m x {self.nq}), got {q.shape}")
        m = q.shape[0]
        out = np.zeros((m, len(self.columns), self.nq))
        if self._program is None:
            self._program = _Program(self)
        for s0 in range(0, m, block):
            s1 = min(s0 + block, m)
            self._program.run(q[s0:s1], out[s0:s1])
        return out

    _program = None

    def _trace(self, tape: "_Tape"):
        """The whole computation on symbolic arrays: returns {(column, joint): value}."""
        nv = len(self.vectors)
        trig = {}
        for js in self.joints:
            for j in js:
                qj = tape.input(j.index)
                if j.revolute:
                    c, s = tape.cos(qj), tape.sin(qj)
                    trig[j.index] = (c, s, 1.0 - c if not j.aligned else None, qj, -s)
                else:
                    trig[j.index] = (None, None, None, qj, None)
        # forward: world vectors in every frame level of every body that needs them
        # levels[i][k][v]: vector v in body i's frame after its first k joints (k = 0: after the fixed rotation)
        levels: list[list[list]] = []
        const = [[float(x) if x != 0.0 else None for x in v] for v in self.vectors]
        for i in range(self.nbody):
            p = self.parents[i]
            top = const if p < 0 else levels[p][-1]
            lv0 = [(_matvec(self.R0T[i], top[v]) if i in self.need[v] and top[v] is not None else None)
                   for v in range(nv)]
            lv = [lv0]
            for j in self.joints[i]:
                cur = lv[-1]
                if j.revolute:
                    cur = [_rotate(j, trig[j.index], x, transpose=True) for x in cur]
                lv.append(cur)
            levels.append(lv)
        outputs = {}
        for ci, col in enumerate(self.columns):
            coef = self.coefs[ci]
            own = [None] * self.nbody  # moment about body origin, body frame, of loads on the body itself
            for body, point, fid, mid in col.loads:
                lvb = levels[body][-1]
                n = None
                if fid is not None:
                    n = _cross_const(point, lvb[fid])
                if mid is not None:
                    n = _vadd(n, lvb[mid])
                own[body] = _vadd(own[body], n)
            passed = [None] * self.nbody  # child's subtree moment about the parent's origin, parent frame
            for i in reversed(range(self.nbody)):
                if not self.moves[i]:
                    continue
                lv = levels[i]

                def force(level, _c=coef[i]):
                    f = None
                    for v, k in _c.items():
                        f = _vadd(f, _vscale(k, level[v]))
                    return f

                N = own[i]
                if col.gravity and self.mass[i] != 0.0:
                    N = _vadd(N, _cross_const(self.mass[i] * self.com[i], lv[-1][0]))
                for ch in self.children[i]:
                    N = _vadd(N, passed[ch])
                    passed[ch] = None
                js = self.joints[i]
                F = force(lv[-1])
                for k in range(len(js) - 1, -1, -1):
                    j = js[k]
                    if j.revolute:
                        t = _sub(_dot_const(j.axis, N), _dot_const(j.axis_x_anchor, F))
                        outputs[(ci, j.index)] = t
                        Na = _vsub(N, _cross_const(j.anchor, F))
                        Na = _rotate(j, trig[j.index], Na, transpose=False)
                        F = force(lv[k])
                        N = _vadd(Na, _cross_const(j.anchor, F))
                    else:
                        outputs[(ci, j.index)] = _dot_const(j.axis, F)
                        qj = trig[j.index][3]
                        N = _vadd(N, _vmul(qj, _cross_const(j.axis, F)))
                        F = force(lv[k])
                if self.parents[i] >= 0:
                    # fixed placement: N_parent = R0 N + pos x F (F in the parent frame)
                    Fp = force(levels[self.parents[i]][-1])
                    passed[i] = _vadd(_matvec(self.R0[i], N), _cross_const(self.pos[i], Fp))
        return outputs


# --------------------------------------------------------------------------------------
# the tape: the kernel traced once on symbolic arrays, then replayed on real ones
# --------------------------------------------------------------------------------------
class _Sym:
    """A symbolic (m,) array while tracing: arithmetic records an operation."""

    __slots__ = ("tape", "id")
    __array_priority__ = 1000

    def __init__(self, tape: "_Tape", ident: int):
        self.tape = tape
        self.id = ident

    def __add__(self, o):
        return self.tape.emit("add", self, o) if isinstance(o, _Sym) else self.tape.emit("adds", self, float(o))

    __radd__ = __add__

    def __sub__(self, o):
        return self.tape.emit("sub", self, o) if isinstance(o, _Sym) else self.tape.emit("adds", self, -float(o))

    def __rsub__(self, o):
        return self.tape.emit("rsubs", self, float(o))

    def __mul__(self, o):
        return self.tape.emit("mul", self, o) if isinstance(o, _Sym) else self.tape.emit("muls", self, float(o))

    __rmul__ = __mul__

    def __neg__(self):
        return self.tape.emit("neg", self, None)


class _Tape:
    def __init__(self):
        self.ops: list[tuple] = []  # (code, out id, a id, b id or scalar or None)
        self.inputs: dict[int, int] = {}  # joint index -> id
        self.n = 0

    def _new(self) -> _Sym:
        s = _Sym(self, self.n)
        self.n += 1
        return s

    def input(self, j: int) -> _Sym:
        s = self._new()
        self.inputs[j] = s.id
        return s

    def emit(self, code: str, a: _Sym, b) -> _Sym:
        out = self._new()
        self.ops.append((code, out.id, a.id, b.id if isinstance(b, _Sym) else b))
        return out

    def cos(self, a: _Sym) -> _Sym:
        return self.emit("cos", a, None)

    def sin(self, a: _Sym) -> _Sym:
        return self.emit("sin", a, None)


_UFUNC = {"add": np.add, "sub": np.subtract, "mul": np.multiply, "adds": np.add, "muls": np.multiply,
          "rsubs": np.subtract, "neg": np.negative, "cos": np.cos, "sin": np.sin}


class _Program:
    """The traced kernel: dead operations dropped, buffers reused (liveness), replayed per block."""

    def __init__(self, kernel: StaticKernel):
        import threading

        tape = _Tape()
        outputs = kernel._trace(tape)
        self.ncol, self.nq = len(kernel.columns), kernel.nq
        # outputs: tau = -value; constants are stored as such
        self.const_out = {k: -v for k, v in outputs.items() if v is not None and not isinstance(v, _Sym)}
        sym_out = {k: v.id for k, v in outputs.items() if isinstance(v, _Sym)}
        # dead-code elimination
        live = set(sym_out.values())
        kept = []
        for op in reversed(tape.ops):
            code, o, a, b = op
            if o in live:
                kept.append(op)
                live.add(a)
                if code in ("add", "sub", "mul"):
                    live.add(b)
        kept.reverse()
        # last use of every id (outputs live to the end)
        last = {}
        for k, (code, o, a, b) in enumerate(kept):
            last[a] = k
            if code in ("add", "sub", "mul"):
                last[b] = k
        end = len(kept)
        for v in sym_out.values():
            last[v] = end
        slot: dict[int, int] = {}
        free: list[int] = []
        nslot = 0

        def take() -> int:
            nonlocal nslot
            if free:
                return free.pop()
            nslot += 1
            return nslot - 1

        for j, ident in tape.inputs.items():
            if ident in live:
                slot[ident] = take()
        prog = []
        for k, (code, o, a, b) in enumerate(kept):
            ins = [a] + ([b] if code in ("add", "sub", "mul") else [])
            # free inputs that die here first, so the output may reuse a slot (ufuncs allow out == in)
            for x in set(ins):
                if last.get(x) == k and x in slot:
                    free.append(slot[x])
            s_out = take()
            slot[o] = s_out
            if code in ("add", "sub", "mul"):
                prog.append((_UFUNC[code], slot[a], slot[b], False, s_out))
            elif code in ("adds", "muls"):
                prog.append((_UFUNC[code], slot[a], b, True, s_out))
            elif code == "rsubs":
                prog.append((_UFUNC[code], b, slot[a], "r", s_out))
            else:
                prog.append((_UFUNC[code], slot[a], None, None, s_out))
        self.prog = prog
        self.nslot = nslot
        self.in_slots = {j: slot[i] for j, i in tape.inputs.items() if i in slot}
        self.out_slots = {k: slot[v] for k, v in sym_out.items()}
        self.nops = len(prog)
        self._local = threading.local()

    def _bound(self, m: int):
        cache = getattr(self._local, "cache", None)
        if cache is None:
            cache = self._local.cache = {}
        hit = cache.get(m)
        if hit is None:
            buf = np.empty((max(self.nslot, 1), m))
            v = list(buf)
            calls = []
            for f, a, b, kind, o in self.prog:
                if kind is False:
                    calls.append((f, (v[a], v[b]), v[o]))
                elif kind is True:
                    calls.append((f, (v[a], b), v[o]))
                elif kind == "r":
                    calls.append((f, (a, v[b]), v[o]))
                else:
                    calls.append((f, (v[a],), v[o]))
            ins = [(j, v[s]) for j, s in self.in_slots.items()]
            outs = [(k, v[s]) for k, s in self.out_slots.items()]
            if len(cache) > 4:
                cache.clear()
            hit = cache[m] = (calls, ins, outs)
        return hit

    def run(self, q: np.ndarray, out: np.ndarray) -> None:
        calls, ins, outs = self._bound(q.shape[0])
        for j, dst in ins:
            dst[:] = q[:, j]
        for f, args, o in calls:
            f(*args, out=o)
        for (ci, j), src in outs:
            np.negative(src, out=out[:, ci, j])
        for (ci, j), val in self.const_out.items():
            out[:, ci, j] = val


# --------------------------------------------------------------------------------------
# the task function and the sweep
# --------------------------------------------------------------------------------------
def tau_chunk(arm: ArmModel, q: np.ndarray, loads=(), payload: Payload | None = None, gravity: bool = True,
              method: str = "kernel") -> np.ndarray:
    """tau_eq (m x npayload x nq) of poses ``q`` (m x nq) for every payload mass.

    A payload's load is its weight, mass x ``arm.gravity``: none with ``gravity`` off
    (then every payload column equals the one without it). Plain data in, a numpy
    array out: this is what a Dask task runs. ``method`` 'kernel' (`StaticKernel`),
    'jacobian' or 'recursive' (`analysis.statics`).
    """
    q = np.ascontiguousarray(q, float)
    masses = np.array(payload.masses if payload else (0.0,), float)
    unit = ()
    if payload is not None and gravity:
        g = np.asarray(arm.gravity, float)
        unit = (Load(payload.body, payload.point, force=g),)
    if method == "kernel":
        cols = [(gravity, tuple(loads))] + ([(False, unit)] if unit else [])
        t = _kernel(arm, cols)(q)
        base, per_kg = t[:, 0], (t[:, 1] if unit else None)
    elif method in ("jacobian", "recursive"):
        from eqcheck.analysis.statics import tau_eq_jacobian, tau_eq_recursive

        fn = tau_eq_jacobian if method == "jacobian" else (lambda a, x, ld, gravity: tau_eq_recursive(
            a, x, ld, gravity=gravity).tau)
        base = np.asarray(fn(arm, q, tuple(loads), gravity=gravity))
        per_kg = np.asarray(fn(arm, q, unit, gravity=False)) if unit else None
    else:
        raise ValueError(f"method: expected 'kernel', 'jacobian' or 'recursive', got {method!r}")
    if per_kg is None:
        return np.repeat(base[:, None, :], len(masses), axis=1)
    return base[:, None, :] + masses[None, :, None] * per_kg[:, None, :]


_KERNELS: dict = {}


def _kernel(arm: ArmModel, cols) -> StaticKernel:
    """A cached `StaticKernel` (building one costs ~1 ms; a sweep calls it per chunk)."""
    key = (arm, tuple((g, tuple(ld)) for g, ld in cols))
    k = _KERNELS.get(key)
    if k is None:
        if len(_KERNELS) > 32:
            _KERNELS.clear()
        k = _KERNELS[key] = StaticKernel(arm, cols)
    return k


def capacities(arm: ArmModel) -> np.ndarray:
    """Per joint, what its motor can hold: |rating x gear| (N m or N); NaN when unrated."""
    out = np.full(arm.nq, np.nan)
    for i, j in enumerate(arm.joints):
        m = arm.motor_for(j.name)
        if m is not None and m.rating is not None:
            out[i] = abs(m.rating * m.gear)
    return out


@dataclass(frozen=True, eq=False)
class SweepResult:
    """A finished sweep (SI). ``summary``: what it reports (`analysis.sweep_summary.SweepSummary`: the worst
    case per joint, the candidates for the worst poses, histograms, and the map of the worst payload's |tau|
    per pose of a grid sweep); ``q`` (npose x nq) and ``tau`` (npose x npayload x nq) the poses and their
    equilibrium torques when kept (``sweep(..., keep_poses=True)``), else None; ``capacity`` (nq,)
    |rating x gear| or NaN (unrated)."""

    spec: SweepSpec
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    q: np.ndarray | None
    tau: np.ndarray | None
    capacity: np.ndarray
    method: str = "kernel"
    seconds: float = 0.0
    meta: dict = field(default_factory=dict)
    summary: SweepSummary | None = None

    def __post_init__(self):
        if self.summary is None:  # built from the arrays (a result made by hand, or by an older caller)
            tau = np.asarray(self.tau, float)
            s = SweepSummary(tau.shape[0], tau.shape[1], tau.shape[2], keep_map=self.spec.mode == "grid")
            s.add(0, tau)
            object.__setattr__(self, "summary", s)

    @property
    def payload_masses(self) -> np.ndarray:
        return self.spec.payload_masses

    def _arrays(self, what: str):
        if self.tau is None:
            raise ValueError(f"{what} needs the per-pose torques: sweep(..., keep_poses=True) (--save-poses)")
        return self.tau

    @property
    def headroom(self) -> np.ndarray:
        """capacity - |tau| (npose x npayload x nq): negative = the motor cannot hold it; NaN unrated."""
        return self.capacity - np.abs(self._arrays("headroom"))

    @property
    def utilisation(self) -> np.ndarray:
        """|tau| / capacity (NaN unrated): above 1 = beyond the rating."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.abs(self._arrays("utilisation")) / self.capacity

    def pose(self, p: int) -> np.ndarray:
        """Pose ``p`` (nq,), SI: from ``q`` when kept, else drawn again (`poses` does not depend on chunking)."""
        return np.array(self.q[p]) if self.q is not None else poses(self.spec, p, p + 1)[0]

    def torque(self, p: int, k: int) -> np.ndarray:
        """tau (nq,) at pose ``p`` and payload ``k``: from ``tau`` when kept, else a worst case or a candidate
        of `worst_cases` kept by the summary (the sweep's own numbers, never recomputed)."""
        if self.tau is not None:
            return np.array(self.tau[p, k])
        return self.summary.torque(p * len(self.payload_masses) + k)

    def pose_map(self) -> np.ndarray:
        """The worst payload's |tau| at every pose (npose x nq): kept for grid sweeps (the headroom map)."""
        if self.summary.map is not None:
            return self.summary.map
        return np.abs(self._arrays("the map of every pose")).max(axis=1)

    def histogram(self, j: int, bins: int = SHOWN_BINS) -> tuple[np.ndarray, np.ndarray]:
        """(edges, counts) of the worst payload's |tau_j| per pose (`SweepSummary.histogram`)."""
        return self.summary.histogram(j, bins)

    def worst(self) -> list[dict]:
        """Per joint the worst case: the largest |tau_j| over every pose and payload (the first one on ties)."""
        out = []
        npay = len(self.payload_masses)
        s = self.summary
        for j, name in enumerate(self.joint_names):
            p, k = divmod(int(s.best_flat[j]), npay) if s.poses_done else (0, 0)
            row = s.best_tau[j]
            tau = float(row[j])
            cap = float(self.capacity[j])
            rated = math.isfinite(cap)
            out.append({
                "joint": name,
                "kind": self.joint_kinds[j],
                "pose_index": p,
                "payload_index": k,
                "q": [float(x) for x in self.pose(p)],
                "payload_mass": float(self.payload_masses[k]),
                "tau": tau,
                "abs_tau": abs(tau),
                "tau_all": [float(x) for x in row],
                "capacity": cap if rated else None,
                "headroom": cap - abs(tau) if rated else None,
                "utilisation": abs(tau) / cap if rated and cap > 0 else None,
            })
        return out

    def score(self) -> np.ndarray:
        """(npose x npayload): max over joints of |tau_j| / capacity_j (rated joints) or
        |tau_j| / max |tau_j| over the sweep (unrated ones): 1 = as bad as it gets."""
        absd = np.abs(self._arrays("score"))
        ref = np.where(np.isfinite(self.capacity), self.capacity, absd.reshape(-1, absd.shape[-1]).max(axis=0)
                       if absd.size else 1.0)
        ref = np.where(ref > 0, ref, 1.0)
        return (absd / ref).max(axis=-1) if absd.shape[-1] else np.zeros(absd.shape[:-1])

    def worst_cases(self, k: int) -> list[tuple[int, int]]:
        """The ``k`` worst (pose index, payload index) pairs: each joint's worst case
        first (most critical first), then the highest `score`, without duplicates (ties: the lower index)."""
        s = self.summary
        if k > s.ncandidate and self.tau is not None:  # more than the candidates kept: from the arrays
            s = SweepSummary(*self.tau.shape, ncandidate=k)
            s.add(0, self.tau)
        return s.worst_cases(k, self.capacity)


SPOT_POSES = 4  # random poses of every chunk from a Dask worker recomputed here (besides each joint's worst)
SPOT_RTOL = 1e-9  # the recomputed torques must agree to this, relative to the chunk's largest |tau|


def check_remote_chunk(arm: ArmModel, q: np.ndarray, result, args: tuple, *, where: str = "") -> np.ndarray:
    """A chunk's torques as a Dask worker returned them (``tau_chunk(arm, q, *args)`` claimed), checked.

    The type (a numpy array, float64), the shape (m x npayload x nq), every value finite, and
    an independent spot check: for each joint the pose of the chunk's largest |tau| (so a
    torque made to look worse is always caught), and `SPOT_POSES` poses drawn by an
    unpredictable generator, recomputed in this process and compared to `SPOT_RTOL`.
    A poisoned chunk is refused with `InputError` (``--scheduler``). This cannot prove every
    pose of a chunk (a torque made to look better at a pose not drawn passes): a scheduler must
    be trusted; Dask unpickles what it receives, which can run code before any check.
    """
    import secrets

    m, nq = q.shape
    npay = len(args[1].masses) if args[1] is not None else 1

    def bad(message: str) -> InputError:
        return InputError("", "--scheduler", f"the chunk of poses {where} came back {message}: refused (a "
                                             "scheduler runs code and returns data that must be trusted)")

    if type(result) is not np.ndarray:
        raise bad(f"as a {type(result).__name__}, not a numpy array")
    if result.dtype != np.float64 or result.shape != (m, npay, nq):
        raise bad(f"as {result.dtype} {result.shape}, not float64 {(m, npay, nq)}")
    if not np.all(np.isfinite(result)):
        raise bad("with non-finite torques")
    if m == 0:
        return result
    a = np.abs(result).reshape(m, -1, nq).max(axis=1)  # (m x nq)
    picks = set(int(i) for i in np.argmax(a, axis=0))
    rng = np.random.default_rng(secrets.randbits(64))
    picks.update(int(i) for i in rng.choice(m, size=min(SPOT_POSES, m), replace=False))
    picks = np.array(sorted(picks))
    ref = tau_chunk(arm, q[picks], *args)
    scale = max(float(np.max(np.abs(ref))), float(np.max(a)), 1e-300)
    err = float(np.max(np.abs(result[picks] - ref)))
    if not err <= SPOT_RTOL * scale:
        raise bad(f"with torques that differ from this machine's at spot-checked poses by {err:.3g} (scale "
                  f"{scale:.3g})")
    return result


def _chunks(n: int, chunk: int):
    for s in range(0, n, chunk):
        yield s, min(s + chunk, n)


def sweep(arm: ArmModel, spec: SweepSpec, *, chunk: int = DEFAULT_CHUNK, method: str = "kernel", client=None,
          threads: int = 1, progress=None, keep_poses: bool = True, keep_map: bool | None = None,
          ncandidate: int = 64) -> SweepResult:
    """Run a sweep: every chunk of poses through `tau_chunk`, locally or on Dask.

    ``client``: a ``distributed.Client`` (tasks: one per chunk; the arm is scattered
    once; the scheduler must be trusted, and every chunk that comes back is checked by
    `check_remote_chunk`); None runs in this process, on ``threads`` threads (numpy releases the GIL
    in its loops). ``progress(done_poses, total_poses)`` is called as chunks finish.
    The result does not depend on where it ran: the same chunks, the same function.

    Each chunk's torques go into the result's `SweepSummary` as they finish (worst cases,
    the ``ncandidate`` candidates per joint for `SweepResult.worst_cases`, histograms;
    with ``keep_map``, default: a grid sweep, the worst payload's |tau| of every pose).
    ``keep_poses``: also keep every pose and torque (``q``, ``tau``: npose x (npayload x) nq
    float64); without it nothing of the size of npose x npayload is allocated.
    """
    import time

    if chunk < 1:
        raise ValueError(f"chunk: must be at least 1, got {chunk}")
    t0 = time.perf_counter()
    n = spec.npose
    npay = len(spec.payload_masses)
    q = np.empty((n, arm.nq)) if keep_poses else None
    tau = np.empty((n, npay, arm.nq)) if keep_poses else None
    summary = SweepSummary(n, npay, arm.nq, ncandidate=ncandidate,
                           keep_map=spec.mode == "grid" if keep_map is None else keep_map)
    spans = list(_chunks(n, chunk))
    done = 0
    args = (tuple(spec.loads), spec.payload, spec.gravity, method)

    def take(s0, s1, qc, tc):
        if keep_poses:
            q[s0:s1] = qc
            tau[s0:s1] = tc
        summary.add(s0, tc)

    if client is not None:
        from distributed import as_completed

        # a key of its own (hash=False): a hashed key is shared with a previous sweep of the same arm, whose
        # release may still be in flight (its tasks then fail with "lost dependencies")
        arm_f = client.scatter(arm, broadcast=True, hash=False)
        futures = {}
        for s0, s1 in spans:
            qc = poses(spec, s0, s1)
            fut = client.submit(tau_chunk, arm_f, qc, *args, pure=False)
            futures[fut] = (s0, s1, qc if keep_poses else None)
        for fut in as_completed(list(futures)):
            s0, s1, qc = futures.pop(fut)
            qc = poses(spec, s0, s1) if qc is None else qc  # the spot check needs them
            try:
                got = fut.result()
            except Exception as e:  # the task failed on the cluster (its exception, as the worker sent it)
                raise InputError("", "--scheduler", f"the chunk of poses {s0}..{s1 - 1} failed on the cluster: "
                                                    f"{type(e).__name__}: {' '.join(str(e).split())[:300]}") from None
            take(s0, s1, qc, check_remote_chunk(arm, qc, got, args, where=f"{s0}..{s1 - 1}"))
            done += s1 - s0
            if progress:
                progress(done, n)
    elif threads > 1 and len(spans) > 1:
        from concurrent.futures import ThreadPoolExecutor, as_completed as done_iter

        def work(span):
            s0, s1 = span
            qc = poses(spec, s0, s1)
            take(s0, s1, qc, tau_chunk(arm, qc, *args))
            return s1 - s0

        with ThreadPoolExecutor(threads) as ex:
            for f in done_iter([ex.submit(work, sp) for sp in spans]):
                done += f.result()
                if progress:
                    progress(done, n)
    else:
        for s0, s1 in spans:
            qc = poses(spec, s0, s1)
            take(s0, s1, qc, tau_chunk(arm, qc, *args))
            done += s1 - s0
            if progress:
                progress(done, n)
    return SweepResult(spec, arm.joint_names, tuple(j.kind for j in arm.joints), q, tau, capacities(arm), method,
                       time.perf_counter() - t0, summary=summary)
