"""URDF robot descriptions into an `ArmModel` (parsed with ``xml.etree``, never executed).

URDF is SI throughout (m, kg, kg m^2, rad; efforts N m or N). What is read:

* ``<link>``: its ``<inertial>`` (``origin`` xyz/rpy of the centre-of-mass frame, ``mass``,
  the full ``inertia`` tensor ixx ixy ixz iyy iyz izz, signed tensor entries). A link
  without ``<inertial>`` is massless. Visual and collision geometry is not needed for
  statics: meshes (``package://`` or files) are never opened; box, cylinder and sphere
  visuals become the drawn shapes, and the notes say what was dropped.
* ``<joint>``: ``revolute`` (``<limit lower upper>``), ``continuous`` (unlimited),
  ``prismatic``, ``fixed`` (the child link is merged into its parent's body with the
  exact combined mass properties, parallel-axis theorem; its frame stays a named frame,
  so loads can be placed on it); ``origin`` xyz/rpy (child frame in the parent link's
  frame, rpy = fixed-axis roll, pitch, yaw: R = Rz(y) Ry(p) Rx(r)), ``axis`` (default
  1 0 0, normalised), ``<limit effort>`` as the motor rating (missing or zero: unrated),
  ``<dynamics damping friction>`` (reported, switched off by the check).
* refused with one line naming the element: ``floating`` and ``planar`` joints (a free
  base has no holding torque), ``<mimic>`` (a coupled joint: the statics of independent
  joints cannot represent it; make the joint ``fixed`` or drop the mimic), unknown joint
  types, two roots, a cycle, a link reached twice, a missing parent or child link,
  duplicate names, NaN or non-physical inertias, an ``<inertial>`` without ``<mass>``,
  a moving link that carries no mass at all (its joint holds nothing).
* links without mass (no ``<inertial>``, or mass 0): fixed to the world or merged by
  fixed joints, they add nothing; a massless link moved by a joint that moves exactly
  one other link (a wrist's intermediate link) is merged into that link's body, its
  joint becoming the body's first joint (exact kinematics; MuJoCo cannot simulate a
  massless moving body), see `_merge_massless`.

Gravity is -9.81 m/s^2 along the root link's z axis (the ROS convention). The root
link is fixed at the world origin. Bodies are in depth-first order (MuJoCo's); each
moving joint gets a `Motor` of its own name, gear 1.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eqcheck.models.arm import PRISMATIC, REVOLUTE, ArmModel, Body, Geometry, Joint, Motor, PartFrame
from eqcheck.models.bounds import check_arm, check_body_mass
from eqcheck.models.errors import InputError, fmt, not_a_file
from eqcheck.models.transforms import as_tuple, combine_inertials, inertia_problem, mat_to_quat, unit_vector

__all__ = ["read_urdf", "rpy_to_mat", "GRAVITY"]

GRAVITY = (0.0, 0.0, -9.81)
KINDS = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC, "fixed": None}
REFUSED = {"floating": "a floating joint (free base) has no static holding torque",
           "planar": "a planar joint (2 translations + 1 rotation) is not a one-degree-of-freedom joint"}


def rpy_to_mat(rpy) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


@dataclass(frozen=True)
class _Inertial:
    mass: float
    com: np.ndarray  # (3,) m, link frame
    inertia: np.ndarray  # (3 x 3) kg m^2 about com, link axes


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str | None  # REVOLUTE, PRISMATIC or None (fixed)
    parent: str
    child: str
    pos: np.ndarray  # (3,) child frame origin in the parent link frame
    rot: np.ndarray  # (3 x 3) child frame axes in the parent link frame
    axis: np.ndarray
    range: tuple[float, float] | None
    effort: float | None
    damping: float
    friction: float
    where: str


class _Reader:
    def __init__(self, file: str):
        self.file = file

    def error(self, where: str, message: str) -> InputError:
        return InputError(self.file, where, message)

    def numbers(self, el, attr: str, where: str, n: int, default=None) -> np.ndarray:
        text = el.get(attr) if el is not None else None
        if text is None:
            if default is None:
                raise self.error(where, f"missing attribute {attr!r}")
            return np.asarray(default, float)
        parts = text.split()
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            hint = " (an unexpanded xacro expression? run xacro first)" if "$" in text else ""
            raise self.error(f"{where} {attr}", f"{fmt(text)} is not {n} numbers{hint}") from None
        if len(vals) != n:
            raise self.error(f"{where} {attr}", f"{fmt(text)} has {len(vals)} values, expected {n}")
        if not all(math.isfinite(v) for v in vals):
            raise self.error(f"{where} {attr}", f"{fmt(text)}: every value must be finite")
        return np.asarray(vals, float)

    def number(self, el, attr: str, where: str, default=None) -> float | None:
        if el is None or el.get(attr) is None:
            return default
        return float(self.numbers(el, attr, where, 1)[0])

    def origin(self, parent, where: str) -> tuple[np.ndarray, np.ndarray]:
        o = parent.find("origin")
        if o is None:
            return np.zeros(3), np.eye(3)
        w = f"{where} origin"
        return self.numbers(o, "xyz", w, 3, (0, 0, 0)), rpy_to_mat(self.numbers(o, "rpy", w, 3, (0, 0, 0)))

    def inertial(self, link, where: str) -> _Inertial | None:
        el = link.find("inertial")
        if el is None:
            return None
        w = f"{where} inertial"
        m = el.find("mass")
        if m is None:
            raise self.error(w, "has no <mass>: give <mass value=...> (a link without <inertial> is massless)")
        mass = self.number(m, "value", f"{w} mass")
        if mass is None:
            raise self.error(f"{w} mass", "missing attribute 'value'")
        if mass < 0:
            raise self.error(f"{w} mass", f"value {fmt(mass)} is negative")
        pos, rot = self.origin(el, w)
        ie = el.find("inertia")
        if ie is None:
            if mass > 0:
                raise self.error(w, "has no <inertia>: give ixx ixy ixz iyy iyz izz (kg m^2)")
            tensor = np.zeros((3, 3))
        else:
            v = {k: self.number(ie, k, f"{w} inertia", 0.0) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            tensor = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                               [v["ixz"], v["iyz"], v["izz"]]])
            if mass > 0:
                # a point mass or rod is physical: fine where merged into a moving link (checked when assembled)
                problem = inertia_problem(tensor, semidefinite=True, unit="kg*m^2")
                if problem:
                    raise self.error(f"{w} inertia", f"{[v[k] for k in v]} (ixx ixy ixz iyy iyz izz) {problem}")
            elif np.any(tensor != 0):
                raise self.error(f"{w} inertia", "a massless link with a nonzero inertia is not physical")
        return _Inertial(mass, pos, rot @ tensor @ rot.T)

    def joint(self, el, index: int) -> _Joint:
        name = el.get("name")
        where = f"joint[{index}]" + (f" {name!r}" if name else "")
        if not name:
            raise self.error(where, "has no name")
        jtype = el.get("type")
        if jtype in REFUSED:
            raise self.error(where, f"type {jtype!r}: {REFUSED[jtype]}; only revolute, continuous, prismatic and "
                                    "fixed joints are supported")
        if jtype not in KINDS:
            raise self.error(where, f"unknown joint type {fmt(jtype)}; URDF joint types are revolute, continuous, "
                                    "prismatic, fixed, floating, planar")
        mimic = el.find("mimic")
        if mimic is not None and jtype != "fixed":
            raise self.error(where, f"mimics joint {mimic.get('joint')!r}: a mimic joint is coupled to another, which "
                                    "the statics of independent joints cannot represent (and must not silently "
                                    "ignore); make it a fixed joint (lock it) or remove the <mimic>")
        ends = {}
        for side in ("parent", "child"):
            e = el.find(side)
            if e is None or not e.get("link"):
                raise self.error(where, f"has no <{side} link=...>")
            ends[side] = e.get("link")
        pos, rot = self.origin(el, where)
        kind = KINDS[jtype]
        axis = np.array([1.0, 0.0, 0.0])
        rng, effort, damping, friction = None, None, 0.0, 0.0
        if kind is not None:
            axis = self.numbers(el.find("axis"), "xyz", f"{where} axis", 3, (1, 0, 0))
            if not np.any(axis):
                raise self.error(f"{where} axis", "xyz has zero length")
            axis = unit_vector(axis)  # scaled first: no overflow or underflow of the norm
            lim = el.find("limit")
            effort = self.number(lim, "effort", f"{where} limit")
            if effort is not None and effort < 0:
                raise self.error(f"{where} limit effort", f"{fmt(effort)} is negative")
            effort = effort or None
            if jtype != "continuous" and lim is not None and (lim.get("lower") is not None
                                                             or lim.get("upper") is not None):
                lo = self.number(lim, "lower", f"{where} limit", 0.0)
                hi = self.number(lim, "upper", f"{where} limit", 0.0)
                if lo > hi:
                    raise self.error(f"{where} limit", f"lower {fmt(lo)} is above upper {fmt(hi)}")
                rng = (lo, hi)
            dyn = el.find("dynamics")
            damping = self.number(dyn, "damping", f"{where} dynamics", 0.0)
            friction = self.number(dyn, "friction", f"{where} dynamics", 0.0)
        return _Joint(name, kind, ends["parent"], ends["child"], pos, rot, axis, rng, effort, damping, friction,
                      where)


def _visuals(r: _Reader, link, where: str, notes: dict) -> list[Geometry]:
    """Box, cylinder and sphere visuals as drawn shapes (link frame); meshes are counted, never opened."""
    out = []
    for k, v in enumerate(link.findall("visual")):
        g = v.find("geometry")
        shape = None if g is None else next(iter(g), None)
        if shape is None:
            continue
        pos, rot = r.origin(v, f"{where} visual[{k}]")
        w = f"{where} visual[{k}] {shape.tag}"
        try:
            if shape.tag == "box":
                size = r.numbers(shape, "size", w, 3)
                out.append(Geometry("box", as_tuple(size / 2), pos=as_tuple(pos), quat=mat_to_quat(rot)))
            elif shape.tag == "sphere":
                out.append(Geometry("sphere", (r.number(shape, "radius", w, 0.0),), pos=as_tuple(pos)))
            elif shape.tag == "cylinder":
                half = 0.5 * r.number(shape, "length", w, 0.0) * rot[:, 2]
                out.append(Geometry("cylinder", (r.number(shape, "radius", w, 0.0),),
                                    fromto=as_tuple(np.concatenate([pos - half, pos + half]))))
            else:
                notes[shape.tag] = notes.get(shape.tag, 0) + 1
        except InputError:  # a malformed visual does not change the statics: draw nothing for it
            notes["malformed"] = notes.get("malformed", 0) + 1
    return [g for g in out if all(s > 0 for s in g.size)]


def read_urdf(path: str | Path) -> ArmModel:
    """Read a URDF file into an `ArmModel` (SI); see the module docstring. Bad input: `InputError`."""
    file = str(path)
    r = _Reader(file)
    p = Path(path)
    problem = not_a_file(p)  # missing, a directory, or a FIFO that would block the read
    if problem is not None:
        raise problem
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as e:
        raise r.error("", f"not well-formed XML: {e}") from None
    if root.tag != "robot":
        raise r.error(root.tag, "the root element of a URDF file must be <robot>")
    links: dict[str, ET.Element] = {}
    for k, el in enumerate(root.findall("link")):
        name = el.get("name")
        if not name:
            raise r.error(f"link[{k}]", "has no name")
        if name in links:
            raise r.error(f"link {name!r}", "duplicate link name")
        links[name] = el
    if not links:
        raise r.error("robot", "no <link> elements")
    joints: list[_Joint] = []
    incoming: dict[str, _Joint] = {}
    for k, el in enumerate(root.findall("joint")):
        j = r.joint(el, k)
        if any(o.name == j.name for o in joints):
            raise r.error(j.where, "duplicate joint name")
        for side in ("parent", "child"):
            if getattr(j, side) not in links:
                raise r.error(f"{j.where} {side}", f"unknown link {getattr(j, side)!r}")
        if j.parent == j.child:
            raise r.error(j.where, f"connects link {j.child!r} to itself")
        if j.child in incoming:
            raise r.error(j.where, f"link {j.child!r} is already the child of joint {incoming[j.child].name!r}: "
                                   "the links must form a tree")
        incoming[j.child] = j
        joints.append(j)
    roots = [n for n in links if n not in incoming]
    if not roots:
        raise r.error("robot", "no root link (every link is some joint's child): the joints form a cycle")
    if len(roots) > 1:
        raise r.error("robot", f"{len(roots)} root links {roots}: a URDF has exactly one root (connect them "
                               "with joints)")
    children: dict[str, list[_Joint]] = {}
    for j in joints:
        children.setdefault(j.parent, []).append(j)
    order, stack = [], [roots[0]]
    while stack:  # depth-first, children in file order: MuJoCo's body order
        name = stack.pop()
        order.append(name)
        stack.extend(reversed([j.child for j in children.get(name, [])]))
    unreached = [n for n in links if n not in order]
    if unreached:  # every link has one parent and one root exists: the rest hang in a cycle
        raise r.error(incoming[unreached[0]].where, f"links {unreached} form a cycle, not connected to the root "
                                                    f"{roots[0]!r}")
    return _assemble(r, root.get("name") or p.stem, links, incoming, order)


def _assemble(r: _Reader, name: str, links, incoming, order) -> ArmModel:
    # the body of each link (itself, or the body a chain of fixed joints welds it to) and its pose there.
    # A root link called "world" is ROS's fixed world frame: it is MuJoCo's world, not a body of the arm.
    body_of: dict[str, str | None] = {}
    pose: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    world = order[0] if order[0] == "world" else None
    for link in order:
        j = incoming.get(link)
        if link == world:
            body_of[link], pose[link] = None, (np.zeros(3), np.eye(3))
        elif j is None or j.kind is not None or body_of[j.parent] is None:
            body_of[link], pose[link] = link, (np.zeros(3), np.eye(3))
        else:
            body_of[link] = body_of[j.parent]
            pp, pr = pose[j.parent]
            pose[link] = (pp + pr @ j.pos, pr @ j.rot)
    inertials = {n: r.inertial(links[n], f"link {n!r}") for n in order}
    visual_notes: dict = {}
    if world is not None and inertials[world] is not None and inertials[world].mass > 0:
        raise r.error("link 'world'", "the root link 'world' is the fixed world frame (ROS convention) and has "
                                      "an <inertial>: rename it if it is a part of the robot")
    recs: dict[str, _BodyRec] = {}
    for b in [n for n in order if body_of[n] == n]:
        members = [n for n in order if body_of[n] == b]
        items, frames, geoms = [], [], []
        for m in members:
            pos, rot = pose[m]
            ine = inertials[m]
            if ine is not None and ine.mass > 0:
                items.append((ine.mass, pos + rot @ ine.com, rot @ ine.inertia @ rot.T))
            # every link of the body (its own too, as CAD parts are) is a named frame that keeps its own mass and
            # centre of mass: a load "at its centre of mass" is at the link's, not the merged body's
            massive = ine is not None and ine.mass > 0
            frames.append(PartFrame(m, as_tuple(pos), mat_to_quat(rot), ine.mass if massive else 0.0,
                                        as_tuple(ine.com) if massive else None))
            for g in _visuals(r, links[m], f"link {m!r}", visual_notes):
                geoms.append(_place(g, pos, rot))
        if items:
            mass, com, inertia = combine_inertials(items)
        else:
            mass, com, inertia = 0.0, np.zeros(3), np.zeros((3, 3))
        j = incoming.get(b)
        rec = _BodyRec(b, None, np.zeros(3), np.eye(3), [], mass, com, inertia, frames, geoms)
        if j is not None and j.kind is None:  # fixed to the world link
            rec.pos, rec.rot = j.pos, j.rot
        elif j is not None:
            pp, pr = pose[j.parent]
            rec.parent = body_of[j.parent]
            rec.pos, rec.rot = pp + pr @ j.pos, pr @ j.rot
            rec.joints = [Joint(j.name, j.kind, as_tuple(j.axis), (0.0, 0.0, 0.0), j.range, damping=j.damping,
                                frictionloss=j.friction)]
        recs[b] = rec
    merged = _merge_massless(r, recs, incoming)
    for b, rec in recs.items():  # a link's inertia may be a point mass or a rod; a moving body's must not be
        if rec.joints and rec.mass > 0:
            fixed = [f.name for f in rec.frames if f.name != b]
            with_ = f" with the links fixed to it {fixed}" if fixed else ""
            check_body_mass(r.file, f"link {b!r} inertial", rec.mass, rec.inertia,
                            f"link {b!r}{with_}, moved by joint {rec.joints[-1].name!r},")
    bodies, index = [], {}
    for b, rec in recs.items():
        index[b] = len(bodies)
        bodies.append(Body(name=b, parent=-1 if rec.parent is None else index[rec.parent], pos=as_tuple(rec.pos),
                           quat=mat_to_quat(rec.rot), mass=float(rec.mass), com=as_tuple(rec.com),
                           inertia=tuple(as_tuple(row) for row in rec.inertia), joints=tuple(rec.joints),
                           parts=tuple(rec.frames), geoms=tuple(rec.geoms)))
    moving = [j for j in incoming.values() if j.kind is not None]
    motors = tuple(Motor(j.name, j.name, 1.0, j.effort) for j in sorted(moving, key=lambda j: order.index(j.child)))
    notes = []
    fixed = len(order) - len(bodies) - (world is not None) - len(merged)
    if fixed:
        notes.append(f"URDF: {fixed} links on fixed joints merged into their parents' bodies "
                     "(combined mass properties; their frames stay named frames for loads)")
    gone = []
    for link, (into, lost) in merged.items():
        notes.append(f"URDF: link {link!r} has no mass and moves one link, {into!r}: its joint is simulated as a "
                     f"joint of {into!r}'s body (MuJoCo cannot simulate a massless moving body; the kinematics are "
                     f"exact), so {[link, *lost]} cannot carry loads")
        joint, before = incoming[link].name, incoming[link].parent
        while before in merged:  # a chain of merged massless links: the first link before it that is a frame
            before = incoming[before].parent
        why = (f"URDF link {link!r} has no mass and was merged into {into!r}: its joint {joint!r} is simulated as a "
               f"joint of the body of {into!r} (MuJoCo cannot simulate a massless moving body), so {link!r} turns "
               f"with {joint!r} but not with the joints after it and none of its points is fixed in a simulated "
               f"body; load {into!r} or {before!r} instead, or give {link!r} an <inertial>")
        gone.append((link, why))
        gone += [(f, f"it is a frame fixed to link {link!r}, which cannot carry loads: {why}") for f in lost]
    if visual_notes:
        dropped = ", ".join(f"{n} {k}" for k, n in sorted(visual_notes.items()))
        notes.append(f"URDF visuals not loaded ({dropped}): meshes are not needed for statics (never opened; "
                     "package:// URIs are not resolved)")
    unrated = [j.name for j in moving if j.effort is None]
    if unrated:
        notes.append(f"joints without <limit effort> (unrated motors): {unrated}")
    gravity_note = f"gravity {list(GRAVITY)} m/s^2 along the root link's z axis (the ROS convention)"
    arm = ArmModel(name=name, bodies=tuple(bodies), motors=motors, gravity=GRAVITY, source=r.file,
                   notes=tuple(notes), gone=tuple(gone), gravity_notes=(gravity_note,))
    check_arm(arm, r.file)  # every number within its bound, as for the other formats
    return arm


@dataclass
class _BodyRec:
    """A body being assembled: its ``parent`` body (None: the world), pose in the parent body's frame at q = 0,
    joints (axes and anchors in its own frame, applied in order, as MuJoCo does) and mass properties."""

    name: str
    parent: str | None
    pos: np.ndarray
    rot: np.ndarray
    joints: list
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    frames: list
    geoms: list


def _merge_massless(r: _Reader, recs: dict, incoming) -> dict:
    """Moving bodies without mass, merged into the one body they move (``recs`` changed in place).

    MuJoCo refuses a moving body whose mass or inertia is below mjMINVAL. A massless
    link between two joints (a wrist's intermediate link) holds nothing itself; when it
    moves exactly one link, its joint becomes that link's first joint: MuJoCo applies a
    body's joints in order in the body frame, so the joint's axis and anchor are
    expressed in the child's frame and the kinematics are exact. Refused (one line):
    a massless moving link that moves nothing with mass (its joint holds nothing; the
    mass matrix is singular), one that moves several links, and a merge whose joints
    move the body the same way (collinear axes: the mass matrix is singular).
    Returns {merged link: (the body it went into, its frames that are gone)}.
    """
    kids: dict[str, list[str]] = {}
    for b, rec in recs.items():
        kids.setdefault(rec.parent, []).append(b)
    carried: dict[str, float] = {}
    for b in reversed(list(recs)):  # children after parents: the mass each body carries, itself included
        carried[b] = recs[b].mass + sum(carried[c] for c in kids.get(b, ()))
    merged: dict = {}
    for b in list(recs):
        rec = recs[b]
        if rec.mass > 0 or not rec.joints:
            continue
        joint = incoming[b].name
        if carried[b] <= 0:
            raise r.error(f"link {b!r}", f"has no mass, nor has any link it carries: its joint {joint!r} holds "
                                         "nothing and its motion is undetermined (a singular mass matrix, which "
                                         f"MuJoCo refuses); make {joint!r} fixed or give {b!r} an <inertial>")
        moved = kids.get(b, [])
        if len(moved) != 1:
            raise r.error(f"link {b!r}", f"moves (joint {joint!r}) but has no mass and moves {len(moved)} links "
                                         f"{moved}: MuJoCo cannot simulate a massless moving body, and it can be "
                                         "merged into the link it moves only when that is one; give it an <inertial>")
        c = moved[0]
        child = recs[c]
        p, R = child.pos, child.rot  # the child's frame in b's
        shifted = [dataclasses.replace(jt, axis=as_tuple(R.T @ np.asarray(jt.axis)),
                                       anchor=as_tuple(R.T @ (np.asarray(jt.anchor) - p))) for jt in rec.joints]
        child.joints = shifted + child.joints
        child.pos, child.rot, child.parent = rec.pos + rec.rot @ p, rec.rot @ R, rec.parent
        problem = _dependent_joints(child.joints)
        if problem:
            raise r.error(f"link {b!r}", f"has no mass; merged into {c!r}, joints {[jt.name for jt in child.joints]} "
                                         f"{problem}: the mass matrix would be singular; give {b!r} an <inertial>")
        kids[rec.parent] = [c if x == b else x for x in kids[rec.parent]]
        merged[b] = (c, [f.name for f in rec.frames if f.name != b])
        for m, (into, lost) in list(merged.items()):
            if into == b:
                merged[m] = (c, lost)
        del recs[b]
    return merged


def _dependent_joints(joints) -> str | None:
    """Why the joints of one body (applied in order, MuJoCo's convention) cannot move it independently, or None.

    Their twists, in the body's frame before the first joint, must be linearly
    independent; tested at a generic configuration (a fixed pseudo-random one), so
    that only a structural dependence counts, not one at a particular pose.
    """
    rng = np.random.default_rng(20250101)
    scale = max([float(np.linalg.norm(j.anchor)) for j in joints] + [1e-3])
    R, t = np.eye(3), np.zeros(3)  # the frame after the joints so far, in the first joint's frame
    cols = []
    for j in joints:
        u, a = np.asarray(j.axis, float), np.asarray(j.anchor, float)
        w = R @ u
        if j.kind == REVOLUTE:
            ap = R @ a + t
            cols.append(np.concatenate([w, np.cross(ap, w) / scale]))  # (omega, v at the origin): v = a x omega
            q = rng.uniform(-np.pi, np.pi)
            Rq = _axis_angle(u, q)
            t, R = t + R @ (a - Rq @ a), R @ Rq
        else:
            cols.append(np.concatenate([np.zeros(3), w]))
            t = t + R @ (u * rng.uniform(-1.0, 1.0) * scale)
    sv = np.linalg.svd(np.array(cols).T, compute_uv=False)
    if sv[-1] <= 1e-9 * sv[0]:
        return "move the body along dependent directions (collinear axes or parallel slides)"
    return None


def _axis_angle(u: np.ndarray, q: float) -> np.ndarray:
    """The rotation by ``q`` rad about the unit vector ``u`` (Rodrigues)."""
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + math.sin(q) * k + (1.0 - math.cos(q)) * (k @ k)


def _place(g: Geometry, pos: np.ndarray, rot: np.ndarray) -> Geometry:
    """A link-frame shape in its body's frame."""
    if g.fromto is not None:
        a = pos + rot @ np.asarray(g.fromto[:3])
        b = pos + rot @ np.asarray(g.fromto[3:])
        return Geometry(g.shape, g.size, fromto=as_tuple(np.concatenate([a, b])), rgba=g.rgba)
    from eqcheck.models.transforms import quat_to_mat

    return Geometry(g.shape, g.size, pos=as_tuple(pos + rot @ np.asarray(g.pos)),
                    quat=mat_to_quat(rot @ quat_to_mat(g.quat)), rgba=g.rgba)
