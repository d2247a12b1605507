"""Scenario files (TOML): which poses and loads to check, in the user's units.

Format (documented in ``models/README.md``)::

    model = "../seed_arm_rr.toml"   # relative to this file: CAD parameter file (.toml), MJCF (.xml) or URDF (.urdf)
    name = "..."                    # optional: the report's title
    description = "..."             # optional: a paragraph under the report's title
    [units]                         # optional: length = m | cm | mm | in | ft; angle = rad | deg; mass = kg | g | lbm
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
    point = [900, 0, 0]             # in that part's/body's frame; default: that part's/link's/body's own centre of mass
    force = [1.2, -0.2, 0]          # world axes, N
    moment = [0, 0, 0]              # world axes, N*<length>
    [[case.payload]]
    body = "link2"                  # a mass carried by the arm: its weight mass * gravity acts at the point
    point = [1000, 0, 0]            # in that part's/body's frame; default: that part's/link's/body's own centre of mass
    mass = 0.5                      # kg (or [units] mass)

A load is the wrench the environment exerts ON the arm, in world axes: an endpoint that
pushes the environment with f is loaded with -f. `pose_scenario` makes the same Scenario
in memory from the values of one pose (the command line's ``MODEL --q ...``), through the
same validation. Everything is converted to SI here; every error names the file, the field
and the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eqcheck.models import units
from eqcheck.models.arm import PRISMATIC, ArmModel
from eqcheck.models.errors import InputError, fmt, fmt_bytes, fmt_count, not_a_file
from eqcheck.models.tomlread import Reader, check_number, check_vector, load_toml

__all__ = ["LoadSpec", "CaseSpec", "Scenario", "load_scenario", "pose_scenario", "model_units", "arm_reach",
           "reach_warning", "is_model_file", "check_steps", "DEFAULT_CHECK", "POSE_SUFFIX"]

TOP_KEYS = {"model", "units", "check", "case", "description", "name"}
UNIT_KEYS = {"length", "angle", "mass"}
CHECK_KEYS = {"duration", "timestep", "tolerance"}
CASE_KEYS = {"name", "q", "gravity", "tau_claimed", "load", "payload", "model", "description", "duration",
             "timestep", "tolerance"}
LOAD_KEYS = {"body", "point", "force", "moment", "description"}
PAYLOAD_KEYS = {"body", "point", "mass", "description"}
DEFAULT_CHECK = {"duration": 2.0, "timestep": 0.001, "tolerance": 1e-6}
LIMIT_SLACK = 1e-9  # rad or m: a pose this close to a limit counts as on it, not beyond
MAX_STEPS = 10**9  # simulated steps per run (duration / timestep): above this a case is refused before any
#                    work (1e9 steps of even a 1-joint arm hold 20 GiB of states); sim.check budgets the memory
MIN_TIMESTEP = 1e-9  # s: a smaller timestep is not a simulation setting (h^2 M^-1 dtau underflows the drift)
POSE_SUFFIX = "-pose"  # an in-memory scenario is named after its model: <model stem>-pose
REACH_FACTOR = 2.0  # a load point farther than this many arm reaches from its body's origin gets a warning


@dataclass(frozen=True)
class LoadSpec:
    """An external load as the user gave it, in SI: the wrench ON the arm.

    ``point`` is in the frame of ``body`` (a body, CAD part, URDF link or site name), m,
    or None for the centre of mass of what ``body`` names (a part's or link's own, also
    when merged into a body with others; a massless frame's origin: `ArmModel.default_point`); ``force`` (N) and ``moment`` (N m, a free
    couple) are in world axes. A payload has a ``mass`` (kg) and zero force and
    moment: its force is its weight, ``mass * gravity`` with the model's gravity
    vector, and nothing when the case has gravity off (`force_on_arm`).
    """

    body: str
    point: tuple[float, float, float] | None
    force: tuple[float, float, float]
    moment: tuple[float, float, float]
    mass: float | None = None

    @property
    def kind(self) -> str:
        """'payload' (a mass whose weight acts at the point) or 'force' (a given force and couple)."""
        return "force" if self.mass is None else "payload"

    def at(self, arm: ArmModel) -> str:
        """Where it acts, for outputs: 'point' (the given point), 'own_com' (the named part's, link's or body's own
        centre of mass), 'body_com' (the combined centre of mass of the body the name is) or 'frame_origin' (a frame
        without mass has no centre of mass); `ArmModel.default_point`."""
        return "point" if self.point is not None else arm.default_point(self.body).of

    def force_on_arm(self, gravity) -> tuple[float, float, float]:
        """The force on the arm (3,) N, world axes; ``gravity`` (3,) m/s^2, or None when gravity is off."""
        if self.mass is None:
            return self.force
        if gravity is None:
            return (0.0, 0.0, 0.0)
        return tuple(float(self.mass * g) for g in gravity)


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
    notes: tuple[str, ...] = ()  # warnings found while reading (e.g. a load point far beyond the arm's reach)


@dataclass(frozen=True)
class Scenario:
    """A scenario file (or one made in memory): its cases, the arms they use, the units to display results in.

    ``origin`` says where an in-memory scenario came from (its ``path`` is then a name
    that no file has: ``<model dir>/<model stem>-pose``); empty for a file.
    """

    path: Path
    length_unit: str
    angle_unit: str
    cases: tuple[CaseSpec, ...]
    arms: dict  # model path -> ArmModel
    name: str = ""  # the file's optional top-level ``name`` (reports use it as their title)
    description: str = ""  # the file's optional top-level ``description``
    mass_unit: str = "kg"
    origin: str = ""

    @property
    def title(self) -> str:
        """What the scenario is, for headings: its file, or its origin."""
        return self.origin or str(self.path)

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
    model file, a negative payload mass.
    """
    if arm_loader is None:
        from eqcheck.models.mjcf import load_arm as arm_loader
    file = str(path)
    base = Path(path).resolve().parent
    top = Reader(file, load_toml(path))
    top.check_keys(TOP_KEYS)
    ur = top.sub("units", None)
    names = {"length": "m", "angle": "rad", "mass": "kg"}
    if ur is not None:
        ur.check_keys(UNIT_KEYS)
        for kind in names:
            names[kind] = ur.string(kind, names[kind])
            try:
                units.factor(kind, names[kind])
            except ValueError as e:
                raise ur.error(kind, str(e)) from None
    u = _Units(names["length"], names["angle"], names["mass"])

    defaults = dict(DEFAULT_CHECK)
    cr = top.sub("check", None)
    if cr is not None:
        cr.check_keys(CHECK_KEYS)
        for k in CHECK_KEYS:
            if cr.has(k):
                defaults[k] = cr.number(k, positive=True)
    overrides = {k: v for k, v in (overrides or {}).items() if v is not None}

    arms: dict[Path, ArmModel] = {}
    found: dict[str, Path] = {}  # model path as written -> the file (looked up once per scenario)
    reaches: dict[Path, float] = {}  # `arm_reach` of each arm, computed once

    def arm_for(r: Reader, key: str) -> tuple[Path, ArmModel]:
        rel = r.string(key)
        p = found.get(rel)
        if p is None:
            p = (base / rel).resolve()
            if not p.is_file():
                what = "is a directory, not a file" if p.is_dir() else "not found"
                raise r.error(key, f"model file {fmt(rel)} {what} (looked for {p})")
            found[rel] = p
        if p not in arms:
            arms[p] = arm_loader(p)
            reaches[p] = arm_reach(arms[p])
        return p, arms[p]

    default_model = top.string("model", None)
    cases = []
    seen = set()
    case_readers = top.tables("case")
    if not case_readers:
        raise InputError(file, "case", "no cases: add at least one [[case]]")
    for cr in case_readers:
        cr.check_keys(CASE_KEYS)
        name = cr.string("name")
        if name in seen:
            raise cr.error("name", f"duplicate case name {fmt(name)}")
        seen.add(name)
        if cr.has("model"):
            mpath, arm = arm_for(cr, "model")
        elif default_model is not None:
            mpath, arm = arm_for(top, "model")
        else:
            raise cr.error("model", "no model: set the top-level 'model' (or a per-case 'model')")
        if not arm.joints:
            raise InputError(file, cr.field("model") if cr.has("model") else "model", f"the model {mpath.name} has no "
                                                                 "joints: nothing to check (a scenario needs a model with joints)")
        q = _pose(file, cr.field("q"), cr.vector("q", None), arm, mpath, u)
        tau_claimed = None
        if cr.has("tau_claimed"):
            raw = cr.vector("tau_claimed", None)
            if len(raw) != arm.nq:
                raise cr.error("tau_claimed", f"has {len(raw)} values but the model has {arm.nq} joints")
            for i, (v, j) in enumerate(zip(raw, arm.joints)):
                check_number(file, f"{cr.field('tau_claimed')}[{i}]", v,
                             bound=("force", 1.0) if j.kind == PRISMATIC else ("moment", u.L))
            tau_claimed = tuple(v * (1.0 if j.kind == PRISMATIC else u.L) for v, j in zip(raw, arm.joints))
        loads = []
        for lr in cr.tables("load"):
            lr.check_keys(LOAD_KEYS)
            loads.append(_load(file, lr.field, arm, u, body=lr.string("body"), point=lr.vector("point", 3, None),
                               force=lr.vector("force", 3, [0.0, 0.0, 0.0]),
                               moment=lr.vector("moment", 3, [0.0, 0.0, 0.0])))
        for pr in cr.tables("payload"):
            pr.check_keys(PAYLOAD_KEYS)
            loads.append(_payload(file, pr.field, arm, u, body=pr.string("body"), point=pr.vector("point", 3, None),
                                  mass=pr.number("mass", nonnegative=True)))
        opts = dict(defaults)
        for k in ("duration", "timestep", "tolerance"):
            if cr.has(k):
                opts[k] = cr.number(k, positive=True)
        opts.update(overrides)

        def where(k: str) -> str:  # the option or field a setting of this case came from
            return f"--{k}" if k in overrides else cr.field(k) if cr.has(k) else f"check.{k}"

        _check_options(file, opts, where, nq=arm.nq)
        fields = [f"{cr.field('load')}[{k}]" for k in range(len(cr.tables("load")))]
        fields += [f"{cr.field('payload')}[{k}]" for k in range(len(cr.tables("payload")))]
        cases.append(CaseSpec(
            name=name, model_path=mpath, q=q, gravity=cr.boolean("gravity", True), loads=tuple(loads),
            tau_claimed=tau_claimed, duration=float(opts["duration"]), timestep=float(opts["timestep"]),
            tolerance=float(opts["tolerance"]), description=cr.string("description", ""),
            notes=_reach_notes(arm, loads, fields, u, reach=reaches[mpath]),
        ))
    return Scenario(Path(path), u.length, u.angle, tuple(cases), arms, name=top.string("name", ""),
                    description=top.string("description", ""), mass_unit=u.mass)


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


def pose_scenario(model: str | Path, *, q, angle_unit: str | None = None, length_unit: str | None = None,
                  mass_unit: str = "kg", loads=(), payloads=(), gravity: bool = True,
                  duration: float | None = None, timestep: float | None = None, tolerance: float | None = None,
                  arm_loader=None) -> Scenario:
    """A one-case Scenario in memory, straight from a model file and one pose (no scenario file).

    ``q``: one value per joint (model order) in ``angle_unit`` (revolute) and
    ``length_unit`` (prismatic); both default to the model file's own units
    (`model_units`: a CAD file's [units], rad and m otherwise). ``loads``: (body,
    point or None, force, moment) with the point in ``length_unit`` in the named
    body's or part's frame, the force N and the moment N*``length_unit`` in world
    axes (the wrench ON the arm). ``payloads``: (body, point or None, mass in
    ``mass_unit``). ``duration``, ``timestep``, ``tolerance``: None = the defaults
    of a scenario file. The checks are the scenario file's (joint count and limits,
    body names, units, finite numbers, masses >= 0); an error names the model file and
    the command-line option (``--q``, ``--load``, ``--payload``). The scenario is named
    ``<model stem>-pose`` (its ``path`` is in the model's folder; no such file is written).
    """
    if arm_loader is None:
        from eqcheck.models.mjcf import load_arm as arm_loader
    mpath = Path(model).resolve()
    file = str(model)
    problem = not_a_file(model, what="model file")  # not found, a directory, not a regular file
    if problem is not None:
        raise problem
    own = model_units(mpath)
    names = {"length": length_unit or own[0], "angle": angle_unit or own[1], "mass": mass_unit}
    for kind, name in names.items():
        try:
            units.factor(kind, name)
        except ValueError as e:
            raise InputError(file, f"--{kind}-unit", str(e)) from None
    u = _Units(names["length"], names["angle"], names["mass"])
    arm = arm_loader(mpath)
    qs = _pose(file, "--q", check_vector(file, "--q", list(q), None), arm, mpath, u)
    specs, fields = [], []
    for k, (body, point, force, moment) in enumerate(loads):
        field = f"--load[{k}]"
        specs.append(_load(file, lambda key, f=field: f"{f}.{key}", arm, u, body=body, point=_opt3(file, field, point),
                           force=check_vector(file, f"{field}.force", list(force), 3),
                           moment=check_vector(file, f"{field}.moment", list(moment), 3)))
        fields.append(field)
    for k, (body, point, mass) in enumerate(payloads):
        field = f"--payload[{k}]"
        specs.append(_payload(file, lambda key, f=field: f"{f}.{key}", arm, u, body=body,
                              point=_opt3(file, field, point),
                              mass=check_number(file, f"{field}.mass", mass, nonnegative=True)))
        fields.append(field)
    opts = dict(DEFAULT_CHECK)
    opts.update({k: v for k, v in (("duration", duration), ("timestep", timestep), ("tolerance", tolerance))
                 if v is not None})
    _check_options(file, opts, lambda k: f"--{k}", nq=arm.nq)
    name = f"{mpath.stem}{POSE_SUFFIX}"
    shown = ", ".join(f"{v:g}" for v in q)
    case = CaseSpec(name=name, model_path=mpath, q=qs, gravity=bool(gravity), loads=tuple(specs), tau_claimed=None,
                    duration=float(opts["duration"]), timestep=float(opts["timestep"]),
                    tolerance=float(opts["tolerance"]), description=f"{mpath.name} at q = ({shown})",
                    notes=_reach_notes(arm, specs, fields, u))
    return Scenario(mpath.parent / name, u.length, u.angle, (case,), {mpath: arm}, mass_unit=u.mass,
                    origin=f"{file} at q = ({shown}) [{_q_unit_text(arm, u)}]")


MODEL_SUFFIXES = (".xml", ".mjcf", ".urdf")


def is_model_file(path: str | Path) -> bool:
    """True for a model file (MJCF, URDF, or a CAD parameter file: [[part]]s and no [[case]]), False for
    anything else (a scenario file, or a file that cannot be read: its reader says why)."""
    p = Path(path)
    if not p.is_file():  # missing, a directory (even one named arm.urdf), a FIFO: the reader says which
        return False
    if p.suffix.lower() in MODEL_SUFFIXES:
        return True
    if p.suffix.lower() != ".toml":
        return False
    try:
        table = load_toml(p)
    except InputError:
        return False
    return "case" not in table and ("part" in table or "ground" in table)


def model_units(path: str | Path) -> tuple[str, str, str]:
    """The (length, angle, mass) units a model file is written in: a CAD file's [units]; m, rad, kg otherwise."""
    if Path(path).suffix.lower() == ".toml":
        from eqcheck.models.cad import file_units

        fu = file_units(path)
        return fu.length_name, fu.angle_name, fu.mass_name
    return "m", "rad", "kg"


# --------------------------------------------------------------------------------------
# the validation shared by scenario files and in-memory poses
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Units:
    length: str
    angle: str
    mass: str

    @property
    def L(self) -> float:
        return units.factor("length", self.length)

    @property
    def A(self) -> float:
        return units.factor("angle", self.angle)

    @property
    def M(self) -> float:
        return units.factor("mass", self.mass)


def _q_unit_text(arm: ArmModel, u: _Units) -> str:
    return ", ".join(u.length if j.kind == PRISMATIC else u.angle for j in arm.joints)


def _pose(file: str, field: str, raw_q, arm: ArmModel, mpath: Path, u: _Units) -> tuple[float, ...]:
    """q in SI from values in the given units: one per joint, within the joint limits."""
    joints = arm.joints
    if not joints:
        raise InputError(file, field, f"the model {mpath.name} has no joints: nothing to check")
    if len(raw_q) != len(joints):
        raise InputError(file, field, f"has {len(raw_q)} values but the model {mpath.name} has {len(joints)} joints "
                                      f"{[j.name for j in joints]}")
    q = []
    for i, (v, j) in enumerate(zip(raw_q, joints)):
        s, unit = (u.L, u.length) if j.kind == PRISMATIC else (u.A, u.angle)
        check_number(file, f"{field}[{i}]", v, bound=("length" if j.kind == PRISMATIC else "angle", s))
        x = v * s
        if j.range is not None:
            lo, hi = j.range
            if x < lo - LIMIT_SLACK or x > hi + LIMIT_SLACK:
                raise InputError(file, f"{field}[{i}]", f"{fmt(v)} {unit} is outside the limits of joint {j.name!r}: "
                                                        f"[{lo / s:.6g}, {hi / s:.6g}] {unit}")
        q.append(float(x))
    return tuple(q)


def _body(file: str, field: str, arm: ArmModel, body) -> str:
    if not isinstance(body, str) or not body.strip():
        raise InputError(file, field, f"must be a body or part name, got {fmt(body)}")
    try:
        arm.locate(body)
    except ValueError as e:
        raise InputError(file, field, str(e)) from None
    return body


def _load(file: str, field_of, arm: ArmModel, u: _Units, *, body, point, force, moment) -> LoadSpec:
    """A force and couple on a body; ``field_of(key)`` names the field of ``key`` in messages."""
    body = _body(file, field_of("body"), arm, body)
    if point is not None:
        check_vector(file, field_of("point"), list(point), 3, bound=("length", u.L))
    check_vector(file, field_of("force"), list(force), 3, bound=("force", 1.0))
    check_vector(file, field_of("moment"), list(moment), 3, bound=("moment", u.L))
    return LoadSpec(body=body, point=None if point is None else tuple(x * u.L for x in point),
                    force=tuple(float(x) for x in force), moment=tuple(x * u.L for x in moment))


def _payload(file: str, field_of, arm: ArmModel, u: _Units, *, body, point, mass) -> LoadSpec:
    """A payload mass (>= 0, in the mass unit) at a point of a body."""
    body = _body(file, field_of("body"), arm, body)
    if point is not None:
        check_vector(file, field_of("point"), list(point), 3, bound=("length", u.L))
    check_number(file, field_of("mass"), mass, nonnegative=True, bound=("mass", u.M))
    return LoadSpec(body=body,
                    point=None if point is None else tuple(x * u.L for x in point),
                    force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0), mass=float(mass) * u.M)


def _opt3(file: str, field: str, point):
    return None if point is None else check_vector(file, f"{field}.point", list(point), 3)


def _check_options(file: str, opts: dict, where, *, nq: int) -> None:
    """duration, timestep, tolerance positive and finite, the timestep within the duration, the steps bounded;
    ``where(key)`` names the option or field each came from."""
    for k, v in opts.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(file, where(k), f"must be a positive number, got {fmt(v)}")
    if opts["timestep"] > opts["duration"]:
        raise InputError(file, where("timestep"), f"timestep {opts['timestep']} s is longer than the duration "
                                                  f"{opts['duration']} s")
    check_steps(file, opts["duration"], opts["timestep"], nq=nq, duration_field=where("duration"),
                timestep_field=where("timestep"))


# --------------------------------------------------------------------------------------
# load points far beyond the arm (a unit mistake, typically)
# --------------------------------------------------------------------------------------
def arm_reach(arm: ArmModel) -> float:
    """An upper bound (m) of the distance from the world origin of any point of the arm, in any pose.

    Along every chain: the offsets of the body frames, twice each joint anchor's
    distance (a frame turning about an off-origin axis), each prismatic joint's
    largest travel (unlimited: not counted), plus each body's own extent (centre of
    mass, part and site frames, visual shapes).
    """
    dist = []
    for b in arm.bodies:
        d = (dist[b.parent] if b.parent >= 0 else 0.0) + float(np.linalg.norm(b.pos))
        for j in b.joints:
            d += 2.0 * float(np.linalg.norm(j.anchor))
            if j.kind == PRISMATIC and j.range is not None:
                d += max(abs(j.range[0]), abs(j.range[1]))
        dist.append(d)
    reach = 0.0
    for d, b in zip(dist, arm.bodies):
        ext = [float(np.linalg.norm(b.com))] + [float(np.linalg.norm(p.pos)) for p in b.parts]
        for g in b.geoms:
            size = float(np.linalg.norm(g.size)) if g.size else 0.0
            if g.fromto is not None:
                ext += [float(np.linalg.norm(g.fromto[:3])) + size, float(np.linalg.norm(g.fromto[3:])) + size]
            else:
                ext.append(float(np.linalg.norm(g.pos)) + size)
        reach = max(reach, d + max(ext))
    return reach


def reach_warning(arm: ArmModel, body: str, point, *, where: str, length_unit: str = "m",
                  reach: float | None = None) -> str | None:
    """A warning when ``point`` (3,) m in the frame of ``body`` (a body or part name) lies far beyond the arm.

    Far: more than `REACH_FACTOR` times `arm_reach` from the body's origin, i.e. outside
    every pose of the arm by at least its reach (a point in mm read as m, typically).
    None when the point is plausible or None (the centre of mass). ``reach``: `arm_reach` of ``arm`` when
    already known.
    """
    if point is None:
        return None
    _, pos, rot = arm.locate(body)
    p = np.asarray(pos, float) + np.asarray(rot, float) @ np.asarray(point, float)
    reach = max(arm_reach(arm) if reach is None else reach, 1e-9)
    d = float(np.linalg.norm(p))
    if d <= REACH_FACTOR * reach:
        return None
    L = units.factor("length", length_unit)
    shown = ", ".join(f"{x / L:.6g}" for x in point)
    return (f"{where}: the point ({shown}) {length_unit} on {body} is {d / L:.4g} {length_unit} from the body's "
            f"origin, {d / reach:.3g} times the arm's reach ({reach / L:.4g} {length_unit}): far beyond the arm; "
            f"check its unit (the length unit is {length_unit})")


def _reach_notes(arm: ArmModel, loads, fields, u: _Units, *, reach: float | None = None) -> tuple[str, ...]:
    out = []
    for ld, field in zip(loads, fields):
        w = reach_warning(arm, ld.body, ld.point, where=field, length_unit=u.length, reach=reach)
        if w:
            out.append(f"warning: {w}")
    return tuple(out)
