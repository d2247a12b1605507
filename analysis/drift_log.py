"""Drift logs (MCAP) read back without MuJoCo: the layout, the arrays and the metadata.

A log is written by `sim.mcap_log.write_log`: one MCAP file per scenario run,
every case in it. This module owns the *layout* (topic names, schema names, the
time epoch, the metadata keys) that the writer follows, and reads a log into
numpy arrays for notebooks and for ``eqcheck inspect`` / ``eqcheck plot``
(validated by `analysis.log_meta`); the linear analyses of what it read are in
`analysis.drift_analysis`, and importable from here too::

    from eqcheck.analysis.drift_log import load_log, residual_torque, stability
    log = load_log("logs/seed_report-20250101T120000.000000Z.mcap")
    case = log["ex1-p5"]
    case.time, case.q, case.drift              # analytic run, (nt,), (nt x nq)
    case.M, case.K_simulated                   # joint inertia, d tau / dq at q0 of the loads as simulated
    stability(case.M, case.K_simulated).kind   # 'stable' | 'marginal' | 'unstable' (as the simulator judges)
    residual_torque(case, "claimed").tau       # torque error that explains the drift

Time: message times are *simulated* time in integer nanoseconds, t = 0 of the
simulation == 0 ns (displayed as the Unix epoch 1970-01-01T00:00:00Z); the
same value is in ``log_time``, ``publish_time`` and the messages' ``timestamp``.
The exact float time (s) is also in each drift message (``time``).

JSON has no NaN or Infinity: a non-finite number (a diverged run) is written as
``null`` and read back as NaN; in joint_states (Foxglove's JointState: optional
numbers, never null) it is left out, and read back as NaN too.

Nothing here imports MuJoCo or `sim`: it is numpy and the ``mcap`` reader.
"""

from __future__ import annotations

import io
import json
import math
import re
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eqcheck.analysis.log_meta import Violation, bad_input, check_case_meta, check_message, check_run_meta
from eqcheck.models.errors import InputError, fmt

_ANALYSIS = ("StabilityResult", "stability", "discrete_response_at", "ResidualEstimate", "residual_torque",
             "roundoff_drift", "summarize_case", "residual_from_log", "RECOMPUTE_LIMIT",
             "recompute_verdict_figures", "summarize")  # in eqcheck.analysis.drift_analysis (`__getattr__`)
__all__ = ["FORMAT", "RUN_METADATA", "CASE_METADATA", "TIME_EPOCH", "WORLD_FRAME", "RUNS", "JOINT_STATES", "DRIFT",
           "WRENCHES", "TRANSFORMS", "SCENE", "PER_STEP", "ONCE", "TOPICS", "SCHEMA_NAMES", "MAGIC", "EPS",
           "ROUNDOFF", "topic_prefix", "run_prefix", "topic", "frame_id", "RunLog", "CaseLog", "Log", "as_floats",
           "load_log", "jsonable", "discrete_response", *_ANALYSIS]

# --------------------------------------------------------------------------------------
# layout shared with the writer (sim/mcap_log.py)
# --------------------------------------------------------------------------------------
FORMAT = "eqcheck.log/1"
RUN_METADATA = "eqcheck.run"
CASE_METADATA = "eqcheck.case"
TIME_EPOCH = ("simulated time: t = 0 of the simulation is 0 ns, i.e. the Unix epoch 1970-01-01T00:00:00Z; "
              "integer nanoseconds in log_time, publish_time and timestamp")
WORLD_FRAME = "world"
RUNS = ("analytic", "claimed")

# per-step topics (one message per logged step), the transforms (logged steps at most 10 ms apart, and the
# last) and the once-only topics (one message at t = 0: the scene, and the loads, which are constant)
JOINT_STATES, DRIFT, WRENCHES, TRANSFORMS, SCENE = "joint_states", "drift", "wrenches", "tf", "scene"
PER_STEP = (JOINT_STATES, DRIFT)
ONCE = (SCENE, WRENCHES)
TOPICS = PER_STEP + (TRANSFORMS,) + ONCE
SCHEMA_NAMES = {
    JOINT_STATES: "foxglove.JointStates",
    TRANSFORMS: "foxglove.FrameTransforms",
    SCENE: "foxglove.SceneUpdate",
    DRIFT: "eqcheck.Drift",
    WRENCHES: "eqcheck.Wrenches",
}

_SAFE = re.compile(r"[^A-Za-z0-9_.\-]")
MAGIC = b"\x89MCAP0\r\n"
_FOOTER = struct.Struct("<BQQQI")  # opcode, record length, summary_start, summary_offset_start, summary_crc
FOOTER_OPCODE, DATA_END_OPCODE = 0x02, 0x0F
EPS = float(np.finfo(float).eps)
ROUNDOFF = 100.0  # a torque computed independently of the simulator differs by ~ this x eps x torque scale


def topic_prefix(name: str, taken: set[str] | None = None) -> str:
    """A topic/frame-safe version of a case name (letters, digits, _ . -), unique within ``taken``."""
    base = _SAFE.sub("_", name) or "case"
    out, k = base, 1
    while taken is not None and out in taken:
        k += 1
        out = f"{base}_{k}"
    if taken is not None:
        taken.add(out)
    return out


def run_prefix(prefix: str, run: str) -> str:
    """``<case>`` for the analytic run, ``<case>/claimed`` for the claimed one (topics and frames)."""
    return prefix if run == "analytic" else f"{prefix}/{run}"


def topic(prefix: str, run: str, kind: str) -> str:
    return f"/{run_prefix(prefix, run)}/{kind}"


def frame_id(prefix: str, run: str, body: str) -> str:
    return f"{run_prefix(prefix, run)}/{body}"


# --------------------------------------------------------------------------------------
# what a log holds
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RunLog:
    """One simulated trajectory as logged (only the logged steps).

    ``step`` (n,) int: the simulation step of every logged sample (0 and the last
    always among them); ``time`` (n,) s; ``q``, ``qdot``, ``effort``, ``drift``
    (n x nq) in rad|m, rad/s|m/s, N m|N, rad|m; ``max_abs`` (n x nq): running
    maximum of |drift| over *every* simulated step up to that sample (not only
    the logged ones). ``meta``: what the writer knew about the run (tau, verdict).
    """

    label: str
    step: np.ndarray
    time: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    effort: np.ndarray
    drift: np.ndarray
    max_abs: np.ndarray
    meta: dict

    @property
    def tau(self) -> np.ndarray:
        return np.asarray(self.meta.get("tau", []), float)

    @property
    def verdict(self) -> dict:
        return self.meta.get("verdict") or {}

    @property
    def passed(self) -> bool | None:
        return self.verdict.get("passed")


@dataclass(frozen=True, eq=False)
class CaseLog:
    """One case of the log: its metadata (decoded JSON) and its runs ('analytic', maybe 'claimed')."""

    name: str
    meta: dict
    runs: dict

    # -- metadata, typed ---------------------------------------------------------------
    @property
    def joints(self) -> list[str]:
        return list(self.meta["joints"])

    @property
    def joint_types(self) -> list[str]:
        return list(self.meta["joint_types"])

    @property
    def nq(self) -> int:
        return len(self.meta["joints"])

    @property
    def q0(self) -> np.ndarray:
        return np.asarray(self.meta["q0"], float)

    @property
    def M(self) -> np.ndarray:
        return np.asarray(self.meta["M"], float).reshape(self.nq, self.nq)

    @property
    def K(self) -> np.ndarray:
        return np.asarray(self.meta["K"], float).reshape(self.nq, self.nq)

    @property
    def K_simulated(self) -> np.ndarray:
        """d tau / dq of the loads as MuJoCo applies them (constant xfrc_applied); K if not stored.

        It differs from ``K`` when a force acts off a body's centre of mass: the
        simulator holds the force at the centre of mass and a fixed couple, while
        ``K`` differentiates the force at its body point. The drift follows this one.
        """
        k = self.meta.get("K_simulated")
        return self.K if k is None else np.asarray(k, float).reshape(self.nq, self.nq)

    @property
    def tau_eq(self) -> np.ndarray:
        return np.asarray(self.meta["tau_eq"], float)

    @property
    def tau_claimed(self) -> np.ndarray | None:
        c = self.meta.get("tau_claimed")
        return None if c is None else np.asarray(c, float)

    @property
    def tau_scale(self) -> np.ndarray:
        return np.asarray(self.meta["tau_scale"], float)

    @property
    def tau_floor(self) -> np.ndarray:
        """Per joint, the round-off torque error the verdict allowed (N m | N); older logs: 100 eps x scale."""
        f = self.meta.get("tau_floor")
        return np.asarray(f, float) if f else ROUNDOFF * EPS * np.maximum(self.tau_scale, 1e-300)

    @property
    def tolerance(self) -> float:
        return float(self.meta["tolerance"])

    @property
    def timestep(self) -> float:
        return float(self.meta["timestep"])

    @property
    def duration(self) -> float:
        return float(self.meta["duration"])

    @property
    def integrator(self) -> str:
        return str(self.meta.get("integrator", "Euler"))

    @property
    def verdict(self) -> dict:
        return self.meta.get("verdict") or {}

    @property
    def horizon(self) -> float | None:
        return self.verdict.get("horizon")

    @property
    def resolution(self) -> np.ndarray:
        return as_floats(self.verdict.get("resolution", []))

    @property
    def passed(self) -> bool | None:
        return self.verdict.get("passed")

    # -- the analytic run's arrays, for notebooks ----------------------------------------
    @property
    def analytic(self) -> RunLog | None:
        return self.runs.get("analytic")

    @property
    def claimed(self) -> RunLog | None:
        return self.runs.get("claimed")

    def _a(self, name: str) -> np.ndarray:
        if self.analytic is None:
            raise KeyError(f"case {self.name!r}: the log holds no analytic run")
        return getattr(self.analytic, name)

    time = property(lambda self: self._a("time"))
    q = property(lambda self: self._a("q"))
    qdot = property(lambda self: self._a("qdot"))
    effort = property(lambda self: self._a("effort"))
    drift = property(lambda self: self._a("drift"))


@dataclass(frozen=True, eq=False)
class Log:
    """A whole log: run metadata, cases by name, and what was not intact (``problems``)."""

    path: Path
    meta: dict
    cases: dict
    channel_counts: dict  # topic -> messages read
    complete: bool = True
    problems: tuple[str, ...] = ()
    attachments: tuple[str, ...] = ()

    def __getitem__(self, name: str) -> CaseLog:
        try:
            return self.cases[name]
        except KeyError:
            raise KeyError(f"no case {name!r} in {self.path}; cases: {list(self.cases)}") from None

    def __iter__(self):
        return iter(self.cases.values())

    def __len__(self) -> int:
        return len(self.cases)


def as_floats(values) -> np.ndarray:
    """A list of numbers and nulls (None) as floats, NaN for null."""
    return np.array([np.nan if v is None else v for v in values], dtype=float)


# --------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------
def _bad(path, field_, message) -> InputError:
    return InputError(str(path), field_, message)


def _check_envelope(path: Path, data: bytes) -> list[str]:
    """Magic at both ends, footer, summary CRC and data-section CRC. Returns the problems found."""
    problems = []
    if len(data) < len(MAGIC) or data[: len(MAGIC)] != MAGIC:
        raise _bad(path, "", "not an MCAP file (no MCAP magic at the start)")
    tail = len(MAGIC) + _FOOTER.size
    if len(data) < len(MAGIC) + tail or data[-len(MAGIC):] != MAGIC:
        return [f"truncated: the file ends at byte {len(data)} without the MCAP footer and closing magic "
                "(it was not completely written)"]
    opcode, length, summary_start, summary_offset_start, summary_crc = _FOOTER.unpack(data[-tail:-len(MAGIC)])
    if opcode != FOOTER_OPCODE or length != 20:
        return ["corrupt: the MCAP footer record is damaged"]
    footer_start = len(data) - tail
    if summary_start == 0:
        problems.append("no summary section (statistics and indexes missing)")
    elif not len(MAGIC) < summary_start <= footer_start:
        return [f"corrupt: footer points to summary at byte {summary_start} outside the file"]
    elif summary_crc != 0:
        crc = zlib.crc32(data[summary_start:footer_start])
        crc = zlib.crc32(data[footer_start:footer_start + 1 + 8 + 16], crc)
        if crc != summary_crc:
            problems.append(f"corrupt: summary CRC mismatch (stored {summary_crc:#010x}, computed {crc:#010x})")
    if summary_start:
        de = summary_start - 13  # DataEnd record: opcode, length (8), crc (4)
        if de > len(MAGIC) and data[de] == DATA_END_OPCODE:
            (stored,) = struct.unpack("<I", data[de + 9:de + 13])
            if stored != 0:
                crc = zlib.crc32(data[:de])
                if crc != stored:
                    problems.append(f"corrupt: data section CRC mismatch (stored {stored:#010x}, computed {crc:#010x})")
        else:
            problems.append("corrupt: no DataEnd record before the summary")
    return problems


def _records(data: bytes, problems: list[str]):
    """Every record of the file in order (chunk contents expanded, chunk CRCs checked); stops at damage."""
    from mcap.stream_reader import StreamReader

    reader = StreamReader(io.BytesIO(data), skip_magic=False, validate_crcs=True,
                          record_size_limit=max(len(data), 1 << 20))
    it = reader.records
    n = 0
    while True:
        try:
            rec = next(it)
        except StopIteration:
            return
        except Exception as e:  # damaged bytes: mcap, struct, zstd/lz4 (their own types), unicode errors
            kind = type(e).__name__
            text = " ".join(str(e).split()) or kind
            if kind == "EndOfFile":
                text = "unexpected end of file"
            problems.append(f"unreadable after record {n}: {text} ({kind})")
            return
        n += 1
        yield rec


def load_log(path, *, partial: bool = False) -> Log:
    """Read an eqcheck MCAP log into numpy arrays and its metadata.

    Every check the format allows is made: MCAP magic at both ends, footer,
    summary and data-section CRCs, every chunk's CRC, a summary with statistics
    and chunk indexes, and per channel the number of messages equal to the
    statistics and to the steps the writer says it logged. A log that fails any
    of them raises `InputError` (one line: file, what is wrong) unless
    ``partial`` is true; then what is intact is read and ``problems`` says what
    was not (``complete`` is False).
    """
    from mcap.records import Attachment, Channel, ChunkIndex, Message, Metadata, Schema, Statistics

    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise _bad(path, "", f"cannot read the log: {e.strerror or e}") from None
    problems = _check_envelope(path, data)
    if problems and not partial:
        raise _bad(path, "", problems[0] + ("" if len(problems) == 1 else f" (and {len(problems) - 1} more)"))

    channels: dict[int, Channel] = {}
    metas: list[Metadata] = []
    attachments: list[str] = []
    stats = None
    chunk_indexes = 0
    by_topic: dict[str, list] = {}
    wanted_kinds = (JOINT_STATES, DRIFT)
    for rec in _records(data, problems):
        if isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None:
                problems.append(f"message on unknown channel {rec.channel_id}")
                continue
            lst = by_topic.setdefault(ch.topic, [])
            lst.append((rec.sequence, rec.log_time, rec.data) if ch.topic.rsplit("/", 1)[-1] in wanted_kinds
                       else (rec.sequence, rec.log_time, None))
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
            by_topic.setdefault(rec.topic, [])
        elif isinstance(rec, Metadata):
            metas.append(rec)
        elif isinstance(rec, Statistics):
            stats = rec
        elif isinstance(rec, ChunkIndex):
            chunk_indexes += 1
        elif isinstance(rec, Attachment):
            attachments.append(rec.name)
        elif isinstance(rec, Schema):
            pass
    if stats is None:
        problems.append("no statistics record (summary missing)")
    else:
        if stats.chunk_count and chunk_indexes != stats.chunk_count:
            problems.append(f"{chunk_indexes} chunk indexes for {stats.chunk_count} chunks")
        for cid, n in stats.channel_message_counts.items():
            ch = channels.get(cid)
            got = len(by_topic.get(ch.topic, [])) if ch else 0
            if got != n:
                problems.append(f"topic {ch.topic if ch else cid}: {got} messages read, statistics say {n}")
    if problems and not partial:
        raise _bad(path, "", problems[0] + ("" if len(problems) == 1 else f" (and {len(problems) - 1} more)"))

    run_meta, case_metas = None, []
    for m in metas:
        try:
            decoded = {k: json.loads(v) for k, v in m.metadata.items()}
        except RecursionError:
            raise _bad(path, f"metadata {m.name}", "a value is nested too deeply") from None
        except (ValueError, TypeError) as e:
            raise _bad(path, f"metadata {m.name}", f"a value is not valid JSON: {e}") from None
        if m.name == RUN_METADATA:
            run_meta = decoded
        elif m.name == CASE_METADATA:
            case_metas.append(decoded)
    if run_meta is None:
        raise _bad(path, "metadata", f"not an eqcheck log: no {RUN_METADATA!r} metadata record"
                   + (f" ({problems[0]})" if problems else ""))
    if run_meta.get("format") != FORMAT:
        raise _bad(path, "metadata.format", f"unsupported log format {fmt(run_meta.get('format'))} (expected {FORMAT!r})")
    try:
        check_run_meta(run_meta)
    except Violation as e:
        raise bad_input(path, f"metadata {RUN_METADATA}", e) from None

    def damaged(err: InputError) -> None:  # strict: the first problem is the error; partial: noted, skipped
        if not partial:
            raise err
        problems.append(str(err).removeprefix(f"{path}: "))

    cases = {}
    for i, cm in enumerate(case_metas):
        record = f"metadata {CASE_METADATA}[{i}]"
        try:
            check_case_meta(cm)
        except Violation as e:
            damaged(bad_input(path, record + (f" (case {cm['name']!r})" if isinstance(cm.get("name"), str) else ""),
                              e))
            continue
        if cm["name"] in cases:
            damaged(_bad(path, f"{record}.name", f"case {cm['name']!r} is in the log twice"))
            continue
        runs = {}
        for label, rmeta in (cm.get("runs") or {}).items():
            where = f"case {cm['name']!r}, run {label}"
            try:
                run = _read_run(label, rmeta, by_topic, cm)
            except Violation as e:
                damaged(InputError(str(path), where + (f", {e.field}" if e.field else ""), e.message))
                continue
            expected = rmeta.get("steps_logged")
            if run is None:
                damaged(_bad(path, where, "no logged step is intact"))
                continue
            if expected is not None and len(run.step) != expected:
                damaged(_bad(path, where, f"{len(run.step)} of {expected} logged steps present"))
            runs[label] = run
        cases[cm["name"]] = CaseLog(cm["name"], cm, runs)
    counts = {t: len(v) for t, v in by_topic.items()}
    return Log(path, run_meta, cases, counts, complete=not problems, problems=tuple(problems),
               attachments=tuple(attachments))


def _read_run(label: str, rmeta: dict, by_topic: dict, cm: dict) -> RunLog | None:
    """The logged steps of one run (those present on both per-step topics), every message checked.

    Raises `Violation` for a message that does not decode to ``nq`` joints of numbers, a step
    logged twice, or a step beyond the run's ``nt`` states.
    """
    topics = rmeta.get("topics") or {}
    nq = len(cm["joints"])
    nt = rmeta.get("nt")
    streams = []
    for kind in (JOINT_STATES, DRIFT):
        recs = sorted(by_topic.get(topics.get(kind, ""), []), key=lambda r: r[0])
        steps = [r[0] for r in recs]
        dup = next((a for a, b in zip(steps, steps[1:]) if a == b), None)
        if dup is not None:
            raise Violation(kind, f"step {dup} is logged twice")
        if recs and nt is not None and steps[-1] >= nt:
            raise Violation(kind, f"step {steps[-1]} is beyond the run's {nt} states")
        streams.append(recs)
    js, dr = streams
    # keep the steps present on both topics (a partial log may have lost the tail of one)
    common = sorted({r[0] for r in js} & {r[0] for r in dr})
    keep = set(common)
    js = [r for r in js if r[0] in keep]
    dr = [r for r in dr if r[0] in keep]
    n = len(common)
    if n == 0:
        return None
    q = np.empty((n, nq))
    qd = np.empty((n, nq))
    ef = np.empty((n, nq))
    d = np.empty((n, nq))
    mx = np.empty((n, nq))
    time = np.empty(n)
    for k, (seq, _, raw) in enumerate(js):
        try:
            _, (q[k], qd[k], ef[k]) = check_message(raw, nq, ("position", "velocity", "effort"))
        except Violation as e:
            raise Violation(f"{JOINT_STATES} step {seq}" + (f" {e.field}" if e.field else ""), e.message) from None
    for k, (seq, t_ns, raw) in enumerate(dr):
        try:
            msg, (d[k], mx[k]) = check_message(raw, nq, ("drift", "max_abs"))
        except Violation as e:
            raise Violation(f"{DRIFT} step {seq}" + (f" {e.field}" if e.field else ""), e.message) from None
        t = msg.get("time")
        if t is not None and not (isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t)):
            raise Violation(f"{DRIFT} step {seq} time", f"must be a finite number, got {fmt(t)}")
        time[k] = t_ns * 1e-9 if t is None else float(t)
    return RunLog(label, np.asarray(common, dtype=np.int64), time, q, qd, ef, d, mx, rmeta)


# --------------------------------------------------------------------------------------
# the log's JSON convention
# --------------------------------------------------------------------------------------
def jsonable(x):
    """JSON-safe: numpy to lists, non-finite floats to None."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


# --------------------------------------------------------------------------------------
# the analyses, in eqcheck.analysis.drift_analysis (importable from here as before the split)
# --------------------------------------------------------------------------------------
def __getattr__(name: str):
    """The analysis names, from `eqcheck.analysis.drift_analysis` (and ``discrete_response``, the one
    implementation, from `eqcheck.analysis.linear`) on first use: drift_analysis imports this module, so it is
    loaded lazily (no import cycle, and reading a log does not load the linear analysis)."""
    if name in _ANALYSIS:
        from eqcheck.analysis import drift_analysis

        return getattr(drift_analysis, name)
    if name == "discrete_response":
        from eqcheck.analysis.linear import discrete_response

        return discrete_response
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
