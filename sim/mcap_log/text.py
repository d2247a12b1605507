"""Numbers to JSON text in bulk: one %-template per message, floats in orjson's shortest text (read back bit for bit)."""

from __future__ import annotations

import json

import numpy as np
import orjson
from eqcheck.analysis import drift_log as L

_NUMPY = orjson.OPT_SERIALIZE_NUMPY


# --------------------------------------------------------------------------------------
# fast JSON: one % template per message, columns formatted by orjson in one pass (round-trips exactly)
# --------------------------------------------------------------------------------------
def _q(s: str) -> str:
    """A JSON string literal, ASCII only (so never a raw newline)."""
    return json.dumps(s, ensure_ascii=True)


def float_texts(x) -> list[str]:
    """The JSON text of every double of ``x`` (any shape, read in C order), in one orjson pass.

    The shortest text that reads back as the same double (``0.00001``, ``1e16``,
    ``-0.0``: orjson's spelling, the same values Python's ``repr`` spells ``1e-05``,
    ``1e+16``); NaN and Infinity as ``null`` (the log's contract). JSON text of
    numbers holds no comma, so the array's text splits into its values.
    """
    x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1)
    if not x.size:
        return []
    return orjson.dumps(x, option=_NUMPY)[1:-1].decode().split(",")


def lit(x: float) -> str:
    """`float_texts` of one number."""
    return orjson.dumps(float(x)).decode()


def texts_batch(V: np.ndarray) -> list:
    """JSON texts of the columns of each matrix of ``V`` (R x n x k): `float_texts` (exact), non-finite as null.

    Per matrix and column: one literal when the column is constant bit for bit
    (it goes into the template), else a list of n texts. Every value of the stack
    is formatted in one orjson pass (column-major per matrix, then sliced).
    """
    V = np.ascontiguousarray(V, dtype=float)
    R, n, k = V.shape
    if n == 0:
        return [["null"] * k for _ in range(R)]
    bits = V.view(np.int64)
    const = (bits == bits[:, :1]).all(axis=1).tolist()
    texts = float_texts(V.transpose(0, 2, 1))  # matrix r, column j: texts[(r k + j) n : (r k + j + 1) n]
    out = []
    a = 0
    for r in range(R):
        row = []
        for c in const[r]:
            row.append(texts[a] if c else texts[a:a + n])
            a += n
        out.append(row)
    return out


def int_texts(*cols: np.ndarray) -> list:
    """As `texts_batch` for integer columns (each (n,), n >= 1): a literal when constant, else n texts."""
    out = []
    for c in cols:
        v = c.tolist()
        out.append(str(v[0]) if v[0] == v[-1] and (len(v) < 3 or np.all(c == v[0])) else list(map(str, v)))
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


def json_texts(d: dict) -> dict[str, str]:
    """{key: `json_text` of its value} (MCAP metadata: every value a JSON string), orjson called directly."""
    dumps = orjson.dumps
    try:
        return {k: dumps(v, default=_plain, option=_ORJSON).decode() for k, v in d.items()}
    except TypeError:  # a value orjson refuses: each value through `json_text` and its fallback
        return {k: json_text(v) for k, v in d.items()}
