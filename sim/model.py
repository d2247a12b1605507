"""The MuJoCo model an equilibrium check runs, with nothing left that could hold the arm.

Joint limits, contacts, equality constraints, friction loss, springs, dampers
and gravity compensation can each hold a wrong torque still. They are switched
off here (and said so in ``notes``); actuators that are not pure torque motors
(position servos, filters) are turned into motors so that the control is the
joint effort itself; joints without a motor get one. Clamping of the control is
left to MuJoCo, and a torque beyond the rating is reported as saturation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from eqcheck.models.arm import ArmModel
from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import build_spec

DISABLED = (
    mujoco.mjtDisableBit.mjDSBL_CONTACT,
    mujoco.mjtDisableBit.mjDSBL_LIMIT,
    mujoco.mjtDisableBit.mjDSBL_EQUALITY,
    mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS,
    mujoco.mjtDisableBit.mjDSBL_SPRING,
    mujoco.mjtDisableBit.mjDSBL_DAMPER,
    mujoco.mjtDisableBit.mjDSBL_AUTORESET,  # a diverging run must show as diverged, not restart from qpos0
)


@dataclass(frozen=True)
class CheckModel:
    """A compiled model ready for the check, and how joint efforts map to controls.

    ``drive[j]`` is the actuator index that drives joint j (model order) and
    ``scale[j]`` the joint effort per unit control (gear x gain), so
    ``ctrl[drive[j]] = tau[j] / scale[j]``. ``ctrl_limit[j]`` is (lo, hi) of
    that actuator's control, or None when unlimited.
    """

    model: mujoco.MjModel
    drive: tuple[int, ...]
    scale: tuple[float, ...]
    ctrl_limit: tuple[tuple[float, float] | None, ...]
    force_limit: tuple[tuple[float, float] | None, ...]
    notes: tuple[str, ...]
    source: str


def _spec_for(path: Path | None, arm: ArmModel) -> mujoco.MjSpec:
    if path is not None and path.suffix.lower() in (".xml", ".mjcf"):
        try:
            return mujoco.MjSpec.from_file(str(path))
        except Exception as e:  # MuJoCo raises ValueError/RuntimeError with its own message
            raise InputError(str(path), "", f"MuJoCo cannot load this MJCF: {' '.join(str(e).split())}") from None
    return build_spec(arm)


def prepare(arm: ArmModel, *, path: str | Path | None = None, timestep: float = 0.001) -> CheckModel:
    """Compile the check model for ``arm`` (from the user's MJCF file when ``path`` is one)."""
    path = Path(path) if path is not None else None
    spec = _spec_for(path, arm)
    notes: list[str] = []
    joint_names = arm.joint_names
    # joints of the spec, by name, to attach motors where none exists
    actuated: dict[str, mujoco.MjsActuator] = {}
    for a in spec.actuators:
        if a.trntype == mujoco.mjtTrn.mjTRN_JOINT and a.target in joint_names and a.target not in actuated:
            actuated[a.target] = a
    for a in spec.actuators:
        if a.trntype != mujoco.mjtTrn.mjTRN_JOINT or actuated.get(a.target) is not a:
            # any other actuator must not push: zero gain and bias
            a.set_to_motor()
            a.gainprm = [0.0] * len(a.gainprm)
            notes.append(f"actuator {a.name or '(unnamed)'} is not the driver of a model joint: switched off")
    for name in joint_names:
        a = actuated.get(name)
        if a is None:
            a = spec.add_actuator(name=f"eqcheck_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_motor()
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            notes.append(f"joint {name} has no actuator: added an unrated motor eqcheck_{name}")
            actuated[name] = a
        elif not _is_motor(a):
            gear = a.gear[0]
            a.set_to_motor()
            a.gear = [gear, 0, 0, 0, 0, 0]
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            notes.append(f"actuator {a.name or name} (not a torque motor: its feedback would hold a wrong torque) "
                         "runs as an unrated torque motor for the check")
    model = spec.compile()
    model.opt.timestep = timestep
    for bit in DISABLED:
        model.opt.disableflags |= int(bit)
    model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    notes.extend(_held_by(model))
    if np.any(model.body_gravcomp != 0):
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in np.flatnonzero(model.body_gravcomp)]
        model.body_gravcomp[:] = 0
        notes.append(f"gravity compensation of bodies {names} switched off (it would hold the arm)")
    drive, scale, climit, flimit = [], [], [], []
    for j, name in enumerate(joint_names):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            jid = j
        aid = next(i for i in range(model.nu)
                   if model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[i, 0] == jid
                   and model.actuator_gainprm[i, 0] != 0)
        drive.append(aid)
        scale.append(float(model.actuator_gear[aid, 0] * model.actuator_gainprm[aid, 0]))
        climit.append(tuple(map(float, model.actuator_ctrlrange[aid])) if model.actuator_ctrllimited[aid] else None)
        flimit.append(tuple(map(float, model.actuator_forcerange[aid])) if model.actuator_forcelimited[aid] else None)
    return CheckModel(model, tuple(drive), tuple(scale), tuple(climit), tuple(flimit), tuple(notes),
                      str(path) if path else arm.source)


def _is_motor(a) -> bool:
    return (a.dyntype == mujoco.mjtDyn.mjDYN_NONE and a.gaintype == mujoco.mjtGain.mjGAIN_FIXED
            and a.biastype == mujoco.mjtBias.mjBIAS_NONE and a.gainprm[0] != 0)


def _held_by(model: mujoco.MjModel) -> list[str]:
    """Notes on what the source model had that could hold the arm (now switched off)."""
    out = []
    if np.any(model.jnt_limited):
        out.append("joint limits switched off for the check (a limit can hold a wrong torque)")
    if np.any(model.dof_damping != 0):
        out.append("joint damping switched off for the check (it would slow the drift)")
    if np.any(model.jnt_stiffness != 0):
        out.append("joint springs switched off for the check")
    if np.any(model.dof_frictionloss != 0):
        out.append("joint friction loss switched off for the check (it would hold a wrong torque)")
    if model.neq:
        out.append(f"{model.neq} equality constraints switched off for the check")
    colliding = int(np.sum((model.geom_contype != 0) | (model.geom_conaffinity != 0)))
    if colliding:
        out.append(f"contacts switched off for the check ({colliding} geoms could collide)")
    return out
