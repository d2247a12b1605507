"""Arms shared by the benchmarks: the seed arm, a 7-joint spatial chain, serial chains of any length."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from eqcheck.models.arm import ArmModel, Body, Joint, Motor  # noqa: E402
from eqcheck.models.mjcf import load_arm  # noqa: E402


def seed_scenario(d: Path, ncase: int, duration: float, timestep: float, *, name: str = "seed256") -> Path:
    """``d/<name>.toml``: ``ncase`` seed-arm cases at random poses within the limits (seed 1), a tip load on
    link2, ``duration`` s at ``timestep`` s, tolerance 1e-6 rad (mm and deg in the file)."""
    rng = np.random.default_rng(1)
    lines = [f'model = "{REPO / "models" / "seed_arm_rr.toml"}"', "[units]", 'length = "mm"', 'angle = "deg"',
             "[check]", f"duration = {duration}", f"timestep = {timestep}", "tolerance = 1e-6"]
    for k in range(ncase):
        q1, q2 = rng.uniform(0, 180), rng.uniform(-90, 90)
        lines += ["[[case]]", f'name = "c{k}"', f"q = [{q1:.6f}, {q2:.6f}]", "[[case.load]]", 'body = "link2"',
                  "point = [1000, 0, 0]", "force = [0.2, -1.0, 0]"]
    p = d / f"{name}.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def seed_arm() -> ArmModel:
    return load_arm(REPO / "models" / "seed_arm_rr.toml")


def chain(nq: int, *, name: str | None = None) -> ArmModel:
    """A spatial serial chain of ``nq`` revolute joints: axes cycling z, y, x, y, z, ...
    (a skew one every 7th), 0.12 m links hanging down (-z) with offset centres of mass, limits
    +-170 deg, gravity -z, a rated motor per joint. q = 0 is the stable hanging pose."""
    cycle = [(0, 0, 1), (0, 1, 0), (1, 0, 0), (0, 1, 0)]
    bodies = []
    for i in range(nq):
        axis = (0.6, 0.0, 0.8) if i % 7 == 6 else cycle[i % 4]
        m = 2.0 * 0.93 ** i
        inertia = ((m * 2e-2, 0.0, 0.0), (0.0, m * 2e-2, 0.0), (0.0, 0.0, m * 1e-2))
        bodies.append(Body(
            name=f"link{i + 1}", parent=i - 1, pos=(0.0, 0.0, -0.12 if i else -0.05),
            quat=(1.0, 0.0, 0.0, 0.0) if i % 3 else (np.cos(0.15), 0.0, 0.0, np.sin(0.15)),
            mass=m, com=(0.02, 0.01, -0.06), inertia=inertia,
            joints=(Joint(f"q{i + 1}", "revolute", axis, range=(-2.967, 2.967)),)))
    motors = tuple(Motor(f"m{i + 1}", f"q{i + 1}", gear=100.0, rating=2.0) for i in range(nq))
    return ArmModel(name or f"chain-{nq}", tuple(bodies), motors, gravity=(0.0, 0.0, -9.81), source=f"chain({nq})")


def machine() -> str:
    import platform
    import subprocess

    try:
        model = next(line.split(":", 1)[1].strip() for line in subprocess.run(
            ["lscpu"], capture_output=True, text=True).stdout.splitlines() if line.startswith("Model name"))
    except Exception:  # noqa: BLE001 - informational only
        model = platform.processor() or "?"
    return f"{model}, {os.cpu_count()} cpus, python {platform.python_version()}, numpy {np.__version__}"


def best_of(fn, repeat: int = 3) -> float:
    import time

    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best
