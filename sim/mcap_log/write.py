"""`write_log`: one MCAP file per scenario run, written atomically, with metadata and attachments."""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import gc
import hashlib
import json
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import mujoco
import numpy as np
from eqcheck.analysis import drift_log as L
from eqcheck.models.outfile import atomic_output, make_output_dir
from eqcheck.sim.check import linear_size

from .messages import CaseContext, case_kinematics, run_messages
from .scene import scene_bytes
from .schemas import SCHEMAS
from .steps import AUTO, AUTO_FRAMES, TF_PERIOD, check_decimate, log_steps, tf_steps
from .text import json_texts

CHUNK_SIZE = 1024 * 1024  # uncompressed bytes per chunk (~150 KiB zstd): small enough that a truncated log keeps most of its chunks


def _sha256(path, cache: dict | None = None) -> str | None:
    key = str(path)
    if cache is not None and key in cache:
        return cache[key]
    try:
        h = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        h = None
    if cache is not None:
        cache[key] = h
    return h


# --------------------------------------------------------------------------------------
# metadata
# --------------------------------------------------------------------------------------
def _verdict_json(v, r) -> dict:
    """A run's verdict ``v`` as the log's JSON; ``r``: its case's `sim.check.CaseResult` (the residual sentence names
    its joints, each in its own unit)."""
    return {"verdict": v.verdict, "passed": v.passed, "max_drift": v.max_drift, "max_drift_full": v.max_drift_full,
            "final_drift": list(v.final_drift), "horizon": v.horizon, "method": v.method,
            "resolution": list(v.resolution), "resolution_worst": v.resolution_worst,
            "resolution_worst_exact": v.resolution_exact, "implied_error": list(v.implied_error),
            "reasons": list(v.reasons), "advice": list(v.advice), "warnings": list(v.warnings),
            "residual": list(v.residual), "residual_floor": list(v.residual_floor), "residual_text": r.residual_text(v)}


def _meta_strings(d: dict) -> dict[str, str]:
    """MCAP metadata values are strings: every value JSON-encoded (non-finite -> null)."""
    return json_texts(d)


@functools.lru_cache(maxsize=None)
def _version(pkg: str) -> str:
    try:
        return version(pkg)
    except PackageNotFoundError:
        return "unknown"


@contextlib.contextmanager
def gc_paused():
    """Python's cyclic garbage collector off for the block, as it was after (also on an exception).

    Writing a log makes ~10^5 short-lived, acyclic objects (texts, lists, mcap's records): reference counting
    frees every one of them, and the collections they trigger only walk the run's results again and again
    (10-50 ms of a 256-case log, `benchmarks/README.md`).
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


# --------------------------------------------------------------------------------------
# the file
# --------------------------------------------------------------------------------------
def log_name(scenario, now: _dt.datetime | None = None) -> str:
    """``<scenario stem>-<UTC wall-clock stamp>.mcap`` (the stamp names the file only, never a message time)."""
    now = now or _dt.datetime.now(_dt.timezone.utc)
    return f"{Path(scenario.path).stem}-{now.strftime('%Y%m%dT%H%M%S.%fZ')}.mcap"


def write_log(results, *, scenario, log_dir, decimate=AUTO, claimed: bool = True, name: str | None = None,
              chunk_size: int = CHUNK_SIZE) -> Path:
    """Write one MCAP log of every case in ``results`` (from one scenario run); return its path.

    ``decimate``: ``"auto"`` (about `AUTO_FRAMES` frames per run and the first steps
    at growing spacing, see `log_steps`) or N: every N-th simulation step (the first
    and the last always); 1 logs every step. The running maximum of |drift| in every
    drift message, and the verdict figures in the metadata, are over every simulated
    step whatever is logged. ``claimed``: also log the trajectories of the claimed
    torques (under ``/<case>/claimed/...``). The file appears under its final name
    only when complete, and never replaces another log: it is written as a hidden
    ``.<stem>.<random>.mcap.partial`` in ``log_dir`` and linked to ``name`` or, when that is
    taken (even by a concurrent run), ``<stem>-2.mcap``, ``-3``, ... On any exception
    the partial file is removed and the exception re-raised; a failed write (full
    disk, unusable ``log_dir``) is an `eqcheck.models.errors.OutputError`.
    """
    with gc_paused():
        return _write_log(results, scenario=scenario, log_dir=log_dir, decimate=decimate, claimed=claimed,
                          name=name, chunk_size=chunk_size)


def _write_log(results, *, scenario, log_dir, decimate, claimed, name, chunk_size) -> Path:
    from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

    decimate = check_decimate(decimate)
    log_dir = make_output_dir(log_dir)
    out = atomic_output(log_dir / (name or log_name(scenario)), "wb", exclusive=True)

    scenario_path = Path(scenario.path)
    hashes: dict = {}
    run_meta = {
        "format": L.FORMAT,
        "time_epoch": L.TIME_EPOCH,
        "scenario_file": str(scenario_path.resolve()) if scenario_path.exists() else str(scenario_path),
        "scenario_sha256": _sha256(scenario_path, hashes),
        "mujoco_version": mujoco.__version__,
        "mcap_version": _version("mcap"),
        "eqcheck_version": _version("eqcheck"),
        "decimate": decimate,
        "auto_frames": AUTO_FRAMES if decimate == AUTO else None,
        "tf_period": TF_PERIOD,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "cases": [r.case.name for r in results],
        "null_means": "a non-finite number (NaN or Infinity) in a message or metadata value",
    }

    with out as f:  # never replaces a log: a taken name becomes <stem>-2.mcap, -3, ...
        w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_crcs=True,
                                 enable_data_crcs=True)
        w.start(profile="", library=f"eqcheck {run_meta['eqcheck_version']}; {LIBRARY_IDENTIFIER}")
        schema_ids = {kind: w.register_schema(SCHEMAS[sname]["title"], "jsonschema", _schema_bytes(sname))
                      for kind, sname in L.SCHEMA_NAMES.items()}
        w.add_metadata(L.RUN_METADATA, _meta_strings(run_meta))
        for p, media in _attachments(scenario_path, results):
            w.add_attachment(create_time=0, log_time=0, name=p.name, media_type=media, data=p.read_bytes())

        ev_t, ev_ch, ev_seq, ev_data = [], [], [], []  # every message: log time ns, channel, sequence, payload
        taken: set[str] = set()
        cases = []
        for r in results:
            prefix = L.topic_prefix(r.case.name, taken)
            plan = {}  # label: (run, logged steps, even spacing, tf steps)
            for label, run in (("analytic", r.analytic), ("claimed", r.claimed)):
                if run is None or (label == "claimed" and not claimed):
                    continue
                steps, d = log_steps(len(run.time), decimate)
                plan[label] = (run, steps, d, tf_steps(len(run.time), d, r.case.timestep))
            cases.append((r, prefix, plan, CaseContext(r, prefix, {label: np.asarray(p[0].q, float)[p[3]]
                                                                    for label, p in plan.items()})))
        case_kinematics([c[3] for c in cases])
        scenes: dict = {}  # the body entities of each arm
        # the messages of all runs, formatted together per logging schedule (same steps, time grid, joints)
        groups: dict[tuple, list] = {}
        for r, prefix, plan, ctx in cases:
            for label, (run, steps, d, tf) in plan.items():
                key = (len(run.time), d, r.case.timestep, r.arm.nq)
                groups.setdefault(key, []).append((ctx, run, label, steps, tf))
        messages = {}
        for items in groups.values():
            for (ctx, _, label, _, _), res in zip(items, run_messages(items)):
                messages[id(ctx), label] = res
        for r, prefix, plan, ctx in cases:
            runs_meta = {}
            wrench_channel = None
            for label, (run, steps, d, tf) in plan.items():
                nt = len(run.time)
                msgs, runmax, max_h = messages[id(ctx), label]
                topics = {L.WRENCHES: L.topic(prefix, "analytic", L.WRENCHES)}  # the loads: one topic per case
                for kind in (L.SCENE, L.WRENCHES) + L.PER_STEP + (L.TRANSFORMS,):
                    if kind == L.WRENCHES and wrench_channel is not None:
                        continue
                    tp = topics[kind] = L.topic(prefix, "analytic" if kind == L.WRENCHES else label, kind)
                    # no channel metadata: the topic names the case and run (and eqcheck.case "runs" maps them)
                    cid = w.register_channel(tp, "json", schema_ids[kind])
                    if kind == L.SCENE:
                        tns, seq, data = [0], [0], [scene_bytes(ctx, label, scenes)]
                    elif kind == L.WRENCHES:
                        wrench_channel = cid
                        tns, seq, data = [0], [0], [ctx.wrenches]
                    else:
                        tns, seq, data = msgs[kind]
                        tns, seq = tns.tolist(), seq.tolist()
                    ev_t += tns
                    ev_ch += [cid] * len(data)
                    ev_seq += seq
                    ev_data += data
                runs_meta[label] = {
                    "tau": list(run.tau), "ctrl": list(run.ctrl), "saturated": list(run.saturated),
                    "verdict": _verdict_json(run.verdict, r), "topics": topics, "nt": nt,
                    "steps_logged": len(steps), "decimate": d, "tf_steps_logged": len(msgs[L.TRANSFORMS][2]),
                    "frames": {b: L.frame_id(prefix, label, b) for b in ctx.body_names},
                    "max_drift_per_joint": max_h.tolist() if r.arm.nq and max_h is not None else [],
                    "max_drift_per_joint_full": runmax.tolist() if r.arm.nq else [],
                }
            w.add_metadata(L.CASE_METADATA, _meta_strings(_case_meta(r, ctx, prefix, decimate, runs_meta,
                                                                      run_meta, hashes)))
        add = w.add_message  # mcap's public API, one call per message (log time = publish time)
        for k in np.argsort(np.array(ev_t, np.int64), kind="stable").tolist():  # time order; ties keep run, topic
            t = ev_t[k]
            add(ev_ch[k], t, ev_data[k], t, ev_seq[k])
        w.finish()
    return out.path


@functools.lru_cache(maxsize=None)
def _schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


def _attachments(scenario_path: Path, results):
    seen = set()
    out = []
    for p in dict.fromkeys([scenario_path] + [Path(r.case.model_path) for r in results]):  # each path once
        try:
            rp = p.resolve()
        except OSError:
            continue
        if rp in seen or not rp.is_file():
            continue
        seen.add(rp)
        media = {".toml": "application/toml", ".xml": "application/xml", ".mjcf": "application/xml",
                 ".urdf": "application/xml"}.get(
            rp.suffix.lower(), "application/octet-stream")
        out.append((rp, media))
    return out


def _case_meta(r, ctx: CaseContext, prefix: str, decimate, runs_meta: dict, run_meta: dict, hashes: dict) -> dict:
    case, arm = r.case, r.arm
    v = r.analytic.verdict if r.analytic is not None else None
    st = r.stability
    return {
        "name": case.name,
        "topic_prefix": prefix,
        "description": case.description,
        "model_file": str(case.model_path),
        "model_sha256": _sha256(case.model_path, hashes),
        "scenario_file": run_meta["scenario_file"],
        "scenario_sha256": run_meta["scenario_sha256"],
        "mujoco_version": mujoco.__version__,
        "integrator": ctx.integrator,
        "timestep": case.timestep,
        "duration": case.duration,
        "tolerance": case.tolerance,
        "gravity": case.gravity,
        "gravity_vector": list(arm.gravity),
        "joints": list(arm.joint_names),
        "joint_types": [j.kind for j in arm.joints],
        "bodies": ctx.body_names,
        "q0": list(case.q),
        "tau_eq": list(r.tau_eq),
        "tau_recursive": list(r.tau_recursive),
        "tau_mujoco": list(r.tau_mujoco),
        "mujoco_difference": r.mujoco_difference,
        "tau_scale": list(r.tau_scale),
        "tau_floor": list(r.tau_floor),
        "q_simulated": list(r.q_simulated or case.q),
        "linear_size": linear_size(arm, case.tolerance),
        "tau_claimed": None if case.tau_claimed is None else list(case.tau_claimed),
        "M": np.asarray(r.M, float).tolist(),
        "K": np.asarray(r.K, float).tolist(),
        "K_simulated": np.asarray(r.K_simulated, float).tolist(),
        "stability": {"kind": st.kind, "growth_rate": st.growth_rate, "K": "K_simulated",
                      "eigenvalues": [[complex(e).real, complex(e).imag] for e in st.eigenvalues]},
        "passed": r.passed if r.analytic is not None else None,
        "verdict": _verdict_json(v, r) if v is not None else None,
        "resolution": list(v.resolution) if v is not None else None,
        "horizon": v.horizon if v is not None else None,
        "claimed": (None if r.claimed is None else {
            "tau": list(r.claimed.tau), "error": [a - b for a, b in zip(r.claimed.tau, r.tau_eq)],
            "verdict": _verdict_json(r.claimed.verdict, r)}),
        "loads": ctx.load_json(),
        "xfrc_applied": {str(b): row.tolist() for b, row in ctx.xfrc_total.items()},
        "notes": list(r.notes),
        "decimate": decimate,
        "runs": runs_meta,
        "time_epoch": L.TIME_EPOCH,
    }
