"""Throughput of the analytic statics engine: batch path vs single-configuration path.

    python3 benchmarks/bench_statics.py [--nbatch 100000] [--nsingle 2000] [--repeat 3]

For a 2-joint planar arm and a 7-joint spatial arm (with weights and a tip load),
prints configurations per second of `tau_eq_jacobian` and `tau_eq_recursive` for
one call on (nbatch x nq) configurations, beside the same functions called once
per configuration on (nq,) in a Python loop, and the ratio batch / single. Also a
per-configuration payload sweep (LoadBatch with nbatch forces). Best of
``--repeat`` runs; a script, not a test.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from eqcheck.analysis.statics import CHUNK, tau_eq_jacobian, tau_eq_recursive  # noqa: E402
from eqcheck.analysis.wrench import Load, LoadBatch  # noqa: E402
from eqcheck.models.arm import ArmModel, Body, Joint  # noqa: E402

I3 = ((1e-2, 0.0, 0.0), (0.0, 1e-2, 0.0), (0.0, 0.0, 1e-2))


def two_joint() -> ArmModel:
    return ArmModel(
        "planar-2R",
        (
            Body("link1", -1, (0, 0, 0), (1, 0, 0, 0), 1.2, (0.15, 0, 0), I3, (Joint("q1", "revolute", (0, 0, 1)),)),
            Body("link2", 0, (0.3, 0, 0), (1, 0, 0, 0), 0.8, (0.12, 0, 0), I3, (Joint("q2", "revolute", (0, 0, 1)),)),
        ),
        gravity=(0.0, -9.81, 0.0),
    )


def seven_joint() -> ArmModel:
    axes = [(0, 0, 1), (0, 1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1), (0, 1, 0), (0.6, 0, 0.8)]
    kinds = ["revolute"] * 5 + ["prismatic", "revolute"]
    bodies = []
    for i, (ax, kind) in enumerate(zip(axes, kinds)):
        bodies.append(
            Body(f"b{i}", i - 1, (0.0, 0.02 * i, 0.25 if i else 0.1), (np.cos(0.1 * i), np.sin(0.1 * i), 0.0, 0.0),
                 2.0 - 0.2 * i, (0.01, 0.0, 0.1), I3, (Joint(f"j{i}", kind, ax, anchor=(0.0, 0.01, 0.0)),))
        )
    return ArmModel("spatial-7", tuple(bodies))


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench(arm: ArmModel, nbatch: int, nsingle: int, repeat: int) -> None:
    rng = np.random.default_rng(0)
    qs = rng.uniform(-np.pi, np.pi, size=(nbatch, arm.nq))
    tip = len(arm.bodies) - 1
    loads = (Load(tip, (0.05, 0.0, 0.1), force=(0.0, 0.0, -20.0), moment=(0.0, 0.5, 0.0)),)
    payload = LoadBatch(bodies=[tip], points=[[0.05, 0.0, 0.1]],
                        forces=rng.uniform(0, 50, size=(nbatch, 1, 1)) * np.array([[[0.0, 0.0, -1.0]]]),
                        moments=np.zeros((1, 3)))
    rows = []
    for name, fn in (("tau_eq_jacobian", tau_eq_jacobian),
                     ("tau_eq_recursive", lambda a, q, ld: tau_eq_recursive(a, q, ld).tau)):
        fn(arm, qs[:10], loads)  # warm up
        t_batch = best_of(lambda: fn(arm, qs, loads), repeat)
        t_payload = best_of(lambda: fn(arm, qs, payload), repeat)
        t_single = best_of(lambda: [fn(arm, qs[k], loads) for k in range(nsingle)], repeat)
        # same answers (spot check)
        batch = fn(arm, qs[:nsingle], loads)
        single = np.array([fn(arm, qs[k], loads) for k in range(min(nsingle, 200))])
        err = float(np.max(np.abs(batch[: len(single)] - single)))
        rows.append((name, nbatch / t_batch, nbatch / t_payload, nsingle / t_single, err))
    print(f"\n{arm.name}: nq = {arm.nq}, nbody = {len(arm.bodies)}, nbatch = {nbatch}, single loop = {nsingle}")
    print(f"  {'method':18s} {'batch cfg/s':>14s} {'+payload cfg/s':>15s} {'single cfg/s':>13s} {'ratio':>8s} {'|batch-single|':>15s}")
    for name, rb, rp, rs, err in rows:
        print(f"  {name:18s} {rb:14.4g} {rp:15.4g} {rs:13.4g} {rb / rs:8.1f} {err:15.2e}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nbatch", type=int, default=100_000)
    ap.add_argument("--nsingle", type=int, default=2_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"numpy {np.__version__}, python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} cpus, CHUNK = {CHUNK}")
    for arm in (two_joint(), seven_joint()):
        bench(arm, args.nbatch, args.nsingle, args.repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
