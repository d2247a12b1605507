"""Forensic reconstruction of the seed report's two-link arm (evidence script).

The seed student report (``/work/shared/seeds/000_77a1b57d8ac97914.txt``) computes
``tau_eq = -sum J_c^T S W`` for 10 problems of a 2-link arm (exercise 1: R-R,
exercise 2: P-R), but its CAD parameter file (Simscape ``smiData``) is lost. This
script recovers the arm's parameters from the report's own tables, then recomputes
every problem three ways:

* ``report``  - the number the report prints, as printed and converted to N*mm
                (or N) under the unit resolution below;
* ``correct`` - correct statics with the reconstructed parameters: every load
                mapped through the Jacobian of its application point (equivalently
                J_c^T times the wrench shifted to c with M_c = M_p + (p - c) x F);
* ``rep-S``   - the report's method as written: J_c^T S_report W with
                S_report = [[I, 0], [skew(c - p), I]] (its ``RigidBody_J(CM - P)``),
                the twist-form shifting matrix, which drops the moment (p - c) x F
                and adds skew(c - p) M to the force rows.

Units. Internally: mm, g, N, N*mm, deg; gravity 9.81 m/s^2 (the value that turns the
report's "m g" into the masses below; see `GRAVITY`). The report's gravity figures
(m1 g = 1097.8 "N") are read as mN (mass in g times m/s^2, or kg times mm/s^2), so
its gravity torques are mN*mm; its external forces are N and their torques N*mm.
`unit_hypotheses()` tests that resolution against the two alternatives on every row.

Run from the repository root (numpy only; deterministic, no randomness)::

    python models/tools/reconstruct_seed.py            # derivation + tables
    python models/tools/reconstruct_seed.py --files    # also: the shipped TOML files
                                                       # agree with the derivation, and
                                                       # (if importable) the project's
                                                       # loader + analysis.statics agree

The printed tables are the evidence quoted in ``models/README.md`` ("The seed arm:
reconstruction").
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# ======================================================================================
# 1. the report's own figures (verbatim; units as the report labels them)
# ======================================================================================
M1G_REPORT = 1097.8     # "m1 g" [N] as printed (really mN, see the unit resolution)
M2G_REPORT = 1201.46    # "m2 g" [N] as printed in exercise 1 (exercise 2 prints 1201.4)
GRAVITY = 9.81          # m/s^2: the student's g (1097.8 / 9.81 = 111.906 g)

# ex1-p1 (q = 90, -90), gravity only: tau = [579770, 579770]  "Nmm" (really mN*mm)
# ex1-p2 (q = 0, 90),   gravity only: tau = [1694925, 0]
A_REPORT = 579770.0     # = m2 g c2x             (ex1-p1, both joints)
B_REPORT = 1694925.0    # = m1 g c1x + m2 g L1   (ex1-p2, joint 1)

# ======================================================================================
# 2. choices where the report's figures leave a degeneracy (documented in the README)
# ======================================================================================
L1 = 1000.0             # mm, joint 1 -> joint 2. The report fixes only L1 + a1 = 1012 +- 6
                        # (ex1-p3) and m1 c1x + m2 L1 (ex1-p2); 1000 is the round value.
LINK1_LEN = 1000.0      # mm, link 1 modelled as a uniform bar from joint 1 to joint 2
MOTOR_R, MOTOR_H = 12.0, 25.0          # mm, motor housing (cylinder, axis = joint axis)
LINK1_SEC = (20.0, 4.0)                # mm, link 1 cross-section (width y, thickness z)
LINK2_SEC = (20.0, 4.2)                # mm, link 2 cross-section
Z_LINK2 = 29.1          # mm, link 2 mid-plane above link 1's (motor 2 sits in between)

# load points (mm, in the named link's frame; x along the link, origin on its joint axis)
P1_EX1 = ("link1", (12.0, 0.0, 0.0))    # ex1-p3: only a1 + L1 = 1012 +- 6 is fixed
P2_EX1 = ("link2", (1000.0, 0.0, 0.0))  # ex1-p3 variant a: -0.7 u = -700
P2B_EX1 = ("link2", (300.0, 0.0, 0.0))  # ex1-p3 variant b: -0.7 u = -210
P3_EX1 = ("link1", (900.0, 0.0, 0.0))   # ex1-p4: 1.0098 a3 = 909 (the example point)
P1_EX2 = ("link2", (1000.0, 0.0, 0.0))  # ex2-p3 fixes only w = 0 (on link 2's axis); see README
P2_EX2 = ("link2", (648.0, 0.0, 0.0))   # ex2-p4: 0.42426 u = 275


# ======================================================================================
# 3. inference from the gravity-only rows
# ======================================================================================
@dataclass(frozen=True)
class Params:
    m1: float   # g, body 1 = motor 1 + link 1
    m2: float   # g, body 2 = motor 2 + link 2
    c1x: float  # mm, body 1 centre of mass along link 1
    c2x: float  # mm, body 2 centre of mass along link 2
    m_motor: float  # g, each motor (the report: motor 2 "geometrically identical" to motor 1)
    m_link1: float
    m_link2: float
    x_link2: float  # mm, link 2's own centre of mass (uniform bar of length 2 x_link2)


def infer() -> Params:
    m1 = M1G_REPORT / GRAVITY           # g  (mN / (m/s^2))
    m2 = M2G_REPORT / GRAVITY
    m1g, m2g = M1G_REPORT / 1000, M2G_REPORT / 1000  # N
    A, B = A_REPORT / 1000, B_REPORT / 1000          # N*mm
    c2x = A / m2g
    c1x = (B - m2g * L1) / m1g
    # motor 1 on the joint axis + link 1 a uniform bar [0, LINK1_LEN]: m1 c1x = m_link1 * LINK1_LEN / 2
    m_link1 = m1 * c1x / (LINK1_LEN / 2)
    m_motor = m1 - m_link1
    m_link2 = m2 - m_motor
    x_link2 = m2 * c2x / m_link2
    return Params(m1, m2, c1x, c2x, m_motor, m_link1, m_link2, x_link2)


# ======================================================================================
# 4. statics of a serial chain (3-D vectors, world frame = base frame, gravity -y)
# ======================================================================================
def rz(deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def skew(v) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass
class Arm:
    """Two bodies. kind1 'R' (revolute about z) or 'P' (prismatic along x); joint 2 revolute
    about z at (L1, 0, 0) of body 1. Body frames sit on their joint axis; ``parts`` maps a
    part name to (body index, offset of the part frame in the body frame)."""

    kind1: str
    mass: tuple[float, float]                 # g
    com: tuple[np.ndarray, np.ndarray]        # mm, body frames
    parts: dict = field(default_factory=dict)

    def frames(self, q):
        """World rotation and origin of each body frame, and each joint's (origin, axis, kind)."""
        z = np.array([0.0, 0.0, 1.0])
        if self.kind1 == "R":
            r1, o1, j1 = rz(q[0]), np.zeros(3), (np.zeros(3), z, "R")
        else:
            r1, o1, j1 = np.eye(3), np.array([q[0], 0.0, 0.0]), (np.zeros(3), np.array([1.0, 0, 0]), "P")
        o2 = o1 + r1 @ np.array([L1, 0.0, 0.0])
        r2 = r1 @ rz(q[1])
        return [(r1, o1), (r2, o2)], [j1, (o2, z, "R")]

    def jac(self, q, body: int, point_w: np.ndarray) -> np.ndarray:
        """6 x 2 geometric Jacobian [angular; linear] of a world point moving with ``body``."""
        _, joints = self.frames(q)
        J = np.zeros((6, 2))
        for j, (o, k, kind) in enumerate(joints[: body + 1]):
            if kind == "R":
                J[:3, j], J[3:, j] = k, np.cross(k, point_w - o)
            else:
                J[3:, j] = k
        return J

    def world(self, q, body: int, local) -> np.ndarray:
        (fr, _) = self.frames(q)
        r, o = fr[body]
        return o + r @ np.asarray(local, float)


@dataclass(frozen=True)
class Load:
    part: str
    point: tuple | None     # part frame, mm; None = centre of mass of the part's body
    force: tuple = (0.0, 0.0, 0.0)   # N, world
    moment: tuple = (0.0, 0.0, 0.0)  # N*mm, world


def tau(arm: Arm, q, loads, gravity: bool, method: str, g_scale: float = 1.0, f_scale: float = 1.0):
    """tau_eq (N*mm revolute, N prismatic) = -sum J_c^T S W.

    method 'correct': S = [[I, [(p-c) x]], [0, I]]; 'report': S = [[I, 0], [skew(c-p), I]].
    Gravity uses mass [g] * 9.81 m/s^2 = mN -> N (times ``g_scale``); loads are scaled by
    ``f_scale`` (both scalings exist only for the unit-hypothesis test)."""
    out = np.zeros(2)
    grav = np.array([0.0, -GRAVITY, 0.0])
    if gravity:
        for b in (0, 1):
            c = arm.world(q, b, arm.com[b])
            w = np.concatenate([np.zeros(3), arm.mass[b] * grav / 1000 * g_scale])
            out -= arm.jac(q, b, c).T @ w
    for ld in loads:
        b, off = arm.parts[ld.part]
        c = arm.world(q, b, arm.com[b])
        p = c if ld.point is None else arm.world(q, b, off + np.asarray(ld.point, float))
        w = np.concatenate([np.asarray(ld.moment, float), np.asarray(ld.force, float)]) * f_scale
        if method == "correct":
            s = np.block([[np.eye(3), skew(p - c)], [np.zeros((3, 3)), np.eye(3)]])
        else:
            s = np.block([[np.eye(3), np.zeros((3, 3))], [skew(c - p), np.eye(3)]])
        out -= arm.jac(q, b, c).T @ (s @ w)
    return out


def build_arms(p: Params) -> tuple[Arm, Arm]:
    z_motor2 = MOTOR_H / 2 + LINK1_SEC[1] / 2  # motor 2's centre of mass above link 1's mid-plane
    com2 = (p.m_motor * np.array([0.0, 0.0, z_motor2])
            + p.m_link2 * np.array([p.x_link2, 0.0, Z_LINK2])) / p.m2
    com1 = np.array([p.c1x, 0.0, -p.m_motor * z_motor2 / p.m1])  # motor 1 below link 1
    parts = {"motor1": (0, np.zeros(3)), "link1": (0, np.zeros(3)),
             "motor2": (1, np.zeros(3)), "link2": (1, np.array([0.0, 0.0, Z_LINK2]))}
    rr = Arm("R", (p.m1, p.m2), (com1, com2), parts)
    pr = Arm("P", (p.m1, p.m2), (com1, com2), parts)
    return rr, pr


# ======================================================================================
# 5. the ten problems (plus the second variant of ex1-p3)
# ======================================================================================
@dataclass(frozen=True)
class Problem:
    name: str
    arm: str            # 'rr' | 'pr'
    q: tuple            # deg (revolute) / mm (prismatic)
    gravity: bool
    loads: tuple
    printed: tuple | None       # the report's numbers as printed (None = missing)
    kind: str                   # 'gravity' (mN*mm), 'force' (N*mm, N), 'mixed' (a sum of both)
    text: str = ""


def ld(pt, force=(0, 0, 0), moment=(0, 0, 0)):
    part, point = pt
    return Load(part, point, tuple(float(x) for x in force), tuple(float(x) for x in moment))


PROBLEMS = (
    Problem("ex1-p1", "rr", (90, -90), True, (), (579770, 579770), "gravity"),
    Problem("ex1-p2", "rr", (0, 90), True, (), (1694925, 0), "gravity"),
    Problem("ex1-p3a", "rr", (30, 60), False,
            (ld(P1_EX1, (-0.7, -0.5, 0)), ld(P2_EX1, (-0.7, -0.5, 0))), (-616, -700), "force"),
    Problem("ex1-p3b", "rr", (30, 60), False,
            (ld(P1_EX1, (-0.7, -0.5, 0)), ld(P2B_EX1, (-0.7, -0.5, 0))), (-126, -210), "force"),
    Problem("ex1-p4", "rr", (30, 60), False,
            (ld(P3_EX1, (1.5, -0.3, 0)), Load("link2", None, moment=(0.0, 0.0, 1200.0))), (-291, -1200), "force"),
    Problem("ex1-p5", "rr", (30, -60), True,
            (ld(P3_EX1, (1.2, -0.2, 0)), ld(P2_EX1, (-0.4, -0.2, 0))), (1969149, 501844), "mixed"),
    Problem("ex2-p1", "pr", (0, 45), True, (), (0, None), "gravity"),
    Problem("ex2-p2", "pr", (0, 90), True, (), (0, None), "gravity"),
    Problem("ex2-p3", "pr", (0, 45), False, (ld(P1_EX2, (-0.8, -0.8, 0)),), (0.8, 0), "force"),
    Problem("ex2-p4", "pr", (0, 45), False,
            (ld(P2_EX2, (-0.8, -0.2, 0)), Load("link2", None, moment=(0.0, 0.0, 500.0))), (0.8, -775), "force"),
    Problem("ex2-p5", "pr", (0, 45), True,
            (ld(P1_EX2, (0.5, -0.6, 0)), ld(P2_EX2, (1.0, -0.4, 0))), (-1.5, 411455), "mixed"),
)


def printed_tolerance(x) -> float:
    """Half a unit of the last printed digit (the report rounds)."""
    if x is None:
        return math.nan
    s = repr(float(x)) if not float(x).is_integer() else "0"
    return 0.5 * 10 ** -(len(s.split(".")[1]) if "." in s else 0)


def claimed_nmm(pr: Problem, joint: int, arm: Arm):
    """The report's number in N*mm (revolute) / N (prismatic) under the resolution:
    gravity rows and the revolute entries of mixed rows are mN*mm -> /1000; force rows are N*mm.
    A prismatic entry (N) is never scaled: gravity has no x component, so it is a pure load term."""
    v = pr.printed[joint]
    if v is None:
        return None
    prismatic = arm.kind1 == "P" and joint == 0
    if pr.kind in ("gravity", "mixed") and not prismatic:
        return v / 1000
    return float(v)


def fmt(x, w=11):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-".rjust(w)
    return f"{x:{w}.3f}"


def main_table(p: Params, rr: Arm, pr_arm: Arm) -> list[dict]:
    rows = []
    print("\n== Per problem: tau_eq (N*mm revolute, N prismatic) ==")
    print("   report = printed figure converted under the resolution (gravity mN*mm -> N*mm);")
    print("   correct = reconstructed parameters, correct shifting; rep-S = the report's S")
    hdr = f"{'case':8s} j {'printed':>10s} {'report':>11s} {'correct':>11s} {'rep-S':>11s} {'rep-corr':>10s}  verdict"
    print(hdr)
    print("-" * len(hdr))
    for pb in PROBLEMS:
        arm = rr if pb.arm == "rr" else pr_arm
        t_ok = tau(arm, pb.q, pb.loads, pb.gravity, "correct")
        t_rs = tau(arm, pb.q, pb.loads, pb.gravity, "report")
        for j in (0, 1):
            c = claimed_nmm(pb, j, arm)
            tol = printed_tolerance(pb.printed[j])
            if pb.kind == "gravity" or (pb.kind == "mixed" and not (arm.kind1 == "P" and j == 0)):
                tol = tol / 1000 if tol == tol else tol
            d = None if c is None else c - t_ok[j]
            if c is None:
                verdict = "not stated"
            elif abs(d) <= tol + 1e-9:
                verdict = "holds"
            else:
                verdict = f"FAILS by {d:+.3f} ({abs(d) / max(abs(t_ok[j]), 1e-12):.1%})"
            pv = "-" if pb.printed[j] is None else f"{pb.printed[j]:.10g}"
            print(f"{pb.name:8s} {j + 1} {pv:>10s} {fmt(c)} {fmt(t_ok[j])} {fmt(t_rs[j])} {fmt(d, 10)}  {verdict}")
            rows.append(dict(case=pb.name, joint=j + 1, printed=pb.printed[j], report=c, correct=t_ok[j],
                             reportS=t_rs[j], verdict=verdict))
    return rows


def unit_hypotheses(rr: Arm, pr_arm: Arm) -> None:
    """Every row under three readings of the report's units; residual = report - physics,
    relative to the physics value, in the report's own number scale."""
    print("\n== Unit hypotheses: relative residual (report - recomputed) / recomputed, per row ==")
    hyps = (
        ("H1 kg, N", 1000.0, 1.0, "masses 111.9 kg / 122.5 kg; loads N; all torques N*mm"),
        ("H2 g, N", 1.0, 1.0, "masses 111.9 g / 122.5 g; gravity mN; loads N (chosen)"),
        ("H3 g, mN", 1.0, 1e-3, "masses in g; loads read as mN; all torques mN*mm"),
    )
    for name, gs, fs, what in hyps:
        print(f"  {name}: {what}")
    print(f"{'case':8s} j " + " ".join(f"{h[0]:>12s}" for h in hyps))
    for pb in PROBLEMS:
        arm = rr if pb.arm == "rr" else pr_arm
        for j in (0, 1):
            v = pb.printed[j]
            if v is None:
                continue
            cells = []
            for _, gs, fs, _ in hyps:
                t = tau(arm, pb.q, pb.loads, pb.gravity, "correct", g_scale=gs, f_scale=fs)
                # the report's number in N*mm under this hypothesis
                if name_is_pure_force(pb, arm, j):
                    claim = v * fs            # force-only entries: F unit * mm
                else:
                    claim = v * (1.0 if gs == 1000.0 else 1e-3)  # gravity-bearing entries
                r = (claim - t[j]) / t[j] if abs(t[j]) > 1e-9 else (claim - t[j])
                cells.append(f"{r:12.2e}")
            print(f"{pb.name:8s} {j + 1} " + " ".join(cells))
    print("  H1/H3 make the mixed rows look close only because they make the loads ~1e-3 of gravity.")
    print("  The part that tests anything is the load part of the mixed rows (report minus its own gravity")
    print("  part, in the report's number scale); it is the same under every hypothesis:")
    for name in ("ex1-p5", "ex2-p5"):
        pb = next(x for x in PROBLEMS if x.name == name)
        arm = rr if pb.arm == "rr" else pr_arm
        g = tau(arm, pb.q, (), True, "correct") * 1000
        g[0] = 0.0 if arm.kind1 == "P" else g[0]
        implied = np.array(pb.printed, float) - g
        f_ok = tau(arm, pb.q, pb.loads, False, "correct")
        print(f"  {name}: implied load part {np.round(implied, 1)}  correct {np.round(f_ok, 1)}  "
              f"difference {np.round(implied - f_ok, 1)}")
        if name == "ex1-p5":
            print(f"          tau1 - tau2 of the load part: implied {implied[0] - implied[1]:.1f}, correct "
                  f"{f_ok[0] - f_ok[1]:.1f} (with F3 at P3 this is {f_ok[0] - f_ok[1]:.1f} for EVERY point of F2 "
                  f"on link 2)")
        dec = g / 1000 + implied
        dec[0] = implied[0] if arm.kind1 == "P" else dec[0]
        t = tau(arm, pb.q, pb.loads, True, "correct")
        print(f"          decomposed claim under H2 (gravity/1000 + implied load part) {np.round(dec, 3)} N*mm "
              f"vs physics {np.round(t, 3)}")
    print("  plausibility: H1 needs 112 kg and 122 kg for ~1 m links (a ~113 x 113 mm solid steel bar) and makes")
    print("  the assignment's ~1 N loads 1e-3 of gravity; H3 needs 1 mN loads. H2: 0.1 g/mm links (a 20 x 4 mm")
    print("  PLA bar); gravity torques 0.4 .. 2.3 N*m and load torques 0.1 .. 1.4 N*m are of the same order.")


def name_is_pure_force(pb: Problem, arm: Arm, j: int) -> bool:
    return pb.kind == "force" or (arm.kind1 == "P" and j == 0)


def inversions(p: Params, rr: Arm, pr_arm: Arm) -> None:
    """How each force-only row pins a load point (correct statics) - printed for the README."""
    print("\n== What the force-only rows fix (correct statics, points on the link axis) ==")
    c30, s30 = math.cos(math.radians(30)), math.sin(math.radians(30))
    k = 0.5 * c30 - 0.7 * s30   # d tau1 / d(radial distance along link 1) for F = (-0.7, -0.5) at q1 = 30
    print(f"ex1-p3: tau2 = -0.7 u2  -> u2 = {700 / 0.7:.1f} mm (a) / {210 / 0.7:.1f} mm (b)")
    print(f"        tau1 - tau2 = {k:.6f} (a1 + L1) = 84 +- 1  -> a1 + L1 = {84 / k:.1f} "
          f"(range {83 / k:.1f} .. {85 / k:.1f}) mm")
    k4 = 1.5 * s30 + 0.3 * c30
    print(f"ex1-p4: tau2 = -M = -1200 (moment on link 2); tau1 = {k4:.6f} a3 - 1200 = -291 "
          f"-> a3 = {909 / k4:.1f} mm (range {908.5 / k4:.1f} .. {909.5 / k4:.1f})")
    r2 = math.sqrt(0.5)
    print("ex2-p3: F1 parallel to link 2 (45 deg) -> P1 on link 2's axis (w1 = 0), any u1; tau1 = -Fx = 0.8")
    print(f"ex2-p4: tau2 = -500 - {0.6 * r2:.5f} u2 = -775 -> u2 = {275 / (0.6 * r2):.1f} mm "
          f"(range {274.5 / (0.6 * r2):.1f} .. {275.5 / (0.6 * r2):.1f})")
    # the mixed rows: what force part they imply after removing the gravity part
    for name, arm in (("ex1-p5", rr), ("ex2-p5", pr_arm)):
        pb = next(x for x in PROBLEMS if x.name == name)
        g = tau(arm, pb.q, (), True, "correct") * 1000      # mN*mm, the report's gravity scale
        f_ok = tau(arm, pb.q, pb.loads, False, "correct")
        f_rs = tau(arm, pb.q, pb.loads, False, "report")
        pr_ = np.array([np.nan if v is None else v for v in pb.printed], float)
        implied = pr_ - np.where([arm.kind1 == "P", False], 0.0, g)
        print(f"{name}: report = gravity part (mN*mm) {np.round(g, 1)} + load part; implied load part "
              f"{np.round(implied, 1)}; correct load part {np.round(f_ok, 1)}; report-S load part {np.round(f_rs, 1)}")
    pb = next(x for x in PROBLEMS if x.name == "ex2-p5")
    g2 = tau(pr_arm, pb.q, (), True, "correct")[1] * 1000
    need = (411455 - g2 - 0.7 * r2 * 2 * 648) / (1.1 * r2)
    print(f"ex2-p5: under the student's own arithmetic the load part {411455 - g2:.1f} with P2 = 648 mm would put "
          f"P1 at u1 = {need:.1f} mm on link 2 (its end is at {2 * infer().x_link2:.1f} mm)")


def s_matrix_demo(p: Params, rr: Arm) -> None:
    print("\n== The report's S on a moment applied off the centre of mass (the leak) ==")
    q = (30, 60)
    for pt in (None, (900.0, 0.0, 0.0)):
        loads = (Load("link2", pt, moment=(0.0, 0.0, 1200.0)),)
        ok = tau(rr, q, loads, False, "correct")
        rs = tau(rr, q, loads, False, "report")
        where = "its centre of mass" if pt is None else f"link2 {pt} mm"
        print(f"M = 1200 N*mm about z on link 2 at {where}: correct {np.round(ok, 3)}, report-S {np.round(rs, 1)}")
    print("   skew(c - p) M has units N*mm^2 and is added to a force: the report's S is not a wrench map.")


def parameters(p: Params) -> None:
    print("== Parameters inferred from the report (mm, g, N*mm) ==")
    print(f"m1 = {M1G_REPORT} mN / {GRAVITY} = {p.m1:.4f} g ; m2 = {M2G_REPORT} mN / {GRAVITY} = {p.m2:.4f} g")
    print(f"ex1-p1: m2 g c2x = {A_REPORT / 1000:.3f} N*mm -> c2x = {p.c2x:.4f} mm")
    print(f"ex1-p2: m1 g c1x + m2 g L1 = {B_REPORT / 1000:.3f} N*mm, L1 = {L1:.0f} -> c1x = {p.c1x:.4f} mm")
    print("        tau2 = 0 in ex1-p2 and tau1 = tau2 in ex1-p1 -> c2y = 0, m1 c1y + m2 J2y = 0 (taken 0, 0)")
    print(f"split (motors identical, on their joint axes; link 1 uniform bar 0..{LINK1_LEN:.0f} mm):")
    print(f"  motor = {p.m_motor:.4f} g ; link1 = {p.m_link1:.4f} g (com 500) ; "
          f"link2 = {p.m_link2:.4f} g (com {p.x_link2:.4f}, uniform bar 0..{2 * p.x_link2:.2f} mm)")


# ======================================================================================
# 6. optional: the shipped files agree with this derivation
# ======================================================================================
def check_files(p: Params, rr: Arm, pr_arm: Arm) -> int:
    import tomllib

    root = Path(__file__).resolve().parents[1]
    bad = 0
    print("\n== Shipped files ==")
    for fname in ("seed_arm_rr.toml", "seed_arm_pr.toml"):
        d = tomllib.loads((root / "models" / fname).read_text())
        parts = {x["name"]: x for x in d["part"]}
        m_b1 = parts["motor1"]["mass"] + parts["link1"]["mass"]
        m_b2 = parts["motor2"]["mass"] + parts["link2"]["mass"]
        mc1 = parts["motor1"]["mass"] * parts["motor1"]["com"][0] + parts["link1"]["mass"] * parts["link1"]["com"][0]
        mc2 = parts["motor2"]["mass"] * parts["motor2"]["com"][0] + parts["link2"]["mass"] * parts["link2"]["com"][0]
        j2 = next(j for j in d["joint"] if j["name"] == "joint2")["translation"][0]
        g = -d["gravity"][1]
        got = dict(m1g=m_b1 * g, m2g=m_b2 * g, A=mc2 * g, B=mc1 * g + m_b2 * g * j2)
        want = dict(m1g=M1G_REPORT, m2g=M2G_REPORT, A=A_REPORT, B=B_REPORT)
        for k in got:
            ok = abs(got[k] - want[k]) <= 0.5 * (0.1 if k == "m1g" else 0.01 if k == "m2g" else 1.0)
            bad += not ok
            print(f"{fname:18s} {k:4s} file {got[k]:14.3f}  report {want[k]:14.3f}  {'ok' if ok else 'MISMATCH'}")
    try:
        sys.path.insert(0, str(root))
        from eqcheck.analysis.statics import tau_eq_jacobian, tau_eq_recursive
        from eqcheck.analysis.wrench import resolve_load
        from eqcheck.models.scenario import load_scenario
    except Exception as e:  # the loader may not exist yet
        print(f"project loader/statics not importable ({e.__class__.__name__}: {e}); skipped")
        return bad
    sc = load_scenario(root / "models" / "scenarios" / "seed_report.toml")
    print("\nproject loader + analysis.statics vs this script (N*mm revolute / N prismatic):")
    for case in sc.cases:
        arm = sc.arm(case)
        loads = [resolve_load(arm, body_or_part=l.body, point=l.point, force=l.force, moment=l.moment)
                 for l in case.loads]
        scale = np.array([1.0 if j.kind == "prismatic" else 1000.0 for j in arm.joints])
        t = tau_eq_jacobian(arm, np.array(case.q), loads, gravity=case.gravity) * scale
        t2 = tau_eq_recursive(arm, np.array(case.q), loads, gravity=case.gravity).tau * scale
        mine = next(pb for pb in PROBLEMS if pb.name == case.name)
        ref = tau(rr if mine.arm == "rr" else pr_arm, mine.q, mine.loads, mine.gravity, "correct")
        d = max(np.max(np.abs(t - ref)), np.max(np.abs(t2 - ref)))
        claim = "-" if case.tau_claimed is None else np.round(np.array(case.tau_claimed) * scale, 3)
        bad += d > 1e-3  # N*mm: the files round masses to 0.1 mg (script: exact inversions)
        print(f"{case.name:8s} jacobian {np.round(t, 4)}  recursive {np.round(t2, 4)}  script {np.round(ref, 4)}"
              f"  max diff {d:.1e}  claimed {claim}")
    return bad


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    np.set_printoptions(suppress=True)
    p = infer()
    rr, pr_arm = build_arms(p)
    parameters(p)
    inversions(p, rr, pr_arm)
    main_table(p, rr, pr_arm)
    unit_hypotheses(rr, pr_arm)
    s_matrix_demo(p, rr)
    if "--files" in argv:
        return 1 if check_files(p, rr, pr_arm) else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
