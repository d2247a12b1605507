"""Workspace sweeps: tau_eq over a grid or random samples of the joint space and of payloads.

Pure numpy, no MuJoCo (the verification of the worst poses lives in `sim.sweep`).

What is swept. Every joint gets an `Axis`: a fixed value, a grid ``start:stop:step``
(both ends included when the step lands on ``stop``) or, in ``samples`` mode, a
uniform range ``[start, stop]``. A joint the user does not name is held at 0 (or
the nearest limit when 0 is outside its range) in grid mode and drawn over its
whole range in samples mode. Optionally one payload: a mass range (kg) at a point
of a body; its weight ``m * gravity`` is one more sweep dimension. Fixed loads
(`analysis.wrench.Load`) act in every pose.

How it is computed. Poses are produced in chunks (``chunk`` poses, default 131072;
memory ~ chunk x npayload x nq x 8 bytes for the result plus a few dozen arrays of
``BLOCK`` floats for the work) and each chunk goes through `tau_chunk`, a
top-level function that takes plain data (an `ArmModel`, the pose chunk as a numpy
array, the loads, the payload masses) so that a Dask worker can run it
(`sweep(..., client=...)`). The torque of every payload mass is
``tau(q, m) = tau(q, 0) + m * tau_1kg(q)`` (statics is linear in the loads); both
terms come from one pass of `StaticKernel`.

`StaticKernel` (`analysis.kernel`) is a third, independent implementation of tau_eq
written for throughput (structure of arrays, a traced and replayed program of ufuncs).

Units: SI everywhere (rad, m, kg, N, N m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from eqcheck.analysis.kernel import StaticKernel, kernel_for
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
    "poses_joint_major",
    "tau_chunk",
    "tau_joint_major",
    "sweep",
    "capacities",
    "DEFAULT_CHUNK",
    "check_remote_chunk",
    "MAX_POSES",
    "MAX_SWEEP_BYTES",
    "sweep_bytes",
]

SAMPLE_BLOCK = 1 << 16  # random samples are drawn in blocks of this many: independent of the chunking
DRAW_PIECE = 8192  # random poses drawn and turned joint-major this many at a time (in the core's cache)
DEFAULT_CHUNK = 2 * SAMPLE_BLOCK  # poses per chunk (one Dask task): whole sample blocks, each drawn once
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
    return poses_joint_major(spec, start, stop).T.copy()


def poses_joint_major(spec: SweepSpec, start: int, stop: int, out: np.ndarray | None = None) -> np.ndarray:
    """The same poses as `poses`, joint-major: (nq x m), one contiguous row per joint (what
    `StaticKernel.evaluate` takes). ``out``: an (nq x m) array to fill instead of a new one."""
    nq = len(spec.axes)
    stop = min(stop, spec.npose)
    m = max(stop - start, 0)
    if out is None:
        out = np.empty((nq, m))
    if spec.mode == "grid":
        idx = np.unravel_index(np.arange(start, stop, dtype=np.int64), spec.grid_shape) if nq else ()
        for j, a in enumerate(spec.axes):
            np.take(a.values(), idx[j], out=out[j])
        return out
    lo = np.array([a.start for a in spec.axes])[:, None]
    width = (np.array([a.stop for a in spec.axes]) - lo[:, 0])[:, None]
    b0, b1 = start // SAMPLE_BLOCK, (stop - 1) // SAMPLE_BLOCK if m else -1
    for b in range(b0, b1 + 1):
        rng = np.random.default_rng([spec.seed, b])
        n_b = min(SAMPLE_BLOCK, spec.npose - b * SAMPLE_BLOCK)
        s0 = max(start, b * SAMPLE_BLOCK)
        s1 = min(stop, b * SAMPLE_BLOCK + n_b)
        # only the poses asked for: the generator jumps to the first (one 64-bit draw per value,
        # tests/test_kernel.py), then draws them a cache-sized piece at a time into one small array, each piece
        # turned joint-major while it is in the cache: the values of drawing the whole block at once
        rng.bit_generator.advance((s0 - b * SAMPLE_BLOCK) * nq)
        u = np.empty((min(DRAW_PIECE, s1 - s0), nq))
        for p0 in range(s0, s1, DRAW_PIECE):
            p1 = min(p0 + DRAW_PIECE, s1)
            piece = rng.random(out=u[:p1 - p0])
            dst = out[:, p0 - start:p1 - start]
            np.multiply(piece.T, width, out=dst)  # lo + (hi - lo) u
            np.add(dst, lo, out=dst)
    return out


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
        t = kernel_for(arm, cols)(q)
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


def tau_joint_major(arm: ArmModel, q_joint: np.ndarray, loads=(), payload: Payload | None = None,
                    gravity: bool = True, *, work: np.ndarray | None = None,
                    out: np.ndarray | None = None) -> np.ndarray:
    """`tau_chunk` of the kernel, joint-major: tau (npayload x nq x m) of the poses ``q_joint`` (nq x m), bit for
    bit the same numbers. ``work`` (ncolumn x nq x m) and ``out`` (npayload x nq x m, with a payload): arrays to
    reuse (a sweep's threads keep theirs); without a payload the kernel's own output is returned."""
    nq, m = q_joint.shape
    unit = ()
    if payload is not None:
        unit = (Load(payload.body, payload.point, force=np.asarray(arm.gravity, float)),)
    cols = [(gravity, tuple(loads))] + ([(False, unit)] if unit else [])
    t = kernel_for(arm, cols).evaluate(q_joint, out=work)
    if not unit:
        return t
    masses = np.array(payload.masses, float)
    if out is None:
        out = np.empty((len(masses), nq, m))
    for k, mass in enumerate(masses):  # tau(q, m) = tau(q, 0) + m tau_1kg(q)
        np.multiply(t[1], mass, out=out[k])
        np.add(t[0], out[k], out=out[k])
    return out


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


def sweep(arm: ArmModel, spec: SweepSpec, *, chunk: int | None = None, method: str = "kernel", client=None,
          threads: int = 1, progress=None, keep_poses: bool = True, keep_map: bool | None = None,
          ncandidate: int = 64) -> SweepResult:
    """Run a sweep: every chunk of poses (``chunk`` of them, default `DEFAULT_CHUNK`) through `tau_chunk`,
    locally or on Dask.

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

    Locally the kernel works joint-major (`poses_joint_major`, `tau_joint_major`,
    `SweepSummary.add_joint_major`: the same numbers as `tau_chunk`, nothing transposed), each
    thread reusing its own arrays from chunk to chunk.
    """
    import threading
    import time

    chunk = DEFAULT_CHUNK if chunk is None else chunk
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
    else:
        local = threading.local()
        nq, ncol = arm.nq, 1 + (spec.payload is not None)

        def work(span) -> int:
            s0, s1 = span
            m = s1 - s0
            if method != "kernel":
                qc = poses(spec, s0, s1)
                take(s0, s1, qc, tau_chunk(arm, qc, *args))
                return m
            buf = getattr(local, "buf", None)
            if buf is None or buf[0].shape[1] != m:  # a thread keeps its arrays: no fresh memory per chunk
                buf = (np.empty((nq, m)), np.empty((ncol, nq, m)), np.empty((npay, nq, m)) if ncol > 1 else None)
                if m == chunk:
                    local.buf = buf
            qj = poses_joint_major(spec, s0, s1, out=buf[0])
            tj = tau_joint_major(arm, qj, spec.loads, spec.payload, spec.gravity, work=buf[1], out=buf[2])
            summary.add_joint_major(s0, tj)
            if keep_poses:
                q[s0:s1] = qj.T
                tau[s0:s1] = tj.transpose(2, 0, 1)
            return m

        if threads > 1 and len(spans) > 1:
            from concurrent.futures import ThreadPoolExecutor, as_completed as done_iter

            with ThreadPoolExecutor(threads) as ex:
                for f in done_iter([ex.submit(work, sp) for sp in spans]):
                    done += f.result()
                    if progress:
                        progress(done, n)
        else:
            for sp in spans:
                done += work(sp)
                if progress:
                    progress(done, n)
    return SweepResult(spec, arm.joint_names, tuple(j.kind for j in arm.joints), q, tau, capacities(arm), method,
                       time.perf_counter() - t0, summary=summary)
