"""The Markdown text of a report: `build_markdown`, a pure function of the results, the notes and the figure plan."""

from __future__ import annotations

import hashlib
import math
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eqcheck.models.scenario import Scenario

from .format import (
    DRIFT_FLOOR_SHARE,
    ROUNDOFF_REL,
    clean_zero,
    com_text,
    display_path,
    drift_unit,
    fdiff,
    fdrift,
    fg,
    fill,
    fpct,
    fq,
    frel,
    ft,
    fvec,
    is_prismatic,
    reasons_in_units,
    residual_in_units,
    slug,
)
from . import mdtext as md
from . import words
from .notes import Notes
from .views import (
    EXPLAINED_DRIFT,
    CaseView,
    case_view,
    disp_tau,
    model_view,
    units_suffix,
)

IMG_DIR = "img"
AGREE_REL = 1e-9  # the recursive method and MuJoCo's inverse dynamics "agree" with tau_eq within this share
PICTURE_NOTE = "*Picture"  # lines starting with this (and image lines) are machine-dependent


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


@dataclass(frozen=True)
class CaseId:
    """How a case is named in a report: ``key`` names its image files, ``anchor`` its section (HTML id)."""

    key: str
    anchor: str


def _unique(idents, bases) -> list[str]:
    """``bases`` made unique: a base that two cases share gets a short hash of the scenario path and case name
    (stable: the same cases always get the same names), and a case listed twice a counter."""
    count = Counter(bases)
    used, out = set(), []
    for (path, name), b in zip(idents, bases):
        if count[b] > 1:
            b = f"{b}-{hashlib.sha256((path + chr(0) + name).encode()).hexdigest()[:8]}"
        base, n = b, 1
        while b in used:
            n += 1
            b = f"{base}-{n}"
        used.add(b)
        out.append(b)
    return out


def case_ids(entries: list[Entry]) -> list[dict[str, CaseId]]:
    """Per entry, {case name: `CaseId`}: file-name-safe keys ``<scenario stem>-<case name>`` (slugged) and
    anchors ``case-<name>``, unique in the report even when slugs collide ("c 1" and "c/1")."""
    idents, keys, anchors = [], [], []
    for e in entries:
        for r in e.results:
            idents.append((display_path(e.scenario.path), r.case.name))
            keys.append(slug(f"{Path(e.scenario.path).stem}-{r.case.name}"))
            anchors.append("case-" + (re.sub(r"[^a-z0-9-]", "", r.case.name.lower().replace(" ", "-")) or "x"))
    ids = iter(zip(_unique(idents, keys), _unique(idents, anchors)))
    return [{r.case.name: CaseId(*next(ids)) for r in e.results} for e in entries]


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


def _note(entries: list[Entry], key: str) -> str:
    """The first non-empty value of a notes key among the entries ('' when none sets it)."""
    return next((getattr(e.notes, key) for e in entries if e.notes and getattr(e.notes, key)), "")


def document_title(entries: list[Entry]) -> str:
    """The notes' title, else the scenarios' names (their top-level ``name``, else their file names); Markdown."""
    if _note(entries, "title"):
        return md.notes(_note(entries, "title"), cell=True)
    names = [md.text(e.scenario.name or Path(e.scenario.path).name) for e in entries]
    return "Equilibrium check: " + "; ".join(dict.fromkeys(names))


def build_markdown(entries: list[Entry], *, figures: Figures | None = None, command: str = "",
                   title: str | None = None, versions: str = "") -> str:
    """The report text (pure: no files are read or written).

    A user's report speaks of its cases ("Per case"); report notes may call them otherwise (``case_word``)
    and may say the document is committed and regenerated by a test (``checked_by``: the seed report).
    ``versions``: e.g. "eqcheck 0.3, MuJoCo 3.2.7", stated under the title of a user's report.
    """
    figures = figures or Figures()
    per_entry, C, M = views(entries)
    ids = case_ids(entries)
    case_word = md.text(_note(entries, "case_word") or "case")
    checked_by = _note(entries, "checked_by")
    out: list[str] = [f"# {md.text(title) if title else document_title(entries)}", ""]
    for e in entries:
        if e.notes and e.notes.intro:
            out += [md.notes(fill(e.notes.intro, C=C, M=M, notes=e.notes, where="intro").strip()), ""]
        elif e.scenario.description:
            out += [md.text(e.scenario.description.strip(), start=True), ""]
    if command and checked_by:
        out += [f"Generated by {md.code(command)} from the shipped scenario and model files; do not edit by hand: "
                f"{md.code(checked_by)} fails when a number here differs from what the code computes.", ""]
    elif command:
        out += [f"Generated by {md.code(command)}" + (f" ({md.text(versions)})" if versions else "") + ".", ""]
    # summary tables
    for k, (e, vs) in enumerate(zip(entries, per_entry)):
        heading = "Summary" if k == 0 else f"Summary: {md.text(Path(e.scenario.path).name)}"
        out += _summary(e, vs, heading, C, M, case_word, ids=ids[k])
    # per case
    out += [f"## Per {case_word}", ""]
    for e, vs, eid in zip(entries, per_entry, ids):
        for v, r in zip(vs, e.results):
            out += _case_section(e, v, r, figures, C, M, eid[r.case.name])
    # closing sections from the notes
    for e in entries:
        if e.notes:
            for i, (t, text) in enumerate(e.notes.sections):
                out += [f"## {md.notes(t, cell=True)}", "",
                        md.notes(fill(text, C=C, M=M, notes=e.notes, where=f"section[{i}]").strip()), ""]
    out += _method_section(entries, per_entry, figures)
    out += _reproduce_section(entries, command, checked_by)
    text = "\n".join(out).rstrip() + "\n"
    return re.sub(r"\n{3,}", "\n\n", text)


def _source_word(e: Entry) -> str:
    return md.text(e.notes.source if e.notes and e.notes.source else "claim")


def _summary(e: Entry, vs: list[CaseView], heading: str, C, M, case_word: str = "case", *, ids) -> list[str]:
    sc = e.scenario
    src = _source_word(e)
    has_stated = any(v.stated is not None for v in vs)
    out = [f"## {heading}", ""]
    units = sorted({u for v in vs for u in v.tau_units}, key=lambda u: u != "N")
    qun = sorted({u for v in vs for u in v.q_units})
    worst = max([max(v.recursive_rel, v.mujoco_rel) for v in vs] + [0.0])
    agree = (f"agree to {frel(worst)} of the torque scale" if worst <= AGREE_REL else
             f"differ by up to {frel(worst)} of the torque scale")
    out.append(f"Scenario {md.code(display_path(sc.path))}. Torques in {' and '.join(reversed(units))}"
               f"{' (prismatic joints in N, marked)' if 'N' in units and len(units) > 1 else ''}; q in "
               f"{' / '.join(qun)}. *Ours* is tau_eq (Jacobian method; the recursive method and MuJoCo's inverse "
               f"dynamics {agree}, see each {case_word}); *in MuJoCo* is the largest drift |q(t) \u2212 q0| (rad for "
               "revolute, m for prismatic joints) of the arm held by it, judged against the tolerance. "
               + words.tally([v.passed for v in vs if v.drift is not None],
                             [v.claimed_passed for v in vs if v.simulated_claim and v.claimed_passed is not None])
               + ".")
    out.append("")
    if has_stated:
        out.append(f"| {case_word} | the {src} states | as torques | ours | ours in MuJoCo | does the {src}'s hold? | "
                   "what explains the difference |")
        out.append("|---|---|---|---|---|---|---|")
    else:
        out.append(f"| {case_word} | claimed | ours | ours in MuJoCo | does the claim hold? | notes |")
        out.append("|---|---|---|---|---|---|")
    for v in vs:
        cn = e.notes.cases.get(v.name) if e.notes else None
        d = v.decimals
        us = units_suffix(v)
        ours = fvec(v.ours, d, us)
        sim = _sim_cell(v)
        holds = _holds_cell(v, src)
        expl = md.notes(fill(cn.summary, c=v, C=C, M=M, notes=e.notes, where=f"case.{v.name}.summary"),
                        cell=True) if cn else ""
        link = f"[{md.text(v.name)}](#{ids[v.name].anchor})"
        if has_stated:
            stated = ("\u2013" if v.stated is None else
                      ", ".join(md.text(s) if s.strip() else "[missing]" for s in v.stated))
            if v.stated is not None and cn and cn.unit:
                stated += f" \"{md.text(cn.unit)}\""
            conv = fvec(v.claimed, d, us) if v.claimed is not None else "\u2013"
            out.append(f"| {link} | {stated} | {conv} | {ours} | {sim} | {holds} | {expl} |")
        else:
            conv = fvec(v.claimed, d, us) if v.claimed is not None else "\u2013"
            out.append(f"| {link} | {conv} | {ours} | {sim} | {holds} | {expl or md.text(v.description)} |")
    out.append("")
    return out


def _sim_cell(v: CaseView) -> str:
    if v.drift is None:
        return "not simulated"
    state = v.state or v.passed
    verdict = words.verdict(state) if v.passed else f"**{words.verdict(state)}**"
    unit = f" {drift_unit(v.kinds)}" if math.isfinite(v.drift) else ""
    return f"{verdict}: drift {fdrift(v.drift, v.tolerance)}{unit} in {fg(v.horizon, 4)} s"



def _holds_cell(v: CaseView, src: str) -> str:
    if v.claimed is None:
        return "nothing stated"
    parts = []
    stated_j = [c is not None for c in v.claimed]
    joints = [md.text(j) for j in v.joints]
    missing = [joints[j] for j, s in enumerate(stated_j) if not s]
    if v.holds_digits is not None:
        shown = [j for j, h in enumerate(v.holds_digits) if h is not None]
        good = [j for j in shown if v.holds_digits[j]]
        bad = [j for j in shown if not v.holds_digits[j]]
        if shown and not bad:
            who = "" if not missing else ", ".join(joints[j] for j in shown) + " "
            parts.append(f"{who}{words.claim_to_digits(True)} (off by " + ", ".join(fdiff(v.err[j]) for j in shown)
                         + ")")
        elif shown:
            parts.append(f"**{words.claim_to_digits(False)}**: "
                         + "; ".join(f"{joints[j]} off by {fdiff(v.err[j])} ({fpct(v.rel[j])})" for j in bad)
                         + (f"; {', '.join(joints[j] for j in good)} within them" if good else ""))
        if missing:
            parts.append(f"{', '.join(missing)} not stated, so not simulated")
    if v.simulated_claim and v.drift_claimed is not None:
        found = words.claim_in_mujoco(v.claimed_passed)
        parts.append(f"applied as stated it {found if v.claimed_passed else f'**{found}**'} (drift "
                     f"{fdrift(v.drift_claimed, v.tolerance)}"
                     f"{' ' + drift_unit(v.kinds) if math.isfinite(v.drift_claimed) else ''} in {fg(v.horizon_claimed, 4)} s)")
    elif v.holds_digits is None and v.err is not None:
        parts.append("off by " + ", ".join(fdiff(x) for x in v.err))
    if not v.simulated_claim and not missing:
        parts.append("not simulated")
    return "; ".join(parts)


def _case_section(e: Entry, v: CaseView, r, figures: Figures, C, M, cid: CaseId) -> list[str]:
    sc = e.scenario
    cn = e.notes.cases.get(v.name) if e.notes else None
    src = _source_word(e)
    d = v.decimals
    key = cid.key
    name = md.text(v.name)
    out = [f'<a id="{cid.anchor}"></a>', "", f"### {name}", ""]
    if v.description:
        out += [f"*{md.text(v.description)}*", ""]
    out += [f"Model {md.code(v.model)}; q = " + ", ".join(f"{fq(x)} {u}" for x, u in zip(v.q, v.q_units))
            + f"; gravity {'on' if r.case.gravity else 'off'}.", ""]
    imgs = []
    if key in figures.pose:
        imgs.append(f"![{name}: the pose, loads and centres of mass]({figures.pose[key]})")
    if key in figures.drift:
        imgs.append(f"![{name}: drift in MuJoCo]({figures.drift[key]})")
    if imgs:
        out += [" ".join(imgs), ""]
    if key in figures.status:
        out += [f"{PICTURE_NOTE}: {md.text(figures.status[key])}*", ""]
    # loads
    if r.loads:
        out += [f"| load | on | point ({v.length_unit}, its frame) | force (N, world) | moment (N*{v.length_unit}, world) |",
                "|---|---|---|---|---|"]
        for k, (spec, ld) in enumerate(zip(r.case.loads, r.loads)):
            pt = com_text(r.arm, spec.body) if v.point[k] is None else "(" + ", ".join(fq(x) for x in v.point[k]) + ")"
            f = "(" + ", ".join(fq(x) for x in ld.force) + ")"
            m = "(" + ", ".join(fq(x / sc.length) for x in ld.moment) + ")"
            on = md.text(spec.body) + ("" if spec.kind == "force" else f" (payload {fq(spec.mass)} kg: its weight)")
            out.append(f"| {md.text(v.load_names[k])} | {on} | {pt} | {f} | {m} |")
        out.append("")
    else:
        out += ["No external loads" + (": gravity only." if r.case.gravity else "."), ""]
    # torques
    head = "| | " + " | ".join(f"{md.text(n)} ({u})" for n, u in zip(v.joints, v.tau_units)) + " |"
    out += [head, "|---|" + "---|" * len(v.joints)]

    def row(label, vals, fmt=lambda x: ft(x, d)):
        out.append(f"| {label} | " + " | ".join("\u2013" if x is None else fmt(x) for x in vals) + " |")

    if v.stated is not None:
        unit = f' "{md.text(cn.unit)}"' if cn and cn.unit else ""
        out.append(f"| the {src} states{unit} | " + " | ".join(md.text(s) if s.strip() else "[missing]"
                                                               for s in v.stated) + " |")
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
        out += ["| run in MuJoCo | joint efforts | max drift (rad \\| m) | judged over | residual at t = 0 | verdict |",
                "|---|---|---|---|---|---|"]
        runs = [("ours (tau_eq)", r.analytic)]
        if r.claimed is not None:
            runs.append((f"the {src}'s claim" if e.notes and e.notes.source else "the claim", r.claimed))
        pri = is_prismatic(r.arm)
        for label, run in runs:
            vd = run.verdict
            reasons = reasons_in_units(run, vd.reasons, length=sc.length, length_unit=sc.length_unit)
            verdict = words.verdict(vd.verdict) + ("" if vd.passed else ": " + "; ".join(
                md.text(x) for x in reasons + list(vd.advice)))
            out.append(f"| {label} | {fvec(disp_tau(run.tau, pri, sc.length), d)} | "
                       f"{fdrift(vd.max_drift, v.tolerance)} | {fg(vd.horizon, 4)} s of {fg(v.duration, 4)} s | "
                       f"{fvec(disp_tau(vd.residual, pri, sc.length), 2)} ({md.text(residual_in_units(vd, r.arm, length=sc.length, length_unit=sc.length_unit))}) | {verdict} |")
        out.append("")
        res = ", ".join(f"{fg(x, 2)} {u}" for x, u in zip(v.resolution, v.tau_units))
        worst = r.analytic.verdict.resolution_worst / (1.0 if all(pri) else sc.length)
        lines = [f"Tolerance {fg(v.tolerance, 3)} rad | m. Resolution (the smallest torque error on one joint this "
                 f"run would catch): {res}; in the worst direction, any error vector of norm above {fg(worst, 2)} "
                 f"is caught."]
        if v.horizon is not None and v.horizon < v.duration - 1e-12:
            lines.append(f"Horizon: {md.text(r.analytic.verdict.method)}.")
        lines.append(_stability_text(v))
        if (r.claimed is not None and v.implied_claimed is not None and not v.claimed_passed
                and v.drift_claimed is not None and v.drift_claimed <= EXPLAINED_DRIFT):
            lines.append(f"The claim's drift implies a torque error of ({_implied(v.implied_claimed)}) "
                         f"under the linear model; it is off by ({', '.join(fdiff(x) for x in v.err)}).")
        out += [" ".join(lines), ""]
    # singularities, notes
    for line in _singularity_lines(r, v):
        out.append(f"- {md.text(line)}.")
    for n in r.notes:
        out.append(f"- {md.text(n)}.")
    out.append("")
    if cn and cn.explain:
        out += [md.notes(fill(cn.explain, c=v, C=C, M=M, notes=e.notes, where=f"case.{v.name}.explain").strip()), ""]
    return out


def _implied(vals) -> str:
    """An implied torque error (a least-squares fit): 3 digits; entries below 1e-3 of the largest as 0."""
    big = max([abs(x) for x in vals if x is not None and math.isfinite(x)] + [0.0])
    return ", ".join("0" if big == 0 or abs(x) < 1e-3 * big else clean_zero(f"{x:.3g}") for x in vals)


def _singularity_lines(r, v: CaseView) -> list[str]:
    """The Jacobian's rank at every load point (or at the last body's centre of mass), one line each."""
    from eqcheck.analysis.singularity import analyse

    points = [(f"{v.load_names[k]}'s point ({r.case.loads[k].body})" if r.case.loads[k].point is not None else
               f"{v.load_names[k]}'s point on {r.case.loads[k].body}, {com_text(r.arm, r.case.loads[k].body)}",
               ld.body, ld.point)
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
    what = words.stability(v.stability, v.growth)
    if v.stability == "unstable":
        return f"The pose is an {what}: a torque error grows exponentially."
    if v.stability == "marginal":
        return f"The pose is a {what} (no restoring stiffness on some motion): a torque error grows like t^2."
    return f"The pose is a {what}: a torque error gives a bounded offset."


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
        "off must fail. It is far finer than any printed figure, so a *rounded* correct torque drifts too."
        + (" For rounded figures the document therefore also asks whether a claim agrees with tau_eq to half a unit "
           "of its last printed digit." if any(v.holds_digits is not None for v in vs) else ""))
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


def _reproduce_section(entries, command: str, checked_by: str = "") -> list[str]:
    import shlex

    paths = " ".join(shlex.quote(display_path(e.scenario.path)) for e in entries)
    lines = []
    if checked_by:
        lines.append("python3 -m pip install -e '.[test]'")
    if command:
        lines.append(f"{command}    # this document and its pictures")
    lines += [f"eqcheck run --no-log {paths}      # the check, as terminal tables",
              f"eqcheck torques {paths}           # both methods, MuJoCo, singularities, joint reactions"]
    if checked_by:
        lines.append(f"python3 -m pytest {checked_by}   # the numbers here are still what the code computes")
    lines = [" ".join(ln.splitlines()) for ln in lines]  # a file name cannot end the block early
    fence = "`" * max([3] + [len(m) + 1 for ln in lines for m in re.findall(r"`{3,}", ln)])
    return ["## Reproduce", "", f"{fence}sh", *lines, fence, ""]
