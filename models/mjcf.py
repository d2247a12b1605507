"""MJCF both ways: build a MuJoCo model from an `ArmModel` with `mujoco.MjSpec`, and
read any serial-chain MJCF file back into an `ArmModel`.

The built model has one body per moving assembly (welded parts already combined
in `models.cad`), hinge/slide joints with the CAD limits, one ``motor`` actuator
per driven joint (gear from the file, ``ctrlrange`` from the rating), visual
geoms that never collide, named sites at the joint frames and centres of mass.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from eqcheck.models.arm import PRISMATIC, REVOLUTE, ArmModel, Body, Geometry, Joint, Motor, PartFrame
from eqcheck.models.errors import InputError
from eqcheck.models.transforms import quat_to_mat

VISUAL_CLASS = "visual"
_GEOM = {
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
}


def build_spec(arm: ArmModel, *, timestep: float = 0.001) -> mujoco.MjSpec:
    """An `mujoco.MjSpec` of the arm: SI, radians, explicit inertials, non-colliding visuals."""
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
        inertia = np.asarray(b.inertia)
        sb.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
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
            sb.add_site(name=f"{j.name}_frame", pos=list(j.anchor))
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


def build_model(arm: ArmModel, *, timestep: float = 0.001) -> mujoco.MjModel:
    """Compile `build_spec` (the MjModel the equilibrium check runs)."""
    return build_spec(arm, timestep=timestep).compile()


def write_mjcf(arm: ArmModel, path: str | Path, *, timestep: float = 0.001) -> Path:
    """Write the MJCF XML of the arm to ``path`` (atomically) and return it.

    Raises `eqcheck.models.errors.OutputError` when ``path`` cannot be written (a
    directory, a missing or read-only folder, a full disk); nothing is left behind.
    """
    from eqcheck.models.outfile import check_output_file, write_atomic

    check_output_file(path)  # before the build: a bad path is reported first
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


def arm_from_mjmodel(model: mujoco.MjModel, *, source: str = "") -> ArmModel:
    """Derive the internal description from a compiled MuJoCo model.

    Every body below the world becomes a `Body` (same order, same names); hinge
    and slide joints become `Joint`s; joint-transmission actuators become `Motor`s.
    Free and ball joints are rejected: the statics engine handles serial chains
    and trees of one-dof joints.
    """
    def name_of(kind, i, prefix):
        n = mujoco.mj_id2name(model, kind, i)
        return n if n else f"{prefix}{i}"

    bodies = []
    for bi in range(1, model.nbody):
        joints = []
        for k in range(model.body_jntnum[bi]):
            ji = model.body_jntadr[bi] + k
            jtype = int(model.jnt_type[ji])
            jname = name_of(mujoco.mjtObj.mjOBJ_JOINT, ji, "joint")
            if jtype not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                kind = {0: 'free', 1: 'ball'}.get(jtype, str(jtype))
                raise InputError(source, f"joint {jname!r}",
                                 f"unsupported joint type {kind!r}: only hinge and slide joints are supported")
            dof = model.jnt_dofadr[ji]
            rng = tuple(float(x) for x in model.jnt_range[ji]) if model.jnt_limited[ji] else None
            axis = np.asarray(model.jnt_axis[ji], float)
            joints.append(Joint(
                name=jname,
                kind=REVOLUTE if jtype == mujoco.mjtJoint.mjJNT_HINGE else PRISMATIC,
                axis=tuple(axis / np.linalg.norm(axis)),
                anchor=tuple(float(x) for x in model.jnt_pos[ji]),
                range=rng,
                damping=float(np.ravel(model.dof_damping[dof])[0]),
                stiffness=float(np.ravel(model.jnt_stiffness[ji])[0]),
                frictionloss=float(model.dof_frictionloss[dof]),
                armature=float(model.dof_armature[dof]),
            ))
        rot = quat_to_mat(model.body_iquat[bi])
        inertia = rot @ np.diag(model.body_inertia[bi]) @ rot.T
        sites = tuple(
            PartFrame(name_of(mujoco.mjtObj.mjOBJ_SITE, si, "site"), tuple(float(x) for x in model.site_pos[si]),
                      tuple(float(x) for x in model.site_quat[si]))
            for si in range(model.nsite) if model.site_bodyid[si] == bi
        )
        bodies.append(Body(
            name=name_of(mujoco.mjtObj.mjOBJ_BODY, bi, "body"),
            parent=int(model.body_parentid[bi]) - 1,
            pos=tuple(float(x) for x in model.body_pos[bi]),
            quat=tuple(float(x) for x in model.body_quat[bi]),
            mass=float(model.body_mass[bi]),
            com=tuple(float(x) for x in model.body_ipos[bi]),
            inertia=tuple(tuple(float(x) for x in row) for row in inertia),
            joints=tuple(joints),
            parts=sites,
            gravcomp=float(model.body_gravcomp[bi]),
        ))
    motors = []
    for ai in range(model.nu):
        if int(model.actuator_trntype[ai]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            continue
        ji = model.actuator_trnid[ai, 0]
        rating = None
        if model.actuator_ctrllimited[ai]:
            lo, hi = model.actuator_ctrlrange[ai]
            rating = float(min(abs(lo), abs(hi))) or None
        motors.append(Motor(
            name=name_of(mujoco.mjtObj.mjOBJ_ACTUATOR, ai, "actuator"),
            joint=name_of(mujoco.mjtObj.mjOBJ_JOINT, ji, "joint"),
            gear=float(model.actuator_gear[ai, 0]),
            rating=rating,
        ))
    name = model.names[: model.names.index(b"\0")].decode() if model.names else ""
    return ArmModel(
        name=name or Path(source).stem,
        bodies=tuple(bodies),
        motors=tuple(motors),
        gravity=tuple(float(x) for x in model.opt.gravity),
        source=source,
    )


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


def read_mjcf_spec(path: str | Path) -> mujoco.MjSpec:
    """Parse an MJCF file into an `mujoco.MjSpec` (unnamed elements named, `name_unnamed`).

    Both the arm description (`arm_from_mjcf`) and the simulated model of the check
    (`eqcheck.sim.model.prepare`) start from this spec. A missing or malformed
    file is an InputError.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(str(p), "", "file not found")
    try:
        spec = mujoco.MjSpec.from_file(str(p))
    except Exception as e:  # MuJoCo raises ValueError/RuntimeError with its own message
        raise InputError(str(p), "", f"MuJoCo cannot load this MJCF: {' '.join(str(e).split())}") from None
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
    """Read an MJCF file (any tree of hinge and slide joints) into an `ArmModel`."""
    return arm_from_mjmodel(load_mjcf(path), source=str(path))


def load_arm(path: str | Path) -> ArmModel:
    """An `ArmModel` from a CAD parameter file (.toml) or an MJCF file (.xml)."""
    from eqcheck.models.cad import read_cad

    suffix = Path(path).suffix.lower()
    if suffix == ".toml":
        return read_cad(path)
    if suffix in (".xml", ".mjcf"):
        return arm_from_mjcf(path)
    raise InputError(str(path), "", f"unknown model file type {suffix!r}: give a CAD parameter file (.toml) or MJCF (.xml)")


def compile_for(path: str | Path, arm: ArmModel | None = None, *, timestep: float = 0.001) -> mujoco.MjModel:
    """The MjModel that the check runs for a model file: the user's own MJCF, or one built from the CAD file."""
    suffix = Path(path).suffix.lower()
    if suffix in (".xml", ".mjcf"):
        m = load_mjcf(path)
        m.opt.timestep = timestep
        return m
    return build_model(arm if arm is not None else load_arm(path), timestep=timestep)
