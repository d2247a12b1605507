"""Markdown reports of equilibrium checks: tables, drift plots, pictures of the poses.

`write_report(entries, out_dir)` writes one self-contained Markdown file and its
images (``img/``) for the results of `sim.check.check_scenario`; the text itself
comes from `build_markdown`, a pure function of the results, the optional
report notes and the figure plan. Nothing in the text depends on the machine or
the moment: no timestamps, no absolute paths (paths are shown relative to the
project root), round-off-level numbers (drifts, differences) are shown as
bounds, so that the committed document can be compared with a fresh run
(`tests/test_report.py`; `comparable` drops the image lines, which are the only
part allowed to differ).

Units: tables are in the scenario's units (its ``[units]``: q in deg / mm,
torques in N*<length> for revolute joints and N for prismatic ones, loads in N
and N*<length>); drifts and tolerances are rad (revolute) / m (prismatic), as the
check judges them. The optional JSON (`write_report(json_path=...)`) is SI.

Report notes (optional, TOML; for a scenario ``DIR/X.toml`` they are read from
``DIR/notes/X.toml``) add what the code cannot know: the figures a source
(the seed report, a lecture) states, how they convert into the scenario's
claims, and explanations. Every text in them is a template: ``{c.ours[0]:.3f}``
is this case's tau_eq of joint 1 in display units, ``{C[ex1-p3a].repS[1]:.1f}``
another case's, ``{M[seed_arm_rr].mg_mN[0]:.1f}`` a model's; see `CaseView` and
`ModelView` for every field. So every number in a report comes from the code.
Format::

    title = "..."                      # optional document title
    intro = '''markdown'''             # optional, after the title
    source = "report"                  # what the stated figures are called ("the report prints")
    gravity_factor = 1000              # optional: the source's gravity-bearing figures are this many
                                       # times N*<length> (mixed rows: stated = factor * gravity + loads)
    report_S = true                    # optional: show what the seed report's S would give per case
    [[section]]                        # optional closing sections (before the method notes)
    title = "..."
    text = '''markdown'''
    [case.NAME]
    stated = ["579770", "579770"]      # the source's figures, verbatim; "" = not stated
    unit = "Nmm"                       # the unit the source labels them with
    divide = [1000, 1000]              # stated / divide = the scenario's tau_claimed (checked)
    reading = "gravity"                # gravity | force | mixed: what the stated figure contains
    loads = ["F1", "F2"]               # optional names of the case's loads (tables, pictures)
    summary = "..."                    # one line for the summary table
    explain = '''markdown'''           # the per-problem explanation
"""

from __future__ import annotations

import json
import math
import re
import string
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis.kinematics import forward_kinematics, point_jacobian
from analysis.statics import tau_eq_jacobian
from analysis.wrench import Load, twist_shifting_matrix
from models.arm import PRISMATIC
from models.errors import InputError
from models.scenario import Scenario
from models.tomlread import load_toml

ROOT = Path(__file__).resolve().parent.parent
IMG_DIR = "img"
PICTURE_NOTE = "*Picture"  # lines starting with this (and image lines) are machine-dependent
ROUNDOFF_REL = 1e-12  # relative differences below this are shown as "< 1e-12"
DRIFT_FLOOR_SHARE = 1e-3  # drifts below this share of the tolerance are shown as a bound
LINEAR_DRIFT = 1e-2  # rad|m: below this a drift is explained by the linear model (implied torque error shown)
NOTES_DIR = "notes"


# ======================================================================================
# small helpers
# ======================================================================================
def display_path(p) -> str:
    """A path for a document: relative to the project root when inside it, else its name."""
    p = Path(p).resolve()
    try:
        return p.relative_to(ROOT).as_posix()
    except ValueError:
        return p.name


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "case"


def load_names(case_notes, loads) -> list[str]:
    """Display names of a case's loads: the notes' names where given, else F1, F2 ... / M1, M2 ..."""
    names, nf, nm = [], 0, 0
    for k, ld in enumerate(loads):
        if case_notes and k < len(case_notes.loads):
            names.append(case_notes.loads[k])
        elif any(ld.force):
            nf += 1
            names.append(f"F{nf}")
        else:
            nm += 1
            names.append(f"M{nm}")
    return names


def _is_prismatic(arm) -> list[bool]:
    return [j.kind == PRISMATIC for j in arm.joints]


def _clean_zero(s: str) -> str:
    """'-0.000' -> '0.000' (a sign on a printed zero says nothing)."""
    if s.startswith("-") and not any(ch in "123456789" for ch in s.split("e")[0]):
        return s[1:]
    return s


class _Formatter(string.Formatter):
    """str.format for note templates: None prints as '-', NaN as 'n/a', no '-0.000'."""

    def format_field(self, value, format_spec):
        if value is None:
            return "\u2013"
        if isinstance(value, float) and not math.isfinite(value):
            return "n/a" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        out = super().format_field(value, format_spec)
        return _clean_zero(out) if isinstance(value, (float, int)) else out


FORMATTER = _Formatter()


# ======================================================================================
# notes
# ======================================================================================
@dataclass(frozen=True)
class CaseNotes:
    stated: tuple[str, ...] | None = None
    unit: str = ""
    divide: tuple[float, ...] | None = None
    reading: str = "force"
    loads: tuple[str, ...] = ()
    summary: str = ""
    explain: str = ""


@dataclass(frozen=True)
class Notes:
    """Report notes of one scenario (see the module docstring)."""

    path: str = ""
    title: str = ""
    intro: str = ""
    source: str = ""
    gravity_factor: float = 1.0
    report_S: bool = False
    sections: tuple[tuple[str, str], ...] = ()
    cases: dict = field(default_factory=dict)


NOTE_KEYS = {"title", "intro", "source", "gravity_factor", "section", "case", "report_S"}
CASE_NOTE_KEYS = {"stated", "unit", "divide", "reading", "loads", "summary", "explain"}
READINGS = ("gravity", "force", "mixed")


def notes_path_for(scenario_path) -> Path:
    p = Path(scenario_path)
    return p.parent / NOTES_DIR / p.name


def load_notes(path) -> Notes:
    """Read a report-notes file; every error names the file and the field."""
    file = display_path(path)
    d = load_toml(path)
    for k in d:
        if k not in NOTE_KEYS:
            raise InputError(file, k, f"unknown key; allowed: {sorted(NOTE_KEYS)}")
    sections = []
    for i, s in enumerate(d.get("section", [])):
        if not isinstance(s, dict) or set(s) - {"title", "text"} or "title" not in s:
            raise InputError(file, f"section[{i}]", "needs 'title' and 'text' only")
        sections.append((str(s["title"]), str(s.get("text", ""))))
    cases = {}
    for name, c in d.get("case", {}).items():
        where = f"case.{name}"
        if not isinstance(c, dict):
            raise InputError(file, where, "must be a table")
        for k in c:
            if k not in CASE_NOTE_KEYS:
                raise InputError(file, f"{where}.{k}", f"unknown key; allowed: {sorted(CASE_NOTE_KEYS)}")
        stated = c.get("stated")
        divide = c.get("divide")
        if stated is not None:
            if not isinstance(stated, list) or not all(isinstance(x, str) for x in stated):
                raise InputError(file, f"{where}.stated", "must be a list of strings (the figures verbatim)")
            for x in stated:
                if x.strip() and _parse_number(x) is None:
                    raise InputError(file, f"{where}.stated", f"{x!r} is not a number")
            if divide is None:
                divide = [1.0] * len(stated)
            if not isinstance(divide, list) or len(divide) != len(stated) or not all(
                    isinstance(x, (int, float)) and x != 0 for x in divide):
                raise InputError(file, f"{where}.divide", "must be nonzero numbers, one per stated figure")
        reading = c.get("reading", "force")
        if reading not in READINGS:
            raise InputError(file, f"{where}.reading", f"{reading!r}: use one of {list(READINGS)}")
        cases[name] = CaseNotes(
            stated=None if stated is None else tuple(stated), unit=str(c.get("unit", "")),
            divide=None if divide is None else tuple(float(x) for x in divide), reading=reading,
            loads=tuple(str(x) for x in c.get("loads", [])), summary=str(c.get("summary", "")),
            explain=str(c.get("explain", "")))
    gf = d.get("gravity_factor", 1.0)
    if not isinstance(gf, (int, float)) or not gf > 0:
        raise InputError(file, "gravity_factor", f"must be a positive number, got {gf!r}")
    return Notes(path=file, title=str(d.get("title", "")), intro=str(d.get("intro", "")),
                 source=str(d.get("source", "")), gravity_factor=float(gf), report_S=bool(d.get("report_S", False)),
                 sections=tuple(sections), cases=cases)


def _parse_number(s: str):
    try:
        return float(s.strip().replace("\u2212", "-"))
    except ValueError:
        return None


def _half_digit(s: str) -> float:
    """Half a unit of the last printed digit of a figure as written."""
    t = s.strip().lower().replace("\u2212", "-")
    mant, _, exp = t.partition("e")
    dec = len(mant.split(".")[1]) if "." in mant else 0
    return 0.5 * 10.0 ** (-dec) * (10.0 ** int(exp) if exp else 1.0)


# ======================================================================================
# mechanics the report adds: the seed report's S, load sensitivities
# ======================================================================================
def tau_report_S(arm, q, loads, *, gravity: bool, length: float = 1.0) -> np.ndarray:
    """tau_eq as the seed report computes it: -sum J_c^T S W with its S = [[I, 0], [skew(c - p), I]].

    That S is the twist shifting matrix (`analysis.wrench.twist_shifting_matrix(p - c)`): a force
    keeps acting as if at the centre of mass c (its moment (p - c) x F is lost), and a couple gains
    a "force" (c - p) x M. That spurious term has units N*<length>^2 and depends on the length unit
    the report computed in: it is evaluated in ``length`` (m per unit; the scenario's), as the
    report did in mm. Gravity acts at c and is unaffected. Returns SI (N m / N).
    """
    q = np.asarray(q, float)
    tau = np.asarray(tau_eq_jacobian(arm, q, (), gravity=gravity), float).copy() if gravity else np.zeros(arm.nq)
    kin = forward_kinematics(arm, q)
    for ld in loads:
        c = kin.coms[ld.body]
        p = kin.point(ld.body, np.asarray(ld.point))
        Jc = np.asarray(point_jacobian(arm, q, ld.body, arm.bodies[ld.body].com))
        S = twist_shifting_matrix(p - c)
        W = np.concatenate([ld.moment, ld.force])
        SW = S @ W
        # the force rows' spurious part (c - p) x M, re-expressed as the report's unit arithmetic gives it
        spurious = SW[3:] - W[3:]
        SW[3:] = W[3:] + spurious / length ** 2
        tau -= Jc.T @ SW
    return tau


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
    from models.transforms import quat_to_mat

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
    horizon, duration, tolerance, resolution (display torque), growth (1/s), stability.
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


def _disp_tau(vals, prismatic, L):
    if vals is None:
        return None
    return [float(v) / (1.0 if p else L) for v, p in zip(vals, prismatic)]


def case_view(sc: Scenario, r, notes: Notes | None) -> CaseView:
    arm = r.arm
    case = r.case
    L, A = sc.length, sc.angle
    pri = _is_prismatic(arm)
    nq = arm.nq
    q = np.asarray(case.q, float)
    cn = notes.cases.get(case.name) if notes else None
    where = f"case.{case.name}"
    ours = _disp_tau(r.tau_eq, pri, L)
    rec = _disp_tau(r.tau_recursive, pri, L)
    mj = _disp_tau(r.tau_mujoco, pri, L)
    grav = _disp_tau(tau_eq_jacobian(arm, q, (), gravity=True) if case.gravity else np.zeros(nq), pri, L)
    load = _disp_tau(tau_eq_jacobian(arm, q, r.loads, gravity=False) if r.loads else np.zeros(nq), pri, L)
    repS = _disp_tau(tau_report_S(arm, q, r.loads, gravity=case.gravity, length=L), pri, L)
    repS_load = _disp_tau(tau_report_S(arm, q, r.loads, gravity=False, length=L), pri, L)
    scale_disp = _disp_tau(r.tau_scale, pri, L)
    scale = max([abs(x) for x in scale_disp] + [0.0])
    decimals = 4 if scale <= 0 else int(np.clip(7 - math.floor(math.log10(scale)), 0, 9))

    def clean(vals):
        if vals is None:
            return None
        return [0.0 if abs(v) <= 1e-9 * max(scale, 1e-300) else v for v in vals]

    ours, rec, mj, grav, load = clean(ours), clean(rec), clean(mj), clean(grav), clean(load)
    repS, repS_load = clean(repS), clean(repS_load)

    claimed = _disp_tau(case.tau_claimed, pri, L)
    simulated_claim = claimed is not None
    stated = stated_num = half = holds = None
    if cn is not None and cn.stated is not None:
        if len(cn.stated) != nq:
            raise InputError(notes.path, f"{where}.stated", f"has {len(cn.stated)} figures, the model has {nq} joints")
        stated = list(cn.stated)
        stated_num = [_parse_number(s) if s.strip() else None for s in stated]
        conv = [None if v is None else v / d for v, d in zip(stated_num, cn.divide)]
        half = [None if s is None or not s.strip() else _half_digit(s) / abs(d) for s, d in zip(stated, cn.divide)]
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
    names = load_names(cn, r.loads)
    for spec, ld in zip(case.loads, r.loads):
        points.append(None if spec.point is None else [x / L for x in spec.point])
        _, ppos, prot = arm.locate(spec.body)
        direction = prot[:, 0]
        moved = Load(ld.body, tuple(np.asarray(ld.point) + direction * L), ld.force, ld.moment)
        lev = _disp_tau(_single_load_tau(arm, q, moved) - _single_load_tau(arm, q, ld), pri, L)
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
        implied_claimed=None if cl is None else _disp_tau(cl.implied_error, pri, L),
        horizon=None if v is None else v.horizon, duration=case.duration, tolerance=case.tolerance,
        resolution=None if v is None else _disp_tau(v.resolution, pri, L),
        growth=float(r.stability.growth_rate), stability=r.stability.kind, passed=bool(r.passed),
        claimed_passed=None if cl is None else bool(cl.passed), mujoco_rel=float(r.mujoco_difference),
        recursive_rel=_rel(r.tau_eq, r.tau_recursive, r.tau_scale), model=display_path(case.model_path))


def _rel(a, b, scale) -> float:
    a, b, s = np.asarray(a, float), np.asarray(b, float), np.asarray(scale, float)
    if not a.size:
        return 0.0
    return float(np.max(np.abs(a - b) / np.maximum(s, 1e-300 + 1e-12 * max(float(np.max(s)), 1e-300))))


# ======================================================================================
# formatting
# ======================================================================================
def ft(x, d: int) -> str:
    """A torque (or a torque difference) with ``d`` decimals; '-' for None."""
    if x is None:
        return "\u2013"
    return _clean_zero(f"{x:.{d}f}")


def fvec(vals, d: int, units=None, sep=", ") -> str:
    if vals is None:
        return "\u2013"
    out = []
    for k, x in enumerate(vals):
        s = ft(x, d)
        if units is not None and x is not None:
            s += f" {units[k]}"
        out.append(s)
    return sep.join(out)


def fg(x, digits: int = 3) -> str:
    if x is None:
        return "\u2013"
    if not math.isfinite(x):
        return "inf" if x > 0 else "n/a"
    return _clean_zero(f"{x:.{digits}g}")


def fdrift(x, tol: float) -> str:
    """A drift in rad|m; round-off-level values as a bound (machine independent)."""
    if x is None:
        return "\u2013"
    if not math.isfinite(x):
        return "diverged"
    floor = DRIFT_FLOOR_SHARE * tol
    if x < floor:
        return f"< {fg(floor, 1)}"
    return fg(x, 3)


def frel(x) -> str:
    return f"< {ROUNDOFF_REL:.0e}" if x < ROUNDOFF_REL else fg(x, 2)


def fdiff(x) -> str:
    """A difference: 4 significant digits (a rounding error must stay visible), exact 0 as 0."""
    if x is None:
        return "\u2013"
    return "0" if x == 0 else _clean_zero(f"{x:.4g}")


def fpct(x) -> str:
    if x is None:
        return "\u2013"
    if x == 0:
        return "0 %"
    if abs(x) < 5e-4:
        return "< 0.05 %"
    return f"{100 * x:+.1f} %"


def fq(x) -> str:
    return _clean_zero(f"{x:.6g}")


def _units_suffix(cv: CaseView) -> list | None:
    """Per-value unit suffixes when an arm mixes joint kinds (the summary's columns carry one unit)."""
    return cv.tau_units if len(set(cv.tau_units)) > 1 else None


def _unit_label(cv: CaseView) -> str:
    return " / ".join(dict.fromkeys(cv.tau_units))


def fill(template: str, *, c=None, C=None, M=None, notes: Notes | None = None, where: str = "") -> str:
    """Fill a note template; a bad field is an InputError naming the notes file and field."""
    if not template:
        return ""
    try:
        return reflow(FORMATTER.format(template, c=c, C=C, M=M))
    except (KeyError, IndexError, AttributeError, ValueError, TypeError) as e:
        raise InputError(notes.path if notes else "", where, f"template: {type(e).__name__}: {e}") from None


def reflow(text: str) -> str:
    """Join the hard-wrapped lines of each paragraph and list item (tables and code stay as they are)."""
    blocks = re.split(r"\n\s*\n", text.strip())
    out = []
    for b in blocks:
        lines = b.splitlines()
        if not lines or lines[0].lstrip().startswith(("|", "```", "<")):
            out.append(b)
            continue
        items: list[str] = []
        for ln in lines:
            s = ln.strip()
            if re.match(r"^([*-]|\d+\.)\s", s) or not items:
                items.append(s)
            else:
                items[-1] += " " + s
        out.append("\n".join(items))
    return "\n\n".join(out)


# ======================================================================================
# the document
# ======================================================================================
@dataclass
class Entry:
    """One scenario's results for a report, with its notes (or None)."""

    scenario: Scenario
    results: list
    notes: Notes | None = None


@dataclass
class Figures:
    """Image paths (relative to the document) by case key, and lines about pictures that failed."""

    pose: dict = field(default_factory=dict)
    drift: dict = field(default_factory=dict)
    status: dict = field(default_factory=dict)  # case key -> why there is no picture
    summary: str = ""  # how pictures were made (or why not)


def case_key(sc: Scenario, name: str) -> str:
    return slug(f"{Path(sc.path).stem}-{name}")


def views(entries: list[Entry]):
    """(CaseViews per entry, all by name, ModelViews by model stem)."""
    per_entry, by_name, models = [], {}, {}
    for e in entries:
        vs = [case_view(e.scenario, r, e.notes) for r in e.results]
        if vs:  # one number format per scenario: the finest its largest torques need
            d = min(v.decimals for v in vs)
            for v in vs:
                v.decimals = d
        per_entry.append(vs)
        for v in vs:
            by_name.setdefault(v.name, v)
            by_name[f"{Path(e.scenario.path).stem}:{v.name}"] = v
        for path, arm in e.scenario.arms.items():
            models.setdefault(Path(path).stem, model_view(arm, e.scenario.length))
    return per_entry, by_name, models


def build_markdown(entries: list[Entry], *, figures: Figures | None = None, command: str = "",
                   title: str | None = None) -> str:
    """The report text (pure: no files are read or written)."""
    figures = figures or Figures()
    per_entry, C, M = views(entries)
    out: list[str] = []
    doc_title = title or next((e.notes.title for e in entries if e.notes and e.notes.title), "") or (
        "Equilibrium check report: " + ", ".join(Path(e.scenario.path).name for e in entries))
    out += [f"# {doc_title}", ""]
    for e in entries:
        if e.notes and e.notes.intro:
            out += [fill(e.notes.intro, C=C, M=M, notes=e.notes, where="intro").strip(), ""]
    if command:
        out += [f"Generated by `{command}` from the shipped scenario and model files; do not edit by hand: "
                "`tests/test_report.py` fails when a number here differs from what the code computes.", ""]
    # summary tables
    for k, (e, vs) in enumerate(zip(entries, per_entry)):
        heading = "Summary" if k == 0 else f"Summary: {Path(e.scenario.path).name}"
        out += _summary(e, vs, heading, C, M)
    # per case
    out += ["## Per problem", ""]
    for e, vs in zip(entries, per_entry):
        for v, r in zip(vs, e.results):
            out += _case_section(e, v, r, figures, C, M)
    # closing sections from the notes
    for e in entries:
        if e.notes:
            for i, (t, text) in enumerate(e.notes.sections):
                out += [f"## {t}", "", fill(text, C=C, M=M, notes=e.notes, where=f"section[{i}]").strip(), ""]
    out += _method_section(entries, per_entry, figures)
    out += _reproduce_section(entries, command)
    text = "\n".join(out).rstrip() + "\n"
    return re.sub(r"\n{3,}", "\n\n", text)


def _source_word(e: Entry) -> str:
    return (e.notes.source if e.notes and e.notes.source else "claim")


def _summary(e: Entry, vs: list[CaseView], heading: str, C, M) -> list[str]:
    sc = e.scenario
    src = _source_word(e)
    has_stated = any(v.stated is not None for v in vs)
    out = [f"## {heading}", ""]
    units = sorted({u for v in vs for u in v.tau_units}, key=lambda u: u != "N")
    qun = sorted({u for v in vs for u in v.q_units})
    out.append(f"Scenario `{display_path(sc.path)}`. Torques in {' and '.join(reversed(units))}"
               f"{' (prismatic joints in N, marked)' if 'N' in units and len(units) > 1 else ''}; q in "
               f"{' / '.join(qun)}. *Ours* is tau_eq (Jacobian method; the recursive method and MuJoCo's inverse "
               "dynamics agree, see each problem); *in MuJoCo* is the largest drift |q(t) \u2212 q0| (rad for revolute, m for "
               "prismatic joints) of the arm held by it, judged against the tolerance.")
    out.append("")
    if has_stated:
        out.append(f"| problem | the {src} states | as torques | ours | ours in MuJoCo | does the {src}'s hold? | "
                   "what explains the difference |")
        out.append("|---|---|---|---|---|---|---|")
    else:
        out.append("| case | claimed | ours | ours in MuJoCo | does the claim hold? | notes |")
        out.append("|---|---|---|---|---|---|")
    for v in vs:
        cn = e.notes.cases.get(v.name) if e.notes else None
        d = v.decimals
        us = _units_suffix(v)
        ours = fvec(v.ours, d, us)
        sim = _sim_cell(v)
        holds = _holds_cell(v, src)
        expl = fill(cn.summary, c=v, C=C, M=M, notes=e.notes, where=f"case.{v.name}.summary") if cn else ""
        link = f"[{v.name}](#{_anchor(v)})"
        if has_stated:
            stated = "\u2013" if v.stated is None else ", ".join(s if s.strip() else "[missing]" for s in v.stated)
            if v.stated is not None and cn and cn.unit:
                stated += f" \"{cn.unit}\""
            conv = fvec(v.claimed, d, us) if v.claimed is not None else "\u2013"
            out.append(f"| {link} | {stated} | {conv} | {ours} | {sim} | {holds} | {expl} |")
        else:
            conv = fvec(v.claimed, d, us) if v.claimed is not None else "\u2013"
            out.append(f"| {link} | {conv} | {ours} | {sim} | {holds} | {expl or v.description} |")
    out.append("")
    return out


def _anchor(v: CaseView) -> str:
    return "case-" + re.sub(r"[^a-z0-9-]", "", v.name.lower().replace(" ", "-"))


def _sim_cell(v: CaseView) -> str:
    if v.drift is None:
        return "not simulated"
    verdict = "PASS" if v.passed else "**FAIL**"
    return f"{verdict}: drift {fdrift(v.drift, v.tolerance)} in {fg(v.horizon, 4)} s"


def _holds_cell(v: CaseView, src: str) -> str:
    if v.claimed is None:
        return "nothing stated"
    parts = []
    stated_j = [c is not None for c in v.claimed]
    missing = [v.joints[j] for j, s in enumerate(stated_j) if not s]
    if v.holds_digits is not None:
        ok = [h for h in v.holds_digits if h is not None]
        if ok and all(ok) and missing:
            shown = [j for j, h in enumerate(v.holds_digits) if h is not None]
            parts.append(", ".join(v.joints[j] for j in shown) + " holds to its printed digits (off by "
                         + ", ".join(fdiff(v.err[j]) for j in shown) + ")")
        elif ok and all(ok):
            parts.append("yes, to its printed digits (off by " + ", ".join(fdiff(x) for x in v.err) + ")")
        elif ok:
            bad = [f"{v.joints[j]} off by {fdiff(v.err[j])} ({fpct(v.rel[j])})" for j, h in
                   enumerate(v.holds_digits) if h is False]
            good = [v.joints[j] for j, h in enumerate(v.holds_digits) if h is True]
            parts.append("**NO**: " + "; ".join(bad) + (f"; {', '.join(good)} holds" if good else ""))
        if missing:
            parts.append(f"{', '.join(missing)} not stated, so not simulated")
    if v.simulated_claim and v.drift_claimed is not None:
        if v.claimed_passed:
            parts.append(f"applied as stated it holds in MuJoCo (drift {fdrift(v.drift_claimed, v.tolerance)})")
        else:
            parts.append(f"applied as stated it drifts {fdrift(v.drift_claimed, v.tolerance)} in "
                         f"{fg(v.duration, 4)} s")
    elif v.holds_digits is None and v.err is not None:
        parts.append("off by " + ", ".join(fdiff(x) for x in v.err))
    if not v.simulated_claim and not missing:
        parts.append("not simulated")
    return "; ".join(parts)


def _case_section(e: Entry, v: CaseView, r, figures: Figures, C, M) -> list[str]:
    sc = e.scenario
    cn = e.notes.cases.get(v.name) if e.notes else None
    src = _source_word(e)
    d = v.decimals
    key = case_key(sc, v.name)
    out = [f'<a id="{_anchor(v)}"></a>', "", f"### {v.name}", ""]
    if v.description:
        out += [f"*{v.description}*", ""]
    out += [f"Model `{v.model}`; q = " + ", ".join(f"{fq(x)} {u}" for x, u in zip(v.q, v.q_units))
            + f"; gravity {'on' if r.case.gravity else 'off'}.", ""]
    imgs = []
    if key in figures.pose:
        imgs.append(f"![{v.name}: the pose, loads and centres of mass]({figures.pose[key]})")
    if key in figures.drift:
        imgs.append(f"![{v.name}: drift in MuJoCo]({figures.drift[key]})")
    if imgs:
        out += [" ".join(imgs), ""]
    if key in figures.status:
        out += [f"{PICTURE_NOTE}: {figures.status[key]}*", ""]
    # loads
    if r.loads:
        out += [f"| load | on | point ({v.length_unit}, its frame) | force (N, world) | moment (N*{v.length_unit}, world) |",
                "|---|---|---|---|---|"]
        for k, (spec, ld) in enumerate(zip(r.case.loads, r.loads)):
            pt = "centre of mass" if v.point[k] is None else "(" + ", ".join(fq(x) for x in v.point[k]) + ")"
            f = "(" + ", ".join(fq(x) for x in ld.force) + ")"
            m = "(" + ", ".join(fq(x / sc.length) for x in ld.moment) + ")"
            out.append(f"| {v.load_names[k]} | {spec.body} | {pt} | {f} | {m} |")
        out.append("")
    else:
        out += ["No external loads" + (": gravity only." if r.case.gravity else "."), ""]
    # torques
    head = "| | " + " | ".join(f"{n} ({u})" for n, u in zip(v.joints, v.tau_units)) + " |"
    out += [head, "|---|" + "---|" * len(v.joints)]

    def row(label, vals, fmt=lambda x: ft(x, d)):
        out.append(f"| {label} | " + " | ".join("\u2013" if x is None else fmt(x) for x in vals) + " |")

    if v.stated is not None:
        unit = f' "{cn.unit}"' if cn and cn.unit else ""
        out.append(f"| the {src} states{unit} | " + " | ".join(s if s.strip() else "[missing]" for s in v.stated)
                   + " |")
    if v.claimed is not None:
        row(f"the {src}'s claim" if v.stated is not None else "claimed", v.claimed)
    row("**tau_eq**, Jacobian method", v.ours)
    row("tau_eq, recursive method", v.rec)
    row("MuJoCo inverse dynamics", v.mj)
    if r.case.gravity and r.loads:
        row("gravity part", v.grav)
        row("load part", v.load)
    if r.loads and e.notes and e.notes.report_S:
        row(f"the {src}'s S (twist form) would give", v.repS)
    if v.claimed is not None:
        row(f"{src} \u2212 ours", v.err, fmt=fdiff)
        out.append("| relative | " + " | ".join(fpct(x) for x in v.rel) + " |")
    if v.half_digit is not None:
        row("half a printed digit", v.half_digit, fmt=lambda x: fg(x, 2))
    if v.implied_load is not None and r.case.gravity and r.loads:
        row(f"load part the {src}'s figure contains", v.implied_load)
    out.append("")
    out.append(f"The two methods agree to {frel(v.recursive_rel)} and MuJoCo's inverse dynamics to "
               f"{frel(v.mujoco_rel)} of the torque scale (relative).")
    out.append("")
    # simulation
    if r.analytic is not None:
        out += ["| run in MuJoCo | joint efforts | max drift (rad \\| m) | judged over | verdict |", "|---|---|---|---|---|"]
        runs = [("ours (tau_eq)", r.analytic)]
        if r.claimed is not None:
            runs.append((f"the {src}'s claim" if e.notes and e.notes.source else "the claim", r.claimed))
        pri = _is_prismatic(r.arm)
        for label, run in runs:
            vd = run.verdict
            verdict = "PASS" if vd.passed else "FAIL: " + "; ".join(vd.reasons)
            out.append(f"| {label} | {fvec(_disp_tau(run.tau, pri, sc.length), d)} | "
                       f"{fdrift(vd.max_drift, v.tolerance)} | {fg(vd.horizon, 4)} s of {fg(v.duration, 4)} s | "
                       f"{verdict} |")
        out.append("")
        res = ", ".join(f"{fg(x, 2)} {u}" for x, u in zip(v.resolution, v.tau_units))
        lines = [f"Tolerance {fg(v.tolerance, 3)} rad | m. Resolution (the smallest torque error on one joint this "
                 f"run would catch): {res}."]
        if v.horizon is not None and v.horizon < v.duration - 1e-12:
            lines.append(f"Horizon: {r.analytic.verdict.method}.")
        lines.append(_stability_text(v))
        if (r.claimed is not None and v.implied_claimed is not None and not v.claimed_passed
                and v.drift_claimed is not None and v.drift_claimed <= LINEAR_DRIFT):
            lines.append(f"The claim's drift implies a torque error of ({_implied(v.implied_claimed)}) "
                         f"under the linear model; it is off by ({', '.join(fdiff(x) for x in v.err)}).")
        out += [" ".join(lines), ""]
    # singularities, notes
    for line in _singularity_lines(r, v):
        out.append(f"- {line}.")
    for n in r.notes:
        out.append(f"- {n}.")
    out.append("")
    if cn and cn.explain:
        out += [fill(cn.explain, c=v, C=C, M=M, notes=e.notes, where=f"case.{v.name}.explain").strip(), ""]
    return out


def _implied(vals) -> str:
    """An implied torque error (a least-squares fit): 3 digits; entries below 1e-3 of the largest as 0."""
    big = max([abs(x) for x in vals if x is not None and math.isfinite(x)] + [0.0])
    return ", ".join("0" if big == 0 or abs(x) < 1e-3 * big else _clean_zero(f"{x:.3g}") for x in vals)


def _singularity_lines(r, v: CaseView) -> list[str]:
    """The Jacobian's rank at every load point (or at the last body's centre of mass), one line each."""
    from analysis.singularity import analyse

    points = [(f"{v.load_names[k]}'s point ({r.case.loads[k].body})" if r.case.loads[k].point is not None else
               f"{v.load_names[k]}'s body ({r.case.loads[k].body}, at its centre of mass)", ld.body, ld.point)
              for k, ld in enumerate(r.loads)]
    if not points:
        last = len(r.arm.bodies) - 1
        points = [(f"the centre of mass of {r.arm.bodies[last].name}", last, r.arm.bodies[last].com)]
    out = []
    for label, body, point in points:
        rep = analyse(r.arm, np.asarray(r.case.q), body=body, point=point)
        out.append(f"Jacobian at {label}: {rep.flag}")
    return out


def _stability_text(v: CaseView) -> str:
    if v.stability == "unstable":
        return (f"The pose is an unstable equilibrium (growth rate {fg(v.growth, 3)} 1/s): a torque error grows "
                "exponentially.")
    if v.stability == "marginal":
        return "The pose is a marginal equilibrium (no restoring stiffness on some motion): a torque error grows like t^2."
    return "The pose is a stable equilibrium: a torque error gives a bounded offset."


def _method_section(entries, per_entry, figures: Figures) -> list[str]:
    vs = [v for group in per_entry for v in group]
    tols = sorted({v.tolerance for v in vs})
    durs = sorted({v.duration for v in vs})
    steps = sorted({r.case.timestep for e in entries for r in e.results})
    out = ["## How the check works", ""]
    out.append(
        "For every case eqcheck computes the motor efforts tau_eq = \u2212\u03a3 J_i^T W_i that hold the pose "
        "against gravity and the loads W acting *on* the arm, two independent ways: the Jacobian-transpose sum with "
        "the correct wrench shifting law, M_c = M_p + (p \u2212 c) \u00d7 F (`analysis.statics.tau_eq_jacobian`), "
        "and the recursive reverse static analysis from the tip to the base (`tau_eq_recursive`). MuJoCo's inverse "
        "dynamics at zero velocity and acceleration gives a third, independent value. Then MuJoCo holds the arm with "
        "tau_eq as constant motor input, the loads in `xfrc_applied`, joint limits, contacts, damping and friction "
        "switched off (none of them may hold a wrong torque), and the joints' drift |q(t) \u2212 q0| is judged; a "
        "claimed torque is simulated the same way.")
    out.append("")
    out.append(
        f"* **Tolerance**: the largest drift allowed, here {', '.join(fg(t, 3) for t in tols)} rad (revolute) or m "
        f"(prismatic), over {', '.join(fg(x, 4) for x in durs)} s of simulated time at a "
        f"{', '.join(fg(x, 4) for x in steps)} s step.")
    out.append(
        "* **Resolution**: near the pose M \u0394q'' + K \u0394q = \u0394\u03c4 (M the joint-space inertia, "
        "K = \u2202tau_eq/\u2202q). From rest this gives the drift G(t) \u0394\u03c4 that a torque error "
        "\u0394\u03c4 causes. The resolution of a joint is the smallest error on that joint alone whose drift reaches "
        "the tolerance within the judged time: the check proves tau_eq to that accuracy, and a claim that is further "
        "off must fail. It is far finer than any printed figure, so a *rounded* correct torque drifts too. For "
        "rounded figures the document therefore also asks whether a claim agrees with tau_eq to half a unit of its "
        "last printed digit.")
    out.append(
        "* **Horizon**: an independently computed torque is never bitwise MuJoCo's own, and an unstable pose "
        "amplifies a round-off error like exp(\u03bbt). The drift is judged only up to the time when a round-off "
        "error of 100 eps times the torque scale could reach a tenth of the tolerance. When that is shorter than the "
        "run, the case says so.")
    out.append(
        f"* **Round-off in this document**: drifts below {fg(DRIFT_FLOOR_SHARE, 1)} of the tolerance are printed as "
        f"a bound (\"< ...\"), relative differences below {ROUNDOFF_REL:.0e} as \"< {ROUNDOFF_REL:.0e}\", and "
        "torques that cancel to round-off as 0. So the text does not depend on the machine that made it.")
    out.append(
        "* **Singularity flags**: the rank of the Jacobian at every load point (or at the last body's centre of "
        "mass), judged against the joints that move that body. Reciprocal wrenches are loads the structure carries "
        "without any motor effort.")
    out.append(
        "* **Pictures**: seen along the joint axes for a planar arm (orthographic), gravity down. Red arrows are the "
        "forces on the arm from their points of application, grey arrows the weights m g at the centres of mass "
        "(yellow), all to one scale (legend). Purple circular arrows are couples in the right-hand sense. Each drift "
        "plot shows |q(t) \u2212 q0| of every joint for tau_eq and for the claim.")
    if figures.summary:
        out += ["", f"{PICTURE_NOTE}s: {figures.summary}.*"]
    out.append("")
    return out


def _reproduce_section(entries, command: str) -> list[str]:
    paths = " ".join(display_path(e.scenario.path) for e in entries)
    out = ["## Reproduce", "", "```sh", "python3 -m pip install -e '.[test]'"]
    if command:
        out.append(f"{command}    # this document and its pictures")
    out += [f"eqcheck run --no-log {paths}      # the check, as terminal tables",
            f"eqcheck torques {paths}           # both methods, MuJoCo, singularities, joint reactions",
            "python3 -m pytest tests/test_report.py   # the numbers here are still what the code computes", "```", ""]
    return out


# ======================================================================================
# images and files
# ======================================================================================
def comparable(text: str) -> str:
    """The document without the lines that may differ between machines (images, picture notes)."""
    keep = [ln for ln in text.splitlines() if not ln.startswith("![") and not ln.startswith(PICTURE_NOTE)]
    return re.sub(r"\n{3,}", "\n\n", "\n".join(keep)).strip() + "\n"


NUMBER = re.compile(r"[-\u2212+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def numbers(text: str) -> list[str]:
    """Every numeric token of a text (for tests: which numbers differ)."""
    return NUMBER.findall(text)


def drift_plot(result, out: Path, *, title: str = "", width: int = 480, height: int = 360) -> Path:
    """|q(t) - q0| per joint for tau_eq (solid) and the claim (dashed), log scale, tolerance, horizon."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"]
    tol = result.case.tolerance
    floor = DRIFT_FLOOR_SHARE * tol * 1e-3
    names = result.arm.joint_names
    shown_any = False
    zero = []
    for label, run, style in (("tau_eq", result.analytic, "-"), ("claim", result.claimed, "--")):
        if run is None:
            continue
        absd = np.abs(run.drift)
        if not np.any(absd > floor):
            zero.append(label)
        y = np.maximum(absd, floor)
        for j, n in enumerate(names):
            ax.plot(run.time, y[:, j], style, color=colors[j % len(colors)], lw=1.3 if style == "-" else 1.1,
                    label=f"{n}, {label}")
            shown_any = True
    ax.set_yscale("log")
    ax.axhline(tol, color="black", ls=":", lw=1.2, label=f"tolerance {tol:.3g}")
    if result.analytic is not None:
        hz = result.analytic.verdict.horizon
        t_end = float(result.analytic.time[-1])
        if hz < t_end - 1e-12:
            ax.axvspan(hz, t_end, color="0.85", alpha=0.7, lw=0, label="not judged")
        ax.set_xlim(0, t_end)
    ax.set_ylim(floor / 3, max(tol * 30, float(np.max([np.max(np.abs(r.drift)) for r in (result.analytic, result.claimed)
                                                            if r is not None] + [tol])) * 3))
    sub = f"\n{' and '.join(zero)}: drift below {fg(floor, 1)}, drawn on the bottom line" if zero else ""
    ax.set_xlabel("simulated time (s)", fontsize=8)
    ax.set_ylabel("|q(t) \u2212 q0| (rad | m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="major", alpha=0.3)
    if shown_any:
        ax.legend(fontsize=6.5, loc="best", framealpha=0.9)
    ax.set_title((title or f"{result.case.name}: drift in MuJoCo") + sub, fontsize=8, loc="left")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    try:  # a palette PNG is a fraction of the size
        from PIL import Image

        im = Image.open(out).convert("RGB")
        im.quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(out, optimize=True)
    except Exception:
        pass
    return out


def pose_jobs(entries: list[Entry], out_dir: Path) -> tuple[list, dict]:
    """Render jobs (sim.render.PoseJob) for every case, and the relative path of each picture by case key."""
    from sim.render import LoadMark, PoseJob

    jobs, rel = [], {}
    for e in entries:
        sc = e.scenario
        for r in e.results:
            key = case_key(sc, r.case.name)
            cn = e.notes.cases.get(r.case.name) if e.notes else None
            names = load_names(cn, r.loads)
            marks = tuple(LoadMark(ld.body, tuple(ld.point), tuple(ld.force), tuple(ld.moment), n)
                          for ld, n in zip(r.loads, names))
            pri = _is_prismatic(r.arm)
            q = ", ".join(fq(x / (sc.length if p else sc.angle)) for x, p in zip(r.case.q, pri))
            name = f"{key}-pose.png"
            jobs.append(PoseJob(out=str(out_dir / IMG_DIR / name), model=str(r.case.model_path), q=tuple(r.case.q),
                                gravity=r.case.gravity, loads=marks, title=f"{r.case.name}   q = ({q})",
                                length_unit=sc.length_unit, length_scale=sc.length))
            rel[key] = f"{IMG_DIR}/{name}"
    return jobs, rel


@dataclass
class ReportOutput:
    markdown: Path
    images: list
    render_message: str
    json: Path | None = None


def write_report(entries: list[Entry], out_dir, *, name: str = "report.md", render: bool = True, plots: bool = True,
                 backends=None, width: int = 480, height: int = 360, command: str = "", json_path=None,
                 title: str | None = None) -> ReportOutput:
    """Write the Markdown report and its images into ``out_dir`` (images in ``out_dir/img``).

    ``render``: pictures of the poses through MuJoCo's offscreen renderer (`sim.render`); when no
    GL backend works the report says so per case and keeps everything else. ``plots``: drift
    plots (matplotlib). ``backends``: MUJOCO_GL values to try (default EGL, then OSMesa).
    """
    from sim import render as rmod

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = Figures()
    images = []
    if plots:
        for e in entries:
            for r in e.results:
                if r.analytic is None:
                    continue
                key = case_key(e.scenario, r.case.name)
                p = drift_plot(r, out_dir / IMG_DIR / f"{key}-drift.png", width=width, height=height)
                figures.drift[key] = f"{IMG_DIR}/{p.name}"
                images.append(p)
    jobs, rel = pose_jobs(entries, out_dir)
    if render:
        outcome = rmod.render_poses(jobs, width=width, height=height,
                                    backends=rmod.BACKENDS if backends is None else tuple(backends))
    else:
        outcome = rmod.RenderOutcome()
    for job in jobs:
        key = next(k for k, v in rel.items() if out_dir / v == Path(job.out))
        why = outcome.reason(job.out)
        if why is None:
            figures.pose[key] = rel[key]
            images.append(Path(job.out))
        else:
            figures.status[key] = why
    figures.summary = outcome.message
    text = build_markdown(entries, figures=figures, command=command, title=title)
    md = out_dir / name
    tmp = md.with_name(md.name + ".partial")
    tmp.write_text(text)
    tmp.replace(md)
    jp = None
    if json_path:
        jp = Path(json_path)
        doc = {"cases": [r.to_json() for e in entries for r in e.results]}
        jp.write_text(json.dumps(doc, indent=1, allow_nan=False))
    return ReportOutput(md, images, outcome.message, jp)


def entries_for(scenarios, results_list, *, use_notes: bool = True) -> list[Entry]:
    """Pair scenarios with results and their notes (``DIR/notes/NAME.toml`` when present)."""
    out = []
    for sc, res in zip(scenarios, results_list):
        notes = None
        if use_notes:
            p = notes_path_for(sc.path)
            if p.is_file():
                notes = load_notes(p)
                unknown = set(notes.cases) - {c.name for c in sc.cases}
                if unknown:
                    raise InputError(notes.path, "case", f"notes for cases not in {display_path(sc.path)}: "
                                                         f"{sorted(unknown)}")
        out.append(Entry(sc, list(res), notes))
    return out
