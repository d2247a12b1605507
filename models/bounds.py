"""Physically sensible bounds of the input numbers (SI), checked where files are read.

Finite is not enough. ``force = [1e308, 0, 0]`` is finite, but the torques, their
squares and the stiffness built from it overflow deep inside numpy; a mass of
1e-300 kg is positive, but MuJoCo refuses a moving body lighter than its
``mjMINVAL``. So every number a reader takes is held to a bound that no real arm
comes near and that keeps every product the check forms (lengths x forces,
masses x lengths^2, inverse inertias x stiffnesses, their squares) far inside the
floating-point range; the table is in ``models/README.md`` ("Bounds"). A value
beyond its bound is bad input (`InputError` naming the file, the field and the value).

Directions (joint axes, rotation axes) have no magnitude bound: any finite nonzero
vector is a direction, normalised without overflow or underflow by
`eqcheck.models.transforms.unit_vector`.
"""

from __future__ import annotations

import numpy as np

from eqcheck.models.errors import InputError, fmt

__all__ = [
    "MJ_MINVAL", "MAX_LENGTH", "MAX_MASS", "MAX_INERTIA", "MAX_ACCELERATION", "MAX_FORCE", "MAX_MOMENT",
    "MAX_ANGLE", "GEAR_RANGE", "LIMITS", "beyond", "check_arm", "check_body_mass",
]

MJ_MINVAL = 1e-15  # MuJoCo's mjMINVAL: the least mass and principal moment of inertia of a moving body
MAX_LENGTH = 1e6  # m: positions, centres of mass, load points, prismatic travel, shape sizes
MAX_MASS = 1e12  # kg: part masses, payloads
MAX_INERTIA = MAX_MASS * MAX_LENGTH**2  # kg m^2: moments and products of inertia
MAX_ACCELERATION = 1e6  # m/s^2: gravity (1e5 g)
MAX_FORCE = 1e15  # N: loads, prismatic torques and ratings
MAX_MOMENT = MAX_FORCE * MAX_LENGTH  # N m: couples, revolute torques and ratings
MAX_ANGLE = 1e6  # rad: poses, limits, rotation angles (beyond, float64 cannot resolve 1e-10 rad)
GEAR_RANGE = (1e-9, 1e9)  # |gear|: a motor's effort times the gear is the joint's

LIMITS = {  # kind -> (largest magnitude in SI, SI unit)
    "length": (MAX_LENGTH, "m"),
    "mass": (MAX_MASS, "kg"),
    "inertia": (MAX_INERTIA, "kg*m^2"),
    "acceleration": (MAX_ACCELERATION, "m/s^2"),
    "force": (MAX_FORCE, "N"),
    "moment": (MAX_MOMENT, "N*m"),
    "angle": (MAX_ANGLE, "rad"),
}


def beyond(kind: str, value_si: float) -> str | None:
    """Why ``value_si`` (SI) is beyond the bound of its ``kind`` (a `LIMITS` key), or None when it is within."""
    limit, unit = LIMITS[kind]
    if abs(value_si) <= limit:
        return None
    return f"is beyond the physically sensible bound |{kind}| <= {limit:g} {unit} (models/README.md, 'Bounds')"


def _check(file: str, field: str, values, kind: str) -> None:
    for i, v in enumerate(np.ravel(np.asarray(values, float))):
        if not np.isfinite(v):
            raise InputError(file, field, f"must be finite, got {fmt(float(v))}")
        why = beyond(kind, float(v))
        if why:
            where = field if np.size(values) == 1 else f"{field}[{i}]"
            raise InputError(file, where, f"{float(v):g} {LIMITS[kind][1]} {why}")


def check_body_mass(file: str, field: str, mass: float, inertia, what: str) -> None:
    """A moving body's mass (kg) and principal moments of inertia (kg m^2) must reach MuJoCo's mjMINVAL.

    ``field``: where the body is given; ``.mass`` or ``.inertia`` is appended.
    """
    if not mass >= MJ_MINVAL:
        raise InputError(file, f"{field}.mass", f"{what} has mass {mass:g} kg, below MuJoCo's mjMINVAL ({MJ_MINVAL:g}): a moving "
                                      "body must be heavier (check the mass and its unit)")
    moments = np.linalg.eigvalsh(0.5 * (np.asarray(inertia, float) + np.asarray(inertia, float).T))
    if not moments[0] >= MJ_MINVAL:
        raise InputError(file, f"{field}.inertia", f"{what} has principal moments of inertia {fmt([float(m) for m in moments])} "
                                      f"kg*m^2, below MuJoCo's mjMINVAL ({MJ_MINVAL:g}) for a moving body (check the "
                                      "inertia and its unit)")


def check_arm(arm, file: str = "") -> None:
    """Every number of an `ArmModel` within its bound, whatever read it (CAD, MJCF, another importer).

    Fields are named by body, joint and motor: ``body 'link1'.com``. Raises `InputError`.
    """
    from eqcheck.models.arm import PRISMATIC

    file = file or arm.source
    _check(file, "gravity", arm.gravity, "acceleration")
    for b in arm.bodies:
        where = f"body {b.name!r}"
        _check(file, f"{where}.pos", b.pos, "length")
        _check(file, f"{where}.com", b.com, "length")
        _check(file, f"{where}.mass", b.mass, "mass")
        _check(file, f"{where}.inertia", b.inertia, "inertia")
        if not np.all(np.isfinite(b.quat)) or not np.any(b.quat):
            raise InputError(file, f"{where}.quat", f"must be a finite nonzero quaternion, got {fmt(b.quat)}")
        for p in b.parts:
            _check(file, f"{where}.part {p.name!r}.pos", p.pos, "length")
        for j in b.joints:
            jw = f"joint {j.name!r}"
            _check(file, f"{jw}.anchor", j.anchor, "length")
            axis = np.asarray(j.axis, float)
            if not np.all(np.isfinite(axis)) or abs(float(np.linalg.norm(axis)) - 1.0) > 1e-9:
                raise InputError(file, f"{jw}.axis", f"must be a finite unit vector, got {fmt(j.axis)}")
            if j.range is not None:
                _check(file, f"{jw}.range", j.range, "length" if j.kind == PRISMATIC else "angle")
            for name in ("damping", "stiffness", "frictionloss", "armature"):
                v = getattr(j, name)
                if not np.isfinite(v):
                    raise InputError(file, f"{jw}.{name}", f"must be finite, got {fmt(v)}")
        if b.joints:
            check_body_mass(file, where, b.mass, b.inertia, f"body {b.name!r}")
    kinds = {j.name: j.kind for j in arm.joints}
    for m in arm.motors:
        mw = f"motor {m.name!r}"
        if not (np.isfinite(m.gear) and GEAR_RANGE[0] <= abs(m.gear) <= GEAR_RANGE[1]):
            raise InputError(file, f"{mw}.gear", f"{m.gear:g} is outside |gear| in [{GEAR_RANGE[0]:g}, "
                                                 f"{GEAR_RANGE[1]:g}] (models/README.md, 'Bounds')")
        if m.rating is not None:
            _check(file, f"{mw}.rating", m.rating, "force" if kinds.get(m.joint) == PRISMATIC else "moment")
