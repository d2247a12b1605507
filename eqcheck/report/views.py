"""Cases and models in display units: the figures that tables and note templates show (`CaseView`, `ModelView`)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from eqcheck.analysis.kinematics import point_jacobian
from eqcheck.analysis.report_s import tau_report_S
from eqcheck.analysis.statics import tau_eq_jacobian
from eqcheck.analysis.wrench import Load
from eqcheck.models.errors import InputError
from eqcheck.models.scenario import Scenario

from .format import display_path, fdrift, is_prismatic, load_names
from .notes import Notes, half_digit, parse_number

EXPLAINED_DRIFT = 1e-2  # rad|m: below this a drift is explained by the linear model (implied torque error shown)


# ======================================================================================
# mechanics the report adds: the seed report's S, load sensitivities
# ======================================================================================
def _single_load_tau(arm, q, ld: Load) -> np.ndarray:
    return np.asarray(tau_eq_jacobian(arm, np.asarray(q, float), (ld,), gravity=False), float)


# ======================================================================================
# views for tables and templates (display units)
# ======================================================================================
@dataclass
class ModelView:
    """A model in display units. Lists run over the MOVING bodies (body 1 first).

    ``mass_g``, ``mass_kg``; ``mg_N`` = m |g| (N), ``mg_mN`` (mN); ``com`` (display
    length, body frame, [x, y, z]); ``pos``: the body frame's origin in its parent's frame at
    the zero pose (display length); ``xmax``: how far the body's visual geometry reaches along
    its body x axis (display length; None without geometry); ``g`` = |gravity| (m/s^2);
    ``bodies`` names.
    """

    name: str
    bodies: list
    mass_g: list
    mass_kg: list
    mg_N: list
    mg_mN: list
    com: list
    pos: list
    xmax: list
    g: float


def model_view(arm, length: float) -> ModelView:
    moving = [i for i, b in enumerate(arm.bodies) if arm.moves(i)]
    g = float(np.linalg.norm(arm.gravity))
    return ModelView(
        name=arm.name, bodies=[arm.bodies[i].name for i in moving],
        mass_g=[arm.bodies[i].mass * 1000 for i in moving], mass_kg=[arm.bodies[i].mass for i in moving],
        mg_N=[arm.bodies[i].mass * g for i in moving], mg_mN=[arm.bodies[i].mass * g * 1000 for i in moving],
        com=[[x / length for x in arm.bodies[i].com] for i in moving],
        pos=[[x / length for x in arm.bodies[i].pos] for i in moving],
        xmax=[_xmax(arm.bodies[i], length) for i in moving], g=g)


def _xmax(body, length: float):
    """Largest body-frame x of a body's visual geoms (boxes and spheres by their extent, capsules by ends)."""
    from eqcheck.models.transforms import quat_to_mat

    best = None
    for g in body.geoms:
        if g.fromto is not None:
            x = max(g.fromto[0], g.fromto[3]) + (g.size[0] if g.shape == "capsule" else 0.0)
        elif g.shape == "box":
            R = quat_to_mat(g.quat)
            x = g.pos[0] + float(np.abs(R[0]) @ np.asarray(g.size))
        else:
            x = g.pos[0] + g.size[0]
        best = x if best is None else max(best, x)
    return None if best is None else best / length


@dataclass
class CaseView:
    """One case in display units (per-joint lists; torque N*<length> revolute, N prismatic).

    ours, rec, mj: tau_eq (Jacobian), recursive, MuJoCo inverse dynamics; grav, load: tau_eq's
    gravity and load parts; repS, repS_load: the seed report's S method (`tau_report_S`);
    repS_err = repS - claimed, repS_miss = max |repS_err|; claimed: the claim (scenario, or the
    notes' stated / divide where the scenario has none); err = claimed - ours, rel = err / |ours|;
    stated (strings), stated_num, half_digit (half a unit of the stated last digit, converted),
    holds_digits; grav_stated = gravity_factor * grav (the gravity part in the source's scale);
    implied_load = the load part the stated figure contains (force rows: the claim; mixed rows:
    stated - grav_stated); split = grav + implied_load (a mixed row read unit-consistently);
    point[k] (load k's point, display length, its part's frame; None = centre of mass), force[k]
    (N, world), moment[k] (N*<length>, world),
    lever[k][j] = d tau_j / d x_k (moving load k along its part's x axis; N), x_for[k][j] = the x
    of load k that would reproduce implied_load at joint j; jac[k] = 6 x nq Jacobian of load k's
    point (rows [angular; linear], linear in display length per rad); d12 dict of joint 1 - joint 2
    differences of ours, grav, load, implied_load; drift, drift_claimed (rad|m, judged horizon;
    drift_s, drift_claimed_s: as printed, round-off shown as a bound - use these in templates),
    horizon, horizon_claimed (s: the judged time of each run), duration, tolerance, resolution (display torque),
    growth (1/s), stability.
    """

    name: str
    scenario: str
    description: str
    joints: list
    kinds: list
    q: list
    q_units: list
    tau_units: list
    length_unit: str
    decimals: int
    scale: float
    ours: list
    rec: list
    mj: list
    grav: list
    load: list
    repS: list
    repS_load: list
    claimed: list | None
    simulated_claim: bool
    err: list | None
    rel: list | None
    repS_err: list | None
    repS_miss: float | None
    stated: list | None
    stated_num: list | None
    half_digit: list | None
    holds_digits: list | None
    grav_stated: list
    implied_load: list | None
    split: list | None
    point: list
    force: list
    moment: list
    load_names: list
    lever: list
    x_for: list
    jac: list
    d12: dict
    drift: float | None
    drift_claimed: float | None
    drift_s: str
    drift_claimed_s: str
    implied_claimed: list | None
    horizon: float | None
    horizon_claimed: float | None
    duration: float
    tolerance: float
    resolution: list | None
    growth: float
    stability: str
    passed: bool
    claimed_passed: bool | None
    mujoco_rel: float
    recursive_rel: float
    model: str
    state: str | None = None  # 'pass' | 'fail' | 'undecided' (None: not simulated)


def disp_tau(vals, prismatic, L):
    if vals is None:
        return None
    return [float(v) / (1.0 if p else L) for v, p in zip(vals, prismatic)]


def case_view(sc: Scenario, r, notes: Notes | None) -> CaseView:
    arm = r.arm
    case = r.case
    L, A = sc.length, sc.angle
    pri = is_prismatic(arm)
    nq = arm.nq
    q = np.asarray(case.q, float)
    cn = notes.cases.get(case.name) if notes else None
    where = f"case.{case.name}"
    ours = disp_tau(r.tau_eq, pri, L)
    rec = disp_tau(r.tau_recursive, pri, L)
    mj = disp_tau(r.tau_mujoco, pri, L)
    grav = disp_tau(tau_eq_jacobian(arm, q, (), gravity=True) if case.gravity else np.zeros(nq), pri, L)
    load = disp_tau(tau_eq_jacobian(arm, q, r.loads, gravity=False) if r.loads else np.zeros(nq), pri, L)
    # the report's method shifts a couple from its point; a free couple given without a point has none to shift
    # from: it is taken at its body's centre of mass c, where the report's S leaves it alone
    loads_S = tuple(dataclasses.replace(ld, point=arm.bodies[ld.body].com)
                    if spec.point is None and not any(ld.force) else ld for spec, ld in zip(case.loads, r.loads))
    repS = disp_tau(tau_report_S(arm, q, loads_S, gravity=case.gravity, length=L), pri, L)
    repS_load = disp_tau(tau_report_S(arm, q, loads_S, gravity=False, length=L), pri, L)
    scale_disp = disp_tau(r.tau_scale, pri, L)
    scale = max([abs(x) for x in scale_disp] + [0.0])
    decimals = 4 if scale <= 0 else int(np.clip(7 - math.floor(math.log10(scale)), 0, 9))

    def clean(vals):
        if vals is None:
            return None
        return [0.0 if abs(v) <= 1e-9 * max(scale, 1e-300) else v for v in vals]

    ours, rec, mj, grav, load = clean(ours), clean(rec), clean(mj), clean(grav), clean(load)
    repS, repS_load = clean(repS), clean(repS_load)

    claimed = disp_tau(case.tau_claimed, pri, L)
    simulated_claim = claimed is not None
    stated = stated_num = half = holds = None
    if cn is not None and cn.stated is not None:
        if len(cn.stated) != nq:
            raise InputError(notes.path, f"{where}.stated", f"has {len(cn.stated)} figures, the model has {nq} joints")
        stated = list(cn.stated)
        stated_num = [parse_number(s) if s.strip() else None for s in stated]
        conv = [None if v is None else v / d for v, d in zip(stated_num, cn.divide)]
        half = [None if s is None or not s.strip() else half_digit(s) / abs(d) for s, d in zip(stated, cn.divide)]
        if claimed is not None:
            for j, (a, b) in enumerate(zip(conv, claimed)):
                if a is None or abs(a - b) > 1e-9 * max(1.0, abs(b)):
                    raise InputError(notes.path, f"{where}.stated",
                                     f"{stated[j]!r} / {cn.divide[j]:g} = {a} but the scenario claims {b:.10g} "
                                     f"for joint {arm.joints[j].name}")
        else:
            claimed = conv if any(v is not None for v in conv) else None
    err = rel = repS_err = None
    repS_miss = None
    if claimed is not None:
        err = [None if c is None else c - o for c, o in zip(claimed, ours)]
        err = [None if e is None else (0.0 if abs(e) <= 1e-9 * max(scale, 1e-300) else e) for e in err]
        rel = [None if e is None or abs(o) <= 1e-9 * max(scale, 1e-300) else e / abs(o) for e, o in zip(err, ours)]
        repS_err = [None if c is None else s - c for c, s in zip(claimed, repS)]
        vals = [abs(x) for x in repS_err if x is not None]
        repS_miss = max(vals) if vals else None
        if half is not None:
            holds = [None if e is None or h is None else abs(e) <= h * (1 + 1e-9) for e, h in zip(err, half)]
    factor = notes.gravity_factor if notes else 1.0
    grav_stated = [g * factor for g in grav]
    reading = cn.reading if cn else "force"
    implied = None
    if claimed is not None and reading == "force":
        implied = list(claimed)
    elif reading == "mixed" and stated_num is not None:
        implied = [None if s is None else s - gs for s, gs in zip(stated_num, grav_stated)]
    split = None if implied is None else [None if i is None else g + i for g, i in zip(grav, implied)]

    # loads: points, names, levers, Jacobians
    points, levers, x_for, jacs = [], [], [], []
    names = load_names(cn, r.loads, r.case.loads)
    for spec, ld in zip(case.loads, r.loads):
        points.append(None if spec.point is None else [x / L for x in spec.point])
        _, ppos, prot = arm.locate(spec.body)
        direction = prot[:, 0]
        moved = Load(ld.body, tuple(np.asarray(ld.point) + direction * L), ld.force, ld.moment)
        lev = disp_tau(_single_load_tau(arm, q, moved) - _single_load_tau(arm, q, ld), pri, L)
        lev = [0.0 if abs(v) <= 1e-12 * max(scale, 1e-300) else v for v in lev]
        levers.append(lev)
        xf = []
        for j in range(nq):
            if implied is None or implied[j] is None or lev[j] == 0 or spec.point is None:
                xf.append(None)
            else:
                xf.append(spec.point[0] / L + (implied[j] - load[j]) / lev[j])
        x_for.append(xf)
        J = np.asarray(point_jacobian(arm, q, ld.body, ld.point), float).copy()
        for j, p in enumerate(pri):
            if p:
                J[:3, j] *= L
            else:
                J[3:, j] /= L
        jacs.append(J.tolist())
    d12 = {}
    if nq >= 2:
        for key, vals in (("ours", ours), ("grav", grav), ("load", load), ("implied_load", implied),
                          ("repS_load", repS_load)):
            d12[key] = None if vals is None or vals[0] is None or vals[1] is None else vals[0] - vals[1]

    an = r.analytic
    v = an.verdict if an is not None else None
    cl = r.claimed.verdict if r.claimed is not None else None
    return CaseView(
        name=case.name, scenario=display_path(sc.path), description=case.description,
        joints=list(arm.joint_names), kinds=[j.kind for j in arm.joints],
        q=[x / (L if p else A) for x, p in zip(q, pri)],
        q_units=[sc.length_unit if p else sc.angle_unit for p in pri],
        tau_units=["N" if p else f"N*{sc.length_unit}" for p in pri], length_unit=sc.length_unit,
        decimals=decimals, scale=scale, ours=ours, rec=rec, mj=mj, grav=grav, load=load, repS=repS,
        repS_load=repS_load, claimed=claimed, simulated_claim=simulated_claim, err=err, rel=rel, repS_err=repS_err,
        repS_miss=repS_miss, stated=stated, stated_num=stated_num, half_digit=half, holds_digits=holds,
        grav_stated=grav_stated, implied_load=implied, split=split, point=points,
        force=[list(map(float, ld.force)) for ld in r.loads], moment=[[x / L for x in ld.moment] for ld in r.loads],
        load_names=names, lever=levers,
        x_for=x_for, jac=jacs, d12=d12,
        drift=None if v is None else v.max_drift, drift_claimed=None if cl is None else cl.max_drift,
        drift_s=fdrift(None if v is None else v.max_drift, case.tolerance),
        drift_claimed_s=fdrift(None if cl is None else cl.max_drift, case.tolerance),
        implied_claimed=None if cl is None else disp_tau(cl.implied_error, pri, L),
        horizon=None if v is None else v.horizon, horizon_claimed=None if cl is None else cl.horizon,
        duration=case.duration, tolerance=case.tolerance,
        resolution=None if v is None else disp_tau(v.resolution, pri, L),
        growth=float(r.stability.growth_rate), stability=r.stability.kind, passed=bool(r.passed),
        claimed_passed=None if cl is None else bool(cl.passed), mujoco_rel=float(r.mujoco_difference),
        recursive_rel=_rel(r.tau_eq, r.tau_recursive, r.tau_scale), model=display_path(case.model_path),
        state=None if v is None else v.verdict)


def _rel(a, b, scale) -> float:
    a, b, s = np.asarray(a, float), np.asarray(b, float), np.asarray(scale, float)
    if not a.size:
        return 0.0
    return float(np.max(np.abs(a - b) / np.maximum(s, 1e-300 + 1e-12 * max(float(np.max(s)), 1e-300))))


def units_suffix(cv: CaseView) -> list | None:
    """Per-value unit suffixes when an arm mixes joint kinds (the summary's columns carry one unit)."""
    return cv.tau_units if len(set(cv.tau_units)) > 1 else None


def unit_label(cv: CaseView) -> str:
    return " / ".join(dict.fromkeys(cv.tau_units))
