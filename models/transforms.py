"""Rotations and rigid transforms: plain numpy, no MuJoCo.

Quaternions are (w, x, y, z) like MuJoCo's. Rotation matrices map vectors from
the child frame to the parent frame (their columns are the child's axes in the
parent's frame).
"""

from __future__ import annotations

import numpy as np


def skew(v) -> np.ndarray:
    """[v x]: the 3 x 3 matrix with skew(v) @ u == cross(v, u)."""
    x, y, z = np.asarray(v, float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def unit_vector(v) -> np.ndarray:
    """``v / |v|`` for any finite nonzero vector, without overflow or underflow.

    Scaled by its largest component first: [1e308, 1e308, 0] and [0, 0, 1e-320]
    are directions like any other (the plain norm overflows, or underflows to 0).
    ValueError for a zero or non-finite vector.
    """
    a = np.asarray(v, float)
    s = float(np.max(np.abs(a))) if a.size else 0.0
    if not np.isfinite(s) or s == 0.0:
        raise ValueError(f"not a direction (zero or non-finite): {a.tolist()}")
    a = a / s
    return a / np.linalg.norm(a)


def axis_angle_to_mat(axis, angle: float) -> np.ndarray:
    """Rodrigues' formula. A zero axis with zero angle is the identity."""
    a = np.asarray(axis, float)
    if not np.any(a):
        if angle != 0.0:
            raise ValueError(f"axis: zero-length axis with nonzero angle {angle}")
        return np.eye(3)
    k = skew(unit_vector(a))
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def quat_to_mat(q) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion (normalised first)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def mat_to_quat(r) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a rotation matrix, w >= 0 (Shepperd's method)."""
    m = np.asarray(r, float)
    t = np.trace(m)
    if t > 0:
        s = np.sqrt(t + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q = q / np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return tuple(float(v) for v in q)


def rot_to_rotvec(r) -> np.ndarray:
    """Axis * angle (rad) of a rotation matrix."""
    w, x, y, z = mat_to_quat(r)
    v = np.array([x, y, z])
    s = np.linalg.norm(v)
    if s < 1e-300:
        return np.zeros(3)
    return v / s * 2.0 * np.arctan2(s, w)


def combine_inertials(items) -> tuple[float, np.ndarray, np.ndarray]:
    """Combine rigidly joined mass properties exactly (parallel-axis theorem).

    ``items`` is an iterable of (mass kg, com (3,) m, inertia about com (3 x 3)
    kg m^2), all in one common frame. Returns (mass, com, inertia about the
    combined com) in that frame.
    """
    items = [(float(m), np.asarray(c, float), np.asarray(i, float)) for m, c, i in items]
    mass = sum(m for m, _, _ in items)
    if mass <= 0:
        raise ValueError(f"mass: combined mass {mass} must be positive")
    com = sum(m * c for m, c, _ in items) / mass
    inertia = np.zeros((3, 3))
    for m, c, i in items:
        d = c - com
        inertia += i + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


def inertia_matrix(moments, products=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The 3 x 3 inertia matrix from [Ixx, Iyy, Izz] and smiData-ordered [Iyz, Izx, Ixy].

    The products are the signed matrix entries (I[1,2] = Iyz, I[2,0] = Izx, I[0,1] = Ixy).
    """
    ixx, iyy, izz = moments
    iyz, izx, ixy = products
    return np.array([[ixx, ixy, izx], [ixy, iyy, iyz], [izx, iyz, izz]], float)


def inertia_problem(inertia, *, rtol: float = 1e-9, semidefinite: bool = False, unit: str = "") -> str | None:
    """Why an inertia matrix about the centre of mass is not physical, or None.

    It must be symmetric, positive definite (``semidefinite``: positive semi-definite,
    i.e. a point mass (all zero) or a thin rod (one zero moment) is accepted: physical,
    though only a body whose COMBINED inertia is positive definite can move in MuJoCo,
    `eqcheck.models.bounds.check_body_mass`), and its principal moments must satisfy
    the triangle inequality I1 + I2 >= I3 (a real mass distribution), up to ``rtol``
    relative to the largest moment. The tests are scale-free: give ``inertia`` in the
    file's own units and name them in ``unit`` (e.g. 'g*mm^2'), so that the message
    shows the user's numbers.
    """
    u = f" {unit}" if unit else ""
    i = np.asarray(inertia, float)
    if i.shape != (3, 3) or not np.all(np.isfinite(i)):
        return "must be a finite 3 x 3 matrix"
    scale = max(float(np.max(np.abs(i))), 1e-300)
    if np.max(np.abs(i - i.T)) > rtol * scale:
        return "is not symmetric"
    ev = np.linalg.eigvalsh(0.5 * (i + i.T))
    if semidefinite:
        if ev[0] < -rtol * scale:
            return f"is not positive semi-definite (principal moments {_moments(ev)}{u})"
    elif ev[0] <= 0:
        return f"is not positive definite (principal moments {_moments(ev)}{u})"
    if ev[0] + ev[1] < ev[2] * (1 - rtol) - rtol * scale:
        return (
            f"violates the triangle inequality: principal moments {ev[0]:.6g} + {ev[1]:.6g} "
            f"< {ev[2]:.6g}{u}"
        )
    return None


def _moments(ev) -> str:
    """Principal moments as short text: [-1e+04, 4e+06, 4e+06] (6 significant digits)."""
    return "[" + ", ".join(f"{float(x):.6g}" for x in ev) + "]"


def as_tuple(v) -> tuple[float, ...]:
    """Plain Python floats (frozen dataclasses hold tuples, not numpy arrays)."""
    return tuple(float(x) for x in np.ravel(v))
