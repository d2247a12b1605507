"""Plain-text tables of check results, in the scenario's units."""

from __future__ import annotations

import numpy as np

from eqcheck.analysis.singularity import analyse
from eqcheck.models.arm import PRISMATIC
from eqcheck.models.scenario import Scenario

from . import words


def _fmt(x: float, digits: int = 6) -> str:
    if x is None or not np.isfinite(x):
        return "inf" if x is not None and np.isposinf(x) else "n/a"
    return f"{x:.{digits}g}"


def _vec(values, digits: int = 6) -> str:
    return "[" + ", ".join(_fmt(v, digits) for v in values) + "]"


def display_q(sc: Scenario, arm, q) -> list[float]:
    """q in the scenario's units (angle unit for revolute, length unit for prismatic)."""
    return [x / (sc.length if j.kind == PRISMATIC else sc.angle) for j, x in zip(arm.joints, q)]


def display_tau(sc: Scenario, arm, tau) -> list[float]:
    """Joint efforts in the scenario's units: N*<length> for revolute joints, N for prismatic."""
    return [x / (1.0 if j.kind == PRISMATIC else sc.length) for j, x in zip(arm.joints, tau)]


def tau_units(sc: Scenario, arm) -> str:
    return "[" + ", ".join("N" if j.kind == PRISMATIC else f"N*{sc.length_unit}" for j in arm.joints) + "]"


def q_units(sc: Scenario, arm) -> str:
    return "[" + ", ".join(sc.length_unit if j.kind == PRISMATIC else sc.angle_unit for j in arm.joints) + "]"


def singularity_flags(r) -> list[dict]:
    """Singularity analysis at every load point (or at the last body's centre of mass)."""
    points = [(ld.body, ld.point) for ld in r.loads]
    if not points:
        last = len(r.arm.bodies) - 1
        points = [(last, r.arm.bodies[last].com)]
    out = []
    for body, point in points:
        rep = analyse(r.arm, np.asarray(r.case.q), body=body, point=point)
        out.append({"body": r.arm.bodies[body].name, "point": list(map(float, point)), "rank": rep.rank,
                    "condition_number": rep.condition_number if np.isfinite(rep.condition_number) else None,
                    "singular": rep.singular, "flag": rep.flag,
                    "reciprocal_wrenches": [list(map(float, c)) for c in rep.reciprocal_wrenches.T]})
    return out


def case_table(sc: Scenario, results) -> str:
    """The `run` table: one block per case."""
    lines = [f"{sc.title}  (q in {sc.angle_unit}/{sc.length_unit}, torques in N*{sc.length_unit} / N)"]
    npass = sum(r.passed for r in results)
    for r in results:
        arm = r.arm
        v = r.analytic.verdict
        verdict = words.verdict(r.passed)
        lines.append("")
        lines.append(f"{verdict}  {r.case.name}   q = {_vec(display_q(sc, arm, r.case.q))} {q_units(sc, arm)}"
                     f"   {r.stability.kind}")
        lines.append(f"  tau_eq       {_vec(display_tau(sc, arm, r.tau_eq))} {tau_units(sc, arm)}"
                     f"   (recursive agrees to {_rel(r.tau_eq, r.tau_recursive):.1e};"
                     f" MuJoCo inverse dynamics differs by {r.mujoco_difference:.1e} rel.)")
        lines.append(f"  drift        max {_fmt(v.max_drift, 3)} (tolerance {_fmt(r.case.tolerance, 3)}) over "
                     f"{_fmt(v.horizon, 4)} s; resolution {_vec(display_tau(sc, arm, v.resolution), 2)}")
        if v.horizon < r.case.duration - 1e-12:
            lines.append(f"               {v.method}")
        for reason in v.reasons:
            lines.append(f"  reason       {reason}")
        if r.claimed is not None:
            c = r.claimed.verdict
            err = [a - b for a, b in zip(r.claimed.tau, r.tau_eq)]
            ok = words.claim_in_mujoco(c.passed)
            lines.append(f"  claimed      {_vec(display_tau(sc, arm, r.claimed.tau))} {ok}: off by "
                         f"{_vec(display_tau(sc, arm, err), 4)}; max drift {_fmt(c.max_drift, 3)}")
        elif r.case.tau_claimed is None:
            pass
        if r.log:
            lines.append(f"  log          {r.log}")
    lines.append("")
    claimed = [r for r in results if r.claimed is not None]
    lines.append(words.tally([r.passed for r in results], [r.claimed.passed for r in claimed]))
    return "\n".join(lines)


def torque_table(sc: Scenario, results) -> str:
    """The `torques` table: both methods, MuJoCo, singularity flags, joint reactions."""
    lines = [f"{sc.title}  (torques in N*{sc.length_unit} / N, reaction forces N, moments N*{sc.length_unit})"]
    for r in results:
        arm = r.arm
        lines.append("")
        lines.append(f"{r.case.name}   q = {_vec(display_q(sc, arm, r.case.q))} {q_units(sc, arm)}   "
                     f"{r.stability.kind}")
        lines.append(f"  tau_eq (Jacobian)   {_vec(display_tau(sc, arm, r.tau_eq))}")
        lines.append(f"  tau_eq (recursive)  {_vec(display_tau(sc, arm, r.tau_recursive))}")
        lines.append(f"  MuJoCo inverse      {_vec(display_tau(sc, arm, r.tau_mujoco))}"
                     f"   (difference {r.mujoco_difference:.1e} rel.)")
        if r.case.tau_claimed is not None:
            lines.append(f"  claimed             {_vec(display_tau(sc, arm, r.case.tau_claimed))}")
        for s in singularity_flags(r):
            lines.append(f"  at {s['body']}: {s['flag']}")
        for name, rw in zip(r.joints, r.reactions):
            lines.append(f"  reaction at {name}: force {_vec(rw[:3], 4)} N, moment "
                         f"{_vec(np.asarray(rw[3:]) / sc.length, 4)} N*{sc.length_unit}")
    return "\n".join(lines)


def _rel(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300)) if a.size else 0.0
