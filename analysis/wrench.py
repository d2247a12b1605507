"""Wrenches, the shifting law and external loads (plain numpy, no MuJoCo).

Order and units. A wrench here is W = [moment (3); force (3)] in world axes
(N m; N), the order of the seed report and of the statics chapter's
``tau = J^T W`` with J = [angular; linear]. MuJoCo orders its 6-vectors
[force; torque] for ``xfrc_applied`` (and [rot; lin] for ``cvel``/``mj_jac`` pairs):
use `mf_to_fm` / `fm_to_mf` at that boundary.

Shifting law (statics chapter, eq. "W(o) = X^T(oc) W(c)"). A force f acting through
point p, plus a free couple n, is equivalent to the same force through point c
plus the couple n + (p - c) x f. With r = p - c:

    [n_c; f] = shifting_matrix(r) @ [n_p; f],   shifting_matrix(r) = [[I, [r x]], [0, I]].

Its transpose [[I, 0], [-[r x], I]] = `twist_shifting_matrix(r)` is the dual map for
twists [omega; v]: it gives the velocity at p from the velocity at c,
v_p = v_c + omega x (p - c); power is invariant: (X W_p) . T_c = W_p . (X^T T_c).
Using the twist form on a wrench loses the moment (p - c) x f (see NOTES_S_matrix.md).
"""

from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from eqcheck.analysis.kinematics import cross
from eqcheck.models.arm import ArmModel

__all__ = [
    "Load",
    "LoadBatch",
    "shift_wrench",
    "shift_moment",
    "shifting_matrix",
    "twist_shifting_matrix",
    "mf_to_fm",
    "fm_to_mf",
    "resolve_load",
    "as_load_batch",
]


def _vec3(value, name: str) -> tuple[float, float, float]:
    if type(value) is tuple and len(value) == 3 and all(type(x) is float and math.isfinite(x) for x in value):
        return value  # already three finite floats: what the checks below return for it
    a = np.asarray(value, float)
    if a.shape != (3,):
        raise ValueError(f"{name}: expected 3 components, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains non-finite values {tuple(a)}")
    return (float(a[0]), float(a[1]), float(a[2]))


def _skew_stack(r: np.ndarray) -> np.ndarray:
    """[r x] for r (... x 3) -> (... x 3 x 3)."""
    z = np.zeros(r.shape[:-1])
    x, y, w = r[..., 0], r[..., 1], r[..., 2]
    return np.stack(
        (np.stack((z, -w, y), -1), np.stack((w, z, -x), -1), np.stack((-y, x, z), -1)), -2
    )


def _check_last(a, size: int, name: str) -> np.ndarray:
    a = np.asarray(a, float)
    if a.ndim == 0 or a.shape[-1] != size:
        raise ValueError(f"{name}: expected shape (... x {size}), got shape {a.shape}")
    return a


# --------------------------------------------------------------------------------------
# the shifting law
# --------------------------------------------------------------------------------------
def shifting_matrix(r) -> np.ndarray:
    """Wrench shifting matrix (... x 6 x 6) [[I, [r x]], [0, I]], [moment; force] order.

    ``r`` (3,) or (... x 3) m is p - c: from the new reference point c to the point
    p the wrench is given about. ``shifting_matrix(p - c) @ W_p`` = W_c, with
    n_c = n_p + (p - c) x f. This is the statics chapter's W(o) = X^T(oc) W(c)
    (its o = our new point c, its c = our old point p, its p(oc) = our r), written
    for the [moment; force] order instead of the chapter's [force; moment].
    """
    r = _check_last(r, 3, "r")
    out = np.zeros(r.shape[:-1] + (6, 6))
    out[..., [0, 1, 2, 3, 4, 5], [0, 1, 2, 3, 4, 5]] = 1.0
    out[..., 0:3, 3:6] = _skew_stack(r)
    return out


def twist_shifting_matrix(r) -> np.ndarray:
    """Twist shifting matrix (... x 6 x 6) [[I, 0], [-[r x], I]] = shifting_matrix(r)^T.

    For a twist T = [omega; v] (rad/s; m/s) and r = p - c (m):
    ``twist_shifting_matrix(p - c) @ T_c`` = T_p, i.e. v_p = v_c + omega x (p - c);
    equally the Jacobian shift J_p = twist_shifting_matrix(p - c) @ J_c. It is NOT
    a wrench shift: applied to [n; f] it keeps n and adds -(p - c) x n to the force.
    """
    return np.swapaxes(shifting_matrix(r), -1, -2)


def shift_wrench(wrench_mf, r) -> np.ndarray:
    """Move a wrench [moment; force] (... x 6, N m; N, world axes) to a new point.

    ``r`` (3,) or (... x 3) m is p - c, p the point the wrench is given about (its
    point of application), c the new point. Returns [n + r x f; f] (... x 6): the
    force is unchanged and the moment picks up r x f (the shifting law).
    """
    w = _check_last(wrench_mf, 6, "wrench_mf")
    r = _check_last(r, 3, "r")
    n, f = w[..., 0:3], w[..., 3:6]
    rxf = cross(r, f)
    return np.concatenate((n + rxf, np.broadcast_to(f, rxf.shape)), axis=-1)


def shift_moment(moment, force, r) -> np.ndarray:
    """The moment part of `shift_wrench` for split arrays: moment + r x force (... x 3), N m.

    ``moment`` (... x 3) N m about p, ``force`` (... x 3) N, ``r`` = p - c (... x 3) m;
    returns the moment about c. The force is unchanged by a shift.
    """
    m = np.asarray(moment, float)
    f = np.asarray(force, float)
    r = np.asarray(r, float)
    return m + cross(r, f)


def mf_to_fm(wrench_mf) -> np.ndarray:
    """[moment; force] -> MuJoCo's [force; torque] order (... x 6); no shift, no sign."""
    w = _check_last(wrench_mf, 6, "wrench_mf")
    return np.concatenate((w[..., 3:6], w[..., 0:3]), axis=-1)


def fm_to_mf(wrench_fm) -> np.ndarray:
    """MuJoCo's [force; torque] -> [moment; force] order (... x 6); no shift, no sign."""
    w = _check_last(wrench_fm, 6, "wrench_fm")
    return np.concatenate((w[..., 3:6], w[..., 0:3]), axis=-1)


# --------------------------------------------------------------------------------------
# loads
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Load:
    """An external load on one body: a force through a point plus a free couple.

    ``body``: body index. ``point`` (3,) m, in that body's frame: where the force
    acts. ``force`` (3,) N and ``moment`` (3,) N m, world axes; the moment is a free
    couple (its effect does not depend on the point). This is the action of the
    environment ON the arm (W_ext of the report; tau_eq = -J^T W_ext holds it).
    """

    body: int
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    moment: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if isinstance(self.body, (bool, np.bool_)) or not isinstance(self.body, (int, np.integer)):
            raise ValueError(f"body: expected a body index (int), got {self.body!r}")
        object.__setattr__(self, "body", int(self.body))
        object.__setattr__(self, "point", _vec3(self.point, "point"))
        object.__setattr__(self, "force", _vec3(self.force, "force"))
        object.__setattr__(self, "moment", _vec3(self.moment, "moment"))

    @property
    def wrench_mf(self) -> np.ndarray:
        """[moment; force] (6,) about the point of application, world axes."""
        return np.array(self.moment + self.force)


@dataclass(frozen=True, eq=False)
class LoadBatch:
    """Loads as arrays, for sweeps over poses and payloads without Python loops.

    ``bodies`` (nload,) int body indices. ``points`` (... x nload x 3) m, each in
    its body's frame; ``forces`` (... x nload x 3) N and ``moments``
    (... x nload x 3) N m in world axes (free couples). The leading ``...`` of the
    three arrays (possibly empty: shared by every configuration) must broadcast
    with each other and with the batch shape of q; e.g. q (npose x 1 x nq) with
    forces (npayload x nload x 3) sweeps every pose with every payload.
    """

    bodies: np.ndarray
    points: np.ndarray
    forces: np.ndarray
    moments: np.ndarray

    def __post_init__(self):
        bodies = np.asarray(self.bodies)
        if bodies.ndim != 1 or (bodies.size and not np.issubdtype(bodies.dtype, np.integer)):
            raise ValueError(f"bodies: expected a 1-D array of body indices, got shape {bodies.shape} "
                             f"dtype {bodies.dtype}")
        nload = bodies.shape[0]
        arrays = {}
        for name in ("points", "forces", "moments"):
            a = np.asarray(getattr(self, name), float)
            if a.ndim < 2 or a.shape[-2:] != (nload, 3):
                raise ValueError(f"{name}: expected shape (... x nload x 3) with nload = {nload}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: contains non-finite values")
            a = np.array(a)
            a.setflags(write=False)
            arrays[name] = a
        try:
            np.broadcast_shapes(*(a.shape[:-2] for a in arrays.values()))
        except ValueError:
            shapes = {k: v.shape for k, v in arrays.items()}
            raise ValueError(f"points/forces/moments: batch shapes do not broadcast: {shapes}") from None
        b = bodies.astype(int).copy()
        b.setflags(write=False)
        object.__setattr__(self, "bodies", b)
        for k, v in arrays.items():
            object.__setattr__(self, k, v)

    @property
    def nload(self) -> int:
        return int(self.bodies.shape[0])

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return np.broadcast_shapes(self.points.shape[:-2], self.forces.shape[:-2], self.moments.shape[:-2])

    @classmethod
    def from_loads(cls, loads) -> "LoadBatch":
        """The same loads as arrays (no batch dimension)."""
        loads = tuple(loads)
        return cls(
            bodies=np.array([ld.body for ld in loads], int).reshape(len(loads)),
            points=np.array([ld.point for ld in loads], float).reshape(len(loads), 3),
            forces=np.array([ld.force for ld in loads], float).reshape(len(loads), 3),
            moments=np.array([ld.moment for ld in loads], float).reshape(len(loads), 3),
        )


def _load_batch_of(items: tuple[Load, ...]) -> LoadBatch:
    """LoadBatch.from_loads without re-validating (a Load is checked when made)."""
    nl = len(items)
    batch = object.__new__(LoadBatch)
    arrays = {
        "bodies": np.array([ld.body for ld in items], int).reshape(nl),
        "points": np.array([ld.point for ld in items], float).reshape(nl, 3),
        "forces": np.array([ld.force for ld in items], float).reshape(nl, 3),
        "moments": np.array([ld.moment for ld in items], float).reshape(nl, 3),
    }
    for k, v in arrays.items():
        v.setflags(write=False)
        object.__setattr__(batch, k, v)
    return batch


def as_load_batch(loads, nbody: int) -> LoadBatch:
    """``loads`` (a Load, a sequence of Load, or a LoadBatch) as a checked LoadBatch."""
    if isinstance(loads, LoadBatch):
        batch = loads
    else:
        if isinstance(loads, Load):
            items = (loads,)
        else:
            try:
                items = tuple(loads)
            except TypeError:
                raise ValueError(f"loads: expected a Load, a sequence of Load or a LoadBatch, got {type(loads).__name__}") from None
        for k, ld in enumerate(items):
            if not isinstance(ld, Load):
                raise ValueError(f"loads[{k}]: expected a Load, got {type(ld).__name__}")
        batch = _load_batch_of(items)
    bad = [(k, int(b)) for k, b in enumerate(batch.bodies) if not 0 <= b < nbody]
    if bad:
        k, b = bad[0]
        raise ValueError(f"loads[{k}].body: index {b} out of range for {nbody} bodies")
    return batch


def resolve_load(arm: ArmModel, *, body_or_part: str, point=None, force, moment=(0.0, 0.0, 0.0)) -> Load:
    """A `Load` from a body, CAD part, URDF link or site name (the scenario layer's bridge).

    ``body_or_part``: a body name or the name of a frame merged into a body (resolved
    with ``arm.locate``). ``point`` (3,) m in that body's or part's own frame; it is
    mapped into the body frame (pos + rot @ point). Default (None): ``arm.default_point``,
    the named thing's centre of mass: a part's or link's OWN centre of mass, also when it
    is merged into a body with others; a body's combined one only for a name that is a
    body without mass of its own (or an MJCF body); the origin of a frame without mass (a
    site, a massless part), which has no centre of mass. ``force`` (3,) N and ``moment``
    (3,) N m are in world axes, not in the part frame; the moment is a free couple.
    """
    if not isinstance(body_or_part, str):
        raise ValueError(f"body_or_part: expected a body or part name (str), got {body_or_part!r}")
    if point is None:
        at = arm.default_point(body_or_part)
        index, p_body = at.body, np.asarray(at.point, float)
    else:
        index, pos, rot = arm.locate(body_or_part)
        p_body = np.asarray(pos, float) + np.asarray(rot, float) @ np.asarray(_vec3(point, "point"))
    return Load(body=index, point=p_body, force=_vec3(force, "force"), moment=_vec3(moment, "moment"))
