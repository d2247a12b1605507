"""Plain-text tables of check results, in the scenario's units: every figure carries its unit.

Joint values are shown in the scenario's units (q and drift: its angle unit for revolute
joints, its length unit for prismatic ones; torques N*<length unit> and N); the tolerance,
which scenario files give in rad or m, is converted the same way and its SI value shown beside
it. Numbers are formatted by `eqcheck.report.format`, the words of findings come from
`eqcheck.report.words`.
"""

from __future__ import annotations

import numpy as np

from eqcheck.analysis.singularity import analyse
from eqcheck.models.arm import PRISMATIC, REVOLUTE
from eqcheck.models.scenario import Scenario

from . import words
from .format import com_text, fg, fquantity, joint_units, reasons_in_units, residual_in_units

__all__ = ["case_table", "torque_table", "singularity_flags", "display_q", "display_tau", "q_units", "tau_units",
           "horizon_peaks"]


def display_q(sc: Scenario, arm, q) -> list[float]:
    """q (or a drift) in the scenario's units (angle unit for revolute, length unit for prismatic)."""
    return [x / (sc.length if j.kind == PRISMATIC else sc.angle) for j, x in zip(arm.joints, q)]


def display_tau(sc: Scenario, arm, tau) -> list[float]:
    """Joint efforts in the scenario's units: N*<length> for revolute joints, N for prismatic."""
    return [x / (1.0 if j.kind == PRISMATIC else sc.length) for j, x in zip(arm.joints, tau)]


def tau_units(sc: Scenario, arm) -> list[str]:
    return joint_units([j.kind for j in arm.joints], f"N*{sc.length_unit}", "N")


def q_units(sc: Scenario, arm) -> list[str]:
    return joint_units([j.kind for j in arm.joints], sc.angle_unit, sc.length_unit)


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


# --------------------------------------------------------------------------------------
# figures with their units
# --------------------------------------------------------------------------------------
def _kinds(arm) -> list[str]:
    """The joint kinds present, revolute first."""
    present = {j.kind for j in arm.joints}
    return [k for k in (REVOLUTE, PRISMATIC) if k in present]


def _unit(sc: Scenario, kind: str) -> tuple[float, str]:
    return (sc.length, sc.length_unit) if kind == PRISMATIC else (sc.angle, sc.angle_unit)


def drift_text(sc: Scenario, arm, run) -> str:
    """The largest |q(t) - q0| of a run within its judged horizon, per joint kind, with the joint where it is:
    '1.2e-07 deg (joint2)', or '3e-08 deg (joint2), 1e-09 mm (joint1)' for a mixed arm."""
    per_joint = horizon_peaks(run, arm.nq)
    parts = []
    for kind in _kinds(arm):
        idx = [i for i, j in enumerate(arm.joints) if j.kind == kind]
        i = max(idx, key=lambda k: per_joint[k])
        scale, unit = _unit(sc, kind)
        where = f" ({arm.joints[i].name})" if per_joint[i] > 0 else ""
        parts.append(f"{fg(per_joint[i] / scale, 3)} {unit}{where}")
    return ", ".join(parts)


def horizon_peaks(run, nq: int) -> np.ndarray:
    """Per joint (nq,), the largest |q(t) - q0| of a run up to its judged horizon (the states at times up to
    ``verdict.horizon``), inf where a state there is not finite; zeros without states.

    Joint by joint over the window's steps (a column's maximum: NaN propagates, then every non-finite
    peak is inf), which is the maximum of the window with each non-finite entry made inf, without
    copying the window.
    """
    time, drift = np.asarray(run.time), np.asarray(run.drift, float)
    if not len(time) or not drift.size:
        return np.zeros(nq)
    within = time <= run.verdict.horizon + 1e-12
    if not within.any():
        return np.zeros(nq)
    out = np.array([np.max(np.abs(drift[:, j]), where=within, initial=-np.inf) for j in range(nq)], float)
    out[~np.isfinite(out)] = np.inf
    return out


def tolerance_text(sc: Scenario, arm, tolerance: float) -> str:
    """The tolerance (rad for revolute joints, m for prismatic) in the scenario's units, with the SI value when
    that differs: '5.73e-05 deg = 1e-06 rad', '5.73e-05 deg, 0.001 mm = 1e-06 rad, m'."""
    kinds = _kinds(arm)
    shown = ", ".join(f"{fg(tolerance / _unit(sc, k)[0], 3)} {_unit(sc, k)[1]}" for k in kinds)
    si = ", ".join("m" if k == PRISMATIC else "rad" for k in kinds)
    if all(_unit(sc, k)[1] == ("m" if k == PRISMATIC else "rad") for k in kinds):
        return shown
    return f"{shown} = {fg(tolerance, 3)} {si}"


def reason_text(sc: Scenario, arm, run, reason: str, tolerance: float) -> str:
    """A verdict reason with its figures in the scenario's units (saturation, a joint the horizon cannot resolve,
    drift beyond the tolerance); other reasons carry no joint figure and are shown as they are."""
    unresolved = getattr(run.verdict, "unresolved", None)
    if reason in run.saturated or (unresolved is not None and reason == unresolved.text()):
        return reasons_in_units(run, [reason], length=sc.length, length_unit=sc.length_unit)[0]
    if reason.startswith("drift ") and " exceeds tolerance " in reason:
        return f"drift {drift_text(sc, arm, run)} exceeds the tolerance {tolerance_text(sc, arm, tolerance)}"
    return reason


def load_lines(sc: Scenario, r) -> list[str]:
    """One line per load: what it is (a force and couple, or a payload and its weight), where, in the units."""
    out = []
    L, lu = sc.length, sc.length_unit
    for spec, ld in zip(r.case.loads, r.loads):
        where = (f"at {com_text(r.arm, spec.body)}" if spec.point is None else
                 f"at {fquantity([x / L for x in spec.point], lu)} (its frame)")
        if spec.kind == "payload":
            weight = "no weight (gravity off)" if not any(ld.force) else f"weight {fquantity(ld.force, 'N', 4)}"
            out.append(f"payload {fg(spec.mass, 6)} kg on {spec.body} {where}: {weight}")
        else:
            text = f"force {fquantity(ld.force, 'N', 6)}"
            if any(ld.moment):
                text += f", couple {fquantity([x / L for x in ld.moment], f'N*{lu}', 6)}"
            out.append(f"load on {spec.body} {where}: {text}")
    return out


def notes_lines(r) -> tuple[str | None, list[str]]:
    """The 'switched off for the check' summary (None when nothing was) and the other notes."""
    off = [label for label, _ in r.switched_off]
    covered = {note for _, note in r.switched_off}
    rest = [n for n in r.notes if n not in covered]
    return ("switched off for the check: " + ", ".join(off) if off else None), rest


def _rel(r) -> float:
    """How far the recursive method is from tau_eq, relative to the torque scale (`analysis.roundoff`)."""
    return r.recursive_difference


def _display_norm(sc: Scenario, arm, value: float) -> tuple[float, str]:
    """A norm of an SI torque vector in the table's torque unit (N*<length> when any joint is revolute)."""
    if any(j.kind != PRISMATIC for j in arm.joints):
        return value / sc.length, f"N*{sc.length_unit}"
    return value, "N"


# --------------------------------------------------------------------------------------
# the tables
# --------------------------------------------------------------------------------------
def _header(sc: Scenario, what: str) -> str:
    return f"{sc.title}  ({what})"


def _case_head(sc: Scenario, r, arm) -> list[str]:
    """The lines every case block starts with after its title: what was switched off, notes, loads."""
    lines = []
    off, rest = notes_lines(r)
    if off:
        lines.append(f"  {off}")
    for text in load_lines(sc, r):
        lines.append(f"  {text}")
    for note in rest:
        lines.append(f"  note         {note}")
    return lines


def case_table(sc: Scenario, results) -> str:
    """The `run` table: one block per case, every figure with its unit."""
    lines = [_header(sc, f"q and drift in {sc.angle_unit} / {sc.length_unit}, torques in N*{sc.length_unit} / N")]
    for r in results:
        arm = r.arm
        v = r.analytic.verdict
        tu = tau_units(sc, arm)
        lines.append("")
        lines.append(f"{words.verdict(v.verdict)}  {r.case.name}   q = {fquantity(display_q(sc, arm, r.case.q), q_units(sc, arm))}"
                     f"   {r.stability.kind}")
        lines += _case_head(sc, r, arm)
        lines.append(f"  tau_eq       {fquantity(display_tau(sc, arm, r.tau_eq), tu)}"
                     f"   (recursive agrees to {fg(_rel(r), 2)} rel., MuJoCo inverse dynamics to "
                     f"{fg(r.mujoco_difference, 2)} rel., relative to the torque scale or round-off floor)")
        worst, wu = _display_norm(sc, arm, v.resolution_worst)
        lines.append(f"  drift        max {drift_text(sc, arm, r.analytic)} (tolerance "
                     f"{tolerance_text(sc, arm, r.case.tolerance)}) over {fg(v.horizon, 4)} s; resolution "
                     f"{fquantity(display_tau(sc, arm, v.resolution), tu, 2)}, worst direction {fg(worst, 2)} {wu}")
        lines.append(f"  residual     {fquantity(display_tau(sc, arm, v.residual), tu, 2)} at t = 0: "
                     f"{residual_in_units(v, arm, length=sc.length, length_unit=sc.length_unit)}")
        if v.horizon < r.case.duration - 1e-12:
            lines.append(f"               {v.method}")
        for reason in v.reasons:
            lines.append(f"  reason       {reason_text(sc, arm, r.analytic, reason, r.case.tolerance)}")
        for advice in v.advice:
            lines.append(f"  to decide    {advice}")
        for warning in v.warnings:
            lines.append(f"  warning      {warning}")
        if r.claimed is not None:
            c = r.claimed.verdict
            err = [a - b for a, b in zip(r.claimed.tau, r.tau_eq)]
            lines.append(f"  claimed      {fquantity(display_tau(sc, arm, r.claimed.tau), tu)} "
                         f"{words.claim_in_mujoco(c.verdict)}: off by {fquantity(display_tau(sc, arm, err), tu, 4)}; "
                         f"max drift {drift_text(sc, arm, r.claimed)}; residual "
                         f"{fquantity(display_tau(sc, arm, c.residual), tu, 3)}")
            for reason in c.reasons:
                if reason.startswith("saturated"):
                    lines.append(f"               {reason_text(sc, arm, r.claimed, reason, r.case.tolerance)}")
        if r.log:
            lines.append(f"  log          {r.log}")
    lines.append("")
    claimed = [r for r in results if r.claimed is not None]
    undecided = sum(r.analytic.verdict.verdict == "undecided" for r in results)
    lines.append(words.tally([r.passed for r in results], [r.claimed.passed for r in claimed])
                 + (f" ({undecided} undecided)" if undecided else ""))
    return "\n".join(lines)


def torque_table(sc: Scenario, results) -> str:
    """The `torques` table: both methods, MuJoCo, singularity flags, joint reactions."""
    lines = [_header(sc, f"q in {sc.angle_unit} / {sc.length_unit}, torques in N*{sc.length_unit} / N, "
                         f"reaction forces N, moments N*{sc.length_unit}")]
    for r in results:
        arm = r.arm
        tu = tau_units(sc, arm)
        lines.append("")
        lines.append(f"{r.case.name}   q = {fquantity(display_q(sc, arm, r.case.q), q_units(sc, arm))}   "
                     f"{r.stability.kind}")
        lines += _case_head(sc, r, arm)
        lines.append(f"  tau_eq (Jacobian)   {fquantity(display_tau(sc, arm, r.tau_eq), tu)}")
        lines.append(f"  tau_eq (recursive)  {fquantity(display_tau(sc, arm, r.tau_recursive), tu)}")
        lines.append(f"  MuJoCo inverse      {fquantity(display_tau(sc, arm, r.tau_mujoco), tu)}"
                     f"   (differs by {fg(r.mujoco_difference, 2)} rel., the recursive method by "
                     f"{fg(_rel(r), 2)} rel., relative to the torque scale or round-off floor)")
        if r.case.tau_claimed is not None:
            lines.append(f"  claimed             {fquantity(display_tau(sc, arm, r.case.tau_claimed), tu)}")
        for s in singularity_flags(r):
            lines.append(f"  at {s['body']}: {s['flag']}")
        for name, rw in zip(r.joints, r.reactions):
            lines.append(f"  reaction at {name}: force {fquantity(rw[:3], 'N', 4)}, moment "
                         f"{fquantity(np.asarray(rw[3:]) / sc.length, f'N*{sc.length_unit}', 4)}")
    return "\n".join(lines)
