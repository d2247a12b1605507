"""Workspace sweeps, the MuJoCo side: verify the worst poses, save the headroom map.

`analysis.sweep` computes tau_eq over the swept poses and payloads (no MuJoCo).
Here the K worst of them are proven in simulation: each becomes a `CaseSpec`
whose claimed torque is the SWEEP's own tau (so the numbers in the map are what
is tested, not a recomputation), `sim.check.prepare_cases` + `run_prepared` run
them all in one `mujoco.rollout` call on every core, and a pose counts as held
when both the sweep's torque and the check's own analytic torque pass.
`save_npz` writes the map as named arrays, `plot_map` the picture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eqcheck.analysis.sweep import SweepResult
from eqcheck.models.arm import ArmModel
from eqcheck.models.scenario import DEFAULT_CHECK, CaseSpec, LoadSpec

__all__ = ["Verification", "verify", "save_npz", "cases_for"]


@dataclass(frozen=True)
class Verification:
    """One verified pose (SI): held = the sweep's torque and the analytic one both pass."""

    name: str
    pose_index: int
    payload_index: int
    q: tuple[float, ...]
    payload_mass: float
    tau_sweep: tuple[float, ...]
    tau_eq: tuple[float, ...]
    held: bool
    max_drift: float
    reasons: tuple[str, ...]
    stability: str

    def to_json(self) -> dict:
        return {
            "name": self.name, "pose_index": self.pose_index, "payload_index": self.payload_index,
            "q": list(self.q), "payload_mass": self.payload_mass, "tau_sweep": list(self.tau_sweep),
            "tau_eq": list(self.tau_eq), "passed": self.held,
            "max_drift": self.max_drift if math.isfinite(self.max_drift) else None,
            "reasons": list(self.reasons), "stability": self.stability,
        }


def _load_specs(arm: ArmModel, result: SweepResult, payload_index: int) -> tuple[LoadSpec, ...]:
    spec = result.spec
    out = [LoadSpec(arm.bodies[ld.body].name, ld.point, ld.force, ld.moment) for ld in spec.loads]
    if spec.payload is not None:
        m = float(spec.payload_masses[payload_index])
        if m != 0.0:  # its weight follows the model's gravity (`LoadSpec.force_on_arm`)
            out.append(LoadSpec(arm.bodies[spec.payload.body].name, spec.payload.point, (0.0, 0.0, 0.0),
                                (0.0, 0.0, 0.0), mass=m))
    return tuple(out)


def cases_for(result: SweepResult, arm: ArmModel, model_path, picks, *, duration: float, timestep: float,
              tolerance: float) -> list[CaseSpec]:
    """`CaseSpec` objects for the (pose, payload) pairs ``picks``, claiming the sweep's torques."""
    cases = []
    for n, (p, k) in enumerate(picks):
        cases.append(CaseSpec(
            name=f"worst{n + 1}", model_path=Path(model_path), q=tuple(float(x) for x in result.pose(p)),
            gravity=result.spec.gravity, loads=_load_specs(arm, result, k),
            tau_claimed=tuple(float(x) for x in result.torque(p, k)), duration=float(duration),
            timestep=float(timestep), tolerance=float(tolerance),
            description=f"sweep pose {p}, payload {result.payload_masses[k]:g} kg"))
    return cases


def verify(result: SweepResult, arm: ArmModel, model_path, k: int = 5, *, duration: float | None = None,
           timestep: float | None = None, tolerance: float | None = None, nthread: int | None = None,
           picks=None) -> list[Verification]:
    """Simulate the ``k`` worst poses of ``result`` (or the given (pose, payload) ``picks``)."""
    from eqcheck.sim.check import prepare_cases, run_prepared
    from eqcheck.sim.model import prepare

    duration = DEFAULT_CHECK["duration"] if duration is None else duration
    timestep = DEFAULT_CHECK["timestep"] if timestep is None else timestep
    tolerance = DEFAULT_CHECK["tolerance"] if tolerance is None else tolerance
    picks = result.worst_cases(k) if picks is None else list(picks)
    if not picks:
        return []
    model_path = Path(model_path).resolve()
    cases = cases_for(result, arm, model_path, picks, duration=duration, timestep=timestep, tolerance=tolerance)
    cm = prepare(arm, path=model_path, timestep=timestep)
    items = prepare_cases(cases, arm, cm)
    out = []
    for (p, kk), c, r in zip(picks, cases, run_prepared(items, nthread=nthread)):
        reasons = []
        for label, run in (("sweep torque", r.claimed), ("analytic torque", r.analytic)):
            if run is not None and not run.passed:
                reasons.extend(f"{label}: {x}" for x in run.verdict.reasons)
        held = r.passed and r.claimed is not None and r.claimed.passed
        out.append(Verification(c.name, int(p), int(kk), c.q, float(result.payload_masses[kk]), c.tau_claimed,
                                r.tau_eq, held, float(r.claimed.verdict.max_drift), tuple(reasons),
                                r.stability.kind))
    return out


# --------------------------------------------------------------------------------------
# the map as data and as a picture
# --------------------------------------------------------------------------------------
def save_npz(result: SweepResult, path, *, save_poses: bool = False, **extra) -> Path:
    """What a sweep reports as an .npz of named SI arrays (see the CLI help), written atomically, uncompressed.

    Always: the joints, the mode and method, the payload masses, the capacities, the worst case per joint
    (``worst_*``: its pose and payload index, q, its tau and every joint's, float64), the histograms of the worst
    payload's |tau| per pose (``hist_edges`` (nq x nbin + 1), ``hist_counts`` (nq x nbin)) with its least and
    largest value per joint (``abs_tau_min``, ``abs_tau_max``), the axes. A grid sweep: the headroom map,
    ``abs_tau_map`` and ``headroom_map`` (grid shape + (nq,), float32; the worst payload of each pose;
    headroom NaN for an unrated joint). ``save_poses``: every pose and torque as well, ``q``, ``tau``,
    ``headroom``, ``utilisation`` (float32: 7 significant digits; the worst cases above are exact).
    """
    path = Path(path)
    spec = result.spec
    worst = result.worst()
    nq = len(result.joint_names)
    hists = [result.histogram(j) for j in range(nq)]
    nbin = max((len(c) for _, c in hists), default=1)
    edges = np.full((nq, nbin + 1), np.nan)
    counts = np.zeros((nq, nbin), np.int64)
    for j, (e, c) in enumerate(hists):
        edges[j, :len(e)], counts[j, :len(c)] = e, c
    s = result.summary
    arrays = {
        "joint_names": np.array(result.joint_names),
        "joint_kinds": np.array(result.joint_kinds),
        "mode": np.array(spec.mode),
        "method": np.array(result.method),
        "payload_mass": result.payload_masses,
        "capacity": result.capacity,
        "grid_shape": np.array(spec.grid_shape if spec.mode == "grid" else (spec.npose,), np.int64),
        "worst_pose_index": np.array([w["pose_index"] for w in worst], np.int64),
        "worst_payload_index": np.array([w["payload_index"] for w in worst], np.int64),
        "worst_q": np.array([w["q"] for w in worst]).reshape(len(worst), -1),
        "worst_tau": np.array([w["tau"] for w in worst]),
        "worst_tau_all": np.array([w["tau_all"] for w in worst]).reshape(len(worst), -1),
        "hist_edges": edges,
        "hist_counts": counts,
        "abs_tau_min": np.where(np.isfinite(s.lo), s.lo, np.nan),
        "abs_tau_max": np.where(np.isfinite(s.hi), s.hi, np.nan),
        "seed": np.array(spec.seed),
    }
    if spec.mode == "grid":
        m = np.asarray(result.pose_map(), np.float32).reshape(tuple(spec.grid_shape) + (nq,))
        arrays["abs_tau_map"] = m
        arrays["headroom_map"] = np.asarray(result.capacity, np.float32) - m
    if save_poses:
        if result.tau is None:
            raise ValueError("save_poses: the sweep kept no per-pose torques (sweep(..., keep_poses=True))")
        arrays["q"] = np.asarray(result.q, np.float32)
        arrays["tau"] = np.asarray(result.tau, np.float32)
        arrays["headroom"] = np.asarray(result.headroom, np.float32)
        arrays["utilisation"] = np.asarray(result.utilisation, np.float32)
    for a in spec.axes:
        arrays[f"axis_{a.joint}"] = a.values() if spec.mode == "grid" else np.array([a.start, a.stop])
    arrays.update(extra)
    from eqcheck.models.outfile import atomic_output

    out = atomic_output(path, "wb")
    with out as f:
        np.savez(f, **arrays)
    return out.path
