"""Equilibrium checks per second: the project (rollout on every core) vs a hand-written mj_step loop.

    python3 benchmarks/bench_throughput.py [--cases 32] [--duration 2] [--timestep 0.001] [--repeat 3]

Each check holds the seed arm (2 joints) at a random pose within its limits, with a tip load,
for --duration s at --timestep (default 2 s at 1 ms = 2000 steps). Timed, best of --repeat:

* hand loop: per case, tau_eq_jacobian at the pose, ctrl and xfrc_applied set, then
  ``mujoco.mj_step`` in a Python loop recording qpos, and max |q - q0| <= tolerance. The least
  work that still is an equilibrium check;
* project: ``sim.check.prepare_cases`` (batched over the cases) (both analytic methods, MuJoCo inverse
  dynamics, inertia, stiffness) + ``run_prepared`` (one ``mujoco.rollout`` on all cores, the
  linear-response verdict) -- what ``eqcheck run`` does;
* project, simulation only: ``run_prepared`` on already prepared cases;
* project + MCAP log: the same plus ``sim.mcap_log.write_log`` of every step (decimate 1), and
  with decimate 10 -- skipped, and said so, when sim/mcap_log.py is not there.

Prints checks per second and the ratios measured in this run.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _arms  # noqa: E402
from _arms import REPO, best_of, machine  # noqa: E402

import mujoco  # noqa: E402

from eqcheck.analysis.statics import tau_eq_jacobian  # noqa: E402
from eqcheck.models.scenario import load_scenario  # noqa: E402
from eqcheck.sim.check import controls_for, prepare_cases, resolve_loads, run_prepared  # noqa: E402
from eqcheck.sim.model import prepare  # noqa: E402
from eqcheck.sim.wrenches import xfrc_applied  # noqa: E402


def write_scenario(d: Path, ncase: int, duration: float, timestep: float) -> Path:
    return _arms.seed_scenario(d, ncase, duration, timestep, name="bench")


def hand_loop(sc, cm) -> int:
    """The plain loop; returns the number of cases that held."""
    held = 0
    model = cm.model
    data = mujoco.MjData(model)
    for case in sc.cases:
        arm = sc.arm(case)
        q0 = np.asarray(case.q)
        loads = resolve_loads(arm, case)
        tau = tau_eq_jacobian(arm, q0, loads)
        mujoco.mj_resetData(model, data)
        data.qpos[:] = cm.names.qpos(q0)
        mujoco.mj_kinematics(model, data)
        xfrc = xfrc_applied(model, data, loads, body_id=cm.names.body_id)
        ctrl, _ = controls_for(cm, tau)
        data.ctrl[:] = ctrl
        data.xfrc_applied[:] = xfrc
        nstep = int(round(case.duration / case.timestep))
        qs = np.empty((nstep, arm.nq))
        for k in range(nstep):
            mujoco.mj_step(model, data)
            qs[k] = cm.names.joint_q(data.qpos)
        held += bool(np.max(np.abs(qs - q0)) <= case.tolerance)
    return held


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=32)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--timestep", type=float, default=0.001)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    nthread = os.cpu_count() or 1
    print(f"{machine()}, mujoco {mujoco.__version__}, {time.strftime('%Y-%m-%d')}")
    print(f"{args.cases} checks of the seed arm, {args.duration} s at {args.timestep * 1e3:g} ms "
          f"({int(round(args.duration / args.timestep))} steps each), rollout threads = {nthread}, best of {args.repeat}")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        sc = load_scenario(write_scenario(d, args.cases, args.duration, args.timestep))
        case0 = sc.cases[0]
        arm = sc.arm(case0)
        cm = prepare(arm, path=case0.model_path, timestep=case0.timestep)

        def project(log: int | None = None):
            items = prepare_cases(sc.cases, arm, cm)
            results = run_prepared(items, nthread=nthread)
            if log:
                from eqcheck.sim.mcap_log import write_log

                write_log(results, scenario=sc, log_dir=d / "logs", decimate=log)
            return results

        items = prepare_cases(sc.cases, arm, cm)
        res = project()
        assert all(r.passed for r in res), [r.analytic.verdict.reasons for r in res if not r.passed]
        assert hand_loop(sc, cm) == len(sc.cases)
        n = len(sc.cases)
        rows = [("hand-written mj_step loop (1 thread)", best_of(lambda: hand_loop(sc, cm), args.repeat))]
        rows.append(("project: prepare_cases + run_prepared", best_of(project, args.repeat)))
        rows.append(("project: run_prepared only (rollout)", best_of(lambda: run_prepared(items, nthread=nthread),
                                                                      args.repeat)))
        rows.append(("project, rollout 1 thread", best_of(lambda: run_prepared(items, nthread=1), args.repeat)))
        has_log = (REPO / "sim" / "mcap_log").is_dir()
        if has_log:
            rows.append(("project + MCAP log (every step)", best_of(lambda: project(1), args.repeat)))
            rows.append(("project + MCAP log (--log-every 10)", best_of(lambda: project(10), args.repeat)))
        t_hand = rows[0][1]
        t_proj = rows[1][1]
        print(f"{'':42s} {'s':>8s} {'checks/s':>10s} {'vs hand loop':>13s} {'vs project':>11s}")
        for label, t in rows:
            print(f"{label:42s} {t:8.4f} {n / t:10.1f} {t_hand / t:12.2f}x {t_proj / t:10.2f}x")
        # the machine's speed drifts (shared VM): pairs timed back to back give a steadier ratio
        pairs = []
        for _ in range(max(args.repeat, 5)):
            th = best_of(lambda: hand_loop(sc, cm), 1)
            tp = best_of(project, 1)
            pairs.append(th / tp)
        pairs.sort()
        print(f"interleaved pairs, project vs hand loop: median {pairs[len(pairs) // 2]:.2f}x "
              f"(range {pairs[0]:.2f}x .. {pairs[-1]:.2f}x over {len(pairs)} pairs)")
        if has_log:
            for label, t in rows[4:]:
                print(f"logging overhead, {label.split('(')[1].rstrip(')')}: {100 * (t - t_proj) / t_proj:.1f} %")
        else:
            print("sim/mcap_log/ not found: logging not measured")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
