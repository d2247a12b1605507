"""Numbers, vectors, units and paths as text, for tables and documents (one formatter for every output)."""

from __future__ import annotations

import math
import re
import string
from pathlib import Path
from typing import TYPE_CHECKING

from eqcheck.models.arm import BODY_COM, OWN_COM, PRISMATIC
from eqcheck.models.errors import InputError

if TYPE_CHECKING:
    from .notes import Notes

ROUNDOFF_REL = 1e-12  # relative differences below this are shown as "< 1e-12"
DRIFT_FLOOR_SHARE = 1e-3  # drifts below this share of the tolerance are shown as a bound


# ======================================================================================
# small helpers
# ======================================================================================
def display_path(p, root=None) -> str:
    """A path for a document: relative to ``root`` (default: the current directory) when inside it, else its name."""
    p = Path(p).resolve()
    try:
        return p.relative_to(Path(root or Path.cwd()).resolve()).as_posix()
    except ValueError:
        return p.name


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "case"


def load_names(case_notes, loads, specs=()) -> list[str]:
    """Display names of a case's loads: the notes' names where given, else F1, F2 ... / M1, M2 ...,
    payload1, payload2 ... for the payloads among ``specs`` (the case's `LoadSpec` list, aligned)."""
    names, nf, nm, npay = [], 0, 0, 0
    for k, ld in enumerate(loads):
        if case_notes and k < len(case_notes.loads):
            names.append(case_notes.loads[k])
        elif k < len(specs) and specs[k].kind == "payload":
            npay += 1
            names.append(f"payload{npay}")
        elif any(ld.force):
            nf += 1
            names.append(f"F{nf}")
        else:
            nm += 1
            names.append(f"M{nm}")
    return names


def com_text(arm, name: str) -> str:
    """Where a load or payload on ``name`` without a point acts, in words (`ArmModel.default_point`): the named
    part's or link's own centre of mass ('its own centre of mass (not body L1's, which includes M2)'), a body's
    combined one, or the origin of a frame without mass."""
    at = arm.default_point(name)
    body = arm.bodies[at.body]
    others = [p.name for p in body.parts if p.mass > 0 and p.name != name]
    if at.of == OWN_COM:
        if not others:
            return "its centre of mass" if name == body.name else f"its own centre of mass (in body {body.name})"
        return f"its own centre of mass (not body {body.name}'s, which includes {', '.join(others)})"
    if at.of == BODY_COM:
        if others:
            return f"the centre of mass of body {body.name} (of {', '.join(others)}: {name} has no mass of its own)"
        return "its centre of mass"
    return "its origin (a frame without mass has no centre of mass)"


def is_prismatic(arm) -> list[bool]:
    return [j.kind == PRISMATIC for j in arm.joints]


def clean_zero(s: str) -> str:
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
        return clean_zero(out) if isinstance(value, (float, int)) else out


FORMATTER = _Formatter()


# ======================================================================================
# formatting
# ======================================================================================
def ft(x, d: int) -> str:
    """A torque (or a torque difference) with ``d`` decimals; '-' for None."""
    if x is None:
        return "\u2013"
    return clean_zero(f"{x:.{d}f}")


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


def fg(x, digits: int = 3, *, missing: str = "\u2013") -> str:
    """A number to ``digits`` significant digits, no '-0'; None -> ``missing`` (a dash in documents, 'n/a' in
    terminal text), NaN -> 'n/a', infinity -> 'inf' / '-inf'."""
    if x is None:
        return missing
    x = float(x)
    if not math.isfinite(x):
        return "n/a" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return clean_zero(f"{x:.{digits}g}")


def fgvec(values, digits: int = 6, *, missing: str = "n/a") -> str:
    """'[a, b, c]': each number as `fg` gives it (terminal text: None is 'n/a')."""
    return "[" + ", ".join(fg(v, digits, missing=missing) for v in (values if values is not None else [])) + "]"


def joint_units(kinds, revolute: str, prismatic: str) -> list[str]:
    """One unit per joint: ``revolute`` or ``prismatic`` by each joint's kind ('revolute' | 'prismatic')."""
    return [prismatic if k == PRISMATIC else revolute for k in kinds]


def fquantity(values, units, digits: int = 6, *, missing: str = "n/a") -> str:
    """Numbers with their units: '[a, b] N*mm' when all share one unit (``units`` one per value, or one str),
    '[a N, b N*mm]' otherwise; a single number and a str unit: 'a N*mm'."""
    if values is None or isinstance(values, (int, float)) or getattr(values, "ndim", 1) == 0:
        return f"{fg(values, digits, missing=missing)} {units}"
    values = list(values)
    units = [units] * len(values) if isinstance(units, str) else list(units)
    if len(set(units)) <= 1:
        return fgvec(values, digits, missing=missing) + (f" {units[0]}" if units else "")
    return "[" + ", ".join(f"{fg(v, digits, missing=missing)} {u}" for v, u in zip(values, units)) + "]"


def reasons_in_units(run, reasons, *, length: float, length_unit: str) -> list[str]:
    """A run's verdict ``reasons`` with each saturation (the run's `sim.check.Saturation`, whose SI message the
    reasons hold) and the joint an undecided horizon cannot resolve (`sim.verdict.Unresolved`) in the units of
    the tables: N*<length_unit> (revolute; ``length`` m per unit) or N; the other reasons as they are."""
    local = {si: sat.text(length=length, length_unit=length_unit) for si, sat in zip(run.saturated, run.saturation)}
    blind = getattr(run.verdict, "unresolved", None)
    if blind is not None and blind.unit == "N m":  # a slider's N is the tables' unit already
        local[blind.text()] = blind.text(factor=length, unit=f"N*{length_unit}")
    return [local.get(x, x) for x in reasons]


def printable(s: str) -> str:
    """``s`` as a picture or plot draws it: CR LF and CR as a line break, every other control character (C0, DEL,
    C1: Pillow's text layout refuses them, matplotlib's font has no glyph for them) as U+FFFD. A case name or a load
    label read from a file can hold them."""
    s = s.replace("\r\n", "\n").replace("\r", "\n")
    return "".join(c if c == "\n" or not (ord(c) < 32 or 127 <= ord(c) < 160) else "\ufffd" for c in s)


def drift_unit(kinds) -> str:
    """The SI unit of a largest drift over joints of these kinds: 'rad', 'm', or 'rad | m' for a mixed arm."""
    units = {"m" if k == PRISMATIC else "rad" for k in kinds}
    return " | ".join(sorted(units, reverse=True)) or "rad"


def residual_in_units(verdict, arm, *, length: float, length_unit: str) -> str:
    """A verdict's t = 0 residual sentence (`sim.verdict.residual_text`) in the units of the tables:
    N*<length_unit> for a revolute joint (``length`` m per unit), N for a prismatic one, the joint named."""
    from eqcheck.sim.verdict import residual_text

    k = [1.0 if j.kind == PRISMATIC else length for j in arm.joints]
    units = [("N" if j.kind == PRISMATIC else f"N*{length_unit}") for j in arm.joints]
    return residual_text([x / s for x, s in zip(verdict.residual, k)],
                         [x / s for x, s in zip(verdict.residual_floor, k)], units=units,
                         joint_names=[j.name for j in arm.joints])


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
    return "0" if x == 0 else clean_zero(f"{x:.4g}")


def fpct(x) -> str:
    if x is None:
        return "\u2013"
    if x == 0:
        return "0 %"
    if abs(x) < 5e-4:
        return "< 0.05 %"
    return f"{100 * x:+.1f} %"


def fq(x) -> str:
    return clean_zero(f"{x:.6g}")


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
