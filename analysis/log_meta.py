"""What a drift log's metadata and messages must be, checked before anything is built from them.

A log can pass every CRC and still say nonsense: an ``M`` of the wrong shape, a
string where a number belongs, a joint list that disagrees with ``q0``, a step
beyond the run. `analysis.drift_log.load_log` takes nothing from a log without
passing it through here; every violation is an `InputError` naming the log file,
the record and field, and the value. What passes is safe for every analysis built
on it (`stability`, `residual_torque`, `summarize`, the plots): consistent sizes
(nq from ``joints``), finite numbers where the analyses need them, a positive
definite ``M``, a linear model whose one-step matrices are finite.

Numbers that the writer stores as JSON ``null`` (a non-finite value: a diverged
drift, an infinite resolution) are allowed exactly where the writer can write them.
"""

from __future__ import annotations

import math

import numpy as np

from eqcheck.models.errors import InputError, fmt
from eqcheck.models.scenario import MAX_STEPS, MIN_TIMESTEP

__all__ = ["JOINT_TYPES", "Violation", "check_run_meta", "check_case_meta", "check_message", "bad_input"]

JOINT_TYPES = ("revolute", "prismatic")
RUN_LABELS = ("analytic", "claimed")


class Violation(Exception):
    """One violation: (field path, message); `bad_input` adds the file and the record."""

    def __init__(self, field: str, message: str):
        super().__init__(field, message)
        self.field, self.message = field, message


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_ABSENT = object()


def _value(meta: dict, key: str, *, required: bool, null: bool):
    """``meta[key]``, or `_ABSENT` when it may be left out (missing and not required, or null and allowed)."""
    if key not in meta:
        if required:
            raise Violation(key, "missing")
        return _ABSENT
    v = meta[key]
    return _ABSENT if v is None and null else v


def _number(meta: dict, key: str, *, null=False, positive=False, nonnegative=False, required=True):
    v = _value(meta, key, required=required, null=null)
    if v is _ABSENT:
        return None
    if not _is_number(v):
        raise Violation(key, f"must be a number, got {fmt(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise Violation(key, f"must be finite, got {fmt(v)}") from None
    if not math.isfinite(x):
        raise Violation(key, f"must be finite, got {fmt(v)}")
    if positive and not x > 0:
        raise Violation(key, f"must be positive, got {fmt(v)}")
    if nonnegative and not x >= 0:
        raise Violation(key, f"must not be negative, got {fmt(v)}")
    return x


def _integer(meta: dict, key: str, *, least: int = 0, required=True, null=False):
    v = _value(meta, key, required=required, null=null)
    if v is _ABSENT:
        return None
    if not isinstance(v, int) or isinstance(v, bool) or v < least:
        raise Violation(key, f"must be an integer >= {least}, got {fmt(v)}")
    return v


def _string(meta: dict, key: str, *, null=True, required=False):
    v = _value(meta, key, required=required, null=null)
    if v is _ABSENT:
        return None
    if not isinstance(v, str):
        raise Violation(key, f"must be a string, got {fmt(v)}")
    return v


def _strings(meta: dict, key: str, *, n: int | None = None, required=True) -> list[str] | None:
    v = meta.get(key)
    if v is None and not required and key not in meta:
        return None
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise Violation(key, f"must be a list of strings, got {fmt(v)}")
    if n is not None and len(v) != n:
        raise Violation(key, f"must have {n} entries (one per joint), got {len(v)}: {fmt(v)}")
    return v


def _vector(meta: dict, key: str, n: int, *, null_entries=False, null=False, required=True, empty=False):
    """A list of ``n`` numbers (``null`` entries allowed when the writer may write them), as a float array."""
    v = _value(meta, key, required=required, null=null)
    if v is _ABSENT:
        return None
    if empty and v == []:
        return np.zeros(0)
    if not isinstance(v, list) or len(v) != n:
        raise Violation(key, f"must be a list of {n} numbers (one per joint), got {fmt(v)}")
    out = np.empty(n)
    for i, x in enumerate(v):
        if x is None and null_entries:
            out[i] = np.nan
            continue
        if not _is_number(x):
            raise Violation(f"{key}[{i}]", f"must be a number, got {fmt(x)}")
        try:
            out[i] = float(x)
        except OverflowError:
            raise Violation(f"{key}[{i}]", f"must be finite, got {fmt(x)}") from None
        if not null_entries and not math.isfinite(out[i]):
            raise Violation(f"{key}[{i}]", f"must be finite, got {fmt(x)}")
    return out


def _matrix(meta: dict, key: str, n: int, *, required=True) -> np.ndarray | None:
    if key not in meta or (meta[key] is None and not required):
        if required:
            raise Violation(key, "missing")
        return None
    v = meta[key]
    if not isinstance(v, list) or len(v) != n or not all(isinstance(r, list) and len(r) == n for r in v):
        raise Violation(key, f"must be a {n} x {n} matrix (nq = {n} joints), got {fmt(v)}")
    out = np.empty((n, n))
    for i, row in enumerate(v):
        for j, x in enumerate(row):
            if not _is_number(x):
                raise Violation(f"{key}[{i}][{j}]", f"must be a number, got {fmt(x)}")
            try:
                out[i, j] = float(x)
            except OverflowError:
                out[i, j] = np.inf
            if not math.isfinite(out[i, j]):
                raise Violation(f"{key}[{i}][{j}]", f"must be finite, got {fmt(x)}")
    return out


def _verdict(v, n: int, key: str) -> None:
    """A stored verdict: the fields the readers use, of the right types (None: no verdict)."""
    if v is None:
        return
    if not isinstance(v, dict):
        raise Violation(key, f"must be a table or null, got {fmt(v)}")
    try:
        if "passed" in v and v["passed"] is not None and not isinstance(v["passed"], bool):
            raise Violation("passed", f"must be true, false or null, got {fmt(v['passed'])}")
        for k in ("max_drift", "max_drift_full"):
            _number(v, k, null=True, nonnegative=True, required=False)
        _number(v, "horizon", null=True, nonnegative=True, required=False)
        _string(v, "method")
        if "reasons" in v:
            _strings(v, "reasons")
        for k in ("resolution", "final_drift", "implied_error", "residual", "residual_floor"):
            if k in v:
                _vector(v, k, n, null_entries=True, empty=True)
        if "verdict" in v:  # issue 12: pass | fail | undecided, and passed exactly for pass
            if v["verdict"] not in ("pass", "fail", "undecided"):
                raise Violation("verdict", f"must be 'pass', 'fail' or 'undecided', got {fmt(v['verdict'])}")
            if "passed" in v and v["passed"] is not None and v["passed"] != (v["verdict"] == "pass"):
                raise Violation("passed", f"must be {v['verdict'] == 'pass'} for verdict {v['verdict']!r}, "
                                f"got {fmt(v['passed'])}")
        _number(v, "resolution_worst", null=True, nonnegative=True, required=False)
    except Violation as e:
        raise Violation(f"{key}.{e.field}", e.message) from None


def check_run_meta(meta) -> dict:
    """The ``eqcheck.run`` record (decoded JSON): the fields `inspect` shows, of the right types.

    Raises `Violation` (the caller names the file and the record).
    """
    if not isinstance(meta, dict):
        raise Violation("", f"must be a table, got {fmt(meta)}")
    for k in ("scenario_file", "scenario_sha256", "mujoco_version", "mcap_version", "eqcheck_version",
              "created_utc", "time_epoch"):
        _string(meta, k)
    _decimate(meta, "decimate")
    _integer(meta, "auto_frames", least=1, required=False, null=True)
    if "cases" in meta:
        _strings(meta, "cases")
    return meta


def _decimate(meta: dict, key: str) -> None:
    v = meta.get(key)
    if v is None or v == "auto" or (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
        return
    raise Violation(key, f"must be 'auto' or an integer >= 1, got {fmt(v)}")


def check_case_meta(meta) -> dict:
    """One ``eqcheck.case`` record (decoded JSON), checked for what every reader takes from it.

    Raises `Violation`.
    """
    if not isinstance(meta, dict):
        raise Violation("", f"must be a table, got {fmt(meta)}")
    name = _string(meta, "name", null=False, required=True)
    if not name:
        raise Violation("name", "must be a non-empty string")
    joints = _strings(meta, "joints")
    n = len(joints)
    if n == 0:
        raise Violation("joints", "is empty: a case without joints has nothing to check")
    if len(set(joints)) != n:
        raise Violation("joints", f"names a joint twice: {fmt(joints)}")
    types = _strings(meta, "joint_types", n=n)
    bad = [t for t in types if t not in JOINT_TYPES]
    if bad:
        raise Violation("joint_types", f"unknown joint type {fmt(bad[0])}; expected one of {list(JOINT_TYPES)}")
    for k in ("description", "model_file", "model_sha256", "scenario_file", "scenario_sha256", "integrator",
              "topic_prefix", "mujoco_version"):
        _string(meta, k)
    _vector(meta, "q0", n)
    _vector(meta, "tau_eq", n)
    for k in ("tau_recursive", "tau_mujoco"):
        _vector(meta, k, n, null_entries=True, required=False)
    scale = _vector(meta, "tau_scale", n)
    if np.any(scale < 0):
        raise Violation("tau_scale", f"must not be negative, got {fmt(meta['tau_scale'])}")
    _vector(meta, "tau_claimed", n, null=True, required=False)
    h = _number(meta, "timestep", positive=True)
    duration = _number(meta, "duration", positive=True)
    _number(meta, "tolerance", positive=True)
    if "tau_floor" in meta:  # issue 12: the round-off floor the verdict allowed, and the tolerance's linear size
        floor = _vector(meta, "tau_floor", n)
        if np.any(floor < 0):
            raise Violation("tau_floor", f"must not be negative, got {fmt(meta['tau_floor'])}")
    _number(meta, "linear_size", positive=True, required=False)
    if h < MIN_TIMESTEP or not duration / h <= MAX_STEPS:
        raise Violation("duration", f"{fmt(meta['duration'])} s at timestep {fmt(meta['timestep'])} s is not a check "
                               f"(at most {MAX_STEPS:,} steps of at least {MIN_TIMESTEP:g} s)")
    M = _matrix(meta, "M", n)
    K = _matrix(meta, "K", n)
    Ks = _matrix(meta, "K_simulated", n, required=False)
    if np.max(np.abs(M - M.T)) > 1e-9 * np.max(np.abs(M)):
        raise Violation("M", f"is not symmetric: {fmt(meta['M'])}")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise Violation("M", f"is not positive definite (a joint-space inertia must be): {fmt(meta['M'])}") from None
    for key, k in (("K", K), ("K_simulated", Ks)):
        if k is None:
            continue
        with np.errstate(all="ignore"):
            a = np.linalg.solve(M, k)
            one_step = h * h * np.max(np.abs(a)) if a.size else 0.0
        if not np.all(np.isfinite(a)) or not math.isfinite(one_step):
            raise Violation(key, f"with M and the timestep gives a non-finite linear model M^-1 K: {fmt(meta[key])}")
    _verdict(meta.get("verdict"), n, "verdict")
    st = meta.get("stability")
    if st is not None:
        if not isinstance(st, dict):
            raise Violation("stability", f"must be a table, got {fmt(st)}")
        try:
            _string(st, "kind")
            _string(st, "K")
            _number(st, "growth_rate", null=True, required=False)
        except Violation as e:
            raise Violation(f"stability.{e.field}", e.message) from None
    _decimate(meta, "decimate")
    runs = meta.get("runs")
    if runs is None:
        runs = {}
    if not isinstance(runs, dict):
        raise Violation("runs", f"must be a table, got {fmt(runs)}")
    for label, r in runs.items():
        if label not in RUN_LABELS:
            raise Violation("runs", f"unknown run {fmt(label)}; runs are {list(RUN_LABELS)}")
        try:
            _check_run(r, n, duration, h)
        except Violation as e:
            raise Violation(f"runs.{label}.{e.field}" if e.field else f"runs.{label}", e.message) from None
    return meta


def _check_run(r, n: int, duration: float, h: float) -> None:
    if not isinstance(r, dict):
        raise Violation("", f"must be a table, got {fmt(r)}")
    topics = r.get("topics")
    if topics is None:
        topics = {}
    if not isinstance(topics, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in topics.items()):
        raise Violation("topics", f"must be a table of topic names, got {fmt(topics)}")
    _vector(r, "tau", n, required=False)
    _verdict(r.get("verdict"), n, "verdict")
    nt = _integer(r, "nt", least=1, required=False)
    most = max(1, int(round(duration / h))) + 1
    if nt is not None and nt > most:
        raise Violation("nt", f"{nt} states are more than the case's duration / timestep + 1 = {most}")
    _integer(r, "steps_logged", least=0, required=False)
    _integer(r, "decimate", least=1, required=False)
    for k in ("max_drift_per_joint", "max_drift_per_joint_full"):
        _vector(r, k, n, null_entries=True, required=False, empty=True)


def check_message(raw: bytes, n: int, fields: tuple[str, ...]):
    """A joint_states or drift message: (dict, per joint the ``fields`` as floats, NaN for null).

    ``joints`` must be a list of ``n`` tables. Raises `Violation` (field: the message part).
    """
    import json

    try:
        msg = json.loads(raw)
    except RecursionError:
        raise Violation("", "nested too deeply") from None
    except (ValueError, TypeError) as e:
        raise Violation("", f"not valid JSON ({e})") from None
    if not isinstance(msg, dict):
        raise Violation("", f"must be a JSON object, got {fmt(msg)}")
    joints = msg.get("joints")
    if not isinstance(joints, list) or len(joints) != n or not all(isinstance(j, dict) for j in joints):
        raise Violation("joints", f"must be a list of {n} tables (one per joint), got {fmt(joints)}")
    out = np.empty((len(fields), n))
    for i, j in enumerate(joints):
        for f, key in enumerate(fields):
            v = j.get(key)
            if v is None:
                out[f, i] = np.nan
            elif _is_number(v):
                try:
                    out[f, i] = float(v)
                except OverflowError:
                    raise Violation(f"joints[{i}].{key}", f"must be finite, got {fmt(v)}") from None
            else:
                raise Violation(f"joints[{i}].{key}", f"must be a number or null, got {fmt(v)}")
    return msg, out


def bad_input(path, record: str, e: Violation) -> InputError:
    """The `InputError` of a violation found in ``record`` of the log at ``path``."""
    return InputError(str(path), f"{record}.{e.field}" if e.field else record, e.message)
