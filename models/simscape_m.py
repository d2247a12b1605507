"""Parse a Simscape Multibody ``*_DataFile.m`` (the ``smiData`` struct) without running it.

The file is MATLAB code, but only a tiny, regular subset of it: one assignment
per line, ``smiData.<Array>(<index>).<field>[.<field>...] = <value>;`` with an
optional trailing ``% <unit>`` comment. This module reads exactly that subset
and rejects everything else with an `InputError` naming the file, the line
number and the text. Nothing is evaluated: there is no eval/exec and no MATLAB.

* values: numbers, row vectors ``[a b c]`` (spaces and/or commas), strings in
  either quote style (``'it''s'`` and ``"say ""hi"" now"``), and ``struct(...)``
  with name/value pairs (a sizing or whole-entry assignment);
* the array is sized by its highest index; the exporter first assigns null
  values at the last index; for every field the last assignment wins;
* the unit of every line is read from its trailing comment and the value is
  converted to SI (m, kg, rad, kg m^2); a dimensional value without a unit
  comment is an error unless it is zero (the null entries);
* a comment saying "This joint has been chosen as a cut joint" marks the joint
  entry that follows it.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from eqcheck.models import units
from eqcheck.models.errors import InputError, not_a_file

LENGTH, MASS, ANGLE, INERTIA, VELOCITY, ANGULAR_VELOCITY, NONE, STRING = (
    "length", "mass", "angle", "inertia", "velocity", "angular velocity", "dimensionless", "string")

# The fields the importer uses: (shape, unit kind). shape: 3 = a 3-vector, 1 = a scalar, "s" = a string.
_KNOWN = {
    ("RigidTransform", "translation"): (3, LENGTH),
    ("RigidTransform", "angle"): (1, ANGLE),
    ("RigidTransform", "axis"): (3, NONE),
    ("Solid", "mass"): (1, MASS),
    ("Solid", "CoM"): (3, LENGTH),
    ("Solid", "MoI"): (3, INERTIA),
    ("Solid", "PoI"): (3, INERTIA),
    ("Solid", "color"): (3, NONE),
    ("Solid", "opacity"): (1, NONE),
}
_REVOLUTE_PRIMITIVES = {"Rx", "Ry", "Rz"}
_PRISMATIC_PRIMITIVES = {"Px", "Py", "Pz"}

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_WORD = re.compile(r"[A-Za-z_]\w*")
_ASSIGN = re.compile(r"^(?P<var>[A-Za-z_]\w*)\s*\.\s*(?P<array>[A-Za-z_]\w*)\s*\(\s*(?P<index>[^)]*?)\s*\)"
                     r"(?P<fields>(?:\s*\.\s*[A-Za-z_]\w*)*)\s*=\s*(?P<value>.*)$")
_VARNAME = re.compile(r"^%%%\s*VariableName\s*:\s*([A-Za-z_]\w*)\s*$")
_VERSION = re.compile(r"Simscape\(TM\)\s*Multibody\(TM\)\s*version:\s*(\S+)")
MAX_NESTING = 8  # struct(...) inside struct(...): the exporter writes at most 2 levels


@dataclass(frozen=True)
class Field:
    """One field's last assignment: the value in SI, the unit as written, where it came from."""

    value: object  # float | tuple[float, ...] | str | None (an empty [] )
    unit: str | None  # the unit comment as written ("mm", "kg*mm^2"), None when there was none
    kind: str  # the unit's kind (LENGTH, ...), NONE or STRING
    line: int
    text: str


@dataclass
class Entry:
    """One element ``smiData.<array>(<index>)``: its fields by dotted name (``Rz.Pos``)."""

    array: str
    index: int
    fields: dict[str, Field] = field(default_factory=dict)
    cut: bool = False  # marked as a cut joint by the comment before it
    cut_line: int | None = None

    @property
    def label(self) -> str:
        return f"{self.array}({self.index})"

    @property
    def id(self) -> str:
        f = self.fields.get("ID")
        return f.value if f is not None and isinstance(f.value, str) else ""

    @property
    def line(self) -> int:
        """The line of the ID assignment (else of the first field seen)."""
        f = self.fields.get("ID")
        if f is not None:
            return f.line
        return min((f.line for f in self.fields.values()), default=0)

    def get(self, name: str) -> Field | None:
        return self.fields.get(name)


@dataclass(frozen=True)
class DataFile:
    """A parsed ``smiData`` file: every struct array, every element (index order), null ones included."""

    path: str
    variable: str
    version: str | None
    arrays: dict[str, tuple[Entry, ...]]
    units_seen: dict[str, tuple[str, ...]]  # unit kind -> the distinct unit comments of that kind, in order

    def entries(self, array: str) -> tuple[Entry, ...]:
        """The elements of ``array`` that carry an ID (null entries left out), index order."""
        return tuple(e for e in self.arrays.get(array, ()) if e.id)

    def null_entries(self, array: str) -> tuple[Entry, ...]:
        return tuple(e for e in self.arrays.get(array, ()) if not e.id)


def unit_kind(unit: str) -> tuple[str, float]:
    """(kind, SI factor) of a unit comment such as 'mm', 'kg*mm^2', 'deg', 'lbm*in^2', 'mm/s'.

    ValueError names the unit and what is accepted.
    """
    u = unit.strip()
    if u in units.LENGTH:
        return LENGTH, units.LENGTH[u]
    if u in units.MASS:
        return MASS, units.MASS[u]
    if u in units.ANGLE:
        return ANGLE, units.ANGLE[u]
    if "*" in u:
        try:
            return INERTIA, units.inertia_factor(u)
        except ValueError:
            pass
    if u.endswith("/s"):
        base = u[:-2].strip()
        if base in units.LENGTH:
            return VELOCITY, units.LENGTH[base]
        if base in units.ANGLE:
            return ANGULAR_VELOCITY, units.ANGLE[base]
    if u == "rpm":
        return ANGULAR_VELOCITY, 2 * math.pi / 60
    raise ValueError(
        f"unknown unit {u!r} in the trailing comment; known: lengths {sorted(units.LENGTH)}, masses "
        f"{sorted(units.MASS)}, angles {sorted(units.ANGLE)}, inertias mass*length^2 (e.g. 'kg*mm^2'), "
        "velocities '<length>/s', '<angle>/s'")


def expected(array: str, name: str) -> tuple[object, str | None]:
    """(shape, kind) the importer requires of a field, or (None, None) for fields it does not use."""
    if name == "ID":
        return "s", STRING
    if (array, name) in _KNOWN:
        return _KNOWN[(array, name)]
    if array.endswith("Joint"):
        parts = name.split(".")
        if len(parts) == 2 and parts[1] == "Pos":
            if parts[0] in _REVOLUTE_PRIMITIVES:
                return 1, ANGLE
            if parts[0] in _PRISMATIC_PRIMITIVES:
                return 1, LENGTH
        if name == "S.Pos.Angle":
            return 1, ANGLE
        if name == "S.Pos.Axis":
            return 3, NONE
    return None, None


class _Line:
    """A cursor over one line of text, with errors that name the file, the line and the text."""

    def __init__(self, file: str, number: int, text: str):
        self.file, self.lineno, self.text = file, number, text
        self.pos = 0
        self.depth = 0  # struct(...) levels open at the cursor

    def error(self, message: str) -> InputError:
        shown = self.text.strip()
        if len(shown) > 160:
            shown = shown[:157] + "..."
        return InputError(self.file, f"line {self.lineno}", f"{message}: {shown!r}")

    def skip_ws(self) -> None:
        while self.pos < len(self.text) and self.text[self.pos] in " \t":
            self.pos += 1

    def peek(self) -> str:
        return self.text[self.pos] if self.pos < len(self.text) else ""

    def at_end(self) -> bool:
        return self.pos >= len(self.text)

    # -- values ------------------------------------------------------------------
    def value(self):
        self.skip_ws()
        c = self.peek()
        if c in ("'", '"'):
            return self.string()
        if c == "[":
            return self.vector()
        if self.text.startswith("struct", self.pos) and self.text[self.pos + 6:].lstrip().startswith("("):
            return self.struct()
        return self.number()

    def string(self) -> str:
        q = self.peek()
        self.pos += 1
        out = []
        while True:
            if self.at_end():
                raise self.error(f"unterminated string (missing closing {q})")
            c = self.text[self.pos]
            if c == q:
                if self.text.startswith(q + q, self.pos):  # MATLAB escapes a quote by doubling it
                    out.append(q)
                    self.pos += 2
                    continue
                self.pos += 1
                return "".join(out)
            out.append(c)
            self.pos += 1

    def number(self) -> float:
        m = _NUMBER.match(self.text, self.pos)
        word = _WORD.match(self.text, self.pos + (1 if self.peek() in "+-" else 0))
        if word and word.group(0).lower() in ("inf", "nan"):
            raise self.error(f"the value {word.group(0)!r} is not finite")
        if not m:
            raise self.error("expected a number, a [vector], a 'string' or struct(...) after '='"
                             " (the file is parsed, never run)")
        end = m.end()
        if end < len(self.text) and (self.text[end].isalnum() or self.text[end] in "_.("):
            raise self.error("expected a number, a [vector], a 'string' or struct(...) after '='"
                             " (the file is parsed, never run)")
        self.pos = end
        x = float(m.group(0))
        if not math.isfinite(x):
            raise self.error(f"the value {m.group(0)!r} is not finite")
        return x

    def vector(self) -> tuple[float, ...]:
        self.pos += 1  # '['
        out = []
        while True:
            self.skip_ws()
            c = self.peek()
            if c == "":
                raise self.error("unterminated vector (missing ']')")
            if c == "]":
                self.pos += 1
                return tuple(out)
            if c == ",":
                self.pos += 1
                continue
            if c == ";":
                raise self.error("only row vectors [a b c] are expected, not matrices")
            out.append(self.number())

    def struct(self) -> dict:
        if self.depth >= MAX_NESTING:
            raise self.error(f"struct(...) nested more than {MAX_NESTING} levels deep (an export nests at most 2)")
        self.depth += 1
        try:
            return self._struct_body()
        finally:
            self.depth -= 1

    def _struct_body(self) -> dict:
        self.pos = self.text.index("(", self.pos) + 1
        out = {}
        self.skip_ws()
        if self.peek() == ")":
            self.pos += 1
            return out
        while True:
            self.skip_ws()
            if self.peek() not in ("'", '"'):
                raise self.error("struct(...) takes 'name', value pairs")
            name = self.string()
            self.skip_ws()
            if self.peek() != ",":
                raise self.error(f"struct(...): missing ',' and a value after {name!r}")
            self.pos += 1
            out[name] = self.value()
            self.skip_ws()
            c = self.peek()
            if c == ",":
                self.pos += 1
                continue
            if c == ")":
                self.pos += 1
                return out
            raise self.error("struct(...): expected ',' or ')'")

    def tail(self) -> str | None:
        """After the value: optional ';', optional '% comment'. Returns the comment text (or None)."""
        self.skip_ws()
        if self.peek() == ";":
            self.pos += 1
            self.skip_ws()
        if self.at_end():
            return None
        if self.peek() == "%":
            return self.text[self.pos + 1:].strip()
        raise self.error("unexpected text after the value (one assignment per line, nothing else)")


def _is_zero(value) -> bool:
    if isinstance(value, float):
        return value == 0.0
    if isinstance(value, tuple):
        return all(v == 0.0 for v in value)
    return value is None


def _scale(value, factor: float):
    if isinstance(value, float):
        return value * factor
    if isinstance(value, tuple):
        return tuple(v * factor for v in value)
    return value


def _field(ln: _Line, array: str, name: str, value, comment: str | None) -> Field:
    """Check one assigned value against what the field must be, and convert it to SI."""
    shape, kind = expected(array, name)
    unit = comment if comment else None
    if shape == "s":
        if not isinstance(value, str):
            raise ln.error(f"{array}.{name} must be a string in quotes")
        if unit is not None:
            raise ln.error(f"{array}.{name} is a string and takes no unit comment")
        return Field(value, None, STRING, ln.lineno, ln.text)
    if isinstance(value, str):
        if shape is not None:
            raise ln.error(f"{array}.{name} must be a number or a vector, not a string")
        if unit is not None:
            raise ln.error("a string takes no unit comment")
        return Field(value, None, STRING, ln.lineno, ln.text)
    if isinstance(value, dict):
        raise ln.error("struct(...) can only be assigned to a whole element")
    if shape == 3 and not (isinstance(value, tuple) and len(value) == 3):
        n = len(value) if isinstance(value, tuple) else 1
        raise ln.error(f"{array}.{name} must be a vector of 3 numbers, got {n}")
    if shape == 1 and not isinstance(value, float):
        if isinstance(value, tuple) and len(value) == 1:
            value = value[0]
        else:
            raise ln.error(f"{array}.{name} must be a single number")
    if kind == NONE:
        if unit is not None:
            raise ln.error(f"{array}.{name} is dimensionless but has the unit comment {unit!r}")
        return Field(value, None, NONE, ln.lineno, ln.text)
    if unit is None:
        if not _is_zero(value):
            want = {LENGTH: "'% mm'", MASS: "'% kg'", ANGLE: "'% deg'", INERTIA: "'% kg*mm^2'"}.get(kind, "a unit")
            raise ln.error(f"{array}.{name} has no unit comment (expected e.g. {want} at the end of the line)")
        return Field(value, None, kind or NONE, ln.lineno, ln.text)
    try:
        got, factor = unit_kind(unit)
    except ValueError as e:
        raise ln.error(str(e)) from None
    if kind is not None and got != kind:
        raise ln.error(f"{array}.{name} needs a {kind} unit, but the comment says {unit!r} (a {got} unit)")
    return Field(_scale(value, factor), unit, got, ln.lineno, ln.text)


def read_text(path: str | Path) -> tuple[str, bool]:
    """The file's text (UTF-8, else Latin-1) and whether it was UTF-8."""
    p = Path(path)
    problem = not_a_file(p)  # missing, a directory, or a FIFO that would block the read
    if problem is not None:
        raise problem
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise InputError(str(p), "", f"cannot read the file: {e.strerror or e}") from None
    try:
        return raw.decode("utf-8-sig"), True
    except UnicodeDecodeError:
        return raw.decode("latin-1"), False


def parse_datafile(path: str | Path, text: str | None = None) -> DataFile:
    """Parse a ``*_DataFile.m``; ``text`` (optional) is its content if already read."""
    file = str(path)
    if text is None:
        text, _ = read_text(path)
    variable = "smiData"
    version = None
    arrays: dict[str, dict[int, Entry]] = {}
    seen: dict[str, list[str]] = {}
    pending_cut: int | None = None
    n_assign = 0
    for number, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("%"):
            m = _VARNAME.match(s)
            if m:
                variable = m.group(1)
            m = _VERSION.search(s)
            if m and version is None:
                version = m.group(1)
            if "cut joint" in s.lower():
                pending_cut = number
            continue
        ln = _Line(file, number, raw)
        m = _ASSIGN.match(s)
        if not m:
            raise ln.error(f"not an assignment to {variable}.<Array>(<index>)... (the file is parsed, never run)")
        if m.group("var") != variable:
            raise ln.error(f"assigns to {m.group('var')!r}, but the file's variable is {variable!r}")
        array = m.group("array")
        idx_text = m.group("index")
        if not re.fullmatch(r"\d+", idx_text):
            raise ln.error(f"the index of {array} must be a positive integer, got {idx_text!r}")
        index = int(idx_text)
        if index < 1:
            raise ln.error(f"the index of {array} must be 1 or more (MATLAB counts from 1), got {index}")
        names = [f.strip() for f in m.group("fields").split(".") if f.strip()]
        ln.pos = len(raw) - len(raw.lstrip()) + m.start("value")
        value = ln.value()
        comment = ln.tail()
        entries = arrays.setdefault(array, {})
        entry = entries.get(index)
        if entry is None:
            entry = entries[index] = Entry(array, index)
        if pending_cut is not None:
            if array.endswith("Joint"):
                entry.cut, entry.cut_line = True, pending_cut
            pending_cut = None
        n_assign += 1
        if not names:
            if not isinstance(value, dict):
                raise ln.error(f"a whole element {array}({index}) can only be assigned struct(...)")
            if comment:
                raise ln.error("struct(...) takes no unit comment")
            for k, v in value.items():
                if not re.fullmatch(r"[A-Za-z_]\w*", k):
                    raise ln.error(f"struct field name {k!r} is not a valid name")
                entry.fields[k] = _field(ln, array, k, v, None)
            continue
        name = ".".join(names)
        f = _field(ln, array, name, value, comment)
        entry.fields[name] = f
        if f.unit is not None:
            lst = seen.setdefault(f.kind, [])
            if f.unit not in lst:
                lst.append(f.unit)
    if n_assign == 0:
        raise InputError(file, "", f"no {variable}.<Array>(<index>) assignments: is this a Simscape Multibody "
                                   "*_DataFile.m?")
    return DataFile(
        path=file,
        variable=variable,
        version=version,
        arrays={a: tuple(e[i] for i in sorted(e)) for a, e in arrays.items()},
        units_seen={k: tuple(v) for k, v in seen.items()},
    )
