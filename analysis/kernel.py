"""`StaticKernel`: tau_eq of many poses at once, for the workspace sweeps (`analysis.sweep`).

A third, independent implementation of tau_eq written for throughput: the recursive reverse
static analysis in each body's LOCAL frame on structure-of-arrays data (one contiguous array per
vector component, no stacked 3 x 3 matmuls, constant coefficients folded and zeros skipped when
the kernel is built). A forward pass rotates the few world vectors it needs (gravity, the load
forces and couples) into the joint frames; the backward pass accumulates the subtree moment about
each frame origin and reads tau_j off the joint axis. The subtree force is never propagated: in any
frame it is a constant combination of the forward-rotated world vectors. Cost per pose is linear in
the number of joints. It agrees with `tau_eq_jacobian` to round-off (tests/test_sweep.py, random
trees).

How it runs. The computation is traced once on symbolic arrays (`_Tape`), the trace is cleaned
(negations folded into the operations that use them, repeated and dead operations dropped: the
values are bit for bit those of the trace) and replayed block by block (`BLOCK` poses) into a few
dozen preallocated buffers of each thread, one numpy ufunc call per operation with its output
given. Poses are joint-major inside (``q_joint`` nq x m; `StaticKernel.evaluate` returns
ncolumn x nq x m): every operation reads and writes contiguous memory.

Units: SI (rad, m, kg, N, N m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eqcheck.analysis.kinematics import topology
from eqcheck.models.arm import ArmModel

__all__ = ["StaticKernel", "kernel_for", "BLOCK"]

BLOCK = 8192  # poses per vectorised block (the buffers of a block stay in the core's cache)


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
        """tau (m x ncolumn x nq) of the poses ``q`` (m x nq), SI."""
        q = np.asarray(q, float)
        if q.ndim != 2 or q.shape[1] != self.nq:
            raise ValueError(f"q: expected shape (m x {self.nq}), got {q.shape}")
        out = self.evaluate(np.ascontiguousarray(q.T), block=block)
        return np.ascontiguousarray(out.transpose(2, 0, 1))

    def evaluate(self, q_joint: np.ndarray, *, block: int = BLOCK, out: np.ndarray | None = None) -> np.ndarray:
        """tau (ncolumn x nq x m) of the poses ``q_joint`` (nq x m: one contiguous row per joint), SI.

        The layout the kernel computes in (structure of arrays): nothing is transposed. ``out``: an array of
        that shape to write into (else a new one). Thread-safe: each thread has buffers of its own."""
        q_joint = np.asarray(q_joint, float)
        if q_joint.ndim != 2 or q_joint.shape[0] != self.nq:
            raise ValueError(f"q_joint: expected shape ({self.nq} x m), got {q_joint.shape}")
        m = q_joint.shape[1]
        if out is None:
            out = np.empty((len(self.columns), self.nq, m))
        elif out.shape != (len(self.columns), self.nq, m):
            raise ValueError(f"out: expected shape {(len(self.columns), self.nq, m)}, got {out.shape}")
        program = self.program
        block = max(int(block), 1)
        for s0 in range(0, m, block):
            program.run(q_joint, out, s0, min(s0 + block, m))
        return out

    def reference(self, q_joint: np.ndarray) -> np.ndarray:
        """`evaluate` the slow way: the traced operations replayed one by one as recorded (every negation, every
        repeated operation, a fresh array each), tau (ncolumn x nq x m). What the cleaned program must equal bit
        for bit (tests/test_kernel.py); not for use in a sweep."""
        q_joint = np.asarray(q_joint, float)
        tape = _Tape()
        outputs = self._trace(tape)
        vals = {ident: q_joint[j] for j, ident in tape.inputs.items()}
        for code, o, a, b in tape.ops:
            f = _UFUNC[code]
            if code in _BINARY:
                vals[o] = f(vals[a], vals[b])
            elif code in ("adds", "muls"):
                vals[o] = f(vals[a], b)
            elif code == "rsubs":
                vals[o] = f(b, vals[a])
            else:
                vals[o] = f(vals[a])
        out = np.zeros((len(self.columns), self.nq, q_joint.shape[1]))
        for (ci, j), v in outputs.items():
            if isinstance(v, _Sym):
                out[ci, j] = -vals[v.id]
            elif v is not None:
                out[ci, j] = -v
        return out

    @property
    def program(self) -> "_Program":
        """The traced operations (built on first use; `_Program`)."""
        if self._program is None:
            self._program = _Program(self)
        return self._program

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


_BINARY = ("add", "sub", "mul")
_UFUNC = {"add": np.add, "sub": np.subtract, "mul": np.multiply, "adds": np.add, "muls": np.multiply,
          "rsubs": np.subtract, "neg": np.negative, "cos": np.cos, "sin": np.sin}


def _fold_signs(ops: list[tuple], first_free: int):
    """The tape without its negations, and without repeated operations, computing bit for bit the same values.

    A negation is exact in IEEE arithmetic, and so are the rewrites used here: a + (-b) = a - b,
    (-a) + (-b) = -(a + b), (-a) * k = a * (-k), (-a) + k = k - a, ... So every value is carried as
    (operation id, sign) and a negation only flips the sign; it is materialised only where a sign cannot
    be absorbed (the argument of cos or sin, never the case for the kernel's inputs). An operation whose
    code and operands were already computed is replaced by that result (common subexpressions).

    Returns (ops, value) where ``value(id) -> (id, sign)`` resolves an original id.
    """
    alias: dict[int, tuple[int, int]] = {}
    seen: dict[tuple, int] = {}
    out: list[tuple] = []
    fresh = [first_free]

    def val(i):
        return alias.get(i, (i, 1))

    def emit(code, o, a, b) -> int:
        key = (code, a, b)
        if code in ("add", "mul") and b < a:
            key = (code, b, a)
        hit = seen.get(key)
        if hit is not None:
            return hit
        out.append((code, o, a, b))
        seen[key] = o
        return o

    for code, o, a, b in ops:
        ra, sa = val(a)
        if code == "neg":
            alias[o] = (ra, -sa)
        elif code in ("cos", "sin"):
            if sa < 0:
                t = fresh[0]
                fresh[0] += 1
                ra = emit("neg", t, ra, None)
            alias[o] = (emit(code, o, ra, None), 1)
        elif code == "muls":
            alias[o] = (emit("muls", o, ra, b * sa), 1)
        elif code == "adds":
            alias[o] = (emit("adds", o, ra, b) if sa > 0 else emit("rsubs", o, ra, b), 1)
        elif code == "rsubs":  # b - a
            alias[o] = (emit("rsubs", o, ra, b) if sa > 0 else emit("adds", o, ra, b), 1)
        else:
            rb, sb = val(b)
            if code == "mul":
                alias[o] = (emit("mul", o, ra, rb), sa * sb)
            elif code == "add":
                if sa == sb:
                    alias[o] = (emit("add", o, ra, rb), sa)
                else:
                    alias[o] = (emit("sub", o, ra, rb) if sa > 0 else emit("sub", o, rb, ra), 1)
            else:  # sub: a - b
                if sa != sb:
                    alias[o] = (emit("add", o, ra, rb), sa)
                else:
                    alias[o] = (emit("sub", o, ra, rb) if sa > 0 else emit("sub", o, rb, ra), 1)
    return out, val


class _Program:
    """The traced kernel: negations folded, repeated and dead operations dropped, buffers reused
    (liveness); replayed per block of poses into buffers of each thread's own."""

    def __init__(self, kernel: StaticKernel):
        import threading

        tape = _Tape()
        outputs = kernel._trace(tape)
        self.ncol, self.nq = len(kernel.columns), kernel.nq
        self.traced_ops = len(tape.ops)
        # outputs: tau = -value; constants are stored as such
        self.const_out = {k: -v for k, v in outputs.items() if v is not None and not isinstance(v, _Sym)}
        ops, value = _fold_signs(tape.ops, tape.n)
        sym_out = {k: value(v.id) for k, v in outputs.items() if isinstance(v, _Sym)}  # (id, sign)
        # dead-code elimination
        live = {i for i, _ in sym_out.values()}
        kept = []
        for op in reversed(ops):
            code, o, a, b = op
            if o in live:
                kept.append(op)
                live.add(a)
                if code in _BINARY:
                    live.add(b)
        kept.reverse()
        # last use of every id (outputs live to the end)
        last = {}
        for k, (code, o, a, b) in enumerate(kept):
            last[a] = k
            if code in _BINARY:
                last[b] = k
        end = len(kept)
        for i, _ in sym_out.values():
            last[i] = end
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
            ins = [a] + ([b] if code in _BINARY else [])
            # free inputs that die here first, so the output may reuse a slot (ufuncs allow out == in)
            for x in set(ins):
                if last.get(x) == k and x in slot:
                    free.append(slot[x])
            s_out = take()
            slot[o] = s_out
            if code in _BINARY:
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
        self.out_slots = {k: (slot[i], sign) for k, (i, sign) in sym_out.items()}
        self.zero_out = tuple((ci, j) for ci in range(self.ncol) for j in range(self.nq)
                              if (ci, j) not in self.out_slots and (ci, j) not in self.const_out)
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
                    calls.append((f, (v[a], v[b], v[o])))
                elif kind is True:
                    calls.append((f, (v[a], b, v[o])))
                elif kind == "r":
                    calls.append((f, (a, v[b], v[o])))
                else:
                    calls.append((f, (v[a], v[o])))
            ins = [(j, v[s]) for j, s in self.in_slots.items()]
            # tau = -value: a value whose sign was folded to negative is tau itself
            outs = [(ci, j, v[s], np.negative if sign > 0 else np.copyto) for (ci, j), (s, sign)
                    in self.out_slots.items()]
            if len(cache) > 4:
                cache.clear()
            hit = cache[m] = (calls, ins, outs)
        return hit

    def run(self, q_joint: np.ndarray, out: np.ndarray, s0: int, s1: int) -> None:
        """Poses ``s0 .. s1 - 1`` of ``q_joint`` (nq x m) into ``out`` (ncolumn x nq x m)."""
        calls, ins, outs = self._bound(s1 - s0)
        for j, dst in ins:
            np.copyto(dst, q_joint[j, s0:s1])
        for f, args in calls:
            f(*args)
        for ci, j, src, put in outs:
            if put is np.copyto:
                np.copyto(out[ci, j, s0:s1], src)
            else:
                put(src, out[ci, j, s0:s1])
        for (ci, j), val in self.const_out.items():
            out[ci, j, s0:s1] = val
        for ci, j in self.zero_out:
            out[ci, j, s0:s1] = 0.0


_KERNELS: dict = {}


def kernel_for(arm: ArmModel, columns) -> StaticKernel:
    """A cached `StaticKernel` of ``arm`` for the load sets ``columns`` (building one costs ~1 ms; a sweep asks
    for it per chunk)."""
    key = (arm, tuple((g, tuple(ld)) for g, ld in columns))
    k = _KERNELS.get(key)
    if k is None:
        if len(_KERNELS) > 32:
            _KERNELS.clear()
        k = _KERNELS[key] = StaticKernel(arm, columns)
    return k
