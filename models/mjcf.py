"""MJCF both ways: build a MuJoCo model from an `ArmModel` with `mujoco.MjSpec`, and
read any serial-chain MJCF file back into an `ArmModel`.

The built model has one body per moving assembly (welded parts already combined
in `models.cad`), hinge/slide joints with the CAD limits, one ``motor`` actuator
per driven joint (gear from the file, ``ctrlrange`` from the rating), visual
geoms that never collide, named sites at the joint frames and centres of mass.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from eqcheck.models.arm import PRISMATIC, REVOLUTE, ArmModel, Body, Geometry, Joint, Motor, PartFrame
from eqcheck.models.errors import InputError, not_a_file
from eqcheck.models.mjcf_assets import drop_missing_assets
from eqcheck.models.mujoco_log import captured, nan_attribute
from eqcheck.models.transforms import axis_angle_to_mat, mat_to_quat, quat_to_mat

VISUAL_CLASS = "visual"
_GEOM = {
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
}


def build_spec(arm: ArmModel, *, timestep: float = 0.001, visuals: bool = True) -> mujoco.MjSpec:
    """An `mujoco.MjSpec` of the arm: SI, radians, explicit inertials, non-colliding visuals.

    ``visuals=False``: no geoms and no sites (the joint frames and centres of mass shown in a viewer): the
    same dynamics bit for bit (the inertials are explicit and nothing collides), without the cost of placing
    them at every step; what the equilibrium check simulates."""
    spec = mujoco.MjSpec()
    spec.modelname = arm.name or "arm"
    spec.comment = f"Built by eqcheck from {arm.source or 'an ArmModel'}. Units: SI (m, kg, s, rad)."
    spec.compiler.degree = False
    spec.compiler.autolimits = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.gravity = list(arm.gravity)
    spec.option.timestep = timestep

    visual = spec.add_default(VISUAL_CLASS, spec.default)
    visual.geom.contype = 0
    visual.geom.conaffinity = 0
    visual.geom.group = 1
    visual.geom.density = 0.0
    visual.geom.mass = 0.0
    spec.default.site.group = 4
    spec.default.site.size = [0.005, 0.005, 0.005]

    scale = _length_scale(arm)
    bodies: list[mujoco.MjsBody] = []
    for i, b in enumerate(arm.bodies):
        parent = spec.worldbody if b.parent < 0 else bodies[b.parent]
        sb = parent.add_body(name=b.name, pos=list(b.pos), quat=list(b.quat))
        sb.explicitinertial = True
        sb.mass = b.mass
        sb.ipos = list(b.com)
        if _massless(b):  # a frame fixed to its parent (a reference part, a URDF link without <inertial>)
            sb.inertia = [0.0, 0.0, 0.0]  # (fullinertia refuses the zero matrix; a massless fixed body is fine)
        elif (eig := np.linalg.eigh(np.asarray(b.inertia, float))).eigenvalues[0] <= 0:  # a point mass or rod
            # (fullinertia refuses it); only a fixed body can be one (a moving body's is checked on reading): its
            # principal axes
            moments, axes = eig
            axes[:, 2] *= np.sign(np.linalg.det(axes))  # a rotation
            sb.inertia = [max(float(x), 0.0) for x in moments]
            sb.iquat = list(mat_to_quat(axes))
        else:
            inertia = np.asarray(b.inertia)
            sb.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
                              inertia[1, 2]]
        sb.gravcomp = b.gravcomp
        for j in b.joints:
            sj = sb.add_joint(
                name=j.name,
                type=mujoco.mjtJoint.mjJNT_HINGE if j.kind == REVOLUTE else mujoco.mjtJoint.mjJNT_SLIDE,
                axis=list(j.axis),
                pos=list(j.anchor),
            )
            if j.range is not None:
                sj.limited = mujoco.mjtLimited.mjLIMITED_TRUE
                sj.range = list(j.range)
            else:
                sj.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            sj.damping = [j.damping, 0.0, 0.0]  # MuJoCo >= 4: polynomial coefficients, linear first
            sj.stiffness = [j.stiffness, 0.0, 0.0]
            sj.frictionloss = j.frictionloss
            sj.armature = j.armature
            if visuals:
                sb.add_site(name=f"{j.name}_frame", pos=list(j.anchor))
        if visuals:
            sb.add_site(name=f"{b.name}_com", pos=list(b.com))
            for k, g in enumerate(b.geoms or _default_geoms(arm, i, scale)):
                _add_geom(spec, sb, g, f"{b.name}_geom{k}")
        bodies.append(sb)

    for m in arm.motors:
        a = spec.add_actuator(name=m.name, target=m.joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_motor()
        a.gear = [m.gear, 0, 0, 0, 0, 0]
        if m.rating is not None:
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.ctrlrange = [-m.rating, m.rating]
        else:
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec


def _massless(b) -> bool:
    """No mass and no inertia: a frame that adds nothing (only a body without joints may be one)."""
    return b.mass == 0.0 and not np.any(np.asarray(b.inertia))


def build_model(arm: ArmModel, *, timestep: float = 0.001) -> mujoco.MjModel:
    """Compile `build_spec` (the MjModel the equilibrium check runs)."""
    return build_spec(arm, timestep=timestep).compile()


MJCF_SUFFIXES = (".xml", ".mjcf")  # what `model_format` reads back as MJCF


def check_mjcf_name(path: str | Path, *, field: str = "") -> None:
    """InputError (naming ``field``, where the name was given) unless the file name ``path`` ends in .xml or
    .mjcf (any case): an MJCF written under another format's name (arm.urdf, arm.toml) would be read back as
    that format, or not at all."""
    suffix = Path(path).suffix
    if suffix.lower() not in MJCF_SUFFIXES:
        raise InputError(str(path), field, f"the output is MJCF, but the suffix {suffix or '(none)'!r} is not MJCF's: "
                                        "give a file name ending in .xml or .mjcf")


def write_mjcf(arm: ArmModel, path: str | Path, *, timestep: float = 0.001) -> Path:
    """Write the MJCF XML of the arm to ``path`` (atomically) and return it; ``path`` ends in .xml or
    .mjcf (`check_mjcf_name`: else an InputError).

    Raises `eqcheck.models.errors.OutputError` when ``path`` cannot be written (a
    directory, a missing or read-only folder, a full disk); nothing is left behind.
    """
    from eqcheck.models.outfile import check_output_file, write_atomic

    check_output_file(path)  # before the build: a bad path is reported first
    check_mjcf_name(path)
    spec = build_spec(arm, timestep=timestep)
    spec.compile()
    xml = _restore_precision(spec.to_xml(), arm)
    return write_atomic(path, xml)


def _num(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _restore_precision(xml: str, arm: ArmModel) -> str:
    """Rewrite the physical attributes of MuJoCo's XML (6 significant digits) at full precision.

    MuJoCo's writer rounds numbers to 6 digits; a CAD round trip must not lose
    mass properties or kinematics, so bodies, inertials, joints and sites are
    written again with the shortest exact representation of every double.
    """
    import xml.etree.ElementTree as ET

    root = ET.fromstring(xml)
    by_name = {b.name: b for b in arm.bodies}
    joints = {j.name: j for j in arm.joints}
    for el in root.iter("body"):
        b = by_name.get(el.get("name"))
        if b is None:
            continue
        el.set("pos", _num(b.pos))
        el.set("quat", _num(b.quat))
        inertial = el.find("inertial")
        if inertial is not None:
            i = np.asarray(b.inertia)
            for k in ("quat", "diaginertia", "fullinertia"):
                inertial.attrib.pop(k, None)
            inertial.set("pos", _num(b.com))
            inertial.set("mass", repr(float(b.mass)))
            if _massless(b):
                inertial.set("diaginertia", "0 0 0")
            else:
                inertial.set("fullinertia", _num([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]))
        for jel in el.findall("joint"):
            j = joints.get(jel.get("name"))
            if j is not None:
                jel.set("axis", _num(j.axis))
                jel.set("pos", _num(j.anchor))
                if j.range is not None:
                    jel.set("range", _num(j.range))
        for sel in el.findall("site"):
            name = sel.get("name", "")
            if name == f"{b.name}_com":
                sel.set("pos", _num(b.com))
    for el in root.iter("general"):
        m = next((m for m in arm.motors if m.name == el.get("name")), None)
        if m is not None:
            el.set("gear", repr(float(m.gear)))
            if m.rating is not None:
                el.set("ctrlrange", _num((-m.rating, m.rating)))
    opt = root.find("option")
    if opt is not None:
        opt.set("gravity", _num(arm.gravity))
    root.insert(0, ET.Comment(f" Built by eqcheck from {arm.source or 'an ArmModel'} with mujoco.MjSpec. "
                              "Units: SI (m, kg, s, rad; N, N m). Visual geoms never collide. "))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _length_scale(arm: ArmModel) -> float:
    """A characteristic size of the arm (m), for default visual radii."""
    spans = [np.linalg.norm(b.pos) for b in arm.bodies] + [np.linalg.norm(b.com) for b in arm.bodies]
    return max(max(spans, default=0.0), 1e-3)


def _default_geoms(arm: ArmModel, i: int, scale: float) -> list[Geometry]:
    """Capsules from the body frame to each child joint, or to twice the centre of mass at the tip."""
    b = arm.bodies[i]
    r = 0.02 * scale
    start = np.asarray(b.joints[0].anchor) if b.joints else np.zeros(3)
    ends = [np.asarray(c.pos) for c in arm.bodies if c.parent == i]
    if not ends and np.linalg.norm(b.com) > 1e-9:
        ends = [2.0 * np.asarray(b.com) - start]
    out = [Geometry("sphere", (1.5 * r,), pos=tuple(start), rgba=(0.3, 0.3, 0.35, 1))]
    for e in ends:
        if np.linalg.norm(e - start) > 1e-9:
            out.append(Geometry("capsule", (r,), fromto=tuple(np.concatenate([start, e]))))
    return out


def _add_geom(spec, body, g: Geometry, name: str) -> None:
    geom = body.add_geom(default=spec.find_default(VISUAL_CLASS), name=name, type=_GEOM[g.shape], rgba=list(g.rgba))
    if g.fromto is not None:
        geom.fromto = list(g.fromto)
        geom.size = [g.size[0], 0, 0]
    else:
        geom.pos = list(g.pos)
        geom.quat = list(g.quat)
        geom.size = list(g.size) + [0] * (3 - len(g.size))


# -- MJCF input -----------------------------------------------------------------------


def _name(model: mujoco.MjModel, kind, i: int, prefix: str) -> str:
    n = mujoco.mj_id2name(model, kind, i)
    return n if n else f"{prefix}{i}"


def refusals(model: mujoco.MjModel, source: str = "") -> None:
    """Raise `InputError` for what the statics of a tree of one-dof joints cannot represent.

    Ball and free joints; active equality constraints (joint and tendon couplings,
    connect/weld loop closures); actuators on tendons (they couple joints);
    flexes; fluid forces that act at rest (``option density``, ``wind``). Each
    message says what and where; nothing is silently turned into another model.
    """
    obj = mujoco.mjtObj
    for ji in range(model.njnt):
        jtype = int(model.jnt_type[ji])
        if jtype not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            kind = {0: "free", 1: "ball"}.get(jtype, str(jtype))
            body = _name(model, obj.mjOBJ_BODY, int(model.jnt_bodyid[ji]), "body")
            raise InputError(source, f"joint {_name(model, obj.mjOBJ_JOINT, ji, 'joint')!r} (body {body!r})",
                             f"unsupported joint type {kind!r}: only hinge and slide joints are supported "
                             "(a floating or ball-jointed body has no static holding torque)")
    kinds = {int(mujoco.mjtEq.mjEQ_CONNECT): ("connect", obj.mjOBJ_BODY), int(mujoco.mjtEq.mjEQ_WELD): ("weld", obj.mjOBJ_BODY),
             int(mujoco.mjtEq.mjEQ_JOINT): ("joint", obj.mjOBJ_JOINT), int(mujoco.mjtEq.mjEQ_TENDON): ("tendon", obj.mjOBJ_TENDON)}
    for k in range(model.neq):
        if not model.eq_active0[k]:
            continue
        kind, o = kinds.get(int(model.eq_type[k]), (str(int(model.eq_type[k])), None))
        between = ""
        if o is not None:
            ids = [int(model.eq_obj1id[k]), int(model.eq_obj2id[k])]
            between = " between " + " and ".join(repr(_name(model, o, i, kind)) for i in ids if i >= 0)
        what = ("couples joints" if kind in ("joint", "tendon") else "closes a kinematic loop")
        raise InputError(source, f"equality {_name(model, obj.mjOBJ_EQUALITY, k, 'equality')!r}",
                         f"{kind} constraint{between} {what}: the statics of a tree of independent joints cannot "
                         "represent it (remove it, or make it inactive with active=\"false\" to check the open tree)")
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_TENDON):
            tendon = _name(model, obj.mjOBJ_TENDON, int(model.actuator_trnid[a, 0]), "tendon")
            raise InputError(source, f"actuator {_name(model, obj.mjOBJ_ACTUATOR, a, 'actuator')!r}",
                             f"drives tendon {tendon!r}, which couples joints: a tendon transmission is not "
                             "represented (drive the joints directly)")
    if model.nflex:
        raise InputError(source, "flex", f"{model.nflex} deformable flex objects: not a rigid-body tree")
    for key in ("density", "wind"):
        v = np.atleast_1d(getattr(model.opt, key))
        if np.any(v != 0):
            raise InputError(source, f"option {key}", f"{v.tolist()}: fluid forces act at rest (buoyancy, wind) "
                                                     "and are not part of the statics; set it to 0")


def _fold_reference(pos, quat, joints, refs, body: str, source: str, degree: bool | None = None):
    """The body frame at q = 0 from MuJoCo's frame at qpos = qpos0 (the XML geometry), see `arm_from_mjmodel`.
    ``degree``: the file's <compiler angle> is degree (True), radian (False) or unknown (None), for messages."""
    if len(refs) > 1 and any(r != 0.0 for r in refs[1:]):
        k = next(i for i, r in enumerate(refs) if i > 0 and r != 0.0)
        r = refs[k]  # compiled: rad or m; shown in the file's own angle unit when known
        value = (f"{r:.6g} m" if joints[k].kind != REVOLUTE else f"{math.degrees(r):.6g} deg" if degree
                 else f"{r:.6g} rad" if degree is not None else f"{r:.6g} rad = {math.degrees(r):.6g} deg")
        raise InputError(source, f"joint {joints[k].name!r} (body {body!r})",
                         f"reference position ref = {value} on the body's joint number {k + 1}: a reference "
                         "offset is represented only on a body's first joint (put the joint in a body of its own)")
    if not refs or refs[0] == 0.0:
        return pos, quat
    j, r = joints[0], refs[0]
    R0 = quat_to_mat(quat)
    t0 = np.asarray(pos, float)
    axis = np.asarray(j.axis, float)
    if j.kind == REVOLUTE:
        Rj = axis_angle_to_mat(axis, -r)
        p = np.asarray(j.anchor, float)
        return tuple(float(x) for x in t0 + R0 @ (p - Rj @ p)), mat_to_quat(R0 @ Rj)
    return tuple(float(x) for x in t0 - r * (R0 @ axis)), tuple(float(x) for x in quat)


def arm_from_mjmodel(model: mujoco.MjModel, *, source: str = "", notes=(), degree: bool | None = None) -> ArmModel:
    """Derive the internal description from a compiled MuJoCo model.

    Every body below the world becomes a `Body` (same order, same names); hinge
    and slide joints become `Joint`s; joint-transmission actuators become `Motor`s.
    What a tree of one-dof joints cannot represent is refused (`refusals`).

    Joint coordinates are MuJoCo's qpos. MuJoCo's body frames (``body_pos``,
    ``body_quat``) are the XML geometry, which is the pose qpos = qpos0 (a joint's
    ``ref``); the `ArmModel`'s are at q = 0, so a body whose first joint has a
    reference r is placed at its XML frame moved by -r along that joint (a
    reference on a later joint of a multi-joint body is refused). Gravity is
    ``option gravity``, or zero when ``<flag gravity="disable"/>``. ``degree``: whether
    the file's angles are in degrees (``<compiler angle>``), for messages; None: unknown.
    """
    refusals(model, source)
    obj = mujoco.mjtObj
    notes = list(notes)
    bodies = []
    for bi in range(1, model.nbody):
        joints, refs = [], []
        bname = _name(model, obj.mjOBJ_BODY, bi, "body")
        for k in range(model.body_jntnum[bi]):
            ji = model.body_jntadr[bi] + k
            jtype = int(model.jnt_type[ji])
            dof = model.jnt_dofadr[ji]
            rng = tuple(float(x) for x in model.jnt_range[ji]) if model.jnt_limited[ji] else None
            axis = np.asarray(model.jnt_axis[ji], float)
            joints.append(Joint(
                name=_name(model, obj.mjOBJ_JOINT, ji, "joint"),
                kind=REVOLUTE if jtype == mujoco.mjtJoint.mjJNT_HINGE else PRISMATIC,
                axis=tuple(axis / np.linalg.norm(axis)),
                anchor=tuple(float(x) for x in model.jnt_pos[ji]),
                range=rng,
                damping=float(np.ravel(model.dof_damping[dof])[0]),
                stiffness=float(np.ravel(model.jnt_stiffness[ji])[0]),
                frictionloss=float(model.dof_frictionloss[dof]),
                armature=float(model.dof_armature[dof]),
            ))
            refs.append(float(model.qpos0[model.jnt_qposadr[ji]]))
        pos, quat = _fold_reference(tuple(float(x) for x in model.body_pos[bi]),
                                    tuple(float(x) for x in model.body_quat[bi]), joints, refs, bname, source,
                                    degree)
        for j, r in zip(joints, refs):
            if r != 0.0:
                notes.append(f"joint {j.name} has reference position {r!r} {j.unit}: its XML geometry is the pose "
                             f"q = {r!r} (MuJoCo's qpos0), which the statics use")
        rot = quat_to_mat(model.body_iquat[bi])
        inertia = rot @ np.diag(model.body_inertia[bi]) @ rot.T
        sites = tuple(
            PartFrame(_name(model, obj.mjOBJ_SITE, si, "site"), tuple(float(x) for x in model.site_pos[si]),
                      tuple(float(x) for x in model.site_quat[si]))
            for si in range(model.nsite) if model.site_bodyid[si] == bi
        )
        bodies.append(Body(
            name=bname,
            parent=int(model.body_parentid[bi]) - 1,
            pos=pos,
            quat=quat,
            mass=float(model.body_mass[bi]),
            com=tuple(float(x) for x in model.body_ipos[bi]),
            inertia=tuple(tuple(float(x) for x in row) for row in inertia),
            joints=tuple(joints),
            parts=sites,
            gravcomp=float(model.body_gravcomp[bi]),
        ))
    motors = []
    for ai in range(model.nu):
        if int(model.actuator_trntype[ai]) not in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
            continue
        ji = model.actuator_trnid[ai, 0]
        motors.append(Motor(
            name=_name(model, obj.mjOBJ_ACTUATOR, ai, "actuator"),
            joint=_name(model, obj.mjOBJ_JOINT, ji, "joint"),
            gear=float(model.actuator_gear[ai, 0]),
            rating=_rating(model, ai, ji),
        ))
    gravity = tuple(float(x) for x in model.opt.gravity)
    if model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_GRAVITY):
        if any(gravity):
            notes.append(f"gravity is disabled by the model's <option><flag gravity=\"disable\"/> "
                         f"(option gravity {list(gravity)} is not applied): the statics have no gravity")
        gravity = (0.0, 0.0, 0.0)
    name = model.names[: model.names.index(b"\0")].decode() if model.names else ""
    return ArmModel(
        name=name or Path(source).stem,
        bodies=tuple(bodies),
        motors=tuple(motors),
        gravity=gravity,
        source=source,
        notes=tuple(notes),
    )


def _rating(model: mujoco.MjModel, ai: int, ji: int) -> float | None:
    """The motor effort (N m | N at the motor, the joint's effort / gear) that MuJoCo's clamps let actuator
    ``ai`` apply to joint ``ji`` in both senses, or None when nothing limits it: the least of its control
    range times its gain (a plain motor's only: a servo's or a plugin's control is a setpoint, and the check
    runs those unrated), its force range (``forcerange``) and the joint's ``actuatorfrcrange`` / |gear|."""
    def half(r) -> float:  # the range that holds in both senses
        return float(min(abs(r[0]), abs(r[1])))

    limits = []
    motor = (int(model.actuator_dyntype[ai]) == int(mujoco.mjtDyn.mjDYN_NONE)
             and int(model.actuator_gaintype[ai]) == int(mujoco.mjtGain.mjGAIN_FIXED)
             and int(model.actuator_biastype[ai]) == int(mujoco.mjtBias.mjBIAS_NONE)
             and int(model.actuator_plugin[ai]) < 0)
    if motor and model.actuator_ctrllimited[ai]:
        limits.append(half(model.actuator_ctrlrange[ai]) * abs(float(model.actuator_gainprm[ai, 0])))
    if model.actuator_forcelimited[ai]:
        limits.append(half(model.actuator_forcerange[ai]))
    gear = abs(float(model.actuator_gear[ai, 0]))
    if model.jnt_actfrclimited[ji] and gear > 0:
        limits.append(half(model.jnt_actfrcrange[ji]) / gear)
    return min(limits) if limits else None  # a one-sided range rates 0: the sweep's |tau| cannot use one sign only


def name_unnamed(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """Give every unnamed body, joint, site and actuator of ``spec`` a name, in place; returns ``spec``.

    The name is the one `arm_from_mjmodel` uses for an unnamed element (``body3``:
    the compiled id, which is the element's index in ``spec.bodies``), made unique,
    so that the arm description and the simulated model can be matched by name.
    """
    for items, prefix in ((spec.bodies, "body"), (spec.joints, "joint"), (spec.sites, "site"),
                          (spec.actuators, "actuator")):
        items = list(items)
        taken = {el.name for el in items if el.name}
        for i, el in enumerate(items):
            if not el.name and not (prefix == "body" and i == 0):
                name = f"{prefix}{i}"
                while name in taken:
                    name += "_"
                el.name = name
                taken.add(name)
    return spec


def read_mjcf_spec(path: str | Path, *, notes: list | None = None) -> mujoco.MjSpec:
    """Parse an MJCF file into an `mujoco.MjSpec`: unnamed elements named (`name_unnamed`), geoms and textures
    whose files are missing dropped when statics does not need them (`drop_missing_assets`; its notes are
    appended to ``notes``).

    Both the arm description (`arm_from_mjcf`) and the simulated model of the check
    (`eqcheck.sim.model.prepare`) start from this spec. A missing or malformed
    file, or a missing mesh that an inertia is computed from, is an InputError.
    """
    p = Path(path)
    problem = not_a_file(p)
    if problem is not None:
        raise problem
    with captured() as said:  # MuJoCo's parser warns (a NaN): not on stderr, no MUJOCO_LOG.TXT
        try:
            spec = mujoco.MjSpec.from_file(str(p))
        except Exception as e:  # MuJoCo raises ValueError/RuntimeError with its own message
            raise InputError(str(p), "", f"MuJoCo cannot load this MJCF: {' '.join(str(e).split())}") from None
    nan = [w for w in said if "xml contains a 'nan'" in w.lower()]  # MuJoCo's words, naming no attribute
    if nan:
        found = nan_attribute(p)
        if found is not None:
            raise InputError(found[0], found[1], f"must be finite, got {found[2]!r} (NaN)")
        raise InputError(str(p), "", f"MuJoCo: {' '.join(nan[0].split())}")
    found = [f"MuJoCo warned while reading the model: {' '.join(w.split())}" for w in dict.fromkeys(said)]
    found += drop_missing_assets(spec, p)
    if notes is not None:
        notes.extend(found)
    return name_unnamed(spec)


def compile_spec(spec: mujoco.MjSpec, path: str | Path) -> mujoco.MjModel:
    """``spec.compile()``; MuJoCo's error becomes an InputError naming ``path``."""
    try:
        return spec.compile()
    except Exception as e:
        raise InputError(str(path), "", f"MuJoCo cannot compile this MJCF: {' '.join(str(e).split())}") from None


def load_mjcf(path: str | Path) -> mujoco.MjModel:
    """Compile an MJCF file (`read_mjcf_spec`); a missing or malformed file is an InputError."""
    return compile_spec(read_mjcf_spec(path), path)


def arm_from_mjcf(path: str | Path) -> ArmModel:
    """Read an MJCF file (any tree of hinge and slide joints) into an `ArmModel` (`arm_from_mjmodel`).

    Numbers beyond the bounds of `models.bounds` are bad input, as in a CAD file.
    """
    from eqcheck.models.bounds import check_arm

    notes: list[str] = []
    spec = read_mjcf_spec(path, notes=notes)
    model = compile_spec(spec, path)
    arm = arm_from_mjmodel(model, source=str(path), notes=notes, degree=bool(spec.compiler.degree))
    check_arm(arm, str(path))
    return arm


def model_format(path: str | Path) -> str:
    """'cad' (.toml), 'mjcf' (.xml, .mjcf) or 'urdf' (.urdf, or an .xml whose root element is <robot>).

    An unknown suffix is an InputError.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".toml":
        return "cad"
    if suffix == ".urdf":
        return "urdf"
    if suffix in (".xml", ".mjcf"):
        import xml.etree.ElementTree as ET

        if not_a_file(path) is not None:
            return "mjcf"  # nothing to look into (a FIFO would block): the MJCF reader says what it is
        try:
            for _event, el in ET.iterparse(str(path), events=("start",)):
                return "urdf" if el.tag == "robot" else "mjcf"
        except (ET.ParseError, OSError):
            pass  # let the MJCF reader say what is wrong
        return "mjcf"
    raise InputError(str(path), "", f"unknown model file type {suffix!r}: give a CAD parameter file (.toml), "
                                    "MJCF (.xml) or URDF (.urdf)")


def load_arm(path: str | Path) -> ArmModel:
    """An `ArmModel` from a CAD parameter file (.toml), an MJCF file (.xml) or a URDF file (.urdf)."""
    kind = model_format(path)
    if kind == "cad":
        from eqcheck.models.cad import read_cad

        return read_cad(path)
    if kind == "urdf":
        from eqcheck.models.bounds import check_arm
        from eqcheck.models.urdf import read_urdf

        arm = read_urdf(path)
        check_arm(arm, str(path))  # the bounds of models.bounds, as for CAD and MJCF files
        return arm
    return arm_from_mjcf(path)


def compile_for(path: str | Path, arm: ArmModel | None = None, *, timestep: float = 0.001) -> mujoco.MjModel:
    """The MjModel that the check runs for a model file: the user's own MJCF, or one built from the arm
    description of a CAD or URDF file (the project's builder keeps every name)."""
    if model_format(path) == "mjcf":
        m = load_mjcf(path)
        m.opt.timestep = timestep
        return m
    return build_model(arm if arm is not None else load_arm(path), timestep=timestep)
