"""Report notes (optional, TOML; for a scenario ``DIR/X.toml`` they are read from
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
    case_word = "problem"              # optional: what the document calls a case (default "case")
    checked_by = "tests/test_report.py"  # optional: the document is committed and this test regenerates
                                       # and compares it (the document says so; default: a user's report)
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

from dataclasses import dataclass, field
from pathlib import Path

from eqcheck.models.errors import InputError
from eqcheck.models.tomlread import load_toml

from .format import display_path

NOTES_DIR = "notes"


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
    case_word: str = ""
    checked_by: str = ""
    sections: tuple[tuple[str, str], ...] = ()
    cases: dict = field(default_factory=dict)


NOTE_KEYS = {"title", "intro", "source", "gravity_factor", "section", "case", "report_S", "case_word", "checked_by"}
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
                if x.strip() and parse_number(x) is None:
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
    words = {}
    for k in ("title", "intro", "source", "case_word", "checked_by"):
        v = d.get(k, "")
        if not isinstance(v, str):
            raise InputError(file, k, f"must be a string, got {v!r}")
        words[k] = v.strip() if k in ("case_word", "checked_by") else v
    if words["case_word"] and not words["case_word"].replace(" ", "").isalpha():
        raise InputError(file, "case_word", f"must be a word (letters), got {words['case_word']!r}")
    return Notes(path=file, gravity_factor=float(gf), report_S=bool(d.get("report_S", False)),
                 sections=tuple(sections), cases=cases, **words)


def parse_number(s: str):
    try:
        return float(s.strip().replace("\u2212", "-"))
    except ValueError:
        return None


def half_digit(s: str) -> float:
    """Half a unit of the last printed digit of a figure as written."""
    t = s.strip().lower().replace("\u2212", "-")
    mant, _, exp = t.partition("e")
    dec = len(mant.split(".")[1]) if "." in mant else 0
    return 0.5 * 10.0 ** (-dec) * (10.0 ** int(exp) if exp else 1.0)
