"""How each cost grows: 2 -> 7 -> 20 joints, and 1 -> 1e4 (1e5) poses or cases.

    python3 benchmarks/bench_scaling.py [--repeat 3] [--quick]

Analytic (per pose, best of --repeat): the sweep kernel (`analysis.sweep.StaticKernel`),
`tau_eq_jacobian` and `tau_eq_recursive` (`analysis.statics`), gravity + a tip load, on the
spatial chains of `benchmarks/_arms.chain` (20 joints: the same construction).
Simulation (poses within 10 % of the limits around the stable hanging pose, so that
no run diverges): ``sim.check.simulate_batch`` (one ``mujoco.rollout`` on all cores) per case-step,
and the full check (``prepare_case`` + ``run_prepared``) per case. The 1e3- and 1e4-case
simulation rows run fewer steps so that every row stays ~2e5 case-steps: 2000 steps (2 s at
1 ms) up to 100 cases, 200 steps for 1e3 cases, 20 steps for 1e4 cases; the cost is printed
per case-step, which is what must stay flat. Prints tables; "x per joint" is the cost per pose
divided by nq, relative to the 2-joint row (1.0 = linear in the number of joints).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _arms import best_of, chain, machine  # noqa: E402

from eqcheck.analysis.statics import tau_eq_jacobian, tau_eq_recursive  # noqa: E402
from eqcheck.analysis.sweep import StaticKernel  # noqa: E402
from eqcheck.analysis.wrench import Load  # noqa: E402
from eqcheck.models.scenario import CaseSpec  # noqa: E402

NQS = (2, 7, 20)
SIM_SCALE = 0.1  # simulated poses: within 10 % of the limits around the hanging pose (no divergence)


def qs_for(arm, n, seed=0, scale=1.0):
    """Uniform within the limits (scale 1) or within scale x the limits around 0."""
    rng = np.random.default_rng(seed)
    lo = scale * np.array([j.range[0] for j in arm.joints])
    hi = scale * np.array([j.range[1] for j in arm.joints])
    return lo + (hi - lo) * rng.random((n, arm.nq))


def tip_load(arm):
    return (Load(len(arm.bodies) - 1, (0.03, 0.0, 0.1), force=(1.0, 2.0, -15.0)),)


def analytic(repeat: int, npose: int, counts) -> None:
    print(f"\nanalytic tau_eq, gravity + tip load: microseconds per pose at {npose} poses")
    print(f"{'nq':>3s} {'kernel':>9s} {'jacobian':>9s} {'recursive':>9s} | per joint vs 2 joints: "
          f"{'kernel':>7s} {'jacobian':>9s} {'recursive':>9s} | vs 7 joints: {'kernel':>7s} {'jacobian':>9s} "
          f"{'recursive':>9s}")
    base = None
    seven = None
    for nq in NQS:
        arm = chain(nq)
        q = qs_for(arm, npose)
        loads = tip_load(arm)
        kern = StaticKernel(arm, [(True, loads)])
        assert np.allclose(kern(q[:500])[:, 0], tau_eq_jacobian(arm, q[:500], loads), rtol=1e-10, atol=1e-10)
        t = [best_of(lambda: kern(q), repeat), best_of(lambda: tau_eq_jacobian(arm, q, loads), repeat),
             best_of(lambda: tau_eq_recursive(arm, q, loads), repeat)]
        us = [1e6 * x / npose for x in t]
        per_joint = [u / nq for u in us]
        base = base or per_joint
        if nq == 7:
            seven = per_joint
        vs7 = (f"{per_joint[0] / seven[0]:7.2f} {per_joint[1] / seven[1]:9.2f} {per_joint[2] / seven[2]:9.2f}"
               if seven else "")
        print(f"{nq:3d} {us[0]:9.3f} {us[1]:9.3f} {us[2]:9.3f} | {'':22s} {per_joint[0] / base[0]:7.2f} "
              f"{per_joint[1] / base[1]:9.2f} {per_joint[2] / base[2]:9.2f} | {'':12s} {vs7}")
    arm = chain(7)
    loads = tip_load(arm)
    kern = StaticKernel(arm, [(True, loads)])
    print("\nanalytic, 7 joints: total seconds and microseconds per pose vs number of poses")
    print(f"{'poses':>7s} {'kernel s':>10s} {'us/pose':>8s} {'jacobian s':>11s} {'us/pose':>8s} "
          f"{'recursive s':>12s} {'us/pose':>8s}")
    for n in counts:
        q = qs_for(arm, n, seed=1)
        r = max(repeat, 3 if n <= 1000 else repeat)
        t = [best_of(lambda: kern(q), r), best_of(lambda: tau_eq_jacobian(arm, q, loads), r),
             best_of(lambda: tau_eq_recursive(arm, q, loads), r)]
        print(f"{n:7d} {t[0]:10.3g} {1e6 * t[0] / n:8.3f} {t[1]:11.3g} {1e6 * t[1] / n:8.3f} "
              f"{t[2]:12.3g} {1e6 * t[2] / n:8.3f}")


def _cases(arm, n, nstep, timestep=0.001):
    q = qs_for(arm, n, seed=2, scale=SIM_SCALE)
    path = Path(arm.source or "chain.toml")
    return [CaseSpec(name=f"c{k}", model_path=path, q=tuple(map(float, q[k])), gravity=True, loads=(),
                     tau_claimed=None, duration=nstep * timestep, timestep=timestep, tolerance=1e-6)
            for k in range(n)]


def simulation(repeat: int, counts) -> None:
    import mujoco

    from eqcheck.sim.check import controls_for, prepare_case, run_prepared, simulate_batch
    from eqcheck.sim.model import prepare

    nthread = os.cpu_count() or 1
    print(f"\nsimulation (mujoco {mujoco.__version__}, rollout on {nthread} threads)")
    print(f"{'nq':>3s} {'cases':>6s} {'steps':>6s} {'rollout s':>10s} {'us/case-step':>13s} | "
          f"{'full check s':>12s} {'ms/case':>8s}")
    rows = [(nq, 32, 2000) for nq in NQS] + [(7, n, s) for n, s in counts]
    for nq, n, nstep in rows:
        arm = chain(nq)
        cm = prepare(arm, timestep=0.001)
        q = qs_for(arm, n, seed=2, scale=SIM_SCALE)
        tau = tau_eq_jacobian(arm, q)
        ctrls = np.array([controls_for(cm, t)[0] for t in tau])
        xfrc = np.zeros((n, cm.model.nbody, 6))
        models = [cm.model] * n
        qpos = cm.names.qpos(q)
        simulate_batch(models[:2], qpos[:2], ctrls[:2], xfrc[:2], 10, nthread=nthread)
        t_sim = best_of(lambda: simulate_batch(models, qpos, ctrls, xfrc, nstep, nthread=nthread),
                        1 if n * nstep > 1e6 else repeat)
        full = ""
        if n <= 100:
            cases = _cases(arm, n, nstep)

            def check():
                return run_prepared([prepare_case(c, arm, cm) for c in cases], nthread=nthread)

            t_full = best_of(check, 1)
            full = f"{t_full:12.3g} {1e3 * t_full / n:8.2f}"
        print(f"{nq:3d} {n:6d} {nstep:6d} {t_sim:10.3g} {1e6 * t_sim / (n * nstep):13.3f} | {full}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="smaller counts (a smoke run)")
    args = ap.parse_args(argv)
    print(f"{machine()}, {time.strftime('%Y-%m-%d')}")
    if args.quick:
        analytic(1, 2000, (1, 100, 1000))
        simulation(1, ((1, 200), (100, 20)))
    else:
        analytic(args.repeat, 100_000, (1, 100, 1_000, 10_000, 100_000))
        simulation(args.repeat, ((1, 2000), (10, 2000), (100, 2000), (1_000, 200), (10_000, 20)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
