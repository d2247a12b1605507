"""The equilibrium check: hold the arm with constant actuator input and watch it not move.

For every case: the analytic ``tau_eq`` (both methods, `analysis.statics`) is
cross-checked with MuJoCo's inverse dynamics, applied as constant control
(through each actuator's gear and gain), the loads go into ``xfrc_applied`` at
the bodies' centres of mass, and MuJoCo integrates headless. Many cases run in
one `mujoco.rollout` call on every core; ``simulate_steps`` is the plain
``mj_step`` loop it must agree with.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from analysis.kinematics import forward_kinematics, topology
from analysis.statics import tau_eq_jacobian, tau_eq_recursive
from analysis.wrench import Load, resolve_load
from models.arm import ArmModel
from models.scenario import CaseSpec, Scenario
from sim.model import CheckModel, prepare
from sim.verdict import Response, Stability, Verdict, judge, linear_response
from sim.wrenches import generalized_load, xfrc_applied

CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)
STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
MUJOCO_AGREEMENT = 1e-9  # relative: analytic vs MuJoCo inverse dynamics


@dataclass(frozen=True, eq=False)
class Run:
    """One simulated trajectory under constant joint efforts ``tau``.

    Arrays: ``time`` (nt,) s with nt = nstep + 1 (the initial state first);
    ``q``, ``qdot``, ``effort``, ``drift`` (nt x nq) in rad|m, rad/s|m/s,
    N m|N (actuator effort at the joint), rad|m.
    """

    label: str
    tau: tuple[float, ...]
    ctrl: tuple[float, ...]
    time: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    effort: np.ndarray
    drift: np.ndarray
    verdict: Verdict
    saturated: tuple[str, ...] = ()

    @property
    def passed(self) -> bool:
        return self.verdict.passed


@dataclass(frozen=True, eq=False)
class CaseResult:
    """Everything known about one case; ``to_json`` gives the CLI's SI record."""

    case: CaseSpec
    arm: ArmModel
    loads: tuple[Load, ...]
    tau_eq: tuple[float, ...]
    tau_recursive: tuple[float, ...]
    tau_mujoco: tuple[float, ...]
    mujoco_difference: float  # max |tau_eq - tau_mujoco| / torque scale
    tau_scale: tuple[float, ...]
    M: np.ndarray  # (nq x nq) joint-space inertia at q0 (MuJoCo)
    K: np.ndarray  # (nq x nq) d tau_eq / dq at q0 (analytic, central differences), loads following their points
    K_simulated: np.ndarray  # (nq x nq) the same for the loads as MuJoCo gets them (see `simulated_loads`)
    load_xfrc: np.ndarray  # (nload x 6) each load's xfrc_applied row [force; torque at xipos], world axes
    integrator: str
    stability: Stability
    analytic: Run | None
    claimed: Run | None
    notes: tuple[str, ...] = ()
    log: str | None = None
    reactions: np.ndarray | None = None  # (nq x 6): [force N; moment N m about the joint anchor], world axes

    @property
    def passed(self) -> bool:
        return self.analytic is not None and self.analytic.passed

    def with_log(self, log: str) -> "CaseResult":
        return dataclasses.replace(self, log=log)

    @property
    def joints(self) -> tuple[str, ...]:
        return self.arm.joint_names

    def to_json(self, *, simulation: bool = True) -> dict:
        d = {
            "name": self.case.name,
            "model": str(self.case.model_path),
            "joints": list(self.joints),
            "joint_types": [j.kind for j in self.arm.joints],
            "q": list(self.case.q),
            "gravity": self.case.gravity,
            "loads": [
                {"body": self.arm.bodies[ld.body].name, "point": list(ld.point), "force": list(ld.force),
                 "moment": list(ld.moment)} for ld in self.loads
            ],
            "tau_eq": list(self.tau_eq),
            "tau_recursive": list(self.tau_recursive),
            "tau_mujoco": list(self.tau_mujoco),
            "mujoco_difference": self.mujoco_difference,
            "stability": {"kind": self.stability.kind, "growth_rate": self.stability.growth_rate},
            "notes": list(self.notes),
        }
        if not simulation or self.analytic is None:
            return json_safe(d)
        v = self.analytic.verdict
        d.update({
            "max_drift": _finite(v.max_drift),
            "max_drift_full_run": _finite(v.max_drift_full),
            "final_drift": list(v.final_drift),
            "tolerance": self.case.tolerance,
            "duration": self.case.duration,
            "timestep": self.case.timestep,
            "horizon": v.horizon,
            "horizon_method": v.method,
            "resolution": [_finite(x) for x in v.resolution],
            "implied_torque_error": [_finite(x) for x in v.implied_error],
            "passed": self.passed,
            "reasons": list(v.reasons),
            "log": self.log,
            "claimed": None,
        })
        if self.claimed is not None:
            c = self.claimed.verdict
            d["claimed"] = {
                "tau": list(self.claimed.tau),
                "error": [a - b for a, b in zip(self.claimed.tau, self.tau_eq)],
                "max_drift": _finite(c.max_drift),
                "passed": c.passed,
                "reasons": list(c.reasons),
            }
        return json_safe(d)


def _finite(x: float):
    """JSON has no NaN or Infinity: None stands for 'not finite'."""
    return float(x) if np.isfinite(x) else None


def json_safe(obj):
    """``obj`` with every non-finite float replaced by None (JSON has no NaN or Infinity)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return _finite(obj)
    return obj


@dataclass
class _Prepared:
    case: CaseSpec
    arm: ArmModel
    cm: CheckModel
    model: mujoco.MjModel
    loads: tuple[Load, ...]
    tau_eq: np.ndarray
    tau_rec: np.ndarray
    reactions: np.ndarray | None
    tau_mujoco: np.ndarray
    tau_scale: np.ndarray
    M: np.ndarray
    K: np.ndarray
    K_sim: np.ndarray
    xfrc: np.ndarray
    load_xfrc: np.ndarray
    notes: list[str] = field(default_factory=list)


def resolve_loads(arm: ArmModel, case: CaseSpec) -> tuple[Load, ...]:
    return tuple(resolve_load(arm, body_or_part=s.body, point=s.point, force=s.force, moment=s.moment)
                 for s in case.loads)


def torque_scale(arm: ArmModel, q: np.ndarray, loads: tuple[Load, ...], *, gravity: bool) -> np.ndarray:
    """Per joint, sum_k |J_kj| |W_k| over every term of every wrench's contribution (N m or N).

    The round-off of an independently computed torque is a few eps of this sum of
    magnitudes, not of the total, which may cancel to zero (a force through a
    joint axis, a balanced pose). One forward-kinematics pass, vectorised over terms.
    """
    if arm.nq == 0:
        return np.zeros(0)
    kin = forward_kinematics(arm, q)
    topo = topology(arm)
    g = np.asarray(arm.gravity)
    bodies = [ld.body for ld in loads]
    points = [kin.point(ld.body, ld.point) for ld in loads]
    wrenches = [np.concatenate([ld.moment, ld.force]) for ld in loads]
    if gravity:
        for i, b in enumerate(arm.bodies):
            if b.mass > 0:
                bodies.append(i)
                points.append(kin.coms[i])
                wrenches.append(np.concatenate([np.zeros(3), b.mass * g]))
    if not bodies:
        return np.zeros(arm.nq)
    p = np.asarray(points)  # (T x 3) world
    w = np.abs(np.asarray(wrenches))  # (T x 6) [moment; force]
    z = np.asarray(kin.joint_axes)  # (nq x 3)
    rev = np.asarray(topo.joint_revolute)[None, :, None]
    lin = np.where(rev, np.cross(z[None], p[:, None, :] - np.asarray(kin.joint_anchors)[None]), z[None])
    ang = np.where(rev, z[None], 0.0)
    mask = np.asarray(topo.ancestor_joints)[bodies]  # (T x nq)
    per_term = (np.abs(ang) * w[:, None, :3]).sum(-1) + (np.abs(lin) * w[:, None, 3:]).sum(-1)
    return (mask * per_term).sum(axis=0)


def simulated_loads(arm: ArmModel, loads: tuple[Load, ...], load_xfrc: np.ndarray) -> tuple[Load, ...]:
    """The loads as MuJoCo gets them: each force at its body's centre of mass plus a couple fixed in world axes.

    ``xfrc_applied`` is set once at q0, so away from q0 the simulated load does not
    follow its point: at q0 the generalised force is the same, its stiffness is not.
    The verdict's linear model uses this stiffness, because it is what the drift obeys.
    """
    return tuple(Load(ld.body, arm.bodies[ld.body].com, tuple(map(float, x[:3])), tuple(map(float, x[3:])))
                 for ld, x in zip(loads, load_xfrc))


def _integrator_name(model: mujoco.MjModel) -> str:
    return mujoco.mjtIntegrator(int(model.opt.integrator)).name.removeprefix("mjINT_")


def stiffness(arm: ArmModel, q: np.ndarray, loads: tuple[Load, ...], *, gravity: bool) -> np.ndarray:
    """K = d tau_eq / dq (nq x nq) by central differences of the analytic torques (batched)."""
    n = arm.nq
    h = 1e-6
    Q = np.concatenate([q + h * np.eye(n), q - h * np.eye(n)])
    T = np.asarray(tau_eq_jacobian(arm, Q, loads, gravity=gravity))
    return ((T[:n] - T[n:]) / (2 * h)).T


def _model_for(cm: CheckModel, gravity: bool) -> mujoco.MjModel:
    if gravity:
        return cm.model
    m = copy.copy(cm.model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_GRAVITY)
    return m


def prepare_case(case: CaseSpec, arm: ArmModel, cm: CheckModel) -> _Prepared:
    """Analytic torques, MuJoCo's inverse dynamics, inertia, stiffness and xfrc for one case."""
    q = np.asarray(case.q, float)
    loads = resolve_loads(arm, case)
    tau = np.asarray(tau_eq_jacobian(arm, q, loads, gravity=case.gravity), float)
    rec = tau_eq_recursive(arm, q, loads, gravity=case.gravity)
    model = _model_for(cm, case.gravity)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    data.qvel[:] = 0
    data.qacc[:] = 0
    mujoco.mj_inverse(model, data)
    tau_mj = data.qfrc_inverse.copy() - generalized_load(model, data, loads)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    xfrc = xfrc_applied(model, data, loads)
    load_xfrc = np.array([xfrc_applied(model, data, (ld,))[ld.body + 1] for ld in loads]).reshape(len(loads), 6)
    scale = torque_scale(arm, q, loads, gravity=case.gravity)
    K = stiffness(arm, q, loads, gravity=case.gravity)
    K_sim = stiffness(arm, q, simulated_loads(arm, loads, load_xfrc), gravity=case.gravity)
    reactions = np.concatenate([np.asarray(rec.reaction_force), np.asarray(rec.reaction_moment)], axis=-1)
    return _Prepared(case, arm, cm, model, loads, tau, np.asarray(rec.tau, float), reactions, tau_mj, scale, M, K,
                     K_sim, xfrc, load_xfrc, list(cm.notes))


def controls_for(cm: CheckModel, tau: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """ctrl (nu,) that makes the actuators apply joint efforts ``tau``, and saturation messages."""
    ctrl = np.zeros(cm.model.nu)
    saturated = []
    names = [mujoco.mj_id2name(cm.model, mujoco.mjtObj.mjOBJ_JOINT, i) or f"joint{i}" for i in range(cm.model.njnt)]
    for j, (a, s) in enumerate(zip(cm.drive, cm.scale)):
        ctrl[a] = tau[j] / s
        lim = cm.ctrl_limit[j]
        if lim is not None and not (lim[0] <= ctrl[a] <= lim[1]):
            saturated.append(f"saturated: joint {names[j]} needs {tau[j]:.6g} ({ctrl[a]:.6g} at the motor), "
                             f"motor rating {lim[0]:.6g}..{lim[1]:.6g}")
        flim = cm.force_limit[j]
        if flim is not None and not (flim[0] <= ctrl[a] * cm.model.actuator_gainprm[a, 0] <= flim[1]):
            saturated.append(f"saturated: joint {names[j]} actuator force limit {flim[0]:.6g}..{flim[1]:.6g}")
    return ctrl, saturated


def simulate_steps(model: mujoco.MjModel, q0, ctrl, xfrc, nstep: int) -> np.ndarray:
    """The plain loop: mj_step ``nstep`` times from rest at q0. Returns states (nstep x nstate), FULLPHYSICS."""
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    data.ctrl[:] = ctrl
    data.xfrc_applied[:] = xfrc
    out = np.zeros((nstep, mujoco.mj_stateSize(model, STATE_SPEC)))
    for k in range(nstep):
        mujoco.mj_step(model, data)
        mujoco.mj_getState(model, data, out[k], STATE_SPEC)
    return out


_POOL: dict[int, list] = {}


def simulate_batch(models, q0s, ctrls, xfrcs, nstep: int, *, nthread: int | None = None) -> np.ndarray:
    """Many runs through `mujoco.rollout` on every core. Returns states (nbatch x nstep x nstate).

    ``models``: one MjModel per run (same size signature); q0s (nbatch x nq),
    ctrls (nbatch x nu), xfrcs (nbatch x nbody x 6). The control vector carries
    ``xfrc_applied`` too (``mjSTATE_XFRC_APPLIED``), or rollout would drop it.
    """
    from mujoco import rollout

    nbatch = len(models)
    m0 = models[0]
    nthread = max(1, min(nthread or os.cpu_count() or 1, nbatch))
    datas = [mujoco.MjData(m0) for _ in range(nthread)]
    nstate = mujoco.mj_stateSize(m0, STATE_SPEC)
    init = np.zeros((nbatch, nstate))
    d = datas[0]
    for i, (m, q0) in enumerate(zip(models, q0s)):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0
        mujoco.mj_getState(m, d, init[i], STATE_SPEC)
    control = np.concatenate([np.asarray(ctrls).reshape(nbatch, -1), np.asarray(xfrcs).reshape(nbatch, -1)],
                             axis=1)[:, None, :]
    control = np.repeat(control, nstep, axis=1)
    state, _ = rollout.rollout(list(models), datas, init, control, control_spec=CONTROL_SPEC, nstep=nstep)
    return state


def _unpack(model: mujoco.MjModel, q0: np.ndarray, states: np.ndarray, timestep: float):
    """time (nt,), q (nt x nq), qdot (nt x nv) with the initial state prepended."""
    t_off = mujoco.mj_stateSize(model, int(mujoco.mjtState.mjSTATE_TIME))
    q_off = mujoco.mj_stateSize(model, int(mujoco.mjtState.mjSTATE_TIME) | int(mujoco.mjtState.mjSTATE_QPOS))
    nq, nv = model.nq, model.nv
    nstep = states.shape[0]
    time = np.arange(nstep + 1) * timestep
    q = np.vstack([q0[None, :], states[:, t_off:t_off + nq]])
    qdot = np.vstack([np.zeros((1, nv)), states[:, q_off:q_off + nv]])
    return time, q, qdot


def run_prepared(items: list[_Prepared], *, use_rollout: bool = True, nthread: int | None = None
                 ) -> list[CaseResult]:
    """Simulate the analytic (and claimed) torques of prepared cases and judge them."""
    jobs = []  # (item index, label, tau)
    for i, it in enumerate(items):
        jobs.append((i, "analytic", it.tau_eq))
        if it.case.tau_claimed is not None:
            jobs.append((i, "claimed", np.asarray(it.case.tau_claimed, float)))
    # group by model signature and step count so that one rollout takes each group
    groups: dict[tuple, list[int]] = {}
    ctrls, sats = [], []
    for k, (i, label, tau) in enumerate(jobs):
        c, s = controls_for(items[i].cm, tau)
        ctrls.append(c)
        sats.append(s)
        it = items[i]
        nstep = max(1, int(round(it.case.duration / it.case.timestep)))
        key = (id(it.cm.model), nstep, it.case.timestep)
        groups.setdefault(key, []).append(k)
    states: dict[int, np.ndarray] = {}
    for (_, nstep, _), ks in groups.items():
        models = [items[jobs[k][0]].model for k in ks]
        q0s = [np.asarray(items[jobs[k][0]].case.q) for k in ks]
        xf = [items[jobs[k][0]].xfrc for k in ks]
        cs = [ctrls[k] for k in ks]
        if use_rollout:
            out = simulate_batch(models, q0s, cs, xf, nstep, nthread=nthread)
            for k, s in zip(ks, out):
                states[k] = s
        else:
            for k, m, q0, c, x in zip(ks, models, q0s, cs, xf):
                states[k] = simulate_steps(m, q0, c, x, nstep)
    runs: dict[tuple[int, str], Run] = {}
    responses: dict[int, Response] = {}
    for k, (i, label, tau) in enumerate(jobs):
        it = items[i]
        q0 = np.asarray(it.case.q)
        time, q, qdot = _unpack(it.model, q0, states[k], it.case.timestep)
        if i not in responses:
            responses[i] = linear_response(it.M, it.K_sim, time)
        drift = q - q0[None, :]
        effort = np.tile(joint_effort(it.cm, ctrls[k]), (len(time), 1))
        verdict = judge(time=time, drift=drift, response=responses[i], tolerance=it.case.tolerance,
                        tau_scale=it.tau_scale, extra_reasons=sats[k])
        runs[(i, label)] = Run(label, tuple(map(float, tau)), tuple(map(float, ctrls[k])), time, q, qdot, effort,
                               drift, verdict, tuple(sats[k]))
    results = []
    for i, it in enumerate(items):
        diff = mujoco_difference(it)
        notes = list(it.notes)
        if diff > MUJOCO_AGREEMENT and np.max(np.abs(it.tau_eq - it.tau_mujoco)) > 1e-12:
            notes.append(f"analytic tau_eq differs from MuJoCo's inverse dynamics by {diff:.3g} (relative): "
                         "the model description and the simulated model disagree")
        at_limit = [j.name for j, x in zip(it.arm.joints, it.case.q)
                    if j.range is not None and min(abs(x - j.range[0]), abs(x - j.range[1])) <= 1e-9]
        if at_limit:
            notes.append(f"pose at the joint limit of {at_limit}: limits are off for the check, so the limit "
                         "cannot hold a wrong torque")
        results.append(_result(it, responses[i].stability, runs[(i, "analytic")], runs.get((i, "claimed")), notes))
    return results


def mujoco_difference(it: _Prepared) -> float:
    """max_j |tau_eq - tau_mujoco|_j / scale_j: the analytic vs MuJoCo disagreement, relative to round-off scale."""
    if not it.arm.nq:
        return 0.0
    floor = 1e-12 * max(float(np.max(it.tau_scale)), 1e-300)
    return float(np.max(np.abs(it.tau_eq - it.tau_mujoco) / np.maximum(it.tau_scale, floor)))


def _result(it: _Prepared, stability: Stability, analytic: Run | None, claimed: Run | None, notes) -> CaseResult:
    return CaseResult(
        case=it.case, arm=it.arm, loads=it.loads, tau_eq=tuple(map(float, it.tau_eq)),
        tau_recursive=tuple(map(float, it.tau_rec)), tau_mujoco=tuple(map(float, it.tau_mujoco)),
        mujoco_difference=mujoco_difference(it), tau_scale=tuple(map(float, it.tau_scale)), M=it.M, K=it.K,
        K_simulated=it.K_sim, load_xfrc=it.load_xfrc, integrator=_integrator_name(it.model),
        stability=stability, analytic=analytic, claimed=claimed, notes=tuple(notes), reactions=it.reactions,
    )


def joint_effort(cm: CheckModel, ctrl: np.ndarray) -> np.ndarray:
    """Actuator effort at each joint (nq,), N m or N, for constant control of the driving motors.

    A motor's force does not depend on the state: gain x ctrl (clamped to
    ``ctrlrange`` as MuJoCo does), clamped to ``forcerange``, times the gear.
    """
    m = cm.model
    out = np.zeros(len(cm.drive))
    for j, a in enumerate(cm.drive):
        c = ctrl[a]
        if cm.ctrl_limit[j] is not None:
            c = min(max(c, cm.ctrl_limit[j][0]), cm.ctrl_limit[j][1])
        f = m.actuator_gainprm[a, 0] * c
        if cm.force_limit[j] is not None:
            f = min(max(f, cm.force_limit[j][0]), cm.force_limit[j][1])
        out[j] = m.actuator_gear[a, 0] * f
    return out


def check_scenario(scenario: Scenario, *, use_rollout: bool = True, nthread: int | None = None,
                   progress=None) -> list[CaseResult]:
    """Run every case of a scenario. ``progress(n_done, n_total)`` is called while preparing."""
    cms: dict[tuple, CheckModel] = {}
    items = []
    n = len(scenario.cases)
    for k, case in enumerate(scenario.cases):
        arm = scenario.arm(case)
        key = (case.model_path, case.timestep)
        if key not in cms:
            cms[key] = prepare(arm, path=case.model_path, timestep=case.timestep)
        items.append(prepare_case(case, arm, cms[key]))
        if progress:
            progress(k + 1, n)
    return run_prepared(items, use_rollout=use_rollout, nthread=nthread)


def analytic_only(scenario: Scenario) -> list[CaseResult]:
    """The `torques` subcommand: both methods and MuJoCo's inverse dynamics, no simulation."""
    cms: dict[tuple, CheckModel] = {}
    out = []
    for case in scenario.cases:
        arm = scenario.arm(case)
        key = (case.model_path, case.timestep)
        if key not in cms:
            cms[key] = prepare(arm, path=case.model_path, timestep=case.timestep)
        it = prepare_case(case, arm, cms[key])
        resp = linear_response(it.M, it.K_sim, np.zeros(1))
        out.append(_result(it, resp.stability, None, None, it.notes))
    return out


def default_scenarios() -> list[Path]:
    """The shipped seed-report scenario(s)."""
    here = Path(__file__).resolve().parent.parent / "models" / "scenarios"
    return sorted(here.glob("*.toml"))
