"""Overhead of MCAP logging against the check itself, measured in the same process.

    python3 benchmarks/bench_logging.py [SCENARIO ...] [--repeat N] [--duration S] [--decimate auto 1 10 ...]

Default scenario: the shipped seed report (`models/scenarios/seed_report.toml`),
or the log-test fixture when it is not there. For each scenario it times
`check_scenario` (MuJoCo rollout of every case and its claimed torques) and
`write_log` at several decimations, interleaved (check, log, check, log, ...) so
that both see the same load on the machine, and prints the best logging time as a
share of the best check time of the same configuration. Target: < 20 % at the
default (``--log-every auto``, `sim.mcap_log.AUTO_FRAMES` frames per run); see
README "Logs and Foxglove" for the figures measured.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from eqcheck.models.scenario import load_scenario  # noqa: E402
from eqcheck.sim.check import check_scenario  # noqa: E402
import eqcheck.sim.mcap_log.steps as mcap_log  # noqa: E402  (AUTO_FRAMES lives there)
from eqcheck.sim.mcap_log import AUTO, AUTO_FRAMES, write_log
from eqcheck.sim.mcap_log.write import CHUNK_SIZE  # noqa: E402

SEED = ROOT / "models" / "scenarios" / "seed_report.toml"
FALLBACK = ROOT / "tests" / "fixtures_logs" / "scenario.toml"
TARGET = 0.20


def _decimate(text: str):
    return AUTO if text == AUTO else int(text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="*", help="scenario files (default: the seed report)")
    ap.add_argument("--repeat", type=int, default=5, help="best of N (default 5)")
    ap.add_argument("--duration", type=float, help="override every case's duration, s")
    ap.add_argument("--decimate", type=_decimate, nargs="+", default=[AUTO, 1, 2, 5, 10, 20, 50, 100],
                    help="decimations to time ('auto' or N; default auto 1 2 5 10 20 50 100)")
    ap.add_argument("--frames", type=int, nargs="*", default=[],
                    help="also time 'auto' with these frames per run instead of AUTO_FRAMES (to choose it)")
    ap.add_argument("--no-variants", action="store_true",
                    help="skip the extra rows (claimed runs not logged, other chunk sizes)")
    args = ap.parse_args(argv)
    paths = [Path(p) for p in args.scenario] or [SEED if SEED.is_file() else FALLBACK]
    overrides = {"duration": args.duration} if args.duration else None
    from mcap.reader import make_reader

    for path in paths:
        sc = load_scenario(path, overrides=overrides)
        results = check_scenario(sc)  # warm up (imports, thread pool)
        runs = sum(1 + (r.claimed is not None) for r in results)
        steps = sum(len(r.analytic.time) + (len(r.claimed.time) if r.claimed is not None else 0) for r in results)
        print(f"\n{path.name}: {len(results)} cases, {runs} runs, {steps} simulated states; "
              f"best of {args.repeat}, check and log interleaved")
        print(f"{'decimate':>9} {'claimed':>7} {'chunk':>6} {'messages':>9} {'file KiB':>9} {'check ms':>9} "
              f"{'log ms':>8} {'overhead':>9}")
        configs = [(d, True, CHUNK_SIZE, AUTO_FRAMES) for d in args.decimate]
        configs += [(AUTO, True, CHUNK_SIZE, n) for n in args.frames]
        if not args.no_variants:
            configs += [(1, False, CHUNK_SIZE, AUTO_FRAMES), (1, True, 256 * 1024, AUTO_FRAMES),
                        (AUTO, True, 256 * 1024, AUTO_FRAMES)]
        with tempfile.TemporaryDirectory() as tmp:
            for k, (dec, claimed, chunk, frames) in enumerate(configs):
                mcap_log.AUTO_FRAMES = frames
                t_check = t_log = float("inf")
                p = None
                for _ in range(args.repeat):
                    t = time.perf_counter()
                    results = check_scenario(sc)
                    t_check = min(t_check, time.perf_counter() - t)
                    t = time.perf_counter()
                    p = write_log(results, scenario=sc, log_dir=Path(tmp) / f"{k}", decimate=dec, claimed=claimed,
                                  chunk_size=chunk)
                    t_log = min(t_log, time.perf_counter() - t)
                with open(p, "rb") as f:
                    nmsg = make_reader(f).get_summary().statistics.message_count
                mcap_log.AUTO_FRAMES = AUTO_FRAMES
                ratio = t_log / t_check
                mark = ""
                label = f"auto({frames})" if dec == AUTO and frames != AUTO_FRAMES else str(dec)
                if dec == AUTO and claimed and chunk == CHUNK_SIZE and frames == AUTO_FRAMES:
                    mark = f"  <- default ({AUTO_FRAMES} frames/run): target < {TARGET:.0%} " + (
                        "met" if ratio < TARGET else "NOT met")
                print(f"{label:>9} {'yes' if claimed else 'no':>7} {chunk // 1024:>5}K {nmsg:>9} "
                      f"{p.stat().st_size / 1024:>9.0f} {t_check * 1e3:>9.1f} {t_log * 1e3:>8.1f} "
                      f"{100 * ratio:>8.0f}%{mark}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
