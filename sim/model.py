"""The MuJoCo model an equilibrium check runs, with nothing left that could hold the arm.

Joint and tendon limits, contacts, equality constraints, friction loss, springs,
dampers (of joints and tendons), gravity compensation, fluid forces (density,
viscosity, wind) and MuJoCo's sleeping (a tree at rest stops being simulated) can
each hold a wrong torque still or slow its drift. They are
switched off here (and said so in ``notes``): limits, contacts, equalities, friction
loss, springs and dampers by MuJoCo's disable flags (with both the spring and the
damper flag set MuJoCo skips every passive force, fluid forces included), and the
fluid's density, viscosity and wind are also set to zero in the check's model, so
that no fluid force acts whatever a later MuJoCo gates by those flags; actuators that are not pure torque motors
(position and velocity servos, integrators, filters, muscles, plugins such as mujoco.pid) are turned into
motors so that the control is the joint effort itself, every other actuator (a second one on a joint, one on
another transmission) is switched off, and joints without a motor get one. Clamping of the control, of
the actuator's force (``forcerange``) and of the joint's total actuator force
(``actuatorfrcrange``) is left to MuJoCo, and a torque beyond any of them is
reported as saturation.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from eqcheck.models.arm import PRISMATIC, REVOLUTE, ArmModel
from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import build_spec, model_format, read_mjcf_spec

DISABLED = (
    mujoco.mjtDisableBit.mjDSBL_CONTACT,
    mujoco.mjtDisableBit.mjDSBL_LIMIT,
    mujoco.mjtDisableBit.mjDSBL_EQUALITY,
    mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS,
    mujoco.mjtDisableBit.mjDSBL_SPRING,
    mujoco.mjtDisableBit.mjDSBL_DAMPER,
    mujoco.mjtDisableBit.mjDSBL_AUTORESET,  # a diverging run must show as diverged, not restart from qpos0
    # with contacts, limits, equalities and friction loss off no constraint can exist (nefc = 0): skipping the
    # constraint stage changes no number (qacc is qacc_smooth either way; tests/test_rollout.py) and saves its time
    mujoco.mjtDisableBit.mjDSBL_CONSTRAINT,
)

# transmissions that apply the actuator's force to one joint's dof times the gear (for hinges and slides,
# jointinparent is the same transmission as joint)
_ON_JOINT = (mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_JOINTINPARENT)


def _readonly(a) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class NameMap:
    """Where the arm's joints and bodies are in a compiled MuJoCo model, found by NAME.

    Arm order is the `ArmModel`'s (``arm.joints``, ``arm.bodies``); MuJoCo compiles
    its bodies depth-first, so the two orders may differ and nothing may be taken
    by position. Arrays (int, read-only): ``joint_id`` (nq,) MuJoCo joint id of arm
    joint j; ``qpos_adr`` (nq,) its qpos address; ``dof_adr`` (nq,) its dof (qvel)
    address; ``body_id`` (nbody,) MuJoCo body id of arm body i. ``qpos0`` (model.nq,)
    is MuJoCo's reference configuration (every qpos the arm does not set).
    """

    joint_names: tuple[str, ...]
    body_names: tuple[str, ...]
    joint_id: np.ndarray
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    body_id: np.ndarray
    qpos0: np.ndarray

    def qpos(self, q) -> np.ndarray:
        """MuJoCo's qpos (... x model.nq) for arm joint coordinates ``q`` (... x nq), rad / m."""
        q = np.asarray(q, float)
        out = np.array(np.broadcast_to(self.qpos0, q.shape[:-1] + self.qpos0.shape))
        out[..., self.qpos_adr] = q
        return out

    def joint_q(self, qpos) -> np.ndarray:
        """Arm joint coordinates (... x nq) from MuJoCo's qpos (... x model.nq)."""
        return np.asarray(qpos)[..., self.qpos_adr]

    def joint_v(self, qvel) -> np.ndarray:
        """Arm joint velocities or generalised forces (... x nq) from a MuJoCo dof vector (... x nv)."""
        return np.asarray(qvel)[..., self.dof_adr]

    def joint_matrix(self, M) -> np.ndarray:
        """A dof x dof matrix (nv x nv, e.g. mj_fullM's) in arm joint order (nq x nq)."""
        return np.asarray(M)[np.ix_(self.dof_adr, self.dof_adr)]


def name_map(model: mujoco.MjModel, arm: ArmModel) -> NameMap:
    """The `NameMap` of ``arm`` in ``model``; ValueError when the two describe different trees.

    Every arm joint must be a MuJoCo hinge (revolute) or slide (prismatic) joint of
    the same name on the body of the same name, every arm body a MuJoCo body of the
    same name with the same parent, and every MuJoCo dof an arm joint.
    """
    obj = mujoco.mjtObj

    def find(kind, name, what):
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise ValueError(f"the simulated model has no {what} named {name!r} (the arm description has one)")
        return i

    body_id = [find(obj.mjOBJ_BODY, b.name, "body") for b in arm.bodies]
    for b, bid in zip(arm.bodies, body_id):
        mj_parent = int(model.body_parentid[bid])
        want = 0 if b.parent < 0 else body_id[b.parent]
        if mj_parent != want:
            raise ValueError(f"body {b.name!r}: parent in the simulated model is "
                             f"{mujoco.mj_id2name(model, obj.mjOBJ_BODY, mj_parent)!r}, in the arm description "
                             f"{arm.bodies[b.parent].name if b.parent >= 0 else 'world'!r}")
    joint_id = []
    kinds = {REVOLUTE: mujoco.mjtJoint.mjJNT_HINGE, PRISMATIC: mujoco.mjtJoint.mjJNT_SLIDE}
    for j, bi in zip(arm.joints, arm.joint_bodies):
        jid = find(obj.mjOBJ_JOINT, j.name, "joint")
        if int(model.jnt_type[jid]) != int(kinds[j.kind]):
            raise ValueError(f"joint {j.name!r}: {j.kind} in the arm description, MuJoCo type "
                             f"{mujoco.mjtJoint(int(model.jnt_type[jid])).name} in the simulated model")
        if int(model.jnt_bodyid[jid]) != body_id[bi]:
            raise ValueError(f"joint {j.name!r}: moves body {arm.bodies[bi].name!r} in the arm description, "
                             f"{mujoco.mj_id2name(model, obj.mjOBJ_BODY, int(model.jnt_bodyid[jid]))!r} "
                             "in the simulated model")
        joint_id.append(jid)
    dof_adr = [int(model.jnt_dofadr[i]) for i in joint_id]
    extra = sorted(set(range(model.nv)) - set(dof_adr))
    if extra:
        names = sorted({mujoco.mj_id2name(model, obj.mjOBJ_JOINT, int(model.dof_jntid[d])) or f"joint{model.dof_jntid[d]}"
                        for d in extra})
        raise ValueError(f"the simulated model has degrees of freedom the arm description lacks: joints {names}")
    return NameMap(
        joint_names=arm.joint_names, body_names=tuple(b.name for b in arm.bodies),
        joint_id=_readonly(np.array(joint_id, int).reshape(arm.nq)),
        qpos_adr=_readonly(np.array([model.jnt_qposadr[i] for i in joint_id], int).reshape(arm.nq)),
        dof_adr=_readonly(np.array(dof_adr, int).reshape(arm.nq)),
        body_id=_readonly(np.array(body_id, int).reshape(len(arm.bodies))),
        qpos0=_readonly(np.array(model.qpos0, float)),
    )


@dataclass(frozen=True)
class CheckModel:
    """A compiled model ready for the check, and how joint efforts map to controls.

    ``drive[j]`` is the actuator index that drives joint j (arm order) and
    ``scale[j]`` the joint effort per unit control (gear x gain), so
    ``ctrl[drive[j]] = tau[j] / scale[j]``. ``ctrl_limit[j]`` is (lo, hi) of
    that actuator's control, or None when unlimited; ``force_limit[j]`` (lo, hi)
    of its force (``forcerange``, N m | N at the actuator), or None;
    ``joint_limit[j]`` (lo, hi) of the total actuator effort on joint j (the
    joint's ``actuatorfrcrange``, N m | N at the joint, which MuJoCo clamps the sum
    of the actuators' forces on the joint to), or None. ``names`` maps arm joints,
    dofs and bodies to MuJoCo's (built once per model, by name).
    """

    model: mujoco.MjModel
    drive: tuple[int, ...]
    scale: tuple[float, ...]
    ctrl_limit: tuple[tuple[float, float] | None, ...]
    force_limit: tuple[tuple[float, float] | None, ...]
    joint_limit: tuple[tuple[float, float] | None, ...]  # per arm joint: its actuatorfrcrange, or None
    notes: tuple[str, ...]
    source: str
    names: NameMap
    switched_off: tuple[tuple[str, str], ...] = ()  # (short label, its note) of what could hold the arm, now off


def _spec_for(path: Path | None, arm: ArmModel) -> mujoco.MjSpec:
    if path is not None and model_format(path) == "mjcf":
        return read_mjcf_spec(path)  # the same spec the arm description was read from
    # CAD and URDF: the project's builder from the arm description (names kept), without the visuals: its
    # inertials are explicit and its geoms never collide, so they change nothing but the cost of a step
    return build_spec(arm, visuals=False)


def prepare(arm: ArmModel, *, path: str | Path | None = None, timestep: float = 0.001) -> CheckModel:
    """Compile the check model for ``arm`` (from the user's MJCF file when ``path`` is one)."""
    path = Path(path) if path is not None else None
    spec = _spec_for(path, arm)
    notes: list[str] = list(arm.notes)  # what reading the model file found (dropped meshes, references, gravity)
    off: list[tuple[str, str]] = []  # what was switched off: (short label for a table, the note)

    def switch_off(label: str, note: str) -> None:
        notes.append(note)
        off.append((label, note))

    joint_names = arm.joint_names
    # joints of the spec, by name, to attach motors where none exists
    actuated: dict[str, mujoco.MjsActuator] = {}
    for a in spec.actuators:
        if a.trntype in _ON_JOINT and a.target in joint_names and a.target not in actuated:
            actuated[a.target] = a
    plugged: list[tuple[mujoco.MjsActuator, str]] = []  # actuators a plugin drove, and the plugin (now removed)
    for a in spec.actuators:
        if a.trntype not in _ON_JOINT or actuated.get(a.target) is not a:
            # any other actuator must not push: a motor of zero gain (no bias, no activation, no plugin)
            label, note = _not_the_driver(a, actuated)
            plugin = _to_torque_motor(a)
            a.gainprm = [0.0] * len(a.gainprm)
            if plugin:
                plugged.append((a, plugin))
                note += f" (it was driven by plugin {plugin}, removed)"
            switch_off(label, note)
    for name in joint_names:
        a = actuated.get(name)
        if a is None:
            a = spec.add_actuator(name=f"eqcheck_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_motor()
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            notes.append(f"joint {name} has no actuator: added an unrated motor eqcheck_{name}")
            actuated[name] = a
        elif not _is_motor(a):
            kind = _servo_kind(a)
            plugin = _to_torque_motor(a)
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            why = (f"driven by plugin {plugin}, removed for the check: its feedback would hold a wrong torque"
                   if plugin else "not a torque motor: its feedback would hold a wrong torque")
            if plugin:
                plugged.append((a, plugin))
            switch_off(f"{kind} actuator {a.name or name} (run as a torque motor)",
                       f"actuator {a.name or name} ({why}) runs as an unrated torque motor for the check")
    _remove_plugins(spec, plugged)
    if path is not None and spec.option.timestep != timestep and _states_timestep(path, spec):
        notes.append(f"the model's timestep {spec.option.timestep:g} s (<option timestep>) is replaced by the "
                     f"check's {timestep:g} s (set it with the scenario's [check] timestep or --timestep)")
    with warnings.catch_warnings(record=True) as said:  # the Python bindings turn compiler warnings into these
        warnings.simplefilter("always")
        try:
            model = spec.compile()
        except ValueError as e:  # what the conversions above could not make compilable: one line, bad input
            what = "; ".join(f"actuator {a.name} was driven by plugin {p}" for a, p in plugged)
            raise InputError(str(path) if path else arm.source, "",
                             f"MuJoCo cannot compile the check's model{f' ({what})' if what else ''}: "
                             f"{' '.join(str(e).split())}") from None
    for w in dict.fromkeys(str(w.message) for w in said):
        notes.append(f"MuJoCo warned while compiling the model, i.e. at its zero pose q = 0, not the case's: {w}")
    model.opt.timestep = timestep
    for bit in DISABLED:
        model.opt.disableflags |= int(bit)
    model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    if model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_ACTUATION):
        model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
        notes.append("the model disables actuation (<flag actuation=\"disable\"/>): enabled for the check, "
                     "whose motors apply the holding torques")
    sleep = getattr(mujoco.mjtEnableBit, "mjENBL_SLEEP", None)  # MuJoCo >= 3.4 (the package allows 3.3.6)
    if sleep is not None and model.opt.enableflags & int(sleep):
        model.opt.enableflags &= ~int(sleep)
        switch_off("sleeping", "sleeping (<flag sleep=\"enable\"/>) switched off for the check (a tree put to "
                               "sleep stops moving: it would freeze a slow drift)")
    if model.opt.disableactuator:  # a bit per actuator group: its actuators apply no force
        groups = [g for g in range(31) if model.opt.disableactuator >> g & 1]
        model.opt.disableactuator = 0
        notes.append(f"the model disables actuator groups {groups} (actuatorgroupdisable): enabled for the check, "
                     "whose motors apply the holding torques")
    for label, note in _held_by(model):
        switch_off(label, note)
    model.opt.density, model.opt.viscosity, model.opt.wind = 0.0, 0.0, np.zeros(3)  # no fluid forces (noted above)
    if np.any(model.jnt_actfrclimited):
        limited = _names(model, mujoco.mjtObj.mjOBJ_JOINT, np.flatnonzero(model.jnt_actfrclimited))
        notes.append(f"joints {limited} limit the total actuator force on them (actuatorfrcrange): kept, as MuJoCo "
                     "clamps it; a torque beyond it is reported as saturated and fails")
    if np.any(model.body_gravcomp != 0):
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in np.flatnonzero(model.body_gravcomp)]
        model.body_gravcomp[:] = 0
        switch_off(f"gravity compensation ({', '.join(map(str, names))})",
                   f"gravity compensation of bodies {names} switched off (it would hold the arm)")
    names = name_map(model, arm)
    drive, scale, climit, flimit, jlimit = [], [], [], [], []
    for jid in names.joint_id:
        aid = next(i for i in range(model.nu)
                   if int(model.actuator_trntype[i]) in map(int, _ON_JOINT) and model.actuator_trnid[i, 0] == jid
                   and model.actuator_gainprm[i, 0] != 0)
        drive.append(aid)
        scale.append(float(model.actuator_gear[aid, 0] * model.actuator_gainprm[aid, 0]))
        climit.append(tuple(map(float, model.actuator_ctrlrange[aid])) if model.actuator_ctrllimited[aid] else None)
        flimit.append(tuple(map(float, model.actuator_forcerange[aid])) if model.actuator_forcelimited[aid] else None)
        jlimit.append(tuple(map(float, model.jnt_actfrcrange[jid])) if model.jnt_actfrclimited[jid] else None)
    return CheckModel(model, tuple(drive), tuple(scale), tuple(climit), tuple(flimit), tuple(jlimit), tuple(notes),
                      str(path) if path else arm.source, names, tuple(off))


def _states_timestep(path: Path, spec: mujoco.MjSpec) -> bool:
    """Whether the MJCF file ``path`` (read into ``spec``) sets its own timestep: one other than MuJoCo's
    default, or an ``<option timestep>`` in the file itself or a file it includes (a CAD or URDF file has
    none)."""
    if model_format(path) != "mjcf":
        return False
    if spec.option.timestep != mujoco.MjSpec().option.timestep:
        return True
    from eqcheck.models.mjcf_files import model_trees

    return any("timestep" in el.attrib for _, root in model_trees(path) for el in root.iter("option"))


def _is_motor(a) -> bool:
    return (a.dyntype == mujoco.mjtDyn.mjDYN_NONE and a.gaintype == mujoco.mjtGain.mjGAIN_FIXED
            and a.biastype == mujoco.mjtBias.mjBIAS_NONE and a.gainprm[0] != 0 and not a.plugin.active)


def _to_torque_motor(a: mujoco.MjsActuator) -> str | None:
    """Make actuator ``a`` a plain torque motor of its own gear, in place: no dynamics, gain 1, no bias, no
    activation state (MuJoCo refuses an ``actrange`` without dynamics) and no plugin. Returns the name of
    the plugin that drove it (its instance is still in the spec: `_remove_plugins`), or None."""
    plugin = (a.plugin.plugin_name or a.plugin.name or "(unnamed)") if a.plugin.active else None
    gear = float(a.gear[0])
    a.set_to_motor()
    a.gear = [gear, 0, 0, 0, 0, 0]
    a.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE
    a.actrange = [0.0, 0.0]
    a.actdim = -1  # MuJoCo's default: the dynamics' own (none)
    a.actearly = False
    a.inheritrange = 0.0  # a position servo's control range taken from its joint's: not a torque's
    a.plugin.active = False
    return plugin


def _remove_plugins(spec: mujoco.MjSpec, plugged) -> None:
    """Delete from ``spec`` the plugin instances of the actuators `_to_torque_motor` took them from (an
    instance left without its actuator fails MuJoCo's compile): an instance named in ``<extension>`` is
    referenced by name, an inline ``<plugin>`` of the actuator is the instance itself (the same id)."""
    if not plugged:
        return
    names = {a.plugin.name for a, _ in plugged if a.plugin.name}
    ids = {a.plugin.id for a, _ in plugged if not a.plugin.name}
    for p in [p for p in spec.plugins if (p.name and p.name in names) or (not p.name and p.id in ids)]:
        spec.delete(p)


def _not_the_driver(a: mujoco.MjsActuator, drivers: dict[str, mujoco.MjsActuator]) -> tuple[str, str]:
    """(short label, note) of an actuator that is not its joint's driver, saying what it acts on."""
    name = a.name or "(unnamed)"
    if a.trntype in _ON_JOINT and a.target in drivers:
        driver = drivers[a.target].name or "(unnamed)"
        return (f"actuator {name} (second actuator on joint {a.target})",
                f"actuator {name} is a second actuator on joint {a.target} (driven by {driver}): switched off "
                "for the check")
    trn = {mujoco.mjtTrn.mjTRN_TENDON: "tendon", mujoco.mjtTrn.mjTRN_SITE: "site",
           mujoco.mjtTrn.mjTRN_BODY: "body", mujoco.mjtTrn.mjTRN_SLIDERCRANK: "slider-crank"}.get(a.trntype, "joint")
    return (f"actuator {name} (drives no joint of the arm)",
            f"actuator {name} acts on {trn} {a.target or '(none)'}, not on a joint of the arm: switched off "
            "for the check")


def _servo_kind(a) -> str:
    """What an actuator that is not a plain torque motor is: 'plugin <name>', 'position', 'velocity',
    'integrator', 'filtered', 'muscle' or 'non-motor'."""
    if a.plugin.active:
        return f"plugin {a.plugin.plugin_name or a.plugin.name}"
    if a.dyntype == mujoco.mjtDyn.mjDYN_INTEGRATOR:
        return "integrator"
    if a.dyntype == mujoco.mjtDyn.mjDYN_MUSCLE or a.gaintype == mujoco.mjtGain.mjGAIN_MUSCLE:
        return "muscle"
    if a.dyntype != mujoco.mjtDyn.mjDYN_NONE:
        return "filtered"
    if a.biastype == mujoco.mjtBias.mjBIAS_AFFINE and a.biasprm[1] != 0:
        return "position"
    if a.biastype == mujoco.mjtBias.mjBIAS_AFFINE and a.biasprm[2] != 0:
        return "velocity"
    return "non-motor"


def _names(model: mujoco.MjModel, kind, ids) -> list[str]:
    return [mujoco.mj_id2name(model, kind, int(i)) or f"#{int(i)}" for i in ids]


def _any_row(a) -> np.ndarray:
    """Per element (first axis): any nonzero coefficient (scalars or polynomial rows)."""
    a = np.asarray(a)
    return np.any(a.reshape(len(a), -1) != 0, axis=1) if a.size else np.zeros(len(a), bool)


def _held_by(model: mujoco.MjModel) -> list[tuple[str, str]]:
    """(short label, note) of what the source model had that could hold the arm or slow its drift (now off)."""
    out = []
    if np.any(model.jnt_limited):
        out.append(("joint limits", "joint limits switched off for the check (a limit can hold a wrong torque)"))
    if np.any(_any_row(model.dof_damping)) or np.any(_any_row(model.dof_dampingpoly)):
        out.append(("joint damping", "joint damping switched off for the check (it would slow the drift)"))
    if np.any(_any_row(model.jnt_stiffness)) or np.any(_any_row(model.jnt_stiffnesspoly)):
        out.append(("joint springs", "joint springs switched off for the check"))
    if np.any(model.dof_frictionloss != 0):
        out.append(("joint friction loss",
                    "joint friction loss switched off for the check (it would hold a wrong torque)"))
    if model.neq:
        out.append((f"{model.neq} equality constraints", f"{model.neq} equality constraints switched off for the check"))
    colliding = int(np.sum((model.geom_contype != 0) | (model.geom_conaffinity != 0)))
    if colliding:
        out.append((f"contacts ({colliding} geoms)",
                    f"contacts switched off for the check ({colliding} geoms could collide)"))
    if model.ntendon:
        T = mujoco.mjtObj.mjOBJ_TENDON
        for label, what, mask, why in (
            ("springs", "springs (stiffness)", _any_row(model.tendon_stiffness) | _any_row(model.tendon_stiffnesspoly),
             "a spring can hold a wrong torque"),
            ("damping", "damping", _any_row(model.tendon_damping) | _any_row(model.tendon_dampingpoly),
             "it would slow the drift"),
            ("limits", "limits", np.asarray(model.tendon_limited) != 0, "a limited tendon can hold a wrong torque"),
            ("friction loss", "friction loss", _any_row(model.tendon_frictionloss), "it would hold a wrong torque"),
        ):
            if np.any(mask):
                names = _names(model, T, np.flatnonzero(mask))
                out.append((f"tendon {label} ({', '.join(names)})",
                            f"tendon {what} of {names} switched off for the check ({why})"))
    fluid = [f"{k} {v:g}" for k, v in (("density", model.opt.density), ("viscosity", model.opt.viscosity)) if v]
    if np.any(model.opt.wind):
        fluid.append(f"wind {list(map(float, model.opt.wind))} m/s")
    if fluid:
        out.append((f"fluid forces ({', '.join(f.split(' ')[0] for f in fluid)})",
                    f"fluid forces switched off for the check ({', '.join(fluid)}: drag would slow the drift, "
                    "wind would push the arm)"))
    return out
