"""Whole commands as users meet them: startup, work and output included, against baselines.

    python3 benchmarks/bench_cli.py            # the four comparisons of issue 15, 3 pairs each (~3 min)
    python3 benchmarks/bench_cli.py --quick    # a smoke run: smaller inputs, 1 pair (~30 s)
    python3 benchmarks/bench_cli.py --only run,sweep --pairs 5

Every figure is a ratio of two subprocesses timed back to back (an interleaved pair: the order
alternates from pair to pair, so a machine that speeds up or slows down does not favour either
side); the median of the pairs is printed, with the range and the median CPU seconds (user + sys) of
each side. The load average is printed with the results: on a busy machine the ratios are what counts,
and the CPU seconds move less than the wall times. Every timed command runs as a user's install
runs it, with Python's bytecode cache: ``PYTHONDONTWRITEBYTECODE`` is removed from the children's
environment (a wheel install compiles its modules to ``.pyc``; an editable one writes them on first
import), and each command runs once untimed before its pairs, so that the caches exist (without
them every eqcheck module is compiled from source at every start, about 0.1 s). The test suite's
environment is not touched. Comparisons:

* **run**: ``eqcheck run SCENARIO --no-log`` of ``--cases`` (256) seed-arm cases (random poses
  within the limits, a tip load, 2 s at 1 ms) vs ``baseline_mj_step.py``, a hand-written Python
  ``mj_step`` loop over the same MJCF (``eqcheck build``), poses, controls and ``xfrc_applied``
  (computed beforehand, not timed). Target >= 2.0x.
* **log**: the same ``eqcheck run`` with its default MCAP log vs ``--no-log``: the logging
  overhead. Target <= 10 %.
* **sweep**: ``eqcheck sweep ARM.xml --samples N`` (N = ``--poses``, 2e6; a 7-joint arm; the
  defaults: 5 worst poses verified in MuJoCo, sweep.npz and sweep.png written) vs
  ``baseline_pinocchio.py``, Pinocchio's ``computeGeneralizedGravity`` in a Python loop over the
  same poses (drawn beforehand with the sweep's own generator, not timed). Target >= 3x.
  Skipped, and said so, without Pinocchio (``pip install pin``).
* **report**: ``eqcheck report -o DIR`` of the shipped scenarios (drift plots and rendered poses)
  vs ``eqcheck run --no-log`` of the same scenarios. Target <= 6x (report time / run time).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import _arms  # noqa: E402
from _arms import REPO, chain, machine  # noqa: E402

TARGETS = {"run": ("x", 2.0, ">="), "log": ("%", 10.0, "<="), "sweep": ("x", 3.0, ">="),
           "report": ("x", 6.0, "<=")}


def eqcheck_cmd() -> list[str]:
    """The console script next to this interpreter (what a user types), else ``python -m eqcheck``."""
    exe = Path(sys.executable).with_name("eqcheck")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "eqcheck"]


def user_env() -> dict[str, str]:
    """This process's environment with Python's bytecode cache on, as a user's install has it."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def timed(cmd: list[str], cwd: Path) -> tuple[float, float]:
    """Wall time (s) and CPU time (user + sys of the command and its children, s) of one run of ``cmd``."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=user_env())
    dt = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 1):  # 1: some case failed (a verdict, not an error)
        raise SystemExit(f"{' '.join(cmd)}: exit status {p.returncode}\n{p.stderr[-2000:]}")
    return dt, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def pairs(a: list[str], b: list[str], n: int, cwd: Path, before=None) -> list[tuple[float, float, float, float]]:
    """n interleaved pairs (t_a, t_b, cpu_a, cpu_b): wall and CPU seconds, after one untimed run of each command
    (it writes the bytecode caches); ``before()`` runs untimed before every command (cleanup)."""
    for cmd in (a, b):
        if before:
            before()
        timed(cmd, cwd)
    out = []
    for k in range(n):
        order = (a, b) if k % 2 == 0 else (b, a)
        ts = {}
        for cmd in order:
            if before:
                before()
            ts[id(cmd)] = timed(cmd, cwd)
        out.append((ts[id(a)][0], ts[id(b)][0], ts[id(a)][1], ts[id(b)][1]))
    return out


def summary(label: str, ps, how: str, unit: str) -> tuple[float, str]:
    """Median ratio of the wall times over pairs; how = 'a/b' (speed-up of b over a) or 'b/a-1' (overhead of b).
    The text also gives each pair's wall times and the median CPU seconds (user + sys) of each side: on a
    shared machine the CPU times move less than the wall times."""
    if how == "a/b":
        vals = sorted(ta / tb for ta, tb, *_ in ps)
    elif how == "b/a":
        vals = sorted(tb / ta for ta, tb, *_ in ps)
    else:
        vals = sorted(100 * (tb / ta - 1) for ta, tb, *_ in ps)
    med = vals[len(vals) // 2]
    fmt = (lambda v: f"{v:+.1f} %") if unit == "%" else (lambda v: f"{v:.2f}x")
    times = "; ".join(f"{ta:.2f} s / {tb:.2f} s" for ta, tb, *_ in ps)
    cpu_a, cpu_b = (sorted(p[k] for p in ps)[len(ps) // 2] for k in (2, 3))
    return med, (f"{label}: median {fmt(med)} (range {fmt(vals[0])} .. {fmt(vals[-1])}; pairs {times}; "
                 f"median CPU {cpu_a:.2f} / {cpu_b:.2f} CPU-s)")


def verdict(name: str, value: float) -> str:
    unit, target, op = TARGETS[name]
    ok = value >= target if op == ">=" else value <= target
    return f"target {op} {target:g}{' %' if unit == '%' else 'x'}: {'met' if ok else 'MISSED'}"


# -- inputs ------------------------------------------------------------------------------
def seed_scenario(d: Path, ncase: int, duration: float, timestep: float) -> Path:
    return _arms.seed_scenario(d, ncase, duration, timestep, name="seed256")


def hand_loop_inputs(d: Path, scenario: Path) -> tuple[Path, Path]:
    """The MJCF (``eqcheck build``) and the per-case q0, ctrl, xfrc the hand loop applies (the project's torques)."""
    from eqcheck.models.scenario import load_scenario
    from eqcheck.sim.check import controls_for, prepare_cases
    from eqcheck.sim.model import prepare

    sc = load_scenario(scenario)
    c0 = sc.cases[0]
    arm = sc.arm(c0)
    xml = d / "seed_arm.xml"
    subprocess.run([*eqcheck_cmd(), "build", str(REPO / "models" / "seed_arm_rr.toml"), "-o", str(xml),
                    "--timestep", str(c0.timestep)], check=True, stdout=subprocess.DEVNULL)
    cm = prepare(arm, path=c0.model_path, timestep=c0.timestep)
    items = prepare_cases(sc.cases, arm, cm)
    npz = d / "hand_cases.npz"
    np.savez(npz, q0=np.array([c.q for c in sc.cases]), ctrl=np.array([controls_for(cm, it.tau_eq)[0] for it in items]),
             xfrc=np.array([it.xfrc for it in items]), nstep=int(round(c0.duration / c0.timestep)),
             timestep=c0.timestep, tolerance=c0.tolerance)
    return xml, npz


def sweep_inputs(d: Path, npose: int) -> tuple[Path, Path]:
    """The 7-joint arm as MJCF and the poses `eqcheck sweep --samples npose --seed 0` draws."""
    from eqcheck.analysis.sweep import make_spec, poses
    from eqcheck.models.mjcf import load_arm, write_mjcf

    xml = write_mjcf(chain(7), d / "chain7.xml")
    spec = make_spec(load_arm(xml), samples=npose, seed=0)
    q = d / "poses.npy"
    np.save(q, poses(spec, 0, npose))
    return xml, q


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller inputs and 1 pair: a smoke run")
    ap.add_argument("--pairs", type=int, help="interleaved pairs per comparison (default 3; --quick 1)")
    ap.add_argument("--only", default="run,log,sweep,report", help="comma-separated subset of run,log,sweep,report")
    ap.add_argument("--cases", type=int, help="seed-arm cases of the run comparison (default 256; --quick 64)")
    ap.add_argument("--poses", type=int, help="poses of the sweep comparison (default 2e6; --quick 2e5)")
    args = ap.parse_args(argv)
    npairs = args.pairs or (1 if args.quick else 3)
    ncase = args.cases or (64 if args.quick else 256)
    npose = args.poses or (200_000 if args.quick else 2_000_000)
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = set(only) - set(TARGETS)
    if unknown:
        ap.error(f"--only: unknown {sorted(unknown)}; choose from {sorted(TARGETS)}")
    eq = eqcheck_cmd()
    py = [sys.executable]
    print(f"{machine()}, {time.strftime('%Y-%m-%d %H:%M')}; {npairs} interleaved pair(s) per comparison")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    lines = []
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        d = Path(tmp)
        if "run" in only or "log" in only:
            sc = seed_scenario(d, ncase, 2.0, 0.001)
            xml, npz = hand_loop_inputs(d, sc)
            run = [*eq, "run", str(sc), "--no-log"]
            if "run" in only:
                ps = pairs([*py, str(HERE / "baseline_mj_step.py"), str(xml), str(npz)], run, npairs, d)
                med, text = summary(f"run, {ncase} cases: eqcheck run vs hand mj_step loop (speed-up)", ps, "a/b", "x")
                lines.append(f"{text}\n    {verdict('run', med)}")
            if "log" in only:
                logs = d / "logs"
                ps = pairs(run, [*eq, "run", str(sc), "--log-dir", str(logs)], npairs, d,
                           before=lambda: shutil.rmtree(logs, ignore_errors=True))
                med, text = summary(f"log, {ncase} cases: default MCAP log vs --no-log (overhead)", ps, "b/a-1", "%")
                lines.append(f"{text}\n    {verdict('log', med)}")
        if "sweep" in only:
            try:
                import pinocchio  # noqa: F401
            except ImportError:
                lines.append("sweep: skipped, Pinocchio is not installed (pip install pin)")
            else:
                xml7, qfile = sweep_inputs(d, npose)
                out = d / "sweep"
                ps = pairs([*py, str(HERE / "baseline_pinocchio.py"), str(xml7), str(qfile)],
                           [*eq, "sweep", str(xml7), "--samples", str(npose), "-o", str(out)], npairs, d)
                med, text = summary(f"sweep, {npose:.3g} poses, 7 joints: eqcheck sweep vs Pinocchio loop (speed-up)",
                                    ps, "a/b", "x")
                lines.append(f"{text}\n    {verdict('sweep', med)}")
        if "report" in only:
            out = d / "report"
            ps = pairs([*eq, "run", "--no-log"], [*eq, "report", "-o", str(out)], npairs, d,
                       before=lambda: shutil.rmtree(out, ignore_errors=True))
            med, text = summary("report, shipped scenarios: eqcheck report / eqcheck run (slow-down)", ps, "b/a", "x")
            lines.append(f"{text}\n    {verdict('report', med)}")
    print("\n".join(lines))
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
