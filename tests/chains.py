"""Random arms for the statics tests: trees of rigid bodies with skew joints.

`random_arm` builds an `ArmModel` with 1..8 joints, revolute and prismatic mixed,
random skew axes (sometimes along a body axis), random anchors, random body
placements and orientations, bodies with two joints, bodies with none (welded to
their parent), branching trees and several roots, random positive masses and
inertias that are positive definite and satisfy the triangle inequality
(principal moments (b + c, a + c, a + b) with a, b, c > 0, i.e. a real mass
distribution), rotated by a random rotation. Everything is drawn from a numpy
Generator so that a Hypothesis example is one integer seed (which shrinks well).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from eqcheck.analysis.wrench import Load
from eqcheck.models.arm import PRISMATIC, REVOLUTE, ArmModel, Body, Joint
from eqcheck.models.transforms import quat_to_mat

MAX_JOINTS = 8


def random_unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_quat(rng: np.random.Generator) -> tuple[float, float, float, float]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return tuple(float(x) for x in q)


def random_inertia(rng: np.random.Generator, mass: float) -> tuple:
    """A symmetric positive-definite inertia (kg m^2) obeying the triangle inequality."""
    a, b, c = mass * rng.uniform(0.002, 0.05, size=3)  # second moments sum m x_k^2
    principal = np.array([b + c, a + c, a + b])
    rot = quat_to_mat(random_quat(rng))
    inertia = rot @ np.diag(principal) @ rot.T
    inertia = 0.5 * (inertia + inertia.T)
    return tuple(tuple(float(x) for x in row) for row in inertia)


def random_axis(rng: np.random.Generator) -> tuple[float, float, float]:
    if rng.random() < 0.25:  # sometimes along a body axis, possibly negative
        v = np.zeros(3)
        v[rng.integers(3)] = rng.choice([-1.0, 1.0])
    else:
        v = random_unit(rng)
    return tuple(float(x) for x in v)


def random_arm(
    rng: np.random.Generator,
    nq: int | None = None,
    *,
    tree: bool = True,
    prismatic: bool = True,
    welded: bool = True,
    gravity=None,
) -> ArmModel:
    """A random arm with ``nq`` (default 1..8) joints; see the module docstring.

    ``tree`` allows branching and several roots (else a serial chain);
    ``prismatic`` allows prismatic joints; ``welded`` allows bodies without joints
    (welded to their parent, or to the world); ``gravity`` (3,) m/s^2 or None for
    a random direction of magnitude 9.81 (half the time straight down).
    """
    if nq is None:
        nq = int(rng.integers(1, MAX_JOINTS + 1))
    if not 1 <= nq <= MAX_JOINTS:
        raise ValueError(f"nq: expected 1..{MAX_JOINTS}, got {nq}")
    bodies: list[Body] = []
    remaining = nq
    jcount = 0
    while remaining > 0 or (welded and not bodies):
        i = len(bodies)
        u = rng.random()
        if welded and u < 0.12:
            k = 0
        elif remaining >= 2 and u > 0.85:
            k = 2
        else:
            k = 1
        k = min(k, remaining)
        if i == 0 or not tree:
            parent = i - 1
        elif rng.random() < 0.1:
            parent = -1
        else:
            parent = int(rng.integers(-1 if rng.random() < 0.05 else max(0, i - 3), i))
        joints = []
        for _ in range(k):
            kind = PRISMATIC if (prismatic and rng.random() < 0.35) else REVOLUTE
            joints.append(
                Joint(
                    name=f"j{jcount}",
                    kind=kind,
                    axis=random_axis(rng),
                    anchor=tuple(float(x) for x in rng.uniform(-0.2, 0.2, size=3)),
                )
            )
            jcount += 1
        mass = float(rng.uniform(0.1, 5.0))
        bodies.append(
            Body(
                name=f"b{i}",
                parent=parent,
                pos=tuple(float(x) for x in rng.uniform(-0.5, 0.5, size=3)),
                quat=random_quat(rng),
                mass=mass,
                com=tuple(float(x) for x in rng.uniform(-0.3, 0.3, size=3)),
                inertia=random_inertia(rng, mass),
                joints=tuple(joints),
            )
        )
        remaining -= k
    if welded and rng.random() < 0.3:  # a welded leaf, e.g. a tool
        i = len(bodies)
        mass = float(rng.uniform(0.1, 2.0))
        bodies.append(
            Body(
                name=f"b{i}",
                parent=int(rng.integers(0, i)),
                pos=tuple(float(x) for x in rng.uniform(-0.3, 0.3, size=3)),
                quat=random_quat(rng),
                mass=mass,
                com=tuple(float(x) for x in rng.uniform(-0.2, 0.2, size=3)),
                inertia=random_inertia(rng, mass),
            )
        )
    if gravity is None:
        gravity = (0.0, 0.0, -9.81) if rng.random() < 0.5 else tuple(float(x) for x in 9.81 * random_unit(rng))
    return ArmModel(name="random", bodies=tuple(bodies), gravity=tuple(float(x) for x in gravity))


def random_q(rng: np.random.Generator, arm: ArmModel, nbatch: int | None = None) -> np.ndarray:
    """Joint coordinates: revolute in (-pi, pi) rad, prismatic in (-0.5, 0.5) m."""
    lim = np.array([np.pi if j.kind == REVOLUTE else 0.5 for j in arm.joints])
    shape = (arm.nq,) if nbatch is None else (nbatch, arm.nq)
    return rng.uniform(-1.0, 1.0, size=shape) * lim


def random_loads(rng: np.random.Generator, arm: ArmModel, nload: int | None = None) -> tuple[Load, ...]:
    """0..4 loads on random bodies: forces up to ~20 N, couples up to ~5 N m."""
    if nload is None:
        nload = int(rng.integers(0, 5))
    return tuple(
        Load(
            body=int(rng.integers(len(arm.bodies))),
            point=rng.uniform(-0.4, 0.4, size=3),
            force=rng.normal(scale=10.0, size=3),
            moment=rng.normal(scale=2.0, size=3),
        )
        for _ in range(nload)
    )


@dataclass(frozen=True)
class Case:
    """One random statics problem (reproducible from ``seed``)."""

    seed: int
    arm: ArmModel
    q: np.ndarray
    loads: tuple[Load, ...]

    def __repr__(self) -> str:  # keep Hypothesis' falsifying-example output short
        kinds = "".join("R" if j.kind == REVOLUTE else "P" for j in self.arm.joints)
        parents = [b.parent for b in self.arm.bodies]
        return f"Case(seed={self.seed}, joints={kinds}, parents={parents}, nload={len(self.loads)})"


def make_case(seed: int, nq: int | None = None, **kwargs) -> Case:
    rng = np.random.default_rng(seed)
    arm = random_arm(rng, nq, **kwargs)
    return Case(seed=seed, arm=arm, q=random_q(rng, arm), loads=random_loads(rng, arm))


@st.composite
def cases(draw, min_nq: int = 1, max_nq: int = MAX_JOINTS, **kwargs) -> Case:
    """Hypothesis strategy: a random `Case` with min_nq..max_nq joints."""
    seed = draw(st.integers(0, 2**32 - 1))
    nq = draw(st.integers(min_nq, max_nq))
    return make_case(seed, nq, **kwargs)


def tau_scale(arm: ArmModel, q, loads, gravity=True) -> np.ndarray:
    """A magnitude bound (... x nq) for tau_eq: sum_i |J_ci|^T |W_i| (no cancellations).

    Used as the reference of relative tolerances: a rounding error in tau_eq is
    relative to the size of the terms it sums, not to their (possibly cancelling)
    total.
    """
    from eqcheck.analysis.kinematics import forward_kinematics, point_jacobian

    q = np.asarray(q, float)
    kin = forward_kinematics(arm, q)
    g = np.asarray(arm.gravity, float) if gravity else np.zeros(3)
    total = np.zeros(q.shape)
    for i, b in enumerate(arm.bodies):
        jac = np.abs(point_jacobian(arm, q, i, b.com))
        w = np.concatenate((np.zeros(3), b.mass * np.abs(g)))
        w = np.broadcast_to(w, q.shape[:-1] + (6,)).copy()
        for ld in loads:
            if ld.body != i:
                continue
            p = kin.point(i, ld.point)
            r = np.linalg.norm(p - kin.coms[..., i, :], axis=-1)[..., None]
            w[..., :3] += np.abs(ld.moment) + r * np.linalg.norm(ld.force)
            w[..., 3:] += np.abs(ld.force)
        total = total + np.einsum("...kj,...k->...j", jac, w)
    return total + 1e-300
