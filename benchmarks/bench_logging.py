"""Overhead of MCAP logging against the check itself, measured in the same process.

    python3 benchmarks/bench_logging.py [SCENARIO ...] [--repeat N] [--duration S]

Default scenarios: the shipped seed-report scenarios (`sim.check.default_scenarios`),
or the log-test fixture when none is shipped. For each scenario it times
`check_scenario` (MuJoCo rollout of every case and its claimed torques) and
`write_log` at several decimations (best of N each, same run), and prints the
logging time as a share of the check time. Target: < 20 % at the default
(decimate = 1); see README "Logs and Foxglove" for the figures measured.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from models.scenario import load_scenario  # noqa: E402
from sim.check import check_scenario, default_scenarios  # noqa: E402
from sim.mcap_log import CHUNK_SIZE, write_log  # noqa: E402

FALLBACK = ROOT / "tests" / "fixtures_logs" / "scenario.toml"


def best(fn, repeat: int) -> tuple[float, object]:
    out = None
    t_best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        t_best = min(t_best, time.perf_counter() - t)
    return t_best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="*", help="scenario files (default: the seed-report scenarios)")
    ap.add_argument("--repeat", type=int, default=5, help="best of N (default 5)")
    ap.add_argument("--duration", type=float, help="override every case's duration, s")
    ap.add_argument("--decimate", type=int, nargs="+", default=[1, 2, 5, 10, 20, 50, 100])
    args = ap.parse_args(argv)
    paths = [Path(p) for p in args.scenario] or default_scenarios()
    if not paths:
        paths = [FALLBACK]
        print(f"(no shipped seed scenario found: using {FALLBACK.relative_to(ROOT)}, duration "
              f"{args.duration or 2.0} s)")
        args.duration = args.duration or 2.0
    overrides = {"duration": args.duration} if args.duration else None
    for path in paths:
        sc = load_scenario(path, overrides=overrides)
        check_scenario(sc)  # warm up (imports, thread pool)
        t_check, results = best(lambda: check_scenario(sc), args.repeat)
        runs = sum(1 + (r.claimed is not None) for r in results)
        steps = sum(len(r.analytic.time) + (len(r.claimed.time) if r.claimed is not None else 0) for r in results)
        print(f"\n{path.name}: {len(results)} cases, {runs} runs, {steps} simulated states; "
              f"check_scenario {t_check * 1e3:.1f} ms (best of {args.repeat})")
        print(f"{'decimate':>8} {'claimed':>7} {'chunk':>6} {'messages':>9} {'file KiB':>9} {'log ms':>8} "
              f"{'overhead':>9}")
        with tempfile.TemporaryDirectory() as tmp:
            configs = [(d, True, CHUNK_SIZE) for d in args.decimate]
            configs += [(1, False, CHUNK_SIZE), (1, True, 256 * 1024), (1, True, 1024 * 1024)]
            for k, (dec, claimed, chunk) in enumerate(configs):
                def log():
                    return write_log(results, scenario=sc, log_dir=Path(tmp) / f"{k}", decimate=dec,
                                     claimed=claimed, chunk_size=chunk)
                t_log, p = best(log, args.repeat)
                from mcap.reader import make_reader

                with open(p, "rb") as f:
                    nmsg = make_reader(f).get_summary().statistics.message_count
                print(f"{dec:>8} {'yes' if claimed else 'no':>7} {chunk // 1024:>5}K {nmsg:>9} "
                      f"{p.stat().st_size / 1024:>9.0f} {t_log * 1e3:>8.1f} {100 * t_log / t_check:>8.0f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
