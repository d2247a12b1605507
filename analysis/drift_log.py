"""Drift logs (MCAP) read back without MuJoCo: arrays, metadata and the linear analyses.

A log is written by `sim.mcap_log.write_log`: one MCAP file per scenario run,
every case in it. This module owns the *layout* (topic names, schema names, the
time epoch, the metadata keys) that the writer follows, and reads a log into
numpy arrays for notebooks and for ``eqcheck inspect`` / ``eqcheck plot``::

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

from eqcheck.analysis.linear import classify, integrator_key, linear_response, step_matrices
from eqcheck.analysis.linear import discrete_response  # noqa: F401  (re-exported: the one implementation)
from eqcheck.analysis.resolution import NONLINEAR, horizons
from eqcheck.analysis.log_meta import Violation, bad_input, check_case_meta, check_message, check_run_meta
from eqcheck.models.errors import InputError, fmt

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
        return _floats(self.verdict.get("resolution", []))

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


def _floats(values) -> np.ndarray:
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
# linear analysis from the stored M and K (independent of sim/verdict.py)
# --------------------------------------------------------------------------------------
EPS = float(np.finfo(float).eps)
ROUNDOFF = 100.0  # a torque computed independently of the simulator differs by ~ this x eps x torque scale


@dataclass(frozen=True)
class StabilityResult:
    """Linear stability of q0 from M ddq + K dq = 0: eigenvalues mu of M^-1 K (1/s^2).

    ``growth_rate`` (1/s) is the largest real part of sqrt(-mu) (a mode growing
    like exp(growth_rate t)); 0 when no mode grows.
    """

    kind: str
    growth_rate: float
    eigenvalues: tuple[complex, ...]

    def explain(self, duration: float | None = None, roundoff_drift: float | None = None) -> str:
        if self.kind == "unstable":
            lam = self.growth_rate
            amp = ""
            if duration:
                x = lam * duration
                amp = (f" - a factor e^({lam:.3g} x {duration:.3g} s) = {math.exp(x):.3g} over the run" if x < 700
                       else " - beyond any floating-point range over the run")
            tail = ""
            if roundoff_drift is not None and np.isfinite(roundoff_drift):
                tail = f"; round-off alone predicts a drift of {roundoff_drift:.3g} by the end"
            return ("unstable equilibrium: moving away from q0, gravity and the loads push the arm further away "
                    f"(M^-1 K has a negative eigenvalue), so any deviation is amplified like exp({lam:.3g} t){amp}. The torque applied is "
                    "computed independently of MuJoCo's own arithmetic and so differs from the simulator's exact "
                    "equilibrium torque by round-off (~1e-16 relative); that tiny error, and the round-off of every "
                    "step, excites the growing mode, so the drift grows even with exact torques" + tail +
                    ". The verdict therefore judges only the horizon before round-off could reach 0.1 x tolerance.")
        if self.kind == "marginal":
            return ("marginal equilibrium: no restoring stiffness along some direction (M^-1 K has a zero "
                    "eigenvalue); a torque error makes the drift grow like t^2, round-off stays at round-off size")
        return ("stable equilibrium: gravity (or the loads) pull the arm back; a torque error gives a bounded "
                "oscillation about an offset pose, round-off stays at round-off size")


def stability(M, K) -> StabilityResult:
    """Classify the equilibrium from the joint inertia M and the stiffness K = d tau_eq / dq (nq x nq).

    unstable: a mode grows (some sqrt(-mu) has a positive real part, e.g. a
    negative eigenvalue of M^-1 K); marginal: none grows but an eigenvalue is
    zero (relative 1e-9); stable otherwise. The thresholds are those of the
    simulator-side verdict, so that both agree for real eigenvalues.
    """
    M = np.asarray(M, float)
    K = np.asarray(K, float)
    nq = M.shape[0] if M.ndim == 2 else 0
    if nq == 0:
        return StabilityResult("marginal", 0.0, ())
    mu = np.linalg.eigvals(np.linalg.solve(M, K))
    kind, growth = classify(mu)  # the same criterion as the simulator-side verdict
    return StabilityResult(kind, growth, tuple(complex(m) for m in mu))


def _step_matrices(M, K, h: float, integrator: str):
    """One step of the integrator on the linear model (`analysis.linear.step_matrices` of one case)."""
    Phi, Gam = step_matrices(np.asarray(M, float)[None], np.asarray(K, float)[None], h, integrator_key(integrator))
    return Phi[0], Gam[0]


def discrete_response_at(M, K, h: float, steps, integrator: str = "Euler") -> np.ndarray:
    """`discrete_response` at the given steps only: G (len(steps) x nq x nq), steps sorted, >= 0.

    Between two requested steps the linear model is advanced by repeated squaring of
    the one-step map (s_{k+g} = Phi^g s_k + sum_{i<g} Phi^i Gamma), so the cost grows with
    the number of steps asked for and the log of their gaps, not with the step
    numbers (a run of 1e8 steps costs a few dozen matrix products). A gap of one step
    is the same arithmetic as `discrete_response`.
    """
    M = np.asarray(M, float)
    K = np.asarray(K, float)
    nq = M.shape[0]
    Phi, Gam = _step_matrices(M, K, h, integrator)
    out = np.zeros((len(steps), nq, nq))
    S = np.zeros((2 * nq, nq))
    at = 0
    with np.errstate(all="ignore"):  # an unstable mode may overflow over a long gap: inf, never an exception
        for i, k in enumerate(np.asarray(steps, dtype=np.int64).tolist()):
            if k < at:
                raise ValueError(f"steps: must be sorted, got {k} after {at}")
            P, B = _power(Phi, Gam, k - at)
            S = P @ S + B if k > at else S
            at = k
            out[i] = S[:nq]
    return out


def _power(Phi: np.ndarray, Gam: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(Phi^n, sum_{i<n} Phi^i Gam) by repeated squaring; (Phi, Gam) exactly for n = 1."""
    P, B = np.eye(len(Phi)), np.zeros_like(Gam)
    base_P, base_B = Phi, Gam
    first = True
    while n:
        if n & 1:
            if first:  # (I, 0) composed with the base is the base itself, exactly
                P, B, first = base_P, base_B, False
            else:
                P, B = P @ base_P, B + P @ base_B
        n >>= 1
        if n:
            base_P, base_B = base_P @ base_P, base_B + base_P @ base_B
    return P, B


@dataclass(frozen=True)
class ResidualEstimate:
    """The constant torque error (N m | N per joint) that best explains a logged drift."""

    tau: np.ndarray
    method: str  # 'linear' (discrete linear model with K) | 'early' (dq ~ M^-1 dtau t^2 / 2)
    samples: int  # logged samples used
    window: float  # s: the last time used
    fit_residual: float  # rms of drift - model over the window (rad|m)
    note: str = ""


def _window(run: RunLog, *, horizon: float | None, linear_limit: float, t_max: float | None) -> int:
    """Number of leading samples usable: drift within the linear range and t within the limits."""
    d = np.abs(run.drift)
    ok = np.all(np.isfinite(d), axis=1) & (np.max(d, axis=1, initial=0.0) <= linear_limit)
    if horizon is not None:
        ok &= run.time <= horizon + 1e-12
    if t_max is not None:
        ok &= run.time <= t_max + 1e-12
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else len(ok)


def residual_torque(case: CaseLog, run: str = "analytic", *, method: str = "linear",
                    linear_limit: float = 1e-3) -> ResidualEstimate:
    """Estimate the torque error dtau that produced the drift of one run of ``case``.

    ``linear``: least squares of drift(t_k) = G(k) dtau over the leading samples
    whose drift stays within ``linear_limit`` (rad|m) and, for the analytic run,
    within the judged horizon; G is the linear model of the stored M and
    `CaseLog.K_simulated`, stepped like the simulator's integrator
    (`discrete_response`). ``early``: only the
    beginning, where K does not matter yet: dq ~ M^-1 dtau t^2/2 (t (t + h)/2 for
    Euler's steps), up to t = 0.1 / sqrt(max |mu|). Both need no MuJoCo.
    """
    r = case.runs.get(run)
    if r is None:
        raise KeyError(f"case {case.name!r} has no {run!r} run in the log")
    M, K, h = case.M, case.K_simulated, case.timestep
    nq = case.nq
    horizon = case.horizon if run == "analytic" else None
    t_max = None
    if method == "early":
        mu = np.linalg.eigvals(np.linalg.solve(M, K)) if nq else np.zeros(0)
        w = float(np.sqrt(np.max(np.abs(mu)))) if mu.size else 0.0
        t_max = 0.1 / w if w > 0 else None
    elif method != "linear":
        raise ValueError(f"method: expected 'linear' or 'early', got {method!r}")
    n = _window(r, horizon=horizon, linear_limit=linear_limit, t_max=t_max)
    sel = np.arange(1, n)  # sample 0 is q0 itself
    if sel.size == 0 and len(r.step) > 1:
        sel = np.array([1])  # the first step is always within the linear range of a finite error
        note = "drift leaves the linear range within the first logged step: one sample used"
    else:
        note = ""
    if sel.size == 0 or nq == 0:
        return ResidualEstimate(np.full(nq, np.nan), method, 0, 0.0, float("nan"), "no usable samples")
    steps = r.step[sel]
    d = r.drift[sel]
    if method == "linear":
        G = discrete_response_at(M, K, h, steps, case.integrator)
    else:
        t = steps * h
        shape = t * (t + h) / 2 if case.integrator.upper() != "RK4" else t * t / 2
        G = shape[:, None, None] * np.linalg.inv(M)[None]
    A = G.reshape(-1, nq)
    b = d.reshape(-1)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        return ResidualEstimate(np.full(nq, np.nan), method, int(sel.size), float(r.time[sel[-1]]), float("nan"),
                                "the linear model or the drift is not finite over the window: no estimate")
    if not np.any(A):
        return ResidualEstimate(np.zeros(nq), method, int(sel.size), float(r.time[sel[-1]]), 0.0, note)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    with np.errstate(over="ignore"):  # a drift near float64's range: the fit's rms may be inf
        fit = float(np.sqrt(np.mean((A @ sol - b) ** 2)))
    return ResidualEstimate(sol, method, int(sel.size), float(r.time[sel[-1]]), fit, note)


def roundoff_drift(case: CaseLog) -> float:
    """The drift (rad|m) a round-off torque error (the stored floor, or ROUNDOFF x eps x torque scale) would
    cause by the end."""
    nstep = int(round(case.duration / case.timestep))
    if case.nq == 0 or nstep <= 0:
        return 0.0
    G = discrete_response_at(case.M, case.K_simulated, case.timestep, [nstep], case.integrator)[-1]
    floor = case.tau_floor
    with np.errstate(all="ignore"):
        out = float(np.max(np.abs(G) @ floor))
    return out if math.isfinite(out) else math.inf


# --------------------------------------------------------------------------------------
# the inspect summary (data; the CLI renders it)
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


def summarize_case(case: CaseLog) -> dict:
    """Everything `eqcheck inspect` shows for one case (SI units), JSON-ready.

    The stability class is recomputed from the stored M and `CaseLog.K_simulated`
    (the stiffness of gravity and of the loads as MuJoCo applies them, which the
    drift obeys and the simulator judges with); with ``K`` (the loads following
    their points) it is given too, under ``loads_following_points``.
    """
    none = StabilityResult("marginal", 0.0, ())
    st = stability(case.M, case.K_simulated) if case.nq else none
    st_k = stability(case.M, case.K) if case.nq else none
    sim_st = case.meta.get("stability") or {}
    # logs written before the simulator judged with K_simulated say nothing of it: compare like with like
    same_basis = st if sim_st.get("K", "K") == "K_simulated" or "K_simulated" not in case.meta else st_k
    agrees = (sim_st.get("kind") == same_basis.kind
              and abs((sim_st.get("growth_rate") or 0.0) - same_basis.growth_rate)
              <= 1e-6 * max(1.0, same_basis.growth_rate))
    rd = roundoff_drift(case)
    k_diff = float(np.max(np.abs(case.K_simulated - case.K), initial=0.0)) if case.nq else 0.0
    out = {
        "name": case.name,
        "model": case.meta.get("model_file"),
        "model_sha256": case.meta.get("model_sha256"),
        "integrator": case.integrator,
        "timestep": case.timestep,
        "duration": case.duration,
        "tolerance": case.tolerance,
        "joints": case.joints,
        "joint_types": case.joint_types,
        "q0": case.q0,
        "passed": case.passed,
        "verdict": case.verdict,
        "state": case.verdict.get("verdict", {True: "pass", False: "fail"}.get(case.passed)),
        "horizon": case.horizon,
        "resolution": case.resolution,
        "resolution_worst": case.verdict.get("resolution_worst"),
        "residual": case.verdict.get("residual"),
        "residual_floor": case.verdict.get("residual_floor"),
        "residual_text": case.verdict.get("residual_text"),
        "recomputed": recompute_verdict_figures(case),
        "tau_eq": case.tau_eq,
        "tau_claimed": case.tau_claimed,
        "claimed_error": None if case.tau_claimed is None else case.tau_claimed - case.tau_eq,
        "stability": {
            "kind": st.kind, "growth_rate": st.growth_rate, "stiffness": "K_simulated",
            "eigenvalues": [[e.real, e.imag] for e in st.eigenvalues],
            "simulator": sim_st.get("kind"), "simulator_growth_rate": sim_st.get("growth_rate"),
            "agrees_with_simulator": agrees,
            "explanation": st.explain(case.duration, rd),
            "roundoff_drift_at_end": rd,
            "loads_following_points": {"kind": st_k.kind, "growth_rate": st_k.growth_rate,
                                       "K_difference": k_diff},
        },
        "runs": {},
    }
    for label, r in case.runs.items():
        rv = r.verdict
        last = len(r.step) - 1
        judged = r.time <= (rv.get("horizon") if rv.get("horizon") is not None else np.inf) + 1e-12
        kj = int(np.flatnonzero(judged)[-1]) if np.any(judged) else 0
        est = residual_torque(case, label)
        early = residual_torque(case, label, method="early")
        entry = {
            "verdict": rv.get("verdict", {True: "pass", False: "fail"}.get(rv.get("passed"))),
            "passed": rv.get("passed"),
            "residual": rv.get("residual"),
            "residual_text": rv.get("residual_text"),
            "residual_from_log": residual_from_log(case, label),
            "tau": r.tau,
            "steps_logged": len(r.step),
            "steps_simulated": r.meta.get("nt"),
            "decimate": case.meta.get("decimate"),
            "max_drift": rv.get("max_drift"),
            "max_drift_full_run": rv.get("max_drift_full"),
            "max_drift_per_joint": r.meta.get("max_drift_per_joint"),
            "max_drift_per_joint_full_run": r.max_abs[last] if last >= 0 else None,
            "max_drift_per_joint_logged_in_horizon": r.max_abs[kj] if last >= 0 else None,
            "final_drift": r.drift[last] if last >= 0 else None,
            "final_time": r.time[last] if last >= 0 else None,
            "horizon": rv.get("horizon"),
            "horizon_method": rv.get("method"),
            "reasons": rv.get("reasons", []),
            "residual_torque": {"tau": est.tau, "method": est.method, "samples": est.samples,
                                "window": est.window, "fit_residual": est.fit_residual, "note": est.note},
            "residual_torque_early": {"tau": early.tau, "samples": early.samples, "window": early.window},
        }
        if label == "claimed" and case.tau_claimed is not None:
            entry["known_error"] = case.tau_claimed - case.tau_eq
        res = case.resolution
        if label == "analytic" and res.size == est.tau.size:
            below = bool(np.all(np.abs(est.tau) <= np.where(np.isfinite(res), res, np.inf)))
            entry["residual_below_resolution"] = below
        out["runs"][label] = entry
    return jsonable(out)


def residual_from_log(case: CaseLog, run: str = "analytic") -> dict:
    """The t = 0 residual (N m | N per joint) recovered from the logged velocity of step 1, against the stored one.

    One step from rest the integrator's velocity is Gamma_v r0 (`analysis.linear.step_matrices`; h M^-1 r0 for
    Euler), r0 the generalised force imbalance MuJoCo saw: it is recovered by solving for it. ``agrees``: within
    1e-6 of the stored residual's size, or of the round-off floor (None when step 1 was not logged).
    """
    r = case.runs.get(run)
    stored = r.verdict.get("residual") if r is not None else None
    if r is None or case.nq == 0 or 1 not in r.step.tolist():
        return {"tau": None, "agrees": None, "note": "step 1 not logged"}
    v1 = r.qdot[r.step.tolist().index(1)]
    _, Gam = _step_matrices(case.M, case.K_simulated, case.timestep, case.integrator)
    r0 = np.linalg.solve(Gam[case.nq:], v1)
    agrees = None
    if stored is not None and len(stored) == case.nq and None not in stored:
        s = np.asarray(stored, float)
        agrees = bool(np.all(np.abs(r0 - s) <= 1e-6 * np.max(np.abs(s)) + 1e-3 * case.tau_floor))
    return {"tau": r0, "agrees": agrees, "note": ""}


RECOMPUTE_LIMIT = 4_000_000  # entries of G (steps x nq^2) a log reader recomputes the verdict's figures for


def recompute_verdict_figures(case: CaseLog) -> dict:
    """The horizon and the resolutions recomputed from the stored M, K_simulated, round-off floor, tolerance,
    timestep and integrator (`analysis.linear`, `analysis.resolution`: the same arithmetic as the check), and
    whether they agree with the stored verdict (relative 1e-6)."""
    nstep = int(round(case.duration / case.timestep))
    if case.nq == 0 or nstep <= 0 or not case.verdict:
        return {"agrees": None}
    if nstep * case.nq * case.nq > RECOMPUTE_LIMIT:
        return {"agrees": None, "note": f"not recomputed: {nstep} steps (G on every step would be too large)"}
    resp = linear_response(case.M, case.K_simulated, timestep=case.timestep, nstep=nstep,
                           integrator=integrator_key(case.integrator))
    (h,) = horizons(resp.G[None], resp.time, tolerances=[case.tolerance], floors=case.tau_floor[None],
                    phases=[resp.phase])
    grow = 1.0 + NONLINEAR * float(case.meta.get("linear_size", case.tolerance))
    res, worst = h.resolution * grow, h.resolution_worst * grow

    def close(a, b):
        a, b = np.asarray(a, float), np.asarray(_floats(np.atleast_1d(b)), float)
        return bool(a.shape == b.shape and np.all((a == b) | (np.abs(a - b) <= 1e-6 * np.abs(b))))

    stored = case.verdict
    agrees = (abs(h.seconds - (stored.get("horizon") or 0.0)) <= 0.5 * case.timestep and close(res, stored.get("resolution", []))
              and ("resolution_worst" not in stored or close([worst], [stored["resolution_worst"]])))
    return {"horizon": h.seconds, "resolution": res, "resolution_worst": worst, "agrees": agrees,
            "integrator_represents_dynamics": resp.fidelity.represented}


def summarize(log: Log) -> dict:
    """The `eqcheck inspect --json` object."""
    return jsonable({
        "log": str(log.path),
        "complete": log.complete,
        "problems": list(log.problems),
        "meta": log.meta,
        "channels": log.channel_counts,
        "cases": [summarize_case(c) for c in log],
    })
