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
import threading
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from eqcheck.analysis.singularity import first_singular_inertia
from eqcheck.analysis.statics import tau_eq_jacobian, tau_eq_recursive
from eqcheck.analysis.wrench import Load, LoadBatch, resolve_load
from eqcheck.models.arm import PRISMATIC, ArmModel
from eqcheck.models.errors import InputError, fmt_bytes, fmt_count
from eqcheck.models.scenario import MAX_STEPS, CaseSpec, Scenario
from eqcheck.sim import mujoco_warnings
from eqcheck.sim.model import CheckModel, prepare
from eqcheck.sim.rollout import (CONTROL_SPEC, STATE_SPEC, segment_steps, simulate_batch,  # noqa: F401
                                 simulate_steps, trajectories)
from eqcheck.analysis.linear import Response, Stability, linear_response, response_stack
from eqcheck.analysis.resolution import CHUNK as HORIZON_CHUNK, Horizon, horizons
from eqcheck.analysis.roundoff import relative_difference, torque_magnitudes
from eqcheck.sim.verdict import Verdict, judge_batch, residual_text
from eqcheck.sim.wrenches import generalized_load, xfrc_applied

MUJOCO_AGREEMENT = 1e-9  # relative: analytic vs MuJoCo inverse dynamics
MAX_CHECK_BYTES = 16 * 2**30  # estimated peak memory of one check (`check_cost`): refused above (24 GiB machine)
LOG_FRAME_BYTES = 600  # per logged frame and (1 + nq): the log's messages and text while it is written (measured
#                        53 MB for the seed report logged at every step: 40,020 frames, nq = 2)
AUTO_LOG_FRAMES = 64  # frames per run a --log-every auto log keeps, at most (25 evenly spaced + the head)
RESPONSE_CHUNK = 256  # cases per batched linear response (`_responses`)
PIPELINE_CASES = 64  # cases per rollout batch: a batch is judged while the next one is simulated
PIPELINE_TAIL = 16  # cases of a group's last batch at most: what is judged after the last rollout, on one core


@dataclass(frozen=True)
class Saturation:
    """A joint effort its motor cannot give: ``tau`` (N m | N) at the joint needs ``motor`` at the motor
    (control x gain, N m | N), beyond ``limit`` (lo, hi): the rating (``what`` 'rating', the control
    range) or the actuator's force range ('force limit'), both at the motor, or the joint's range of the
    total actuator force on it ('joint force limit', MJCF ``actuatorfrcrange``), at the joint.
    ``str()`` is the SI message."""

    joint: str
    prismatic: bool
    tau: float
    motor: float
    limit: tuple[float, float]
    what: str

    def text(self, *, length: float = 1.0, length_unit: str = "m") -> str:
        """The message with every effort in N*<length_unit> (revolute; ``length`` m per unit) or N (prismatic)."""
        f, u = (1.0, "N") if self.prismatic else (length, f"N*{length_unit}")
        if self.what == "rating":
            return (f"saturated: joint {self.joint} needs {self.tau / f:.6g} {u} ({self.motor / f:.6g} {u} at the "
                    f"motor), motor rating {self.limit[0] / f:.6g}..{self.limit[1] / f:.6g} {u}")
        if self.what == "joint force limit":
            return (f"saturated: joint {self.joint} needs {self.tau / f:.6g} {u}, the joint's actuator force limit "
                    f"(actuatorfrcrange) {self.limit[0] / f:.6g}..{self.limit[1] / f:.6g} {u}")
        return (f"saturated: joint {self.joint} needs {self.motor / f:.6g} {u} at the motor, actuator force limit "
                f"{self.limit[0] / f:.6g}..{self.limit[1] / f:.6g} {u}")

    def __str__(self) -> str:
        return self.text()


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
    saturation: tuple[Saturation, ...] = ()  # the same, structured (``saturated`` are their SI messages)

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
    mujoco_difference: float  # max_j |tau_eq - tau_mujoco|_j / max(tau_scale_j, tau_floor_j / MUJOCO_AGREEMENT)
    tau_scale: tuple[float, ...]  # per joint, the sizes of the terms summed in its torque (`analysis.roundoff`)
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
    mujoco_bodies: tuple[int, ...] = ()  # MuJoCo body id of each arm body (by name; MuJoCo's order may differ)
    switched_off: tuple[tuple[str, str], ...] = ()  # (short label, note) of what the check switched off
    tau_floor: tuple[float, ...] = ()  # per joint, the round-off torque error of tau_eq vs MuJoCo (N m | N)
    q_simulated: tuple[float, ...] = ()  # q0 as simulated (revolute joints beyond a turn reduced modulo 2 pi)

    def residual_text(self, v) -> str:
        """`sim.verdict.residual_text` of a run's verdict ``v`` in SI, each joint in its own unit (N m | N), named
        (the --json's and the log's ``residual_text``)."""
        return residual_text(v.residual, v.residual_floor, units=["N" if j.kind == PRISMATIC else "N m"
                                                                  for j in self.arm.joints],
                             joint_names=self.arm.joint_names)

    @property
    def recursive_difference(self) -> float:
        """How far the recursive method's torques are from tau_eq, as `mujoco_difference` (relative to the
        torque scale, or to the round-off floor over `MUJOCO_AGREEMENT` where that is larger)."""
        return relative_difference(self.tau_eq, self.tau_recursive, self.tau_scale, floor=self.tau_floor or None,
                                   agreement=MUJOCO_AGREEMENT)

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
                 "moment": list(ld.moment), "kind": spec.kind, "mass": spec.mass, "on": spec.body,
                 "at": spec.at(self.arm)}
                for spec, ld in zip(self.case.loads, self.loads)
            ],
            "tau_eq": list(self.tau_eq),
            "tau_recursive": list(self.tau_recursive),
            "tau_mujoco": list(self.tau_mujoco),
            "mujoco_difference": self.mujoco_difference,
            "recursive_difference": self.recursive_difference,
            "tau_scale": list(self.tau_scale),
            "tau_floor": list(self.tau_floor),
            "q_simulated": list(self.q_simulated or self.case.q),
            "stability": {"kind": self.stability.kind, "growth_rate": self.stability.growth_rate},
            "notes": list(self.notes),
            "switched_off": [label for label, _ in self.switched_off],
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
            "resolution_worst": _finite(v.resolution_worst),
            "resolution_worst_exact": v.resolution_exact,
            "implied_torque_error": [_finite(x) for x in v.implied_error],
            "residual": [_finite(x) for x in v.residual],
            "residual_floor": list(v.residual_floor),
            "residual_text": self.residual_text(v),
            "verdict": v.verdict,
            "passed": self.passed,
            "reasons": list(v.reasons),
            "advice": list(v.advice),
            "warnings": list(v.warnings),
            "log": self.log,
            "claimed": None,
        })
        if self.claimed is not None:
            c = self.claimed.verdict
            d["claimed"] = {
                "tau": list(self.claimed.tau),
                "error": [a - b for a, b in zip(self.claimed.tau, self.tau_eq)],
                "max_drift": _finite(c.max_drift),
                "verdict": c.verdict,
                "passed": c.passed,
                "reasons": list(c.reasons),
                "residual": [_finite(x) for x in c.residual],
                "residual_text": self.residual_text(c),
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
    tau_floor: np.ndarray
    q_sim: np.ndarray
    M: np.ndarray
    K: np.ndarray
    K_sim: np.ndarray
    xfrc: np.ndarray
    load_xfrc: np.ndarray
    notes: list[str] = field(default_factory=list)


def resolve_loads(arm: ArmModel, case: CaseSpec) -> tuple[Load, ...]:
    """The case's loads as `Load` objects, in ``case.loads`` order (one each).

    A payload's force is its weight, mass x the model's gravity vector (world axes),
    and zero when the case has gravity off; from here on it is a load like any other
    (both analytic methods, ``xfrc_applied``, the stiffness K, the log's wrenches).
    """
    gravity = arm.gravity if case.gravity else None
    return tuple(resolve_load(arm, body_or_part=s.body, point=s.point, force=s.force_on_arm(gravity),
                              moment=s.moment) for s in case.loads)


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


def _model_for(cm: CheckModel, gravity: bool) -> mujoco.MjModel:
    if gravity:
        return cm.model
    m = copy.copy(cm.model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_GRAVITY)
    return m


def prepare_case(case: CaseSpec, arm: ArmModel, cm: CheckModel) -> _Prepared:
    """Analytic torques, MuJoCo's inverse dynamics, inertia, stiffness and xfrc for one case."""
    return prepare_cases([case], arm, cm)[0]


def prepare_cases(cases, arm: ArmModel, cm: CheckModel) -> list[_Prepared]:
    """`prepare_case` for many cases of one arm, the analytic side batched (no Python loop per case).

    Cases are grouped by gravity on/off and by which bodies carry loads; each group
    makes one call of each analytic function over all its poses and loads.
    """
    cases = list(cases)
    if not arm.nq:
        raise InputError(arm.source, "model", f"{arm.name!r} has no joints: nothing to check")
    out: list[_Prepared | None] = [None] * len(cases)
    loads_all = [resolve_loads(arm, c) for c in cases]
    groups: dict[tuple, list[int]] = {}
    for k, (c, loads) in enumerate(zip(cases, loads_all)):
        groups.setdefault((c.gravity, tuple(ld.body for ld in loads)), []).append(k)
    for (gravity, bodies), ks in groups.items():
        n, nl = len(ks), len(bodies)
        Q = simulated_pose(arm, np.array([cases[k].q for k in ks], float).reshape(n, arm.nq))
        lb = LoadBatch(
            bodies=np.array(bodies, int),
            points=np.array([[ld.point for ld in loads_all[k]] for k in ks], float).reshape(n, nl, 3),
            forces=np.array([[ld.force for ld in loads_all[k]] for k in ks], float).reshape(n, nl, 3),
            moments=np.array([[ld.moment for ld in loads_all[k]] for k in ks], float).reshape(n, nl, 3),
        )
        tau = np.asarray(tau_eq_jacobian(arm, Q, lb, gravity=gravity), float).reshape(n, arm.nq)
        rec = tau_eq_recursive(arm, Q, lb, gravity=gravity)
        reactions = np.concatenate([np.asarray(rec.reaction_force), np.asarray(rec.reaction_moment)], axis=-1)
        tau_rec = np.asarray(rec.tau, float).reshape(n, arm.nq)
        model = _model_for(cm, gravity)
        data = mujoco.MjData(model)
        names, body_id = cm.names, cm.names.body_id  # arm <-> MuJoCo by name: orders may differ
        mj = []
        with mujoco_warnings.captured():  # a singular M warns (refused below): not on stderr, no MUJOCO_LOG.TXT
            for k, q in zip(ks, Q):
                loads = loads_all[k]
                mujoco.mj_resetData(model, data)
                data.qpos[:] = names.qpos(q)
                mujoco.mj_inverse(model, data)
                tau_mj = names.joint_v(data.qfrc_inverse - generalized_load(model, data, loads, body_id=body_id))
                M = np.zeros((model.nv, model.nv))
                mujoco.mj_fullM(model, data, M)
                M = names.joint_matrix(M)
                xfrc = xfrc_applied(model, data, loads, body_id=body_id)
                load_xfrc = np.array([xfrc_applied(model, data, (ld,), body_id=body_id)[body_id[ld.body]]
                                      for ld in loads]).reshape(nl, 6)
                mj.append((tau_mj, M, xfrc, load_xfrc))
        singular = first_singular_inertia(np.array([m[1] for m in mj]).reshape(n, arm.nq, arm.nq), arm.joint_names)
        if singular:  # the first case in order whose M is singular, as `singular_inertia` says it
            raise InputError(arm.source, f"case {cases[ks[singular[0]]].name!r} q", singular[1])
        load_xfrc_all = np.array([m[3] for m in mj]).reshape(n, nl, 6)
        coms = np.array([arm.bodies[b].com for b in bodies], float).reshape(nl, 3)
        lb_sim = LoadBatch(bodies=lb.bodies, points=np.broadcast_to(coms, (n, nl, 3)),
                           forces=load_xfrc_all[..., :3], moments=load_xfrc_all[..., 3:])
        K = stiffness_batch(arm, Q, lb, gravity=gravity)
        K_sim = stiffness_batch(arm, Q, lb_sim, gravity=gravity)
        mags = torque_magnitudes(arm, Q, lb, gravity=gravity)
        for i, k in enumerate(ks):
            tau_mj, M, xfrc, load_xfrc = mj[i]
            notes = list(cm.notes) + list(cases[k].notes)
            if cases[k].gravity:  # what the model says of its gravity, after what reading it found (arm.notes)
                notes[len(arm.notes):len(arm.notes)] = arm.gravity_notes
            moved = np.flatnonzero(Q[i] != np.asarray(cases[k].q, float))
            if moved.size:
                notes.append("q0 of " + ", ".join(f"{arm.joints[j].name} ({cases[k].q[j]:.17g} rad)" for j in moved)
                             + " reduced modulo 2 pi for the simulation, to "
                             + ", ".join(f"{Q[i, j]:.17g}" for j in moved) + " rad (the same pose; the float "
                             "spacing of a large angle would swallow the simulator's steps)")
            out[k] = _Prepared(cases[k], arm, cm, model, loads_all[k], tau[i], tau_rec[i], reactions[i], tau_mj,
                               mags.scale[i], mags.floor[i], Q[i], M, K[i], K_sim[i], xfrc, load_xfrc, notes)
    return out


TWO_PI_HI = 6.28318530717958623  # 2 pi = TWO_PI_HI + TWO_PI_LO, to twice double precision
TWO_PI_LO = 2.4492935982947064e-16
TURN = 2 * np.pi


def simulated_pose(arm: ArmModel, Q: np.ndarray) -> np.ndarray:
    """Q (n x nq) with every revolute coordinate beyond one turn (|q| > 2 pi) reduced into [-pi, pi].

    The same pose; but the float spacing of a large angle (1e5 turns: 1e-10 rad)
    would swallow the simulator's position steps. k x 2 pi is subtracted in two
    parts (Cody-Waite), so the reduced angle is off by ~1e-16 |k| rad, not the
    2.4e-16 |k| rad of subtracting k x fl(2 pi).
    """
    Q = np.array(Q, float, copy=True)
    rev = np.array([j.kind != PRISMATIC for j in arm.joints], bool)
    big = rev[None, :] & (np.abs(Q) > TURN)
    if np.any(big):
        k = np.round(Q[big] / TURN)
        Q[big] = (Q[big] - k * TWO_PI_HI) - k * TWO_PI_LO
    return Q


def stiffness_batch(arm: ArmModel, Q: np.ndarray, loads: LoadBatch, *, gravity: bool) -> np.ndarray:
    """K = d tau_eq / dq (n x nq x nq) at poses Q (n x nq) with per-pose loads (n x nload x 3 arrays).

    Central differences of the analytic torques, all poses and steps in one call.
    """
    n, nq = Q.shape
    h = 1e-6
    steps = np.concatenate([h * np.eye(nq), -h * np.eye(nq)])  # (2nq x nq)
    QQ = Q[:, None, :] + steps[None]  # (n x 2nq x nq)
    lb = LoadBatch(bodies=loads.bodies, points=np.asarray(loads.points)[:, None],
                   forces=np.asarray(loads.forces)[:, None], moments=np.asarray(loads.moments)[:, None])
    T = np.asarray(tau_eq_jacobian(arm, QQ, lb, gravity=gravity)).reshape(n, 2 * nq, nq)
    return np.swapaxes((T[:, :nq] - T[:, nq:]) / (2 * h), 1, 2)


def controls_for(cm: CheckModel, tau: np.ndarray) -> tuple[np.ndarray, list[Saturation]]:
    """ctrl (nu,) that makes the actuators apply joint efforts ``tau``, and what saturates (`Saturation`)."""
    ctrl = np.zeros(cm.model.nu)
    saturated = []
    names = cm.names.joint_names
    prismatic = [int(cm.model.jnt_type[jid]) == int(mujoco.mjtJoint.mjJNT_SLIDE) for jid in cm.names.joint_id]
    for j, (a, s) in enumerate(zip(cm.drive, cm.scale)):
        ctrl[a] = tau[j] / s
        gain = float(cm.model.actuator_gainprm[a, 0])
        lim = cm.ctrl_limit[j]
        if lim is not None and not (lim[0] <= ctrl[a] <= lim[1]):
            saturated.append(Saturation(names[j], prismatic[j], float(tau[j]), float(ctrl[a] * gain),
                                        (lim[0] * gain, lim[1] * gain), "rating"))
        flim = cm.force_limit[j]
        if flim is not None and not (flim[0] <= ctrl[a] * gain <= flim[1]):
            saturated.append(Saturation(names[j], prismatic[j], float(tau[j]), float(ctrl[a] * gain),
                                        (float(flim[0]), float(flim[1])), "force limit"))
        jlim = cm.joint_limit[j]
        if jlim is not None and not (jlim[0] <= tau[j] <= jlim[1]):
            saturated.append(Saturation(names[j], prismatic[j], float(tau[j]), float(ctrl[a] * gain),
                                        (float(jlim[0]), float(jlim[1])), "joint force limit"))
    return ctrl, saturated


def _unpack(model: mujoco.MjModel, names, states: np.ndarray):
    """q and qdot (nstep x nq each) in arm joint order (by name) of FULLPHYSICS states (nstep x nstate)."""
    t_off = mujoco.mj_stateSize(model, int(mujoco.mjtState.mjSTATE_TIME))
    q_off = mujoco.mj_stateSize(model, int(mujoco.mjtState.mjSTATE_TIME) | int(mujoco.mjtState.mjSTATE_QPOS))
    return (names.joint_q(states[:, t_off:t_off + model.nq]), names.joint_v(states[:, q_off:q_off + model.nv]))


@dataclass(frozen=True)
class CheckCost:
    """What a check will take, estimated before anything is simulated or allocated.

    ``steps``: simulated steps over every run; ``bytes``: estimated peak memory
    (float64 states, controls, the runs' arrays, the linear responses G(t), the
    log); ``parts``: those bytes by what holds them; ``worst``: the case that needs the
    most (name, duration s, timestep s, steps per run).
    """

    steps: int
    bytes: int
    parts: dict
    worst: tuple[str, float, float, int] | None


def check_cost(items: list[_Prepared], *, log_every=None) -> CheckCost:
    """Estimate the memory of simulating, judging (and logging, ``log_every`` 'auto' or N) prepared cases.

    Per run of nstep steps: q, qdot and drift (nt x 3 nq) and the states' times; per group of
    runs rolled out together, the rollout's segment buffers (`sim.rollout`: states, sensor data, the input and the
    columns taken from them, for at most `sim.rollout.SEGMENT_BYTES` worth of steps; the whole
    run for a model that could have constraints); G(t) (nt x nq x nq per case) of the
    `PIPELINE_CASES` cases of one rollout batch (computed while it is simulated, dropped once it
    is judged) and the horizons' work arrays; the log's frames (`LOG_FRAME_BYTES` x (1 + nq) each).
    A duration / timestep beyond `MAX_STEPS` is a cost beyond any limit (never
    converted to an int).
    """
    parts = {"states": 0, "controls": 0, "runs": 0, "responses": 0, "log": 0}
    steps_total, worst, worst_bytes = 0, None, -1.0
    groups: dict[tuple, float] = {}
    for it in items:
        ratio = it.case.duration / it.case.timestep
        nruns = 1 + (it.case.tau_claimed is not None)
        if not ratio <= MAX_STEPS:  # also NaN
            return CheckCost(2**1024, 2**1024, parts, (it.case.name, it.case.duration, it.case.timestep, 2**1024))
        nstep = max(1, int(round(ratio)))
        nt = nstep + 1
        m = it.model
        nq, nv = it.arm.nq, m.nv
        nstate = mujoco.mj_stateSize(m, STATE_SPEC) + m.nsensordata
        ncontrol = m.nu + 6 * m.nbody
        case_bytes = {
            "states": 0,
            "runs": 8 * nruns * nt * (3 * nq + 1),
            "responses": 0,  # per batch, below
            "log": 0,
        }
        if log_every is not None:
            frames = AUTO_LOG_FRAMES if log_every == "auto" else nt // max(int(log_every), 1) + 2
            case_bytes["log"] = nruns * min(frames, nt) * LOG_FRAME_BYTES * (1 + nq)
        for k, v in case_bytes.items():
            parts[k] += v
        key = (id(it.cm.model), nstep)
        nb, _ = groups.get(key, (0, None))
        groups[key] = (nb + nruns, (m, nstep, nstate, ncontrol, nq))
        steps_total += nruns * nstep
        if sum(case_bytes.values()) > worst_bytes:
            worst_bytes = sum(case_bytes.values())
            worst = (it.case.name, it.case.duration, it.case.timestep, nstep)
    for nb, (m, nstep, nstate, ncontrol, nq) in groups.values():  # groups are rolled out one after the other
        seg = segment_steps(m, nb, nstep)
        parts["states"] = max(parts["states"], 8 * nb * seg * (nstate + 2 * nq))
        parts["controls"] = max(parts["controls"], 8 * nb * seg * ncontrol)
    # G (nt x nq x nq per case) of one rollout batch at a time (a batch's responses go once it is judged), and
    # the horizons' work arrays (three of CHUNK x nt)
    grids: dict[tuple, int] = {}
    for it in items:
        key = (it.arm.nq, max(1, int(round(it.case.duration / it.case.timestep))) + 1)
        grids[key] = min(grids.get(key, 0) + 1, PIPELINE_CASES)
    parts["responses"] = max((8 * n * nt * nq * nq + 24 * min(n, HORIZON_CHUNK) * nt for (nq, nt), n in grids.items()),
                             default=0)
    return CheckCost(steps_total, int(sum(parts.values())), parts, worst)


def require_budget(items: list[_Prepared], *, file: str = "", log_every=None,
                   max_bytes: int = MAX_CHECK_BYTES) -> CheckCost:
    """`check_cost` of the cases, or InputError (the figures and what to change) when above ``max_bytes``."""
    cost = check_cost(items, log_every=log_every)
    if cost.bytes <= max_bytes:
        return cost
    name, duration, timestep, nstep = cost.worst
    if cost.bytes >= 2**1024:
        need = "more memory than exists"
    else:
        big = sorted(((v, k) for k, v in cost.parts.items() if v), reverse=True)[:3]
        need = (f"{fmt_bytes(cost.bytes)} of memory ({', '.join(f'{k} {fmt_bytes(v)}' for v, k in big)}) and "
                f"about {_seconds_text(cost.steps * _step_seconds(items))} of simulation")
    many = f" (and {len(items) - 1} more cases)" if len(items) > 1 else ""
    log = "; or log fewer steps (--log-every)" if log_every is not None and cost.parts["log"] > cost.bytes / 3 else ""
    raise InputError(file, f"case {name!r}", f"duration {duration:g} s at timestep {timestep:g} s is "
                     f"{fmt_count(nstep)} steps per run{many}: the check would need {need}, more than the "
                     f"{fmt_bytes(max_bytes)} it may use; shorten the duration (--duration) or raise the timestep "
                     f"(--timestep), or check fewer cases at a time{log}")


def _step_seconds(items: list[_Prepared]) -> float:
    """Seconds per simulated step, measured on the largest model (a few hundred steps; only when refusing)."""
    import time

    m = max((it.model for it in items), key=lambda m: m.nv + m.nbody)
    d = mujoco.MjData(m)
    t0 = time.perf_counter()
    for _ in range(200):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / 200 / max(1, os.cpu_count() or 1)


def _seconds_text(s: float) -> str:
    for unit, k in (("days", 86400), ("h", 3600), ("min", 60)):
        if s >= 2 * k:
            return f"{s / k:.3g} {unit}"
    return f"{s:.3g} s"


def run_prepared(items: list[_Prepared], *, use_rollout: bool = True, nthread: int | None = None,
                 log_every=None, file: str = "") -> list[CaseResult]:
    """Simulate the analytic (and claimed) torques of prepared cases and judge them.

    The memory it needs is estimated first (`require_budget`; ``log_every`` adds the
    log that will be written of the results): a check that would not fit is bad input.
    """
    require_budget(items, file=file, log_every=log_every)
    jobs = []  # (item index, label, tau)
    for i, it in enumerate(items):
        jobs.append((i, "analytic", it.tau_eq))
        if it.case.tau_claimed is not None:
            jobs.append((i, "claimed", np.asarray(it.case.tau_claimed, float)))
    # group by model signature and step count so that one rollout takes each group, then split each group into
    # batches of up to PIPELINE_CASES cases (a case's runs together; `pipeline_sizes`): one rollout per batch
    groups: dict[tuple, dict[int, list[int]]] = {}
    ctrls, sats = [], []
    for k, (i, label, tau) in enumerate(jobs):
        c, s = controls_for(items[i].cm, tau)
        ctrls.append(c)
        sats.append(s)
        it = items[i]
        nstep = max(1, int(round(it.case.duration / it.case.timestep)))
        groups.setdefault((id(it.cm.model), nstep, it.case.timestep), {}).setdefault(i, []).append(k)
    batches = []  # (nstep, timestep, case indices, job indices)
    for (_, nstep, h), by_case in groups.items():
        cases = list(by_case)
        a = 0
        for size in pipeline_sizes(len(cases)):
            part = cases[a:a + size]
            a += size
            batches.append((nstep, h, part, [k for i in part for k in by_case[i]]))
    with mujoco_warnings.captured():  # before the rollouts start: the warning handler is global to the process
        residuals = _residuals(items, jobs, ctrls)
    # the batches are simulated one after the other in the background (MuJoCo releases the GIL) while each
    # batch's linear responses and horizons, which depend on the cases only, are computed here and its runs are
    # judged as soon as it is simulated: the cores that would wait for the last rollout are used
    futures = [_Future() for _ in batches]
    cancel = threading.Event()  # the caller stopped waiting (an exception, Ctrl-C): no further batch

    def simulate_all():
        for b, ((nstep, _, _, ks), fut) in enumerate(zip(batches, futures)):
            try:
                if cancel.is_set():
                    raise RuntimeError("cancelled")
                fut.set(_simulate_group([items[jobs[k][0]] for k in ks], [ctrls[k] for k in ks], nstep,
                                        use_rollout=use_rollout, nthread=nthread))
            except BaseException as e:  # raised again in the caller's thread, for this batch and every later one
                for f in futures[b:]:
                    f.fail(e)
                return

    breaks: dict[int, mujoco_warnings.Stop] = {}  # job: where MuJoCo stopped simulating it as asked
    warned: dict[int, list[str]] = {}  # case: notes on MuJoCo's warnings, once each
    times: dict[tuple, np.ndarray] = {}
    runs: dict[tuple[int, str], Run] = {}
    stability: dict[int, Stability] = {}
    worker = threading.Thread(target=simulate_all, name="eqcheck-rollout", daemon=True)
    worker.start()
    try:
        for (nstep, h, part, ks), fut in zip(batches, futures):
            responses, hzs = _responses(items, part)
            if (nstep, h) not in times:
                times[(nstep, h)] = np.arange(nstep + 1) * h
            time = times[(nstep, h)]
            Q, V, T, messages = fut.result()
            m0 = items[jobs[ks[0]][0]].model
            names = [mujoco.mj_id2name(m0, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}" for a in range(m0.nu)]
            row = {k: n for n, k in enumerate(ks)}
            diagnose = partial(_own_cause, items, jobs, ctrls, Q, V, row)
            if use_rollout:
                stops, rest = mujoco_warnings.find_stops({k: T[n][:, None] for n, k in enumerate(ks)},
                                                         {k: ctrls[k] for k in ks}, h, messages, actuator_names=names,
                                                         diagnose=diagnose)
                _note_stops(ks, jobs, h, stops, rest, breaks, warned)
            else:
                for n, k in enumerate(ks):
                    stops, rest = mujoco_warnings.find_stops({k: T[n][:, None]}, {k: ctrls[k]}, h, messages[n],
                                                             own=True, actuator_names=names, diagnose=diagnose)
                    _note_stops([k], jobs, h, stops, rest, breaks, warned)
            for n, k in enumerate(ks):
                if k in breaks:  # what follows MuJoCo's stop is not this case's motion: never let it pass
                    Q[n, breaks[k].step + 1:] = np.nan
                    V[n, breaks[k].step + 1:] = np.nan
            D = Q - np.array([items[jobs[k][0]].q_sim for k in ks], float).reshape(len(ks), 1, -1)
            its = [items[jobs[k][0]] for k in ks]
            extras = [[str(x) for x in sats[k]] for k in ks]
            stopped = [None if k not in breaks else
                       (breaks[k].step * it.case.timestep,
                        f"MuJoCo stopped simulating the case at t = {breaks[k].step * it.case.timestep:.6g} s "
                        f"({breaks[k].what}): the run diverged") for k, it in zip(ks, its)]
            verdicts = judge_batch(  # the runs of one model and time grid: `judge` of each, reduced at once
                time=time, drifts=D, responses=[responses[jobs[k][0]] for k in ks],
                horizons=[hzs[jobs[k][0]] for k in ks], tolerances=[it.case.tolerance for it in its],
                tau_scales=[it.tau_scale for it in its],
                linear_sizes=[linear_size(it.arm, it.case.tolerance) for it in its],
                residuals=[residuals[k] for k in ks], residual_floors=[it.tau_floor for it in its],
                extra_reasons=extras, stopped=stopped, joint_names=[it.arm.joint_names for it in its],
                joint_units=[[j.unit for j in it.arm.joints] for it in its])
            for n, (k, it, extra, verdict) in enumerate(zip(ks, its, extras, verdicts)):
                i, label, tau = jobs[k]
                q, qdot, drift = Q[n], V[n], D[n]
                effort = np.broadcast_to(joint_effort(it.cm, ctrls[k]), q.shape)  # constant: one row, read-only
                runs[(i, label)] = Run(label, tuple(map(float, tau)), tuple(map(float, ctrls[k])), time, q, qdot,
                                       effort, drift, verdict, tuple(extra), tuple(sats[k]))
            stability.update((i, responses[i].stability) for i in part)  # G of the batch goes with its responses
            del responses, hzs, Q, V, T, D
    finally:
        cancel.set()
        worker.join()
    results = []
    for i, it in enumerate(items):
        diff = mujoco_difference(it)
        notes = list(it.notes) + warned.get(i, [])
        if diff > MUJOCO_AGREEMENT:
            notes.append(f"analytic tau_eq differs from MuJoCo's inverse dynamics by {diff:.3g} (relative): "
                         "the model description and the simulated model disagree")
        at_limit = [j.name for j, x in zip(it.arm.joints, it.case.q)
                    if j.range is not None and min(abs(x - j.range[0]), abs(x - j.range[1])) <= 1e-9]
        if at_limit:
            notes.append(f"pose at the joint limit of {at_limit}: limits are off for the check, so the limit "
                         "cannot hold a wrong torque")
        results.append(_result(it, stability[i], runs[(i, "analytic")], runs.get((i, "claimed")), notes))
    return results


def pipeline_sizes(n: int) -> list[int]:
    """Batch sizes (summing to n) of a group of n cases: `PIPELINE_CASES` each, and a last one of at least twice
    `PIPELINE_TAIL` split so that the group ends with `PIPELINE_TAIL` cases (nothing overlaps the judging of the
    last batch: the others are judged while the next one is simulated)."""
    sizes = [PIPELINE_CASES] * (n // PIPELINE_CASES) + ([n % PIPELINE_CASES] if n % PIPELINE_CASES else [])
    if sizes and sizes[-1] >= 2 * PIPELINE_TAIL:
        sizes[-1:] = [sizes[-1] - PIPELINE_TAIL, PIPELINE_TAIL]
    return sizes


class _Future:
    """The result of one background rollout, or its exception (raised in the thread that waits)."""

    def __init__(self):
        self._done = threading.Event()
        self._value = None
        self._error: BaseException | None = None

    def set(self, value) -> None:
        self._value = value
        self._done.set()

    def fail(self, error: BaseException) -> None:
        self._error = error
        self._done.set()

    def result(self):
        self._done.wait()
        if self._error is not None:
            raise self._error
        return self._value


def _own_cause(items, jobs, ctrls, Q, V, row, k, step) -> str | None:
    """What MuJoCo found bad when it stopped run ``k`` at ``step``: `mujoco_warnings.unstable_value` of the state the
    step started from (row ``step`` of its q and qdot, arm order; ``row``: run -> its row in Q and V)."""
    it = items[jobs[k][0]]
    names = it.cm.names
    qvel = np.zeros(it.model.nv)
    qvel[names.dof_adr] = V[row[k], step]
    return mujoco_warnings.unstable_value(it.model, names.qpos(Q[row[k], step]), qvel, ctrls[k], it.xfrc)


def _note_stops(ks, jobs, timestep, stops, rest, breaks, warned) -> None:
    """Record MuJoCo's stops (`mujoco_warnings.find_stops`) per run and its warnings once per case."""
    for k, stop in stops.items():
        breaks[k] = stop
        i, label = jobs[k][0], jobs[k][1]
        note = (f"MuJoCo warned in the {label} run at t = {stop.step * timestep:.6g} s: {stop.what}; it stopped "
                "simulating the case as asked there (reset the state, skipped steps or zeroed the controls), so "
                "the run counts as diverged")
        if note not in warned.setdefault(i, []):
            warned[i].append(note)
    for i in dict.fromkeys(jobs[k][0] for k in ks):
        for m in rest:
            note = f"MuJoCo warned while simulating this case (with the others of its batch): {m}"
            if note not in warned.setdefault(i, []):
                warned[i].append(note)


def _simulate_group(its: list[_Prepared], ctrls, nstep: int, *, use_rollout: bool, nthread):
    """q and qdot (nrun x nstep + 1 x nq each, arm joint order), the states' times (nrun x nstep) and MuJoCo's
    warnings (one list for the rollout, one per run for the plain loop) of runs of one model and step count."""
    names = its[0].cm.names
    qpos0s = np.array([it.cm.names.qpos(it.q_sim) for it in its])
    xf = np.array([it.xfrc for it in its])
    cs = np.array(ctrls)
    if use_rollout:
        with mujoco_warnings.captured() as messages:  # not on stderr, not into ./MUJOCO_LOG.TXT
            Q, V, T = trajectories([it.model for it in its], qpos0s, cs, xf, nstep, qpos_adr=names.qpos_adr,
                                   dof_adr=names.dof_adr, nthread=nthread)
        return Q, V, T, messages
    Q = np.empty((len(its), nstep + 1, len(names.qpos_adr)))
    V = np.empty_like(Q)
    T = np.empty((len(its), nstep))
    per_run = []
    for n, (it, q0, c, x) in enumerate(zip(its, qpos0s, cs, xf)):
        with mujoco_warnings.captured() as messages:
            states = simulate_steps(it.model, q0, c, x, nstep)
        per_run.append(messages)
        Q[n, 0], V[n, 0], T[n] = q0[names.qpos_adr], 0.0, states[:, 0]
        Q[n, 1:], V[n, 1:] = _unpack(it.model, names, states)
    return Q, V, T, per_run


def _responses(items: list[_Prepared], which=None) -> tuple[dict[int, Response], dict[int, Horizon]]:
    """The linear drift response and the horizon of the cases ``which`` (indices into ``items``; all by
    default), batched over cases with the same size, time grid and integrator."""
    groups: dict[tuple, list[int]] = {}
    for i in range(len(items)) if which is None else which:
        it = items[i]
        nstep = max(1, int(round(it.case.duration / it.case.timestep)))
        groups.setdefault((it.arm.nq, nstep, it.case.timestep, _integrator_name(it.model)), []).append(i)
    out: dict[int, Response] = {}
    hz: dict[int, Horizon] = {}
    for (nq, nstep, h, integrator), idx in groups.items():
        for k in range(0, len(idx), RESPONSE_CHUNK):  # bounded memory: G is (n x nt x nq x nq)
            chunk = idx[k:k + RESPONSE_CHUNK]
            rs, G = response_stack(np.array([items[i].M for i in chunk]), np.array([items[i].K_sim for i in chunk]),
                                   timestep=h, nstep=nstep, integrator=integrator)
            out.update(zip(chunk, rs))
            hs = horizons(G, rs[0].time, tolerances=[items[i].case.tolerance for i in chunk],
                          floors=np.array([items[i].tau_floor for i in chunk]).reshape(len(chunk), nq),
                          phases=[r.phase for r in rs])
            hz.update(zip(chunk, hs))
    return out, hz


def _residuals(items: list[_Prepared], jobs, ctrls) -> dict[int, np.ndarray]:
    """`initial_residual` of every run (job index -> (nq,) in arm joint order)."""
    data: dict[int, mujoco.MjData] = {}
    out = {}
    for k, (i, _, _) in enumerate(jobs):
        it = items[i]
        if id(it.model) not in data:
            data[id(it.model)] = mujoco.MjData(it.model)
        d = data[id(it.model)]
        out[k] = initial_residual(it.model, d, it.cm.names.qpos(it.q_sim), ctrls[k], it.xfrc, names=it.cm.names)
    return out


def initial_residual(model: mujoco.MjModel, data: mujoco.MjData, qpos, ctrl, xfrc, *, names=None) -> np.ndarray:
    """The generalised force imbalance MuJoCo sees at t = 0 (N m | N): M qacc(0) from rest at ``qpos``.

    With the check's control (actuator gear, gain and clamping as MuJoCo applies them)
    and ``xfrc_applied`` (nbody x 6): mj_forward's ``qfrc_smooth`` (actuator + applied
    + passive - bias, xfrc_applied mapped in), which is M qacc when nothing constrains
    the arm. For small drift the drift is G(t) times this force: it is the sharpest
    evidence the simulator gives of how far the applied torques are from its own
    equilibrium. ``names`` (`sim.model.NameMap`): returned in arm joint order, else (nv,).
    """
    mujoco.mj_resetData(model, data)
    data.qpos[:] = qpos
    data.ctrl[:] = ctrl
    data.xfrc_applied[:] = xfrc
    mujoco.mj_forward(model, data)
    r = data.qfrc_smooth.copy()
    return names.joint_v(r) if names is not None else r


def linear_size(arm: ArmModel, tolerance: float) -> float:
    """The tolerance as a size for the linear model's validity: rad, or m over the arm's reach (prismatic only)."""
    if any(j.kind != PRISMATIC for j in arm.joints):
        return tolerance
    reach = sum(float(np.linalg.norm(b.pos)) + float(np.linalg.norm(b.com)) for b in arm.bodies) or 1.0
    return tolerance / reach


def mujoco_difference(it: _Prepared) -> float:
    """max_j |tau_eq - tau_mujoco|_j / max(tau_scale_j, tau_floor_j / MUJOCO_AGREEMENT): the analytic vs MuJoCo
    disagreement, relative to the torque scale (the sizes of the terms summed in each joint's torque,
    `analysis.roundoff`), or to the round-off floor where that is larger: a figure above `MUJOCO_AGREEMENT` is a
    difference beyond both (a joint whose torque is round-off of large, cancelling terms is not a disagreement)."""
    return relative_difference(it.tau_eq, it.tau_mujoco, it.tau_scale, floor=it.tau_floor, agreement=MUJOCO_AGREEMENT)


def _result(it: _Prepared, stability: Stability, analytic: Run | None, claimed: Run | None, notes) -> CaseResult:
    return CaseResult(
        case=it.case, arm=it.arm, loads=it.loads, tau_eq=tuple(map(float, it.tau_eq)),
        tau_recursive=tuple(map(float, it.tau_rec)), tau_mujoco=tuple(map(float, it.tau_mujoco)),
        mujoco_difference=mujoco_difference(it), tau_scale=tuple(map(float, it.tau_scale)), M=it.M, K=it.K,
        K_simulated=it.K_sim, load_xfrc=it.load_xfrc, integrator=_integrator_name(it.model),
        stability=stability, analytic=analytic, claimed=claimed, notes=tuple(notes), reactions=it.reactions,
        mujoco_bodies=tuple(int(b) for b in it.cm.names.body_id), switched_off=it.cm.switched_off,
        tau_floor=tuple(map(float, it.tau_floor)), q_simulated=tuple(map(float, it.q_sim)),
    )


def joint_effort(cm: CheckModel, ctrl: np.ndarray) -> np.ndarray:
    """Actuator effort at each joint (nq,), N m or N, for constant control of the driving motors.

    A motor's force does not depend on the state: gain x ctrl (clamped to
    ``ctrlrange`` as MuJoCo does), clamped to ``forcerange``, times the gear,
    clamped to the joint's ``actuatorfrcrange`` (the driver is the only actuator
    on the joint that pushes: `sim.model.prepare` switches the others off).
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
        if cm.joint_limit[j] is not None:
            out[j] = min(max(out[j], cm.joint_limit[j][0]), cm.joint_limit[j][1])
    return out


def check_scenario(scenario: Scenario, *, use_rollout: bool = True, nthread: int | None = None,
                   progress=None, log_every=None) -> list[CaseResult]:
    """Run every case of a scenario. ``progress(n_done, n_total)`` is called while preparing.

    ``log_every`` ('auto' or N, None for no log): the log that will be written of the
    results, counted in the memory estimate made before anything is simulated.
    """
    items = _prepare_all(scenario, progress)
    return run_prepared(items, use_rollout=use_rollout, nthread=nthread, log_every=log_every,
                        file=str(scenario.path))


def _prepare_all(scenario: Scenario, progress=None) -> list[_Prepared]:
    """Prepare every case, batched per (model, timestep), in scenario order."""
    groups: dict[tuple, list[int]] = {}
    for k, case in enumerate(scenario.cases):
        groups.setdefault((case.model_path, case.timestep), []).append(k)
    items: list[_Prepared | None] = [None] * len(scenario.cases)
    done = 0
    for (path, timestep), ks in groups.items():
        arm = scenario.arm(scenario.cases[ks[0]])
        cm = prepare(arm, path=path, timestep=timestep)
        for k in range(0, len(ks), 4096):  # bounded memory per batch
            chunk = ks[k:k + 4096]
            for i, it in zip(chunk, prepare_cases([scenario.cases[i] for i in chunk], arm, cm)):
                items[i] = it
            done += len(chunk)
            if progress:
                progress(done, len(scenario.cases))
    return items


def analytic_only(scenario: Scenario) -> list[CaseResult]:
    """The `torques` subcommand: both methods and MuJoCo's inverse dynamics, no simulation."""
    out = []
    for it in _prepare_all(scenario):
        resp = linear_response(it.M, it.K_sim, timestep=it.case.timestep, nstep=0,
                               integrator=_integrator_name(it.model))
        out.append(_result(it, resp.stability, None, None, it.notes))
    return out


def default_scenarios() -> list[Path]:
    """The shipped seed-report scenario(s), found inside the installed package."""
    from importlib.resources import as_file, files

    with as_file(files("eqcheck.models.scenarios")) as here:
        return sorted(Path(here).glob("*.toml"))
