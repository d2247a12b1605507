"""A sweep's summary gathered chunk by chunk equals the same figures computed from every pose at once."""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from eqcheck.analysis.sweep_summary import FINE_BINS, SweepSummary

REPO = Path(__file__).resolve().parent.parent


def brute_worst_cases(tau: np.ndarray, capacity: np.ndarray, k: int) -> list[tuple[int, int]]:
    """The definition, from every pose: each joint's worst case (first maximum) first, the most critical first,
    then the largest score, ties by the lowest flat index."""
    n, npay, nq = tau.shape
    flat = np.abs(tau).reshape(-1, nq)
    best = flat.max(axis=0)
    ref = np.where(np.isfinite(capacity), capacity, best)
    ref = np.where(ref > 0, ref, 1.0)
    score = (flat / ref).max(axis=1)
    worst = [int(np.argmax(flat[:, j])) for j in range(nq)]
    picks = []
    for j in sorted(range(nq), key=lambda j: -score[worst[j]]):
        if worst[j] not in picks:
            picks.append(worst[j])
    for f in np.lexsort((np.arange(len(score)), -score)).tolist():
        if len(picks) >= k:
            break
        if f not in picks:
            picks.append(f)
    return [divmod(f, npay) for f in picks[:k]]


def summarise(tau: np.ndarray, chunk: int, *, shuffle: int | None = 0, threads: int = 2, **kw) -> SweepSummary:
    n, npay, nq = tau.shape
    s = SweepSummary(n, npay, nq, **kw)
    spans = [(a, min(a + chunk, n)) for a in range(0, n, chunk)]
    if shuffle is not None:
        np.random.default_rng(shuffle).shuffle(spans)
    with ThreadPoolExecutor(threads) as ex:
        list(ex.map(lambda sp: s.add(sp[0], tau[sp[0]:sp[1]]), spans))
    return s


def check_against_arrays(s: SweepSummary, tau: np.ndarray, capacity: np.ndarray, k: int) -> None:
    n, npay, nq = tau.shape
    flat = np.abs(tau).reshape(-1, nq)
    assert s.best_flat.tolist() == [int(np.argmax(flat[:, j])) for j in range(nq)]
    for j in range(nq):
        assert np.array_equal(s.best_tau[j], tau.reshape(-1, nq)[s.best_flat[j]])
    per_pose = np.abs(tau).max(axis=1)
    assert np.array_equal(s.lo, per_pose.min(axis=0)) and np.array_equal(s.hi, per_pose.max(axis=0))
    assert s.worst_cases(k, capacity) == brute_worst_cases(tau, capacity, k)
    for j in range(nq):
        edges, counts = s.histogram(j)
        assert counts.sum() == n and edges[0] == 0.0 and edges[-1] > per_pose[:, j].max()
        assert 0.4 * 60 <= len(counts) <= 60 or per_pose[:, j].max() == 0
        want, _ = np.histogram(per_pose[:, j], bins=edges)
        assert np.array_equal(counts, want), j
    idx, rows = s.candidates()
    for f, row in zip(idx.tolist()[:50], rows[:50]):
        assert np.array_equal(s.torque(f), tau.reshape(-1, nq)[f])


@pytest.mark.parametrize("chunk", [7, 100, 4096])
def test_random_sweep_in_any_chunk_order(chunk):
    rng = np.random.default_rng(chunk)
    tau = rng.normal(size=(3000, 3, 4)) * np.array([1.0, 5.0, 0.2, 30.0])
    capacity = np.array([np.nan, 12.0, np.nan, 80.0])
    s = summarise(tau, chunk, ncandidate=9)
    check_against_arrays(s, tau, capacity, 9)
    assert len(s.candidates()[0]) <= 9 * 4


def test_ties_and_a_joint_that_never_carries_torque():
    """A symmetric grid has exact ties (the lowest index wins, as np.argmax), and a vertical axis carries 0 at
    every pose: the candidates stay bounded and the choice is the definition's."""
    q1 = np.linspace(-np.pi, np.pi, 181)
    q2 = np.linspace(-1, 1, 41)
    Q1, Q2 = np.meshgrid(q1, q2, indexing="ij")
    t = np.stack([np.zeros_like(Q1), 3.0 * np.cos(Q1) + np.cos(Q1 + Q2), np.round(np.cos(Q1 + Q2), 3)], -1)
    tau = t.reshape(-1, 1, 3)
    s = summarise(tau, 500, ncandidate=6)
    check_against_arrays(s, tau, np.array([np.nan, 3.5, np.nan]), 6)
    assert len(s.candidates()[0]) <= 6 * 3
    assert s.best_flat[0] == 0, "all zero: the first pose"


def test_histogram_range_grows_exactly():
    """Chunks of growing size: the fine bins double (pairs merged) and still count what np.histogram counts."""
    rng = np.random.default_rng(5)
    parts = [rng.uniform(0, 10.0 ** e, size=(400, 1, 2)) for e in (-3, -1, 0, 2, 3)]
    tau = np.concatenate(parts)
    s = summarise(tau, 400, shuffle=None, threads=1)
    assert s.range[0] >= tau[:, 0, 0].max() and s.range[0] == 2.0 ** np.ceil(np.log2(s.range[0]))
    check_against_arrays(s, tau, np.array([np.nan, np.nan]), 3)
    assert s.counts.sum(axis=1).tolist() == [2000, 2000] and s.counts.shape[1] == FINE_BINS


def test_negative_control_one_spoiled_pose_is_found():
    """A single large torque in the last chunk is the worst case and the first pick; without it, it is not."""
    rng = np.random.default_rng(1)
    tau = rng.normal(size=(5000, 1, 3))
    spoiled = tau.copy()
    spoiled[4321, 0, 1] = 50.0
    cap = np.array([10.0, 10.0, 10.0])  # rated: the score is |tau| / 10 on every joint
    assert summarise(spoiled, 64).worst_cases(1, cap) == [(4321, 0)]
    assert summarise(tau, 64).worst_cases(1, cap) != [(4321, 0)]
    with pytest.raises(KeyError):
        summarise(tau, 64, ncandidate=2).torque(17)  # no per-pose torque is kept beyond the candidates


def test_sweep_keeps_no_per_pose_array_unless_asked():
    """The library's sweep without keep_poses: no q or tau, the same worst cases and picks as with them."""
    sys.path.insert(0, str(REPO / "tests"))
    from eqcheck.analysis.sweep import make_spec, sweep
    from eqcheck.models.mjcf import load_arm

    arm = load_arm(REPO / "models" / "seed_arm_rr.toml")
    spec = make_spec(arm, samples=20_000, seed=3)
    full = sweep(arm, spec, chunk=3000, threads=2)
    lean = sweep(arm, spec, chunk=3000, threads=2, keep_poses=False)
    assert lean.q is None and lean.tau is None and lean.summary.map is None
    assert lean.worst() == full.worst()
    assert lean.worst_cases(5) == full.worst_cases(5) == brute_worst_cases(full.tau, full.capacity, 5)
    for p, k in lean.worst_cases(5):
        assert np.array_equal(lean.torque(p, k), full.tau[p, k]) and np.array_equal(lean.pose(p), full.q[p])
    with pytest.raises(ValueError, match="keep_poses"):
        lean.headroom


def test_cli_default_npz_is_the_summary(tmp_path):
    """`eqcheck sweep` writes what users read by default; --save-poses adds every pose (float32)."""
    cmd = [sys.executable, "-P", "-m", "eqcheck", "sweep", str(REPO / "models" / "seed_arm_rr.toml"), "--samples",
           "30000", "--verify", "1", "--duration", "0.2", "--json"]
    lean = subprocess.run([*cmd, "-o", str(tmp_path / "a")], capture_output=True, text=True)
    full = subprocess.run([*cmd, "--save-poses", "-o", str(tmp_path / "b")], capture_output=True, text=True)
    assert lean.returncode == full.returncode == 0, lean.stderr + full.stderr
    a, b = json.loads(lean.stdout), json.loads(full.stdout)
    assert a["worst"] == b["worst"] and a["verification"][0]["tau_sweep"] == b["verification"][0]["tau_sweep"]
    da, db = np.load(tmp_path / "a" / "sweep.npz"), np.load(tmp_path / "b" / "sweep.npz")
    assert "tau" not in da and "q" not in da and db["tau"].shape == (30000, 1, 2) and db["q"].dtype == np.float32
    assert (tmp_path / "a" / "sweep.npz").stat().st_size < 20_000 < (tmp_path / "b" / "sweep.npz").stat().st_size
    assert da["hist_counts"].sum(axis=1).tolist() == [30000, 30000]
    np.testing.assert_array_equal(da["worst_tau"], db["worst_tau"])
    per_pose = np.abs(db["tau"]).max(axis=1)
    np.testing.assert_allclose(da["abs_tau_max"], per_pose.max(axis=0), rtol=1e-6)


def _state(s: SweepSummary):
    idx, rows = s.candidates()
    return [s.best, s.best_flat, s.best_tau, s.lo, s.hi, s.range, s.counts, idx, rows]


@pytest.mark.parametrize("npay", [1, 3])
def test_joint_major_accumulation_is_the_same_summary(npay):
    """`add_joint_major` (what the sweep engine feeds) gives bit for bit what `add` gives, in any chunk order and
    from any thread: ties, exact zeros, a NaN and an infinity included."""
    rng = np.random.default_rng(npay)
    tau = np.round(rng.normal(size=(5000, npay, 4)) * np.array([1.0, 5.0, 0.0, 30.0]), 2)  # ties; joint 2 all 0
    tau[1234, 0, 1] = np.nan
    tau[4000, npay - 1, 3] = -np.inf
    spans = [(a, min(a + 700, 5000)) for a in range(0, 5000, 700)]
    ref = SweepSummary(5000, npay, 4, ncandidate=7)
    for s0, s1 in spans:
        ref.add(s0, tau[s0:s1])
    for order in (None, 3):
        sp = list(spans)
        if order is not None:
            np.random.default_rng(order).shuffle(sp)
        s = SweepSummary(5000, npay, 4, ncandidate=7)
        with ThreadPoolExecutor(2) as ex:
            list(ex.map(lambda p: s.add_joint_major(p[0], np.ascontiguousarray(tau[p[0]:p[1]].transpose(1, 2, 0))),
                        sp))
        for a, b in zip(_state(s), _state(ref)):
            assert np.array_equal(a, b, equal_nan=True)
    with pytest.raises(ValueError, match="expected shape"):
        s.add_joint_major(0, tau[:10])  # pose-major given where joint-major is expected


def test_histogram_range_does_not_depend_on_a_first_chunk_of_zeros():
    """A joint whose first chunk is all zeros and whose other values are tiny (a joint that carries round-off
    only): its range is the least power of two above its largest value whatever the order, and every value
    lies in the bins np.histogram puts it in."""
    tau = np.zeros((3000, 1, 1))
    tau[1000:, 0, 0] = np.linspace(1e-16, 7e-15, 2000)
    for order in ([0, 1, 2], [2, 1, 0], [1, 0, 2]):
        s = SweepSummary(3000, 1, 1)
        for k in order:
            s.add(1000 * k, tau[1000 * k:1000 * (k + 1)])
        assert s.range[0] == 2.0 ** np.ceil(np.log2(7e-15)) and s.counts.sum() == 3000
        edges, counts = s.histogram(0)
        assert np.array_equal(counts, np.histogram(tau[:, 0, 0], bins=edges)[0]) and counts[0] >= 1000
    zeros = SweepSummary(10, 1, 1)
    zeros.add(0, np.zeros((10, 1, 1)))
    assert zeros.range[0] == 1.0 and zeros.histogram(0)[1].tolist() == [10]


def test_sorted_unique_is_np_unique():
    """The candidates' index sets are deduplicated without np.unique (whose first call imports numpy.ma while the
    sweep runs): the same values, sorted, of the same dtype, on empty, single, all-equal and random arrays; and
    duplicates really go (negative control: the input itself is not what comes back)."""
    from eqcheck.analysis.sweep_summary import sorted_unique

    rng = np.random.default_rng(5)
    cases = [np.zeros(0, np.int64), np.array([7]), np.full(9, 3), rng.integers(0, 50, 400), rng.integers(0, 10**9, 64),
             np.arange(100)[::-1].copy()]
    for a in cases:
        got = sorted_unique(a.copy())
        want = np.unique(a)
        assert got.dtype == want.dtype and np.array_equal(got, want)
    dup = np.array([4, 1, 4, 2, 1])
    assert not np.array_equal(sorted_unique(dup), np.sort(dup)) and sorted_unique(dup).tolist() == [1, 2, 4]
