"""The internal description of an arm: a kinematic tree of rigid bodies, SI units.

This is the contract between the layers. `models` produces it (from a CAD
parameter file, a Simscape export or an MJCF file), `analysis` computes statics
from it without MuJoCo, `sim` builds and checks MuJoCo models against it.

Conventions (the same as MuJoCo's, so that an MJCF file maps one to one):

* Every body has a frame. ``pos`` and ``quat`` place it in its parent's frame at
  the zero pose (q = 0); ``parent == -1`` is the world (ground) frame.
* A body's joints are applied in order, each about (revolute) or along
  (prismatic) its ``axis`` (unit vector, body frame) through its ``anchor``
  (point, body frame). A body with no joint is welded to its parent.
* Mass properties are the combined ones of every CAD part welded into the body:
  ``com`` in the body frame (m), ``inertia`` about the centre of mass along the
  body axes (kg m^2, a symmetric 3 x 3 matrix given as three rows).
* Quaternions are (w, x, y, z), as in MuJoCo.
* Joint coordinates: rad (revolute), m (prismatic).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

REVOLUTE = "revolute"
PRISMATIC = "prismatic"
JOINT_KINDS = (REVOLUTE, PRISMATIC)


@dataclass(frozen=True)
class Joint:
    """A one-degree-of-freedom joint between a body and its parent.

    ``axis`` is a unit vector in the child body frame; ``anchor`` a point on the
    axis in the child body frame (m). ``range`` is (lower, upper) in rad or m, or
    None when unlimited. The passive terms (MJCF input may carry them; CAD files
    have none) are reported and switched off by the equilibrium check.
    """

    name: str
    kind: str
    axis: Vec3
    anchor: Vec3 = (0.0, 0.0, 0.0)
    range: tuple[float, float] | None = None
    damping: float = 0.0
    stiffness: float = 0.0
    frictionloss: float = 0.0
    armature: float = 0.0

    @property
    def unit(self) -> str:
        """The unit of this joint's coordinate: 'rad' or 'm'."""
        return "rad" if self.kind == REVOLUTE else "m"

    @property
    def effort_unit(self) -> str:
        """The unit of this joint's generalised force: 'N*m' or 'N'."""
        return "N*m" if self.kind == REVOLUTE else "N"


@dataclass(frozen=True)
class PartFrame:
    """A named frame of a body: a CAD part or URDF link merged into it, or an MJCF site.

    ``pos``, ``quat`` place the frame in the body frame (m). ``mass`` (kg) and ``com`` (3,) m,
    in this frame's own axes and origin, are the part's or link's OWN mass properties (kept when
    welded or fixed parts are merged into one body, so that a load "at its centre of mass" is at
    this part's, not the body's combined one); ``mass = 0`` and ``com = None``: a frame without
    mass of its own (a site, a reference part, a massless link), which has no centre of mass.
    """

    name: str
    pos: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = (1.0, 0.0, 0.0, 0.0)
    mass: float = 0.0
    com: Vec3 | None = None


OWN_COM = "own_com"  # a named part's, link's or body's own centre of mass
BODY_COM = "body_com"  # the combined centre of mass of a body (every part merged into it)
FRAME_ORIGIN = "frame_origin"  # the origin of a frame without mass (a site, a massless part or link): no centre of mass


@dataclass(frozen=True)
class DefaultPoint:
    """Where a load or payload on a named body, part, link or site acts when no point is given: ``body``
    index, ``point`` (3,) m in that body's frame, and ``of``: `OWN_COM` (the named thing's own centre of
    mass: a part or link merged into a body keeps its own), `BODY_COM` (a body's combined centre of mass:
    the name is a body that has no mass of its own, or an MJCF body, which nothing is merged into) or
    `FRAME_ORIGIN` (a frame without mass, which has no centre of mass: its origin)."""

    body: int
    point: Vec3
    of: str


@dataclass(frozen=True)
class Geometry:
    """A simple visual shape in the body frame (never collides).

    ``shape`` is 'capsule', 'box', 'cylinder' or 'sphere'. For a capsule or
    cylinder ``fromto`` gives the two end points (m) and ``size`` = (radius,);
    for a box ``size`` = half sizes (m) centred at ``pos``; for a sphere
    ``size`` = (radius,) at ``pos``.
    """

    shape: str
    size: tuple[float, ...]
    pos: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = (1.0, 0.0, 0.0, 0.0)
    fromto: tuple[float, float, float, float, float, float] | None = None
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 1.0)


@dataclass(frozen=True)
class Body:
    """One rigid moving (or fixed) assembly of the arm, see the module docstring."""

    name: str
    parent: int
    pos: Vec3
    quat: Quat
    mass: float
    com: Vec3
    inertia: Mat3
    joints: tuple[Joint, ...] = ()
    parts: tuple[PartFrame, ...] = ()
    geoms: tuple[Geometry, ...] = ()
    gravcomp: float = 0.0


@dataclass(frozen=True)
class Motor:
    """A motor driving one joint.

    ``gear`` maps motor effort to joint effort (joint torque = gear * motor
    torque). ``rating`` is the motor's continuous torque (N m, revolute) or
    force (N, prismatic) at the motor side, or None when unrated; the MJCF
    actuator gets ``ctrlrange = [-rating, rating]``.
    """

    name: str
    joint: str
    gear: float = 1.0
    rating: float | None = None


@dataclass(frozen=True)
class ArmModel:
    """A kinematic tree of rigid bodies with motors and gravity, SI units.

    ``bodies`` are in topological order (every parent before its children).
    ``gravity`` is the gravitational acceleration in world axes (m/s^2).
    ``source`` names the file it came from (for messages and logs).
    """

    name: str
    bodies: tuple[Body, ...]
    motors: tuple[Motor, ...] = ()
    gravity: Vec3 = (0.0, 0.0, -9.81)
    source: str = ""
    notes: tuple[str, ...] = field(default=(), compare=False)
    # notes about the model's gravity that hold only while gravity is on (URDF's implied ROS convention): a case
    # checked with gravity off does not show them
    gravity_notes: tuple[str, ...] = field(default=(), compare=False)
    # names the file defines that are no frame of any body, with why (e.g. a massless URDF link merged into the
    # link it moves: it turns with its own joint only, so none of its points is fixed in a simulated body)
    gone: tuple[tuple[str, str], ...] = field(default=(), compare=False)

    # -- derived, read-only views (of frozen fields: computed once per arm, kept in the instance) --
    @cached_property
    def joints(self) -> tuple[Joint, ...]:
        """Every joint, in model (MuJoCo qpos) order."""
        return tuple(j for b in self.bodies for j in b.joints)

    @cached_property
    def joint_bodies(self) -> tuple[int, ...]:
        """For every joint (model order), the index of the body it moves."""
        return tuple(i for i, b in enumerate(self.bodies) for _ in b.joints)

    @cached_property
    def nq(self) -> int:
        return len(self.joints)

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def total_mass(self) -> float:
        """Mass of the moving bodies and the fixed ones, kg."""
        return float(sum(b.mass for b in self.bodies))

    def body_index(self, name: str) -> int:
        """Index of the body called ``name``; ValueError if there is none."""
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise ValueError(f"unknown body {name!r}; bodies are {[b.name for b in self.bodies]}")

    def locate(self, name: str) -> tuple[int, np.ndarray, np.ndarray]:
        """Where a named body or CAD part sits: (body index, pos (3,), rot (3 x 3)).

        ``pos`` and ``rot`` place the named frame in its body's frame; for a body
        name they are the identity. ValueError names the known names otherwise.
        """
        from eqcheck.models.transforms import quat_to_mat

        found = self.__dict__.setdefault("_located", {}).get(name)  # kept per arm (its fields are frozen)
        if found is not None:
            return found[0], found[1].copy(), found[2].copy()
        for i, b in enumerate(self.bodies):
            if b.name == name:
                found = (i, np.zeros(3), np.eye(3))
                break
        else:
            for i, b in enumerate(self.bodies):
                for p in b.parts:
                    if p.name == name and found is None:
                        found = (i, np.asarray(p.pos, float), quat_to_mat(p.quat))
        if found is not None:
            self.__dict__["_located"][name] = found
            return found[0], found[1].copy(), found[2].copy()
        for gone, why in self.gone:
            if gone == name:
                raise ValueError(f"{name!r} cannot carry loads: {why}")
        known = [b.name for b in self.bodies] + [p.name for b in self.bodies for p in b.parts]
        raise ValueError(f"unknown body or part {name!r}; known: {sorted(set(known))}")

    def default_point(self, name: str) -> DefaultPoint:
        """Where a load on ``name`` without a point acts ("at its centre of mass"), see `DefaultPoint`.

        A part or link merged into a body (CAD welds, URDF fixed joints) has its own centre of mass,
        also when it gives the body its name; a body without mass of its own (an MJCF body, or one
        whose own part is massless) has its combined one; a frame without any mass (a site, a massless
        part or link, a massless body) has none, and the load acts at its origin. ValueError: unknown name.
        """
        from eqcheck.models.transforms import quat_to_mat

        index, pos, _ = self.locate(name)
        body = self.bodies[index]
        own = next((p for p in body.parts if p.name == name), None)
        if own is not None and own.mass > 0 and own.com is not None:
            point = np.asarray(own.pos, float) + quat_to_mat(own.quat) @ np.asarray(own.com, float)
            return DefaultPoint(index, tuple(float(x) for x in point), OWN_COM)
        if body.name == name and body.mass > 0:
            return DefaultPoint(index, tuple(float(x) for x in body.com), BODY_COM)
        return DefaultPoint(index, tuple(float(x) for x in pos), FRAME_ORIGIN)

    def moves(self, index: int) -> bool:
        """True when body ``index`` is moved by a joint (its own or an ancestor's); False if welded to the world."""
        while index >= 0:
            if self.bodies[index].joints:
                return True
            index = self.bodies[index].parent
        return False

    def motor_for(self, joint: str) -> Motor | None:
        for m in self.motors:
            if m.joint == joint:
                return m
        return None
