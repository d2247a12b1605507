"""Option strings shared by the commands: loads, payloads, poses and units (`run`, `torques`, `sweep`).

Everything here turns text into plain numbers in the user's units; converting
them to SI and checking them against the model (body names, joint limits) is
the library's job (`eqcheck.models.scenario.pose_scenario`, `eqcheck.models.units`).
Errors are `InputError` naming the option and the text.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

from eqcheck.models import units
from eqcheck.models.errors import InputError

__all__ = ["LoadText", "PayloadText", "parse_load", "parse_payload", "parse_q", "unit_names", "LOAD_CONVENTION",
           "LOAD_HELP", "PAYLOAD_HELP", "add_pose_options", "add_unit_options"]

LOAD_CONVENTION = """\
load convention: a load is the wrench the environment exerts ON the arm, in world axes
  (tau_eq = -sum J^T W holds it). A lecture's "the endpoint exerts f" (tau = J^T f) is the
  opposite: enter -f. Worked example, the lecture's planar limb (models/lecture_planar_2r.toml,
  l1 = 0.254 m, l2 = 0.305 m): q = (135, -120) deg, the endpoint pushes with 1 N in -y, so the arm
  is pushed back with +1 N in y:
    eqcheck torques models/lecture_planar_2r.toml --q 135,-120 --no-gravity \\
        --load link2:0.305,0,0:0,1,0
  gives tau_eq = (-0.115, -0.295) N*m, the lecture's J^T f. Entering 0,-1,0 gives the opposite."""

LOAD_HELP = ("a force (and couple) ON the arm, world axes: point PX,PY,PZ in the frame of BODY (a body, CAD part "
             "or site; 'com' = its centre of mass: a part's or link's own, also when merged into a body) in --length-unit, force N, couple N*<length-unit>; repeatable. "
             "The sweep's form BODY:FX,FY,FZ[,MX,MY,MZ][@PX,PY,PZ] is accepted too")
PAYLOAD_HELP = ("a payload mass (kg) at a point of BODY (in --length-unit, its frame): its weight, mass x the "
                "model's gravity, acts there (nothing with --no-gravity); repeatable. BODY:MASS[@PX,PY,PZ] is "
                "accepted too (at the centre of mass without a point: that part's or link's own)")

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


class LoadText(NamedTuple):
    """One --load, numbers in the user's units: point (3,) length unit or None (the centre of mass),
    force (3,) N, moment (3,) N*length unit; world axes, the wrench ON the arm."""

    body: str
    point: tuple[float, ...] | None
    force: tuple[float, ...]
    moment: tuple[float, ...]


class PayloadText(NamedTuple):
    """One --payload: point (3,) in the length unit or None (the centre of mass), masses kg."""

    body: str
    point: tuple[float, ...] | None
    masses: tuple[float, ...]


def _fail(option: str, message: str) -> InputError:
    return InputError("", option, message)


def _numbers(text: str):
    """The comma-separated finite numbers of ``text``, or None when it is not such a list."""
    parts = [p.strip() for p in text.split(",")]
    if not all(re.fullmatch(_NUM, p) for p in parts):
        return None
    vals = [float(p) for p in parts]
    return vals if all(math.isfinite(v) for v in vals) else None


def _candidates(text: str, option: str, form: str):
    """The readings of ``text`` as (body, [numeric fields], point after '@' or None), most numeric fields first.

    Fields are split on ':' from the right, so a body name may itself contain ':' (even ':2'):
    the caller takes the first reading that fits its form.
    """
    head, at, tail = text.partition("@")
    point = None
    if at:
        point = _numbers(tail)
        point = None if point is None else tuple(point)
        if point is None or len(point) != 3:
            raise _fail(option, f"malformed point after '@' in {text!r}: expected PX,PY,PZ; the form is {form}")
    fields = head.split(":")
    nums = []
    while len(fields) > 1:
        v = _numbers(fields[-1])
        if v is None and fields[-1].strip().lower() == "com" and nums:
            v = "com"
        if v is None:
            break
        nums.insert(0, v)
        fields.pop()
    out = []
    head_fields = head.split(":")
    for k in range(len(nums), 0, -1):
        given_back = nums[:len(nums) - k]  # numeric fields read as part of the name: single numbers only
        body = ":".join(head_fields[:len(head_fields) - k]).strip()
        if body and all(x != "com" and len(x) == 1 for x in given_back):
            out.append((body, nums[len(nums) - k:], point))
    if not out:
        raise _fail(option, f"malformed {text!r}: expected {form}")
    return out


def _is3(x) -> bool:
    return x != "com" and len(x) == 3


def parse_load(text: str, option: str = "--load") -> LoadText:
    """``BODY:PX,PY,PZ:FX,FY,FZ[:MX,MY,MZ]`` (point 'com' = the centre of mass), or the sweep's
    ``BODY:FX,FY,FZ[,MX,MY,MZ][@PX,PY,PZ]`` -> LoadText; numbers in the user's units."""
    form = "BODY:PX,PY,PZ:FX,FY,FZ[:MX,MY,MZ] (or BODY:FX,FY,FZ[,MX,MY,MZ][@PX,PY,PZ])"
    for body, nums, at_point in _candidates(text, option, form):
        if len(nums) == 1 and nums[0] != "com" and len(nums[0]) in (3, 6):  # the sweep's form
            v = nums[0]
            return LoadText(body, at_point, tuple(v[:3]), tuple(v[3:]) if len(v) == 6 else (0.0, 0.0, 0.0))
        if at_point is None and len(nums) in (2, 3) and (nums[0] == "com" or _is3(nums[0])) \
                and all(_is3(x) for x in nums[1:]):
            point = None if nums[0] == "com" else tuple(nums[0])
            moment = tuple(nums[2]) if len(nums) == 3 else (0.0, 0.0, 0.0)
            return LoadText(body, point, tuple(nums[1]), moment)
    last = _candidates(text, option, form)[-1][1]
    if len(last) == 1 and last[0] != "com":
        raise _fail(option, f"force in {text!r}: expected 3 or 6 comma-separated numbers (FX,FY,FZ[,MX,MY,MZ]), "
                            f"got {len(last[0])}; the forms are {form}")
    raise _fail(option, f"malformed {text!r}: expected {form}, three numbers in each group")


def parse_payload(text: str, option: str = "--payload", *, ranges: bool = False) -> PayloadText:
    """``BODY:PX,PY,PZ:MASS`` (or ``BODY:MASS[@PX,PY,PZ]``; with ``ranges`` also ``M0:M1:DM`` for MASS,
    both ends included) -> PayloadText with the masses (kg, >= 0)."""
    mass_form = "M0:M1:DM" if ranges else "MASS"
    form = f"BODY:PX,PY,PZ:{mass_form} (or BODY:{mass_form}[@PX,PY,PZ]), masses in kg"
    counts = (1, 3) if ranges else (1,)
    extra = "" if ranges else "; a mass range is for `eqcheck sweep`"
    for k, (body, nums, point) in enumerate(_candidates(text, option, form)):
        if nums and (nums[0] == "com" or _is3(nums[0])) and point is None:
            point = None if nums[0] == "com" else tuple(nums[0])
            nums = nums[1:]
        scalars = all(x != "com" and len(x) == 1 for x in nums)
        if k == 0 and not ranges and len(nums) == 3 and scalars:  # M0:M1:DM, not a name ending in numbers
            raise _fail(option, f"{text!r} reads as a mass range M0:M1:DM{extra}; give one mass")
        if len(nums) in counts and scalars:
            return PayloadText(body, point, _masses([x[0] for x in nums], text, option))
    raise _fail(option, f"malformed {text!r}: expected {form}{extra}")


def _masses(vals: list[float], text: str, option: str) -> tuple[float, ...]:
    if len(vals) == 1:
        masses = (vals[0],)
    else:
        m0, m1, dm = vals
        if not dm > 0:
            raise _fail(option, f"mass step must be > 0, got {dm:g} kg in {text!r}")
        if m1 < m0:
            raise _fail(option, f"mass range {m0:g}..{m1:g} kg is empty in {text!r}")
        from eqcheck.analysis.sweep import MAX_POSES

        ratio = (m1 - m0) / dm
        if not ratio < MAX_POSES:  # counted before anything is allocated (also catches an overflowing ratio)
            raise _fail(option, f"{m0:g}..{m1:g} kg in steps of {dm:g} kg is {ratio:.3g} masses, more than "
                                f"the {MAX_POSES:,} a sweep allows: use a larger mass step")
        n = int(math.floor(ratio + 1e-9)) + 1
        masses = tuple(m0 + dm * k for k in range(n))
    if min(masses) < 0:
        raise _fail(option, f"masses must be >= 0 kg, got {min(masses):g} in {text!r}")
    return masses


def parse_q(text: str) -> list[float]:
    """``Q1,Q2,...`` (one value per joint, model order) -> floats; the units are --angle-unit / --length-unit."""
    vals = _numbers(text)
    if vals is None:
        raise _fail("--q", f"expected comma-separated finite numbers, one per joint (model order), got {text!r}")
    return vals


def unit_names(kind: str) -> str:
    """The accepted units of ``kind`` ('length', 'angle', 'mass'), as help text lists them: 'm | cm | mm'."""
    return " | ".join(sorted(units.KINDS[kind], key=units.KINDS[kind].get, reverse=True))


def add_pose_options(p) -> None:
    """The options of a pose given on the command line (`run MODEL --q ...`, `torques MODEL --q ...`)."""
    g = p.add_argument_group("one pose straight from a model file (no scenario file)")
    g.add_argument("--q", metavar="Q1,Q2,...", help="the pose: one value per joint in model order (revolute: "
                                                    "--angle-unit, prismatic: --length-unit); needs one MODEL")
    add_unit_options(g, angles="revolute q", lengths="prismatic q, load points and couples")
    g.add_argument("--load", action="append", metavar="BODY:PX,PY,PZ:FX,FY,FZ[:MX,MY,MZ]", help=LOAD_HELP)
    g.add_argument("--payload", action="append", metavar="BODY:PX,PY,PZ:MASS", help=PAYLOAD_HELP)
    g.add_argument("--no-gravity", action="store_true", help="gravity off for the pose (a payload has no weight)")


def add_unit_options(p, *, angles: str, lengths: str) -> None:
    """--angle-unit and --length-unit (default None: the model file's own units, `model_units`)."""
    p.add_argument("--angle-unit", choices=sorted(units.ANGLE),
                   help=f"unit of {angles} ({unit_names('angle')}); default: the model file's own "
                        "(a CAD file's [units], rad for MJCF)")
    p.add_argument("--length-unit", choices=sorted(units.LENGTH),
                   help=f"unit of {lengths} ({unit_names('length')}); default: the model file's own "
                        "(a CAD file's [units], m for MJCF)")
