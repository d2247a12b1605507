"""Typed reading of TOML tables with errors that name the file, the field and the value.

Shared by the CAD parameter reader and the scenario reader.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from eqcheck.models.errors import InputError, fmt, not_a_file

_MISSING = object()
MAX_NESTING = 32  # arrays, inline tables and tables inside each other: no parameter file needs more than 4


_LAST: list = [None, None]  # the last file parsed: (its bytes, its table); see `load_toml`


def load_toml(path: str | Path) -> dict:
    """Parse a TOML file (UTF-8, a leading byte-order mark allowed); a missing file, bad syntax or nesting
    deeper than `MAX_NESTING` is an InputError.

    The last file parsed is remembered with its bytes: reading the same file again with the same bytes
    (the CLI tells a scenario from a model file, then reads it) returns the same table without parsing
    it again. Callers only read the table.
    """
    p = Path(path)
    problem = not_a_file(p)  # also before opening: a FIFO would block the read forever
    if problem is not None:
        raise problem
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise InputError(str(p), "", f"cannot read the file: {e.strerror or e}") from None
    key = raw  # the table depends on the bytes only
    if _LAST[0] == key:
        return _LAST[1]
    try:
        # utf-8-sig: a byte-order mark (Windows editors write one) is not part of the text; TOML is UTF-8
        data = tomllib.loads(raw.decode("utf-8-sig"))
    except RecursionError:  # tomllib recurses once per nested array or inline table
        raise InputError(str(p), "", f"nested too deeply for a parameter file (more than {MAX_NESTING} levels of "
                                     "arrays or tables)") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(str(p), "", f"not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise InputError(str(p), "", f"not UTF-8 text: {e}") from None
    where = _too_deep(data)
    if where is not None:
        raise InputError(str(p), where, f"nested too deeply for a parameter file (more than {MAX_NESTING} levels of "
                                        "arrays or tables)")
    _LAST[:] = [key, data]
    return data


def _too_deep(data) -> str | None:
    """The path of the first value nested deeper than `MAX_NESTING`, or None (iterative: no recursion)."""
    containers = (dict, list)
    stack = [(data, "", 0)]
    while stack:  # only tables and arrays are visited: a number or string cannot be too deep by itself
        value, path, depth = stack.pop()
        if depth > MAX_NESTING:
            return path
        if isinstance(value, dict):
            stack.extend((v, f"{path}.{k}" if path else str(k), depth + 1) for k, v in value.items()
                         if isinstance(v, containers))
        else:
            stack.extend((v, f"{path}[{i}]", depth + 1) for i, v in enumerate(value) if isinstance(v, containers))
    return None


class Reader:
    """Reads fields of one table; every error carries ``file`` and the field path."""

    def __init__(self, file: str, table: dict, path: str = ""):
        if not isinstance(table, dict):
            raise InputError(file, path or "(top level)", f"must be a table, got {fmt(table)}")
        self.file = file
        self.table = table
        self.path = path

    def field(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, message: str) -> InputError:
        return InputError(self.file, self.field(key), message)

    def has(self, key: str) -> bool:
        return key in self.table

    def check_keys(self, allowed) -> None:
        """Reject keys that are not in ``allowed`` (typos must not pass silently)."""
        for k in self.table:
            if k not in allowed:
                raise self.error(k, f"unknown key; allowed keys here are {sorted(allowed)}")

    def raw(self, key: str, default=_MISSING):
        if key not in self.table:
            if default is _MISSING:
                raise self.error(key, "missing (required)")
            return default
        return self.table[key]

    def string(self, key: str, default=_MISSING) -> str:
        v = self.raw(key, default)
        if v is default and default is not _MISSING:
            return v
        if not isinstance(v, str) or not v.strip():
            raise self.error(key, f"must be a non-empty string, got {fmt(v)}")
        return v

    def boolean(self, key: str, default=_MISSING) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            raise self.error(key, f"must be true or false, got {fmt(v)}")
        return v

    def number(self, key: str, default=_MISSING, *, positive=False, nonnegative=False, nonzero=False,
               bound: tuple[str, float] | None = None) -> float:
        """A number as written. ``bound``: (kind, SI factor of the file's unit), held to `models.bounds`."""
        v = self.raw(key, default)
        if v is None and default is None:
            return None
        return check_number(self.file, self.field(key), v, positive=positive, nonnegative=nonnegative, nonzero=nonzero,
                            bound=bound)

    def vector(self, key: str, n: int | None = 3, default=_MISSING, *, nonzero=False,
               bound: tuple[str, float] | None = None) -> tuple[float, ...]:
        """Numbers as written. ``bound``: (kind, SI factor of the file's unit), held to `models.bounds`."""
        if key not in self.table and default is not _MISSING:
            return None if default is None else tuple(float(x) for x in default)
        v = self.raw(key)
        return check_vector(self.file, self.field(key), v, n, nonzero=nonzero, bound=bound)

    def tables(self, key: str) -> list["Reader"]:
        """An array of tables ([[key]]); absent means empty."""
        v = self.table.get(key, [])
        if isinstance(v, dict):
            v = [v]
        if not isinstance(v, list):
            raise self.error(key, f"must be an array of tables ([[{key}]]), got {fmt(v)}")
        return [Reader(self.file, t, f"{self.field(key)}[{i}]") for i, t in enumerate(v)]

    def sub(self, key: str, default=_MISSING) -> "Reader | None":
        v = self.raw(key, default)
        if v is None and default is None:
            return None
        return Reader(self.file, v, self.field(key))


def _bounded(file: str, field: str, v, bound) -> None:
    """``v`` (in the file's unit, SI factor ``bound[1]``) within the bound of its kind ``bound[0]``."""
    if bound is None:
        return
    from eqcheck.models.bounds import beyond

    why = beyond(bound[0], float(v) * bound[1])
    if why:
        raise InputError(file, field, f"{fmt(v)} {why}")


def check_number(file: str, field: str, v, *, positive=False, nonnegative=False, nonzero=False,
                 bound: tuple[str, float] | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(file, field, f"must be a number, got {fmt(v)}")
    try:
        x = float(v)
    except OverflowError:  # a TOML integer beyond the float range
        raise InputError(file, field, f"must be finite, got {fmt(v)}") from None
    if not math.isfinite(x):
        raise InputError(file, field, f"must be finite, got {fmt(v)}")
    if positive and x <= 0:
        raise InputError(file, field, f"must be positive, got {fmt(v)}")
    if nonnegative and x < 0:
        raise InputError(file, field, f"must not be negative, got {fmt(v)}")
    if nonzero and x == 0:
        raise InputError(file, field, f"must be nonzero, got {fmt(v)}")
    _bounded(file, field, x, bound)
    return x


def _limit(kind: str) -> float:
    """The SI bound of ``kind`` (`models.bounds.LIMITS`)."""
    from eqcheck.models.bounds import LIMITS

    return LIMITS[kind][0]


def check_vector(file: str, field: str, v, n: int | None, *, nonzero=False,
                 bound: tuple[str, float] | None = None) -> tuple[float, ...]:
    if not isinstance(v, list):
        raise InputError(file, field, f"must be an array of {n or 'some'} numbers, got {fmt(v)}")
    if n is not None and len(v) != n:
        raise InputError(file, field, f"must have {n} values, got {len(v)}: {fmt(v)}")
    limit, scale = (None, 1.0) if bound is None else (_limit(bound[0]), bound[1])
    out = []
    for i, x in enumerate(v):
        if x.__class__ is float or x.__class__ is int:  # the common case, checked inline (bool is not int here)
            try:
                f = float(x)
            except OverflowError:
                f = math.inf
            if math.isfinite(f) and (limit is None or abs(f * scale) <= limit):
                out.append(f)
                continue
        out.append(check_number(file, f"{field}[{i}]", x, bound=bound))  # says why it is refused
    if nonzero and not any(out):
        raise InputError(file, field, f"must not be the zero vector, got {fmt(v)}")
    return tuple(out)
