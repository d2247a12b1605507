"""The sweep kernel's program (analysis/kernel.py): the cleaned, replayed program computes bit for bit the
values of the trace as recorded (negations folded, repeated and dead operations dropped, buffers reused),
joint-major and pose-major agree, and the sweep engine's joint-major path gives the same numbers as the
per-chunk task function that a Dask worker runs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from chains import make_case, random_q
from eqcheck.analysis.kernel import StaticKernel, kernel_for
from eqcheck.analysis.sweep import (SAMPLE_BLOCK, Payload, make_spec, poses, poses_joint_major, sweep, tau_chunk,
                                    tau_joint_major)
from eqcheck.analysis.sweep_summary import SweepSummary
from eqcheck.analysis.wrench import Load
from eqcheck.models.mjcf import load_arm

REPO = Path(__file__).resolve().parent.parent
DEG = np.pi / 180


@pytest.mark.parametrize("seed", range(40))
def test_cleaned_program_equals_the_trace_bit_for_bit(seed):
    """Random trees (prismatic and skew joints, welded bodies, loads with couples): every value the same bits."""
    case = make_case(seed)
    q = random_q(np.random.default_rng(seed + 1000), case.arm, 37)
    k = StaticKernel(case.arm, [(True, case.loads), (False, case.loads), (True, ())])
    qj = np.ascontiguousarray(q.T)
    ref = k.reference(qj)
    for block in (16, 37, 8192):  # several blocks and a partial one; one block
        got = k.evaluate(qj, block=block)
        assert np.array_equal(got, ref), (seed, block)
    assert np.array_equal(k(q, block=16), ref.transpose(2, 0, 1))  # pose-major: the same numbers
    assert k.program.nops <= k.program.traced_ops


def test_the_program_has_no_negation_left_and_fewer_operations():
    """The 7-joint arm of the benchmarks: its 22 negations are folded away, and nothing else is lost."""
    import sys

    sys.path.insert(0, str(REPO / "benchmarks"))
    from _arms import chain

    k = StaticKernel(chain(7), [(True, ())])
    names = [f.__name__ for f, *_ in k.program.prog]
    assert "negative" not in names and names.count("sin") == names.count("cos") == 6
    assert k.program.nops < 230 < k.program.traced_ops
    q = np.random.default_rng(0).uniform(-3, 3, (7, 500))
    assert np.array_equal(k.evaluate(q), k.reference(q))


def test_negative_control_a_changed_program_differs():
    """The bitwise comparison can fail: the reference of a slightly heavier arm is not the same numbers."""
    import dataclasses

    case = make_case(3)
    q = np.ascontiguousarray(random_q(np.random.default_rng(1), case.arm, 20).T)
    b = case.arm.bodies[-1]
    heavier = dataclasses.replace(case.arm, bodies=case.arm.bodies[:-1] + (dataclasses.replace(b, mass=b.mass * (1 + 1e-12)),))
    assert not np.array_equal(StaticKernel(heavier, [(True, ())]).evaluate(q), StaticKernel(case.arm, [(True, ())]).evaluate(q))


def test_joint_major_poses_and_torques_are_the_task_functions():
    arm = load_arm(REPO / "models" / "seed_arm_rr.toml")
    load = Load(2, (0.9, 0.0, 0.0), force=(0.3, -2.0, 0.0), moment=(0.0, 0.0, 0.05))
    payload = Payload(2, (0.5, 0.0, 0.0), (0.0, 0.25, 1.5))
    for spec in (make_spec(arm, samples=150_000, seed=4, loads=(load,), payload=payload),
                 make_spec(arm, {"joint1": (0, 180 * DEG, 0.5 * DEG), "joint2": (-90 * DEG, 90 * DEG, 2 * DEG)},
                           loads=(load,), payload=payload)):
        for s0, s1 in ((0, 1), (65_530, 65_545), (0, 20_000), (spec.npose - 3, spec.npose)):
            qj = poses_joint_major(spec, s0, s1)
            assert np.array_equal(qj, poses(spec, s0, s1).T)
            want = tau_chunk(arm, qj.T, (load,), payload)
            assert np.array_equal(tau_joint_major(arm, qj, (load,), payload), want.transpose(1, 2, 0))
        assert kernel_for(arm, [(True, (load,))]) is kernel_for(arm, [(True, (load,))])


def test_the_sweep_engine_equals_the_task_function_chunk_by_chunk():
    """`sweep` (joint-major, threads, reused buffers) and the Dask path's pieces (`poses`, `tau_chunk`,
    `SweepSummary.add`) give the same arrays, worst cases, candidates and histograms, bit for bit."""
    arm = load_arm(REPO / "models" / "seed_arm_rr.toml")
    payload = Payload(2, (0.5, 0.0, 0.0), (0.0, 0.5))
    spec = make_spec(arm, samples=300_001, seed=9, payload=payload)
    res = sweep(arm, spec, threads=2)
    ref = SweepSummary(spec.npose, 2, 2, ncandidate=64)
    q = np.empty((spec.npose, 2))
    tau = np.empty((spec.npose, 2, 2))
    for s0 in range(0, spec.npose, 100_000):
        s1 = min(s0 + 100_000, spec.npose)
        q[s0:s1] = poses(spec, s0, s1)
        tau[s0:s1] = tau_chunk(arm, q[s0:s1], (), payload)
        ref.add(s0, tau[s0:s1])
    assert np.array_equal(res.q, q) and np.array_equal(res.tau, tau)
    s = res.summary
    for name in ("best", "best_flat", "best_tau", "lo", "hi", "range", "counts"):
        assert np.array_equal(getattr(s, name), getattr(ref, name)), name
    for a, b in zip(s.candidates(), ref.candidates()):
        assert np.array_equal(a, b)
    assert res.worst_cases(5) == sweep(arm, spec, threads=1, keep_poses=False).worst_cases(5)


# ---------------------------------------------------------------------------------- the map's child process
def _small_sweep():
    arm = load_arm(REPO / "models" / "seed_arm_rr.toml")
    return sweep(arm, make_spec(arm, samples=4000, seed=2), threads=1)


def test_the_map_child_writes_the_map_plot_map_writes(tmp_path):
    from eqcheck.report.plots import plot_map
    from eqcheck.report.sweep_map import MapChild

    res = _small_sweep()
    child = MapChild.start()
    child.draw(res, tmp_path / "child.png", title="t", angle_unit="deg", length_unit="mm")
    got = child.finish()
    assert got == (tmp_path / "child.png").resolve() and child.proc is None
    want = plot_map(res, tmp_path / "here.png", title="t", angle_unit="deg", length_unit="mm")
    assert got.read_bytes() == want.read_bytes()


def test_a_map_child_that_fails_leaves_the_error_to_the_parent(tmp_path):
    """Negative control: the child cannot write there; finish() draws in-process and raises what plot_map
    raises (one line for the user), and leaves no file behind."""
    from eqcheck.models.outfile import OutputError
    from eqcheck.report.sweep_map import MapChild

    (tmp_path / "a_file").write_text("x")
    child = MapChild.start()
    child.draw(_small_sweep(), tmp_path / "a_file" / "sweep.png")
    with pytest.raises(OutputError):
        child.finish()
    idle = MapChild.start()
    idle.cancel()  # nothing to draw: the child exits
    assert idle.proc is None and idle.finish() is None


def test_an_idle_map_child_is_stopped_not_waited_for(tmp_path):
    """`cancel` of a child given nothing (bad input found after the early start) stops it at once: it is reaped,
    ended by a signal (it was still importing matplotlib), and nothing of it is left. Negative control: a child
    given a map is waited for, exits on its own (status 0) and its PNG is there."""
    import signal

    from eqcheck.report.sweep_map import MapChild

    idle = MapChild.start()
    proc = idle.proc
    idle.cancel()
    assert idle.proc is None and proc.returncode is not None
    if sys.platform != "win32":
        assert proc.returncode == -signal.SIGKILL
    busy = MapChild.start()
    proc = busy.proc
    busy.draw(_small_sweep(), tmp_path / "m.png")
    busy.cancel()
    assert proc.returncode == 0 and busy.sent[1].is_file()


def test_bad_input_stops_the_early_map_child(tmp_path, monkeypatch):
    """`eqcheck sweep` starts its map's child before it reads the model: bad input (exit 2) stops and reaps it,
    and nothing is written. (A good sweep waits for it: the CLI tests of tests/test_sweep.py read its PNG.)"""
    import eqcheck.report.sweep_map as sweep_map
    from eqcheck.cli.main import main

    started = []
    real_start = sweep_map.MapChild.start.__func__

    def spy(cls):
        child = real_start(cls)
        started.append((child, child.proc))
        return child

    monkeypatch.setattr(sweep_map.MapChild, "start", classmethod(spy))
    monkeypatch.delitem(sys.modules, "matplotlib.figure", raising=False)  # as in a fresh process: a child draws
    model = REPO / "models" / "seed_arm_rr.toml"
    assert main(["sweep", str(model), "--grid", "elbow=0:1:0.1", "-o", str(tmp_path / "bad")]) == 2
    (child, proc), = started
    assert child.proc is None and proc.returncode is not None and not (tmp_path / "bad").exists()


def test_a_few_poses_are_drawn_by_jumping_to_them():
    """Any range of poses, drawn by jumping the block's generator to its first pose and drawing it piece by piece:
    the values of the definition, lo + (hi - lo) u with u the whole block drawn at once from its own generator
    (numpy's PCG64 makes one 64-bit draw per float64). Negative control: the generator of the next block does not
    give them."""
    arm = load_arm(REPO / "models" / "seed_arm_rr.toml")
    spec = make_spec(arm, samples=200_000, seed=11)
    lo = np.array([a.start for a in spec.axes])
    width = np.array([a.stop for a in spec.axes]) - lo

    def block(b):  # the definition, written out
        n_b = min(SAMPLE_BLOCK, spec.npose - b * SAMPLE_BLOCK)
        return (lo + width * np.random.default_rng([spec.seed, b]).random((n_b, arm.nq))).T

    every = np.concatenate([block(b) for b in range(4)], axis=1)
    assert every.shape == (arm.nq, spec.npose)
    for a, z in ((65_536, 65_537), (65_537, 65_538), (100_000, 100_001), (131_071, 131_072), (131_000, 131_100),
                 (5, 65_536), (1, 200_000), (0, 200_000), (70_000, 70_000 + 3 * 8192 + 5), (199_990, 200_000)):
        assert np.array_equal(poses_joint_major(spec, a, z), every[:, a:z]), (a, z)
    assert np.array_equal(poses(spec, 199_990, 200_000), every[:, 199_990:].T)
    wrong = (lo + width * np.random.default_rng([spec.seed, 2]).random((10, arm.nq))).T
    assert not np.array_equal(poses_joint_major(spec, 65_536, 65_546), wrong)
