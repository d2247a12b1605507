"""What a sweep reports, gathered chunk by chunk: nothing of the size of the sweep has to be kept.

A sweep of 2e6 poses of a 7-joint arm has 112 MB of torques per payload mass; what its
users read is much smaller. `SweepSummary.add` takes the torques of one chunk of poses
(m x npayload x nq, any order of chunks, from any thread) and keeps:

* per joint the worst case: the largest |tau_j| over every pose and payload, the first
  one (lowest flat index ``pose * npayload + payload``) when several are equal, and the
  torques of all joints there;
* the candidates for the worst poses of `worst_cases`: per joint the ``ncandidate``
  largest |tau_j| (ties: the lowest flat index first) with the tau of every joint.
  The ``k`` poses with the largest score ``max_j |tau_j| / ref_j`` (ref_j > 0 fixed per
  joint, ties: the lowest index) are among them for any ref when ``ncandidate >= k``: a
  pose beaten on its own scoring joint by k others is beaten by those k on the score;
* per joint the histogram of the worst payload's |tau| per pose, counted exactly in
  `FINE_BINS` bins over [0, R), R a power of two above the largest value seen, doubled
  (pairs of bins merged, exactly: the bin of x is floor(x FINE_BINS / R)) as larger ones
  arrive; `histogram` shows it in about `SHOWN_BINS` bins;
* per joint the least and largest worst-payload |tau| over the poses;
* optionally (grid sweeps: the map) the worst payload's |tau| of every pose (npose x nq).

Units: whatever the torques are in (SI: N m or N).
"""

from __future__ import annotations

import math
import threading

import numpy as np

__all__ = ["SweepSummary", "FINE_BINS", "SHOWN_BINS", "sorted_unique"]

FINE_BINS = 4096
SHOWN_BINS = 60


class SweepSummary:
    """Worst cases, candidates, histograms and the optional map of a sweep (see the module docstring)."""

    def __init__(self, npose: int, npayload: int, nq: int, *, ncandidate: int = 64, keep_map: bool = False):
        self.npose, self.npayload, self.nq = int(npose), int(npayload), int(nq)
        self.ncandidate = max(int(ncandidate), 1)
        self.best = np.full(nq, -np.inf)  # largest |tau_j| so far (NaN, once seen, stays: as np.argmax)
        self.best_flat = np.full(nq, np.iinfo(np.int64).max, np.int64)
        self.best_tau = np.full((nq, nq), np.nan)  # row j: tau of every joint at joint j's worst case
        self.lo = np.full(nq, np.inf)
        self.hi = np.full(nq, -np.inf)
        self.range = np.zeros(nq)  # R per joint, 0 before any finite value
        self.counts = np.zeros((nq, FINE_BINS), np.int64)
        self.map = np.empty((self.npose, nq)) if keep_map else None
        self._cand: list[tuple[np.ndarray, np.ndarray]] = []  # (flat indices (c,), tau rows (c x nq))
        self._cand_rows = 0
        self._normal = True  # the candidates are exactly the largest per joint (merged)
        self._floor = np.full(nq, -np.inf)  # per joint a lower bound of the ncandidate-th largest |tau_j| of the sweep
        self._zero_only = np.ones(nq, bool)  # per joint: every value counted so far was 0
        self.poses_done = 0
        self._lock = threading.Lock()

    # -- accumulation -----------------------------------------------------------------------------------------
    def add(self, start: int, tau: np.ndarray) -> None:
        """The torques ``tau`` (m x npayload x nq) of poses ``start .. start + m - 1``. Thread-safe."""
        tau = np.asarray(tau, float)
        self.add_joint_major(start, np.ascontiguousarray(tau.transpose(1, 2, 0)))

    def add_joint_major(self, start: int, tau: np.ndarray) -> None:
        """The same as `add` for torques laid out joint-major, ``tau`` (npayload x nq x m): what the sweep
        kernel computes, every joint's values contiguous. Thread-safe; the work is done outside the lock."""
        tau = np.asarray(tau, float)
        npay, nq = self.npayload, self.nq
        m = tau.shape[2] if tau.ndim == 3 else 0
        if m == 0 or nq == 0:
            with self._lock:
                self.poses_done += m
            return
        if tau.shape != (npay, nq, m):
            raise ValueError(f"tau: expected shape ({npay} x {nq} x m), got {tau.shape}")
        absd = np.abs(tau)
        per_pose = absd[0] if npay == 1 else absd.max(axis=0)  # the worst payload of each pose (nq x m); NaN stays
        base = start * npay
        first = np.argmax(per_pose, axis=1)  # per joint: the first pose of the largest (or a NaN), as np.argmax
        hi = per_pose[np.arange(nq), first]  # the largest, NaN when a NaN is there (= per_pose.max(axis=1))
        lo = per_pose.min(axis=1)
        clean = np.isfinite(hi)  # joints whose every value is finite (|tau| >= 0: the max is finite)
        best_k, best_f, rows = np.zeros(nq, np.int64), np.zeros(nq, np.int64), np.empty((nq, nq))
        for j in range(nq):
            p = int(first[j])
            k = int(np.argmax(absd[:, j, p])) if npay > 1 else 0
            best_k[j], best_f[j] = k, base + p * npay + k
            rows[j] = tau[k, :, p]
        vals = absd[best_k, np.arange(nq), first]
        if not clean.all():
            finite = np.isfinite(per_pose)
            for j in np.flatnonzero(~clean):
                x = per_pose[j][finite[j]]
                lo[j], hi[j] = (x.min(), x.max()) if x.size else (np.inf, -np.inf)
        cand = self._chunk_candidates(absd, clean)  # flat indices within the chunk (sorted)
        cand_p, cand_k = np.divmod(cand, npay)
        cand_rows = tau[cand_k, :, cand_p]  # (c x nq)
        if self.map is not None:
            self.map[start:start + m] = per_pose.T
        rng = np.where(self._zero_only, 0.0, self.range)  # a snapshot: counted at least at this range, unlocked
        local = [self._count_joint(per_pose[j], clean[j], hi[j], rng[j]) for j in range(nq)]
        with self._lock:
            for j in range(nq):
                if _beats(vals[j], best_f[j], self.best[j], self.best_flat[j]):
                    self.best[j], self.best_flat[j], self.best_tau[j] = vals[j], best_f[j], rows[j]
            if len(cand):
                self._cand.append((base + cand, cand_rows))
                self._cand_rows += len(cand)
                self._normal = False
            if self._cand_rows > 64 * self.ncandidate * nq:
                self._merge()
            self.lo, self.hi = np.minimum(self.lo, lo), np.maximum(self.hi, hi)
            for j, got in enumerate(local):
                if got is not None:
                    self._merge_counts(j, *got)
            self.poses_done += m

    def _chunk_candidates(self, absd: np.ndarray, clean: np.ndarray) -> np.ndarray:
        """Flat indices (pose * npayload + payload, within the chunk, sorted) among the ``ncandidate`` largest
        |tau_j| of some joint j (ties: the lowest index first). A value below the ``ncandidate``-th largest kept
        so far (`_floor`, a lower bound of the sweep's) cannot be among the sweep's largest and is skipped."""
        npay, nq, m = absd.shape
        n = m * npay
        c = min(self.ncandidate, n)
        keep = []
        floor = self._floor.copy()
        for j in range(nq):
            col = absd[0, j] if npay == 1 else np.ascontiguousarray(absd[:, j, :].T).reshape(-1)  # flat order
            if not clean[j] and np.isnan(col).any():  # NaN is the largest, as in np.argmax: NaN rows first
                col = np.where(np.isnan(col), np.inf, col)
            idx = None
            if floor[j] > -np.inf:
                idx = np.flatnonzero(col >= floor[j])
                if len(idx) <= c:
                    keep.append(idx)
                    continue
                sub = col[idx]
            else:
                sub = col
            if len(sub) == c:
                top = np.arange(c)
            else:
                thr = np.partition(sub, len(sub) - c)[len(sub) - c]
                above = np.flatnonzero(sub > thr)
                top = np.concatenate([above, np.flatnonzero(sub == thr)[: c - len(above)]])
                if c == self.ncandidate and np.isfinite(thr):
                    with self._lock:
                        self._floor[j] = max(self._floor[j], thr)
            keep.append(top if idx is None else idx[top])
        return sorted_unique(np.concatenate(keep)) if keep else np.zeros(0, np.int64)

    def _top(self, flat: np.ndarray) -> np.ndarray:
        """Rows of ``flat`` among the ``ncandidate`` largest of some column (ties: lowest row first), sorted."""
        n, nq = flat.shape
        c = min(self.ncandidate, n)
        if c == n:
            return np.arange(n)
        keep = []
        for j in range(nq):
            col = flat[:, j]
            if np.isnan(col).any():  # NaN is the largest, as in np.argmax: take NaN rows first, lowest first
                col = np.where(np.isnan(col), np.inf, col)
            thr = np.partition(col, n - c)[n - c]
            above = np.flatnonzero(col > thr)
            keep.append(above)
            keep.append(np.flatnonzero(col == thr)[: c - len(above)])
        return sorted_unique(np.concatenate(keep))

    def _merge(self) -> None:
        idx = np.concatenate([c[0] for c in self._cand])
        rows = np.concatenate([c[1] for c in self._cand])
        order = np.argsort(idx, kind="stable")
        idx, rows = idx[order], rows[order]
        sel = self._top(np.abs(rows))
        self._cand = [(idx[sel], rows[sel])]
        self._cand_rows = len(sel)
        self._normal = True

    def _count_joint(self, x: np.ndarray, clean: bool, hi: float, r: float):
        """(range R, fine counts (FINE_BINS,)) of the values ``x`` of one joint, R a power of two above ``hi``
        and at least ``r`` (0: none yet); None when no value is finite."""
        if not np.isfinite(hi):
            return None
        if r == 0.0:
            r = 2.0 ** math.ceil(math.log2(hi)) if hi > 0 else 1.0
        while hi >= r:
            r *= 2.0
        if not clean:
            x = x[np.isfinite(x)]
        b = (x * (FINE_BINS / r)).astype(np.intp)  # exact: x >= 0 and a power-of-two scale (floor = truncation)
        return r, hi, np.bincount(b, minlength=FINE_BINS)

    def _merge_counts(self, j: int, r: float, hi: float, counts: np.ndarray) -> None:
        """Add one chunk's counts of joint j at range ``r`` to the sweep's (under the lock): the smaller range
        doubles (pairs of bins merged, exactly) until both agree. The sweep's range ends as the least power of
        two above its largest value (1 when every value is 0), whatever the order of the chunks: zeros lie in
        bin 0 at any range."""
        if hi == 0.0:  # every value 0
            self.counts[j, 0] += counts[0]
            if self.range[j] == 0.0:
                self.range[j] = 1.0
            return
        if self._zero_only[j]:  # nothing counted yet, or zeros only
            self.range[j] = r
            self.counts[j] += counts
            self._zero_only[j] = False
            return
        mine = self.range[j]
        while mine < r:
            _halve(self.counts[j])
            mine *= 2.0
        while r < mine:
            _halve(counts)
            r *= 2.0
        self.range[j] = mine
        self.counts[j] += counts

    # -- what the sweep reports ------------------------------------------------------------------------------
    def worst_flat(self) -> np.ndarray:
        """Per joint the flat index (pose * npayload + payload) of the largest |tau_j| (nq,)."""
        return self.best_flat.copy()

    def candidates(self) -> tuple[np.ndarray, np.ndarray]:
        """(flat indices (c,), tau rows (c x nq)), sorted by flat index."""
        with self._lock:
            if not self._cand:
                return np.zeros(0, np.int64), np.zeros((0, self.nq))
            if len(self._cand) != 1 or not self._normal:
                self._merge()
            return self._cand[0]

    def worst_cases(self, k: int, capacity: np.ndarray) -> list[tuple[int, int]]:
        """The ``k`` worst (pose, payload) pairs: every joint's worst case first (the most critical first), then
        the largest score ``max_j |tau_j| / ref_j`` (ref_j the capacity of a rated joint, else its largest
        |tau_j| over the sweep), without duplicates; ties by the lowest flat index."""
        if k > self.ncandidate:
            raise ValueError(f"worst_cases: k = {k} is more than the {self.ncandidate} candidates kept per joint")
        if k <= 0 or self.nq == 0 or self.poses_done == 0:
            return []
        idx, rows = self.candidates()
        ref = np.where(np.isfinite(capacity), capacity, self.best)
        ref = np.where(ref > 0, ref, 1.0)
        score = (np.abs(rows) / ref).max(axis=1)
        score = np.where(np.isnan(score), np.inf, score)
        where = {int(f): i for i, f in enumerate(idx.tolist())}
        worst = [int(f) for f in self.best_flat]
        order = sorted(range(self.nq), key=lambda j: -score[where[worst[j]]])  # stable: joint order on ties
        picks: list[int] = []
        for j in order:
            if worst[j] not in picks:
                picks.append(worst[j])
        for i in np.lexsort((idx, -score)).tolist():
            if len(picks) >= k:
                break
            if int(idx[i]) not in picks:
                picks.append(int(idx[i]))
        return [divmod(f, self.npayload) for f in picks[:k]]

    def torque(self, flat: int) -> np.ndarray:
        """tau (nq,) at flat index ``flat`` (pose * npayload + payload), a worst case or a candidate (KeyError
        for any other: the summary keeps no other)."""
        for j in range(self.nq):
            if int(self.best_flat[j]) == flat:
                return self.best_tau[j].copy()
        idx, rows = self.candidates()
        i = int(np.searchsorted(idx, flat))
        if i < len(idx) and int(idx[i]) == flat:
            return rows[i].copy()
        raise KeyError(f"pose-payload {flat} is neither a worst case nor a candidate of this sweep")

    def histogram(self, j: int, bins: int = SHOWN_BINS) -> tuple[np.ndarray, np.ndarray]:
        """(edges (nb + 1,), counts (nb,)) of the worst payload's |tau_j| per pose, about ``bins`` bins over
        [0, the largest value], each a whole number of the exact fine bins."""
        r = self.range[j]
        if r == 0.0:
            return np.array([0.0, 1.0]), np.zeros(1, np.int64)
        width = r / FINE_BINS
        nf = min(int(self.hi[j] // width) + 1, FINE_BINS)
        g = max(1, -(-nf // max(bins, 1)))
        nb = -(-nf // g)
        c = np.zeros(nb * g, np.int64)
        c[:nf] = self.counts[j, :nf]
        return np.arange(nb + 1) * (g * width), c.reshape(nb, g).sum(axis=1)


def sorted_unique(a: np.ndarray) -> np.ndarray:
    """The distinct values of the 1-D integer array ``a``, sorted: ``np.unique(a)``, without the import of numpy.ma that
    np.unique makes on its first call (~20 ms of a command's time, while the sweep runs)."""
    a = np.sort(a)
    if a.size > 1:
        a = a[np.concatenate(([True], a[1:] != a[:-1]))]
    return a


def _halve(c: np.ndarray) -> None:
    """Fine counts at twice the range, in place: pairs of bins merged (exact: the bins are nested)."""
    c[: FINE_BINS // 2] = c[0::2] + c[1::2]
    c[FINE_BINS // 2:] = 0


def _beats(v: float, f: int, best: float, best_f: int) -> bool:
    """Does (value v, flat index f) come before the best so far? Larger first, NaN largest, then lower index."""
    if math.isnan(best):
        return math.isnan(v) and f < best_f
    if math.isnan(v):
        return True
    return v > best or (v == best and f < best_f)
