"""CAD parameter files (TOML): read, validate, and assemble into an `ArmModel`.

The format is documented in ``models/README.md``. Everything is converted to SI
here; a violation raises `InputError` naming the file, the field and the value.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eqcheck.models import units
from eqcheck.models.arm import JOINT_KINDS, PRISMATIC, ArmModel, Body, Geometry, Joint, Motor, PartFrame
from eqcheck.models.bounds import GEAR_RANGE, check_arm, check_body_mass
from eqcheck.models.errors import InputError, fmt
from eqcheck.models.tomlread import Reader, load_toml
from eqcheck.models.transforms import (
    as_tuple,
    axis_angle_to_mat,
    combine_inertials,
    inertia_matrix,
    inertia_problem,
    mat_to_quat,
    unit_vector,
)

TOP_KEYS = {"name", "ground", "gravity", "units", "part", "joint", "weld", "motor", "description", "format"}
UNIT_KEYS = {"length", "mass", "angle", "inertia", "torque", "force"}
PART_KEYS = {"name", "mass", "com", "inertia", "products", "shape", "description"}
JOINT_KEYS = {"name", "type", "parent", "child", "translation", "rotation", "axis", "anchor", "lower", "upper",
              "description"}
WELD_KEYS = {"name", "parent", "child", "translation", "rotation", "description"}
MOTOR_KEYS = {"name", "joint", "gear", "rating", "description"}
SHAPES = {"box": {"center", "size"}, "capsule": {"from", "to", "radius"}, "cylinder": {"from", "to", "radius"},
          "sphere": {"center", "radius"}}
OTHER_JOINT_TYPES = {"spherical", "cylindrical", "planar", "universal", "bushing", "sixdof", "free", "gimbal",
                     "ball", "weld", "fixed"}


@dataclass(frozen=True)
class Units:
    """SI factors of one file's units, and the names for display."""

    length: float
    mass: float
    angle: float
    inertia: float
    torque: float
    force: float
    length_name: str = "m"
    angle_name: str = "rad"
    mass_name: str = "kg"
    inertia_name: str = "kg*m^2"


@dataclass(frozen=True)
class Part:
    name: str
    mass: float  # kg
    com: np.ndarray  # (3,) m, part frame
    inertia: np.ndarray  # (3 x 3) kg m^2 about com, part axes
    shape: Geometry | None
    field: str = ""  # where in the file it was given ("part[2]")


@dataclass(frozen=True)
class Connection:
    """A joint (kind revolute/prismatic) or a weld (kind None) from parent part to child part."""

    name: str
    kind: str | None
    parent: str
    child: str
    translation: np.ndarray  # (3,) m: child frame origin in parent part frame, zero pose
    rotation: np.ndarray  # (3 x 3): child frame axes in parent part frame
    axis: np.ndarray | None  # (3,) unit, child part frame
    anchor: np.ndarray  # (3,) m, child part frame
    range: tuple[float, float] | None
    field: str


def read_units(file: str, r: Reader | None) -> Units:
    """The [units] table (absent: SI)."""
    if r is None:
        return Units(1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    r.check_keys(UNIT_KEYS)

    def one(key, kind, default):
        name = r.string(key, default)
        try:
            return units.factor(kind, name), name
        except ValueError as e:
            raise r.error(key, str(e)) from None

    length, lname = one("length", "length", "m")
    mass, mname = one("mass", "mass", "kg")
    angle, aname = one("angle", "angle", "rad")
    force, fname = one("force", "force", "N")
    iname = r.string("inertia", f"{mname}*{lname}^2")
    try:
        inertia = units.inertia_factor(iname)
    except ValueError as e:
        raise r.error("inertia", str(e)) from None
    try:
        torque = units.torque_factor(r.string("torque", f"N*{lname}"))
    except ValueError as e:
        raise r.error("torque", str(e)) from None
    return Units(length, mass, angle, inertia, torque, force, lname, aname, mname, iname)


def file_units(path: str | Path) -> Units:
    """The [units] of a CAD parameter file, read alone (the rest of the file is not validated here)."""
    file = str(path)
    top = Reader(file, load_toml(path))
    return read_units(file, top.sub("units", None))


def _rotation(r: Reader, u: Units) -> np.ndarray:
    rot = r.sub("rotation", None)
    if rot is None:
        return np.eye(3)
    rot.check_keys({"axis", "angle"})
    axis = np.asarray(rot.vector("axis"))
    angle = rot.number("angle", bound=("angle", u.angle)) * u.angle
    if not np.any(axis):
        if angle != 0.0:
            raise rot.error("axis", f"zero-length axis with nonzero angle {fmt(rot.raw('angle'))}")
        return np.eye(3)
    return axis_angle_to_mat(axis, angle)


def _shape(r: Reader | None, u: Units) -> Geometry | None:
    if r is None:
        return None
    kind = r.string("type")
    if kind not in SHAPES:
        raise r.error("type", f"unknown shape type {fmt(kind)}; use one of {sorted(SHAPES)}")
    r.check_keys(SHAPES[kind] | {"type", "rgba"})
    rgba = r.vector("rgba", 4, (0.6, 0.6, 0.65, 1.0))
    L = u.length
    length = ("length", L)
    if kind == "box":
        size = np.asarray(r.vector("size", bound=length)) * L
        if np.any(size <= 0):
            raise r.error("size", f"must be positive lengths, got {fmt(r.raw('size'))}")
        return Geometry("box", as_tuple(size / 2), pos=as_tuple(np.asarray(r.vector("center", bound=length)) * L),
                        rgba=rgba)
    radius = r.number("radius", positive=True, bound=length) * L
    if kind == "sphere":
        return Geometry("sphere", (radius,), pos=as_tuple(np.asarray(r.vector("center", bound=length)) * L),
                        rgba=rgba)
    a = np.asarray(r.vector("from", bound=length)) * L
    b = np.asarray(r.vector("to", bound=length)) * L
    if np.allclose(a, b):
        raise r.error("to", f"must differ from 'from' ({fmt(r.raw('to'))})")
    return Geometry(kind, (radius,), fromto=as_tuple(np.concatenate([a, b])), rgba=rgba)


def read_part(r: Reader, u: Units) -> Part:
    r.check_keys(PART_KEYS)
    name = r.string("name")
    mass = r.number("mass", nonnegative=True, bound=("mass", u.mass)) * u.mass
    com = np.asarray(r.vector("com", 3, [0.0, 0.0, 0.0], bound=("length", u.length))) * u.length
    moments = r.vector("inertia", bound=("inertia", u.inertia))
    products = r.vector("products", 3, [0.0, 0.0, 0.0], bound=("inertia", u.inertia))
    raw = inertia_matrix(moments, products)  # in the file's units
    inertia = raw * u.inertia
    if mass == 0.0:  # a massless reference part (a frame, a part without material): it adds nothing
        if np.any(inertia):
            raise r.error("inertia", f"a massless part (mass = 0) must have zero inertia, got {fmt(list(moments))} "
                                     f"with products {fmt(list(products))}")
        return Part(name, 0.0, com, inertia, _shape(r.sub("shape", None), u), r.path)
    # tested in the file's units (the tests are scale-free), so the message shows the user's numbers; a point mass or
    # rod is physical: its body is checked when assembled
    problem = inertia_problem(raw, semidefinite=True, unit=u.inertia_name)
    if problem:
        raise r.error("inertia", f"inertia {fmt(list(moments))} with products {fmt(list(products))} {problem}")
    return Part(name, mass, com, inertia, _shape(r.sub("shape", None), u), r.path)


def read_connection(r: Reader, u: Units, kind: str | None) -> Connection:
    if kind is None:
        r.check_keys(WELD_KEYS)
    else:
        r.check_keys(JOINT_KEYS)
        kind = r.string("type")
        if kind not in JOINT_KINDS:
            if kind.lower() in OTHER_JOINT_TYPES:
                raise r.error("type", f"unsupported joint type {fmt(kind)}: only revolute and prismatic "
                                      "joints are supported (split it into those, or weld it)")
            raise r.error("type", f"unknown joint type {fmt(kind)}; use one of {list(JOINT_KINDS)}")
    parent = r.string("parent")
    child = r.string("child")
    name = r.string("name", None) or (f"weld:{parent}:{child}" if kind is None else None)
    if name is None:
        raise r.error("name", "missing (required)")
    translation = np.asarray(r.vector("translation", 3, [0.0, 0.0, 0.0], bound=("length", u.length))) * u.length
    rotation = _rotation(r, u)
    axis = None
    anchor = np.zeros(3)
    rng = None
    if kind is not None:
        axis = unit_vector(r.vector("axis", nonzero=True))  # any finite nonzero direction, no overflow
        anchor = np.asarray(r.vector("anchor", 3, [0.0, 0.0, 0.0], bound=("length", u.length))) * u.length
        scale = u.length if kind == PRISMATIC else u.angle
        has_lo, has_hi = r.has("lower"), r.has("upper")
        if has_lo != has_hi:
            raise r.error("upper" if has_lo else "lower", "give both 'lower' and 'upper' (or neither)")
        if has_lo:
            travel = ("length" if kind == PRISMATIC else "angle", scale)
            lo, hi = r.number("lower", bound=travel), r.number("upper", bound=travel)
            if lo > hi:
                raise r.error("lower", f"lower limit {fmt(lo)} is above upper limit {fmt(hi)}")
            rng = (lo * scale, hi * scale)
    return Connection(name, kind, parent, child, translation, rotation, axis, anchor, rng, r.path)


def read_cad(path: str | Path) -> ArmModel:
    """Read, validate and assemble a CAD parameter file into an `ArmModel` (SI)."""
    file = str(path)
    top = Reader(file, load_toml(path))
    top.check_keys(TOP_KEYS)
    u = read_units(file, top.sub("units", None))
    gravity = top.vector("gravity", 3, [0.0, 0.0, -9.80665], bound=("acceleration", 1.0))

    parts: dict[str, Part] = {}
    for r in top.tables("part"):
        p = read_part(r, u)
        if p.name in parts:
            raise r.error("name", f"duplicate part name {fmt(p.name)}")
        parts[p.name] = p
    if not parts:
        raise InputError(file, "part", "no parts: give at least the ground part and one moving part ([[part]])")

    conns: list[Connection] = []
    names: set[str] = set()
    for kind, key in ((True, "joint"), (None, "weld")):
        for r in top.tables(key):
            c = read_connection(r, u, "?" if kind else None)
            if c.name in names:
                raise r.error("name", f"duplicate {key} name {fmt(c.name)}")
            names.add(c.name)
            for side in ("parent", "child"):
                if getattr(c, side) not in parts:
                    raise r.error(side, f"unknown part {fmt(getattr(c, side))}; parts are {sorted(parts)}")
            if c.parent == c.child:
                raise r.error("child", f"a part cannot be connected to itself ({fmt(c.child)})")
            conns.append(c)

    ground = top.string("ground", None)
    if ground is not None and ground not in parts:
        raise top.error("ground", f"unknown part {fmt(ground)}; parts are {sorted(parts)}")
    incoming: dict[str, Connection] = {}
    for c in conns:
        if c.child in incoming:
            raise InputError(file, f"{c.field}.child",
                             f"part {fmt(c.child)} is reached twice (also by {incoming[c.child].field}): "
                             "the parts must form a tree; cut one connection")
        incoming[c.child] = c
    if ground is None:
        roots = [n for n in parts if n not in incoming]
        if len(roots) != 1:
            raise top.error("ground", f"not given, and the parts without a parent are {roots}: name the ground part")
        ground = roots[0]
    if ground in incoming:
        raise InputError(file, f"{incoming[ground].field}.child",
                         f"the ground part {fmt(ground)} cannot be the child of a connection")
    children: dict[str, list[Connection]] = {}
    for c in conns:
        children.setdefault(c.parent, []).append(c)
    # depth-first (pre-order, children in file order): the order in which MuJoCo compiles the built model, so
    # the model joint order is MuJoCo's qpos order (the check maps by name anyway, so nothing depends on it)
    order, stack = [], [ground]
    while stack:
        name = stack.pop()
        order.append(name)
        stack.extend(reversed([c.child for c in children.get(name, [])]))
    unreached = [n for n in parts if n not in order]
    for start in unreached:
        seen, p = [], start
        while p in incoming and p not in seen:
            seen.append(p)
            p = incoming[p].parent
        if p in seen:
            loop = seen[seen.index(p):] + [p]
            raise InputError(file, f"{incoming[p].field}.parent",
                             f"the connections form a loop {' -> '.join(reversed(loop))}: the parts must form a "
                             "tree rooted at the ground (cut one connection)")
    if unreached:
        raise InputError(file, "part", f"parts not connected to the ground {fmt(ground)}: {unreached} "
                                       "(every part needs a joint or weld path to the ground; loops are not allowed)")

    motors = _read_motors(top, u, conns)
    arm = _assemble(file, top.string("name", Path(file).stem), ground, parts, conns, order, gravity, motors)
    check_arm(arm, file)  # the assembled bodies too (combined masses, placed frames), whatever the fields were
    return arm


def _read_motors(top: Reader, u: Units, conns: list[Connection]) -> tuple[Motor, ...]:
    joints = {c.name: c for c in conns if c.kind is not None}
    out, seen_names, seen_joints = [], set(), set()
    for r in top.tables("motor"):
        r.check_keys(MOTOR_KEYS)
        name = r.string("name")
        joint = r.string("joint")
        if name in seen_names:
            raise r.error("name", f"duplicate motor name {fmt(name)}")
        if joint not in joints:
            raise r.error("joint", f"unknown joint {fmt(joint)}; joints are {sorted(joints)}")
        if joint in seen_joints:
            raise r.error("joint", f"joint {fmt(joint)} already has a motor (one motor per joint)")
        seen_names.add(name)
        seen_joints.add(joint)
        gear = r.number("gear", 1.0, nonzero=True)
        if not GEAR_RANGE[0] <= abs(gear) <= GEAR_RANGE[1]:
            raise r.error("gear", f"{fmt(gear)} is outside |gear| in [{GEAR_RANGE[0]:g}, {GEAR_RANGE[1]:g}] "
                                  "(models/README.md, 'Bounds')")
        prismatic = joints[joint].kind == PRISMATIC
        rating = r.number("rating", None, positive=True, bound=("force", u.force) if prismatic else ("moment", u.torque))
        if rating is not None:
            rating *= u.force if prismatic else u.torque
        out.append(Motor(name, joint, gear, rating))
    return tuple(out)


def _assemble(file, name, ground, parts, conns, order, gravity, motors) -> ArmModel:
    """Group welded parts into bodies, combine their mass properties, place the bodies."""
    incoming = {c.child: c for c in conns}
    # root part of each part's rigid assembly, and the part's pose in the root's frame
    root: dict[str, str] = {}
    pose: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for p in order:
        c = incoming.get(p)
        if c is None or c.kind is not None:
            root[p] = p
            pose[p] = (np.zeros(3), np.eye(3))
        else:
            root[p] = root[c.parent]
            pp, pr = pose[c.parent]
            pose[p] = (pp + pr @ c.translation, pr @ c.rotation)
    body_roots = [p for p in order if root[p] == p]
    index = {r: i for i, r in enumerate(body_roots)}
    bodies = []
    for r in body_roots:
        members = [p for p in order if root[p] == r]
        items, frames, geoms = [], [], []
        for p in members:
            pos, rot = pose[p]
            part = parts[p]
            if part.mass > 0:  # massless reference parts add nothing (their frames stay named frames)
                items.append((part.mass, pos + rot @ part.com, rot @ part.inertia @ rot.T))
            # the part's own mass and centre of mass (part frame) stay with its frame: a load "at M2's centre
            # of mass" is at M2's, not at the combined body's
            frames.append(PartFrame(p, as_tuple(pos), mat_to_quat(rot), float(part.mass),
                                    as_tuple(part.com) if part.mass > 0 else None))
            if part.shape is not None:
                geoms.append(_place_geometry(part.shape, pos, rot))
        mass, com, inertia = combine_inertials(items) if items else (0.0, np.zeros(3), np.zeros((3, 3)))
        c = incoming.get(r)
        if c is not None:  # a moving body: MuJoCo needs its mass and inertia above mjMINVAL
            check_body_mass(file, parts[r].field, mass, inertia,
                            f"the body of parts {members} (moved by joint {c.name!r})")
        if c is None:  # the ground assembly: fixed at the world origin
            parent, bpos, bquat, joints = -1, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), ()
        else:
            pr_root = root[c.parent]
            ppos, prot = pose[c.parent]
            parent = index[pr_root]
            bpos = as_tuple(ppos + prot @ c.translation)
            bquat = mat_to_quat(prot @ c.rotation)
            joints = (Joint(c.name, c.kind, as_tuple(c.axis), as_tuple(c.anchor), c.range),)
        bodies.append(Body(
            name=r, parent=parent, pos=bpos, quat=bquat, mass=float(mass), com=as_tuple(com),
            inertia=tuple(as_tuple(row) for row in inertia), joints=joints, parts=tuple(frames), geoms=tuple(geoms),
        ))
    return ArmModel(name=name, bodies=tuple(bodies), motors=motors, gravity=as_tuple(gravity), source=file)


def _place_geometry(g: Geometry, pos: np.ndarray, rot: np.ndarray) -> Geometry:
    """A part's visual shape expressed in its body's frame."""
    if g.fromto is not None:
        a = pos + rot @ np.asarray(g.fromto[:3])
        b = pos + rot @ np.asarray(g.fromto[3:])
        return Geometry(g.shape, g.size, fromto=as_tuple(np.concatenate([a, b])), rgba=g.rgba)
    return Geometry(g.shape, g.size, pos=as_tuple(pos + rot @ np.asarray(g.pos)), quat=mat_to_quat(rot), rgba=g.rgba)


def load_arm(path: str | Path) -> ArmModel:
    """An `ArmModel` from a CAD parameter file (.toml) or an MJCF file (.xml)."""
    from eqcheck.models.mjcf import load_arm as _load

    return _load(path)
