"""Numbers to JSON text in bulk: one %-template per message, floats written with ``repr`` (read back bit for bit)."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import orjson
from eqcheck.analysis import drift_log as L


# --------------------------------------------------------------------------------------
# fast JSON: one % template per message, columns formatted with repr (round-trips exactly)
# --------------------------------------------------------------------------------------
def _q(s: str) -> str:
    """A JSON string literal, ASCII only (so never a raw newline)."""
    return json.dumps(s, ensure_ascii=True)


def lit(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "null"


def texts_batch(V: np.ndarray) -> list:
    """JSON texts of the columns of each matrix of ``V`` (R x n x k): repr (exact), non-finite as null.

    Per matrix and column: one literal when the column is constant bit for bit
    (it goes into the template), else a list of n texts. A few numpy passes and one
    ``tolist`` for the whole stack; the per-value work is ``map(repr, ...)``.
    """
    V = np.ascontiguousarray(V, dtype=float)
    R, n, k = V.shape
    if n == 0:
        return [["null"] * k for _ in range(R)]
    bits = V.view(np.int64)
    const = (bits == bits[:, :1]).all(axis=1).tolist()
    first = V[:, 0].tolist()
    bad = ~np.isfinite(V)
    badcol = bad.any(axis=1).tolist()
    cols = V.transpose(0, 2, 1).tolist()
    out = []
    for r in range(R):
        row = []
        for j, (c, b) in enumerate(zip(const[r], badcol[r])):
            if c:
                row.append(lit(first[r][j]))
                continue
            txt = list(map(repr, cols[r][j]))
            if b:
                for i in np.flatnonzero(bad[r, :, j]).tolist():
                    txt[i] = "null"
            row.append(txt)
        out.append(row)
    return out


def _texts(V: np.ndarray) -> list:
    """`texts_batch` of one matrix (n x k)."""
    return texts_batch(np.asarray(V, dtype=float)[None])[0]


def int_texts(*cols: np.ndarray) -> list:
    """As `_texts` for integer columns (each (n,), n >= 1)."""
    out = []
    for c in cols:
        v = c.tolist()
        out.append(str(v[0]) if v[0] == v[-1] and (len(v) < 3 or np.all(c == v[0])) else list(map(str, v)))
    return out


def abs_texts_batch(values: np.ndarray, signed: np.ndarray, signed_texts: list) -> list:
    """JSON texts of ``values`` (R x n x k, running maxima of |x|) reusing the texts of ``signed`` x.

    repr(|x|) is repr(x) without its sign, so a running maximum that is the current
    |x| (a growing drift) costs no float formatting, and one that has not changed
    since the previous row reuses that row's text; only the others are formatted.
    ``signed_texts``: per matrix, the `texts_batch` of ``signed``.
    """
    values = np.ascontiguousarray(values, dtype=float)
    R, n, k = values.shape
    if n == 0:
        return [["null"] * k for _ in range(R)]
    bits = values.view(np.int64)
    const = (bits == bits[:, :1]).all(axis=1).tolist()
    same = ((values == np.abs(signed)) & np.isfinite(values)).transpose(0, 2, 1).tolist()
    cols = values.transpose(0, 2, 1).tolist()
    out = []
    for r in range(R):
        row = []
        for j, (c, col, st) in enumerate(zip(const[r], cols[r], signed_texts[r])):
            if c:
                row.append(lit(col[0]))
                continue
            txt = []
            prev_v, prev_s = None, None
            for v, eq, s in zip(col, same[r][j], itertools.repeat(st) if isinstance(st, str) else st):
                if eq:
                    s = s[1:] if s[0] == "-" else s
                elif v == prev_v:
                    s = prev_s
                else:
                    s = lit(v)
                txt.append(s)
                prev_v, prev_s = v, s
            row.append(txt)
        out.append(row)
    return out


def optional(head: str, col) -> list:
    """The pieces of an optional JSON field: ``head`` (',"key":') and its texts ``col`` (a literal or n texts),
    left out of the messages where the value is not finite ("null"), for schemas whose number field may be
    absent but not null (Foxglove's JointState)."""
    if col.__class__ is str:
        return [] if col == "null" else [head + col]
    if "null" not in col:
        return [head, col]
    return [["" if t == "null" else head + t for t in col]]


def render(pieces: list, n: int) -> list[bytes]:
    """``n`` JSON messages from ``pieces``: literal text (str, ``%`` escaped) and columns (lists of n texts).

    One ``%`` per message; literal pieces and constant columns are joined into the
    template once.
    """
    fmt = "".join([p if p.__class__ is str else "%s" for p in pieces])
    cols = [p for p in pieces if p.__class__ is not str]
    if not cols:
        return [(fmt % ()).encode()] * n
    # JSON text here never holds a raw newline: one encode for all messages, then split
    return "\n".join([fmt % t for t in zip(*cols)]).encode().split(b"\n")


def qf(s: str) -> str:
    """`_q` for a %-template."""
    return _q(s).replace("%", "%%")


_ENCODE = json.JSONEncoder(allow_nan=False, separators=(",", ":")).encode  # the fallback for what orjson refuses
_ORJSON = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def _plain(x):
    """orjson's ``default``: numpy scalars and arrays it does not take directly, as Python values."""
    if isinstance(x, (np.generic, np.ndarray)):
        return x.tolist()
    raise TypeError(f"not JSON: {type(x).__name__}")


def json_bytes(obj) -> bytes:
    """Compact JSON of ``obj`` (metadata values, one-off messages).

    orjson: floats in the shortest text that reads back bit for bit (``1e-5``, ``1e16``:
    not Python's ``repr`` spelling, the same value; tests/test_mcap_log.py checks the round
    trip for every kind of double), NaN and Infinity as ``null`` (the log's contract), numpy
    arrays and scalars as lists and numbers, dict keys that are not strings as strings;
    anything else it refuses (an int beyond 64 bits) goes through the standard library.
    """
    try:
        return orjson.dumps(obj, default=_plain, option=_ORJSON)
    except TypeError:  # orjson.JSONEncodeError is a TypeError
        return _ENCODE(L.jsonable(obj)).encode()


def json_text(obj) -> str:
    """`json_bytes` as text."""
    return json_bytes(obj).decode()
