"""Scenario files (TOML): which poses and loads to check, in the user's units.

Format (documented in ``models/README.md``)::

    model = "../seed_arm_rr.toml"   # relative to this file: CAD parameter file (.toml) or MJCF (.xml)
    name = "..."                    # optional: the report's title
    description = "..."             # optional: a paragraph under the report's title
    [units]                         # optional: length = m | cm | mm | in; angle = rad | deg
    [check]                         # optional defaults: duration (s), timestep (s), tolerance (rad or m)
    [[case]]
    name = "ex1-p5"
    q = [30, -60]                   # one value per joint, model joint order
    gravity = true
    tau_claimed = [...]             # optional: N*<length> (revolute), N (prismatic)
    model = "..."                   # optional per-case override of the top-level model
    description = "..."             # optional
    [[case.load]]
    body = "link1"                  # a part or body of the model
    point = [900, 0, 0]             # in that part's/body's frame; default: the body's centre of mass
    force = [1.2, -0.2, 0]          # world axes, N
    moment = [0, 0, 0]              # world axes, N*<length>

Everything is converted to SI here; every error names the file, the field and the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from eqcheck.models import units
from eqcheck.models.arm import PRISMATIC, ArmModel
from eqcheck.models.errors import InputError, fmt, fmt_bytes, fmt_count
from eqcheck.models.tomlread import Reader, check_number, load_toml

TOP_KEYS = {"model", "units", "check", "case", "description", "name"}
CHECK_KEYS = {"duration", "timestep", "tolerance"}
CASE_KEYS = {"name", "q", "gravity", "tau_claimed", "load", "model", "description", "duration", "timestep",
             "tolerance"}
LOAD_KEYS = {"body", "point", "force", "moment", "description"}
DEFAULT_CHECK = {"duration": 2.0, "timestep": 0.001, "tolerance": 1e-6}
LIMIT_SLACK = 1e-9  # rad or m: a pose this close to a limit counts as on it, not beyond
MAX_STEPS = 10**9  # simulated steps per run (duration / timestep): above this a case is refused before any
#                    work (1e9 steps of even a 1-joint arm hold 20 GiB of states); sim.check budgets the memory
MIN_TIMESTEP = 1e-9  # s: a smaller timestep is not a simulation setting (h^2 M^-1 dtau underflows the drift)


@dataclass(frozen=True)
class LoadSpec:
    """An external load as the user gave it, in SI.

    ``point`` is in the frame of ``body`` (a body or CAD part name), m, or None
    for the body's centre of mass; ``force`` (N) and ``moment`` (N m, a free
    couple) are in world axes.
    """

    body: str
    point: tuple[float, float, float] | None
    force: tuple[float, float, float]
    moment: tuple[float, float, float]


@dataclass(frozen=True)
class CaseSpec:
    """One equilibrium check, in SI: the pose ``q`` (rad / m, model joint order), loads, options."""

    name: str
    model_path: Path
    q: tuple[float, ...]
    gravity: bool
    loads: tuple[LoadSpec, ...]
    tau_claimed: tuple[float, ...] | None
    duration: float
    timestep: float
    tolerance: float
    description: str = ""


@dataclass(frozen=True)
class Scenario:
    """A scenario file: its cases, the arms they use, and the units to display results in."""

    path: Path
    length_unit: str
    angle_unit: str
    cases: tuple[CaseSpec, ...]
    arms: dict  # model path -> ArmModel
    name: str = ""  # the file's optional top-level ``name`` (reports use it as their title)
    description: str = ""  # the file's optional top-level ``description``

    @property
    def length(self) -> float:
        return units.LENGTH[self.length_unit]

    @property
    def angle(self) -> float:
        return units.ANGLE[self.angle_unit]

    def arm(self, case: CaseSpec) -> ArmModel:
        return self.arms[case.model_path]


def load_scenario(path: str | Path, *, overrides: dict | None = None, arm_loader=None) -> Scenario:
    """Read and validate a scenario file (and the models it names).

    ``overrides`` may set duration, timestep, tolerance for every case (the CLI
    options). Errors name the file, the field and the value: unknown body,
    wrong number of q values, a pose outside the joint limits, NaN, a missing
    model file.
    """
    if arm_loader is None:
        from eqcheck.models.mjcf import load_arm as arm_loader
    file = str(path)
    base = Path(path).resolve().parent
    top = Reader(file, load_toml(path))
    top.check_keys(TOP_KEYS)
    ur = top.sub("units", None)
    length_unit, angle_unit = "m", "rad"
    if ur is not None:
        ur.check_keys({"length", "angle"})
        length_unit = ur.string("length", "m")
        angle_unit = ur.string("angle", "rad")
        for key, kind, name in (("length", "length", length_unit), ("angle", "angle", angle_unit)):
            try:
                units.factor(kind, name)
            except ValueError as e:
                raise ur.error(key, str(e)) from None
    L = units.LENGTH[length_unit]
    A = units.ANGLE[angle_unit]

    defaults = dict(DEFAULT_CHECK)
    cr = top.sub("check", None)
    if cr is not None:
        cr.check_keys(CHECK_KEYS)
        for k in CHECK_KEYS:
            if cr.has(k):
                defaults[k] = cr.number(k, positive=True)
    overrides = {k: v for k, v in (overrides or {}).items() if v is not None}

    arms: dict[Path, ArmModel] = {}

    def arm_for(r: Reader, key: str) -> tuple[Path, ArmModel]:
        rel = r.string(key)
        p = (base / rel).resolve()
        if not p.is_file():
            raise r.error(key, f"model file {fmt(rel)} not found (looked for {p})")
        if p not in arms:
            arms[p] = arm_loader(p)
        return p, arms[p]

    default_model = top.string("model", None)
    cases = []
    names = set()
    case_readers = top.tables("case")
    if not case_readers:
        raise InputError(file, "case", "no cases: add at least one [[case]]")
    for cr in case_readers:
        cr.check_keys(CASE_KEYS)
        name = cr.string("name")
        if name in names:
            raise cr.error("name", f"duplicate case name {fmt(name)}")
        names.add(name)
        if cr.has("model"):
            mpath, arm = arm_for(cr, "model")
        elif default_model is not None:
            mpath, arm = arm_for(top, "model")
        else:
            raise cr.error("model", "no model: set the top-level 'model' (or a per-case 'model')")
        joints = arm.joints
        if not joints:
            raise InputError(file, cr.field("model") if cr.has("model") else "model", f"the model {mpath.name} has no joints: nothing to "
                                                                 "check (a scenario needs a model with joints)")
        raw_q = cr.vector("q", None)
        for i, (v, j) in enumerate(zip(raw_q, joints)):
            kind, scale = ("length", L) if j.kind == PRISMATIC else ("angle", A)
            check_number(file, f"{cr.field('q')}[{i}]", v, bound=(kind, scale))
        if len(raw_q) != len(joints):
            raise cr.error("q", f"has {len(raw_q)} values but the model {mpath.name} has {len(joints)} joints "
                                f"{[j.name for j in joints]}")
        q = []
        for i, (v, j) in enumerate(zip(raw_q, joints)):
            x = v * (L if j.kind == PRISMATIC else A)
            if j.range is not None:
                lo, hi = j.range
                if x < lo - LIMIT_SLACK or x > hi + LIMIT_SLACK:
                    s = L if j.kind == PRISMATIC else A
                    unit = length_unit if j.kind == PRISMATIC else angle_unit
                    raise InputError(file, f"{cr.field('q')}[{i}]",
                                     f"{fmt(v)} {unit} is outside the limits of joint {j.name!r}: "
                                     f"[{lo / s:.6g}, {hi / s:.6g}] {unit}")
            q.append(x)
        tau_claimed = None
        if cr.has("tau_claimed"):
            raw = cr.vector("tau_claimed", None)
            if len(raw) != len(joints):
                raise cr.error("tau_claimed", f"has {len(raw)} values but the model has {len(joints)} joints")
            for i, (v, j) in enumerate(zip(raw, joints)):
                check_number(file, f"{cr.field('tau_claimed')}[{i}]", v,
                             bound=("force", 1.0) if j.kind == PRISMATIC else ("moment", L))
            tau_claimed = tuple(v * (1.0 if j.kind == PRISMATIC else L) for v, j in zip(raw, joints))
        loads = []
        for lr in cr.tables("load"):
            lr.check_keys(LOAD_KEYS)
            body = lr.string("body")
            try:
                arm.locate(body)
            except ValueError as e:
                raise lr.error("body", str(e)) from None
            point = lr.vector("point", 3, None, bound=("length", L))
            loads.append(LoadSpec(
                body=body,
                point=None if point is None else tuple(x * L for x in point),
                force=lr.vector("force", 3, [0.0, 0.0, 0.0], bound=("force", 1.0)),
                moment=tuple(x * L for x in lr.vector("moment", 3, [0.0, 0.0, 0.0], bound=("moment", L))),
            ))
        opts = dict(defaults)
        for k in ("duration", "timestep", "tolerance"):
            if cr.has(k):
                opts[k] = cr.number(k, positive=True)
        opts.update(overrides)

        def where(k: str) -> str:  # the option or field a setting of this case came from
            return f"--{k}" if k in overrides else cr.field(k) if cr.has(k) else f"check.{k}"

        for k, v in opts.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(file, where(k), f"must be a positive number, got {fmt(v)}")
        if opts["timestep"] > opts["duration"]:
            raise InputError(file, where("timestep"), f"timestep {opts['timestep']} s is longer than the duration "
                                                      f"{opts['duration']} s")
        check_steps(file, opts["duration"], opts["timestep"], nq=len(joints), duration_field=where("duration"),
                    timestep_field=where("timestep"))
        cases.append(CaseSpec(
            name=name, model_path=mpath, q=tuple(q), gravity=cr.boolean("gravity", True), loads=tuple(loads),
            tau_claimed=tau_claimed, duration=float(opts["duration"]), timestep=float(opts["timestep"]),
            tolerance=float(opts["tolerance"]), description=cr.string("description", ""),
        ))
    return Scenario(Path(path), length_unit, angle_unit, tuple(cases), arms, name=top.string("name", ""),
                    description=top.string("description", ""))


def check_steps(file: str, duration: float, timestep: float, *, nq: int, duration_field: str = "--duration",
                timestep_field: str = "--timestep") -> int:
    """The steps per run of a check (duration / timestep), or InputError before anything is allocated.

    Refused: a timestep below `MIN_TIMESTEP`, or more than `MAX_STEPS` steps (the
    message gives the count and what the states alone would need). ``nq``: the
    arm's joints (for that figure); the fields name where the settings came from.
    """
    if not timestep >= MIN_TIMESTEP:
        raise InputError(file, timestep_field, f"timestep {timestep:g} s is below {MIN_TIMESTEP:g} s: not a "
                                               "simulation timestep (raise it)")
    steps = duration / timestep
    if not steps <= MAX_STEPS:
        states = steps * 8 * (1 + 2 * nq)  # at least time, q and qdot per step, float64
        opt = duration_field if duration_field.startswith("--") else "the duration (or --duration)"
        opt_h = timestep_field if timestep_field.startswith("--") else "the timestep (or --timestep)"
        raise InputError(file, duration_field, _too_many_steps(duration, timestep, steps, states, opt, opt_h))
    return max(1, int(round(steps)))


def _too_many_steps(duration: float, timestep: float, steps: float, states: float, opt: str, opt_h: str) -> str:
    need = f"at least {fmt_bytes(states)}" if states < 1e300 else "more memory than exists"
    return (f"duration {duration:g} s at timestep {timestep:g} s is {fmt_count(int(min(steps, 1e301)))} steps per "
            f"run, more than the {MAX_STEPS:,} a check allows (the states alone would need {need}): shorten {opt} "
            f"or raise {opt_h}")
