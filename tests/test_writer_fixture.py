"""The MCAP writer against its own past: the log of fixed inputs, as the reference writer wrote it.

``fixtures_logs/writer_v3.json.gz`` holds

* ``input``: everything `sim.mcap_log.write_log` reads of the results of ``fixtures_logs/scenario.toml``
  (every field of every `CaseResult`, `Run`, `Verdict`, `Stability`, `Saturation` and `Load`: the
  trajectories, torques, verdict figures, notes...), floats exactly (JSON ``repr`` text reads back bit for
  bit); only the case (`CaseSpec`) and the arm come from ``scenario.toml`` and its model files;
* ``logs``: the content of the log the reference writer wrote of that input with ``--log-every auto`` and
  ``7``: every message (topic, log and publish time, sequence, payload text) in file order, every metadata
  record, the schemas, channels and the attachments' names.

The writer is fed the stored input, not a fresh simulation, so the comparison never depends on MuJoCo,
numpy or the verdict code: it cannot be skipped, and it fails only when what the writer writes changes.
Today's writer must write the same records in the same order, every message payload decoding to exactly
the same JSON values (floats bit for bit, ``null`` where they were null) and the same bytes for the
per-step topics; metadata values the same except the ones that name the moment or the machine
(``created_utc``, file paths, versions). What the writer computes itself from its input (the forward
kinematics of the logged poses for ``tf`` and the scene) is part of what is compared.

History: ``writer_v1`` (before issue 15) was what mcap 1.x's private chunk attributes wrote (`BatchWriter`);
the public ``Writer`` that replaced it was checked against it (commit f4dad19). ``writer_v2`` was written by
the public-``Writer`` code of main on the inputs of today's check (`regenerate`), after the verdict rework had
changed the simulation's output that ``v1`` was pinned to (the old test then skipped); f4dad19's writer, fed
the same input, writes every message of ``v2`` byte for byte and the same metadata but for the keys added
since (tau_floor, q_simulated, linear_size, the verdict's new fields). ``writer_v3`` (issue 15, 2026-12-16)
was regenerated when the log's t = 0 residual sentence began naming its joint in that joint's unit (N for a
slider; it said ``joint #0`` and N m): 2cd7fef's writer (per-step floats in orjson's spelling, ``0.00001``
for ``repr``'s ``1e-05``) had been checked against ``v2`` with ``v2``'s floats re-spelled, every other byte of
the per-step topics equal, and today's writer writes ``v2``'s content but for those 8 residual sentences
(checked before regenerating). Later writers are checked against ``v3``. Regenerate (``python tests/test_writer_fixture.py --regenerate``) only on a commit whose
writer passes this test, and only when the input itself must change (a new field of the results).
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import math
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

FIXTURES = Path(__file__).parent / "fixtures_logs"
FIXTURE = FIXTURES / "writer_v3.json.gz"
SAME_TEXT = {"joint_states", "drift", "tf"}  # per-step messages: byte for byte
VOLATILE = {"created_utc", "scenario_file", "model_file", "mujoco_version", "mcap_version", "eqcheck_version"}
DECIMATES = ("auto", 7)


# --------------------------------------------------------------------------------------
# the writer's input as JSON, exactly
# --------------------------------------------------------------------------------------
def _classes() -> dict:
    from eqcheck.analysis.linear import Stability
    from eqcheck.analysis.wrench import Load
    from eqcheck.sim.check import CaseResult, Run, Saturation
    from eqcheck.sim.verdict import Verdict

    return {c.__name__: c for c in (CaseResult, Run, Verdict, Stability, Saturation, Load)}


def encode(obj):
    """JSON-able, exact: dataclasses by class name and field, arrays with their shape, tuples and complex
    numbers tagged; the case and the arm of a `CaseResult` by the case's name (they come from the scenario)."""
    from eqcheck.models.arm import ArmModel
    from eqcheck.models.scenario import CaseSpec

    if isinstance(obj, CaseSpec):
        return {"$case": obj.name}
    if isinstance(obj, ArmModel):
        return {"$arm": True}
    if dataclasses.is_dataclass(obj):
        assert type(obj).__name__ in _classes(), type(obj)
        return {"$": type(obj).__name__, **{f.name: encode(getattr(obj, f.name)) for f in dataclasses.fields(obj)}}
    if isinstance(obj, np.ndarray):
        return {"$nd": [encode(x) for x in obj.reshape(-1).tolist()], "shape": list(obj.shape), "dtype": obj.dtype.str}
    if isinstance(obj, tuple):
        return {"$t": [encode(x) for x in obj]}
    if isinstance(obj, list):
        return [encode(x) for x in obj]
    if isinstance(obj, (complex, np.complexfloating)):
        return {"$c": [float(obj.real), float(obj.imag)]}
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj)  # json writes repr (exact), NaN and Infinity as tokens
    assert obj is None or isinstance(obj, str), type(obj)
    return obj


def decode(obj, sc, case=None):
    """The inverse of `encode`; ``sc``: the scenario the cases and arms come from."""
    if isinstance(obj, list):
        return [decode(x, sc, case) for x in obj]
    if not isinstance(obj, dict):
        return obj
    if "$case" in obj:
        return next(c for c in sc.cases if c.name == obj["$case"])
    if "$arm" in obj:
        return sc.arm(case)
    if "$nd" in obj:
        return np.array([decode(x, sc, case) for x in obj["$nd"]], dtype=np.dtype(obj["dtype"])).reshape(obj["shape"])
    if "$t" in obj:
        return tuple(decode(x, sc, case) for x in obj["$t"])
    if "$c" in obj:
        return complex(*obj["$c"])
    cls = _classes()[obj["$"]]
    if cls.__name__ == "CaseResult":
        case = decode(obj["case"], sc)
    stored = {k for k in obj if k != "$"}
    fields = {f.name for f in dataclasses.fields(cls)}
    assert stored == fields, (f"{cls.__name__}: the fixture's input has fields {sorted(stored - fields)} that are gone "
                              f"and lacks {sorted(fields - stored)}: regenerate it (see the module docstring)")
    return cls(**{k: decode(v, sc, case) for k, v in obj.items() if k != "$"})


# --------------------------------------------------------------------------------------
# the log's content
# --------------------------------------------------------------------------------------
def decoded(path) -> dict:
    """Everything of an MCAP log that its content is: records in file order, payloads as text."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        messages = [[ch.topic, m.log_time, m.publish_time, m.sequence, m.data.decode()]
                    for _, ch, m in reader.iter_messages(log_time_order=False)]
        f.seek(0)
        metadata = [[m.name, dict(m.metadata)] for m in make_reader(f).iter_metadata()]
        f.seek(0)
        attachments = [a.name for a in make_reader(f).iter_attachments()]
    schemas = sorted([s.name, s.encoding, s.data.decode()] for s in summary.schemas.values())
    channels = sorted([c.topic, c.message_encoding, summary.schemas[c.schema_id].name, dict(c.metadata)]
                      for c in summary.channels.values())
    return {"messages": messages, "metadata": metadata, "attachments": attachments, "schemas": schemas,
            "channels": channels, "chunks": summary.statistics.chunk_count}


def same_value(a, b, where: str = "") -> None:
    """Exact equality of decoded JSON: floats bit for bit (-0.0 is not 0.0), ints not floats."""
    if isinstance(a, float) or isinstance(b, float):
        assert type(a) is type(b) and struct.pack("<d", a) == struct.pack("<d", b), f"{where}: {a!r} != {b!r}"
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), f"{where}: keys {list(a)} != {list(b) if isinstance(b, dict) else b}"
        for k in a:
            same_value(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{where}: {a!r} != {b!r}"
        for i, (x, y) in enumerate(zip(a, b)):
            same_value(x, y, f"{where}[{i}]")
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


def scenario():
    from eqcheck.models.scenario import load_scenario

    return load_scenario(FIXTURES / "scenario.toml")


def regenerate() -> None:
    """Write the fixture: today's check of scenario.toml as the input, today's writer's logs of it."""
    import tempfile

    from eqcheck.sim.check import check_scenario
    from eqcheck.sim.mcap_log import write_log

    sc = scenario()
    data = {"input": encode(list(check_scenario(sc))), "logs": {}}
    results = decode(data["input"], sc)  # what the test will feed the writer
    with tempfile.TemporaryDirectory() as tmp:
        for d in DECIMATES:
            data["logs"][str(d)] = decoded(write_log(results, scenario=sc, log_dir=Path(tmp) / str(d), decimate=d))
    FIXTURE.write_bytes(gzip.compress(json.dumps(data, separators=(",", ":")).encode(), mtime=0))


# --------------------------------------------------------------------------------------
# tests
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pinned():
    want = json.loads(gzip.decompress(FIXTURE.read_bytes()))
    sc = scenario()
    return sc, decode(want["input"], sc), want


def test_input_round_trips_exactly(pinned):
    """The stored input decodes to what encodes back to it (floats bit for bit), every field present."""
    sc, results, want = pinned
    assert json.dumps(encode(results)) == json.dumps(want["input"])
    # negative control: one ulp on one drift value is seen
    spoiled = json.loads(json.dumps(want["input"]))
    run = spoiled[0]["analytic"]["drift"]["$nd"]
    run[5] = float(np.nextafter(run[5], np.inf))
    assert json.dumps(encode(decode(spoiled, sc))) != json.dumps(want["input"])


@pytest.mark.parametrize("decimate", DECIMATES)
def test_log_content_is_what_the_reference_writer_wrote(pinned, decimate, tmp_path):
    from eqcheck.sim.mcap_log import write_log
    from eqcheck.sim.mcap_log.schemas import SCHEMAS

    sc, results, want = pinned
    want = want["logs"][str(decimate)]
    got = decoded(write_log(results, scenario=sc, log_dir=tmp_path, decimate=decimate))
    assert got["schemas"] == want["schemas"]
    assert all(json.loads(s[2]) == SCHEMAS[s[0]] for s in got["schemas"])
    assert got["channels"] == want["channels"]
    assert got["attachments"] == want["attachments"]
    assert len(got["messages"]) == len(want["messages"])
    for k, (g, w) in enumerate(zip(got["messages"], want["messages"])):
        assert g[:4] == w[:4], f"message {k}: topic, times, sequence {g[:4]} != {w[:4]}"
        same_value(json.loads(g[4]), json.loads(w[4]), f"message {k} ({w[0]})")
        if w[0].rsplit("/", 1)[1] in SAME_TEXT:
            assert g[4] == w[4], f"message {k} ({w[0]}): the text changed"
    assert [m[0] for m in got["metadata"]] == [m[0] for m in want["metadata"]]
    for (name, g), (_, w) in zip(got["metadata"], want["metadata"]):
        assert list(g) == list(w)
        for key in g:
            if key not in VOLATILE:
                same_value(json.loads(g[key]), json.loads(w[key]), f"metadata {name}.{key}")
    assert got["chunks"] >= 1


def test_a_changed_input_changes_the_log(pinned, tmp_path):
    """Negative control: the comparison sees one ulp of one logged drift value."""
    from eqcheck.sim.mcap_log import write_log

    sc, results, want = pinned
    r = results[0]
    drift = np.array(r.analytic.drift, copy=True)
    drift[7, 0] = np.nextafter(drift[7, 0], np.inf)  # step 7: logged with --log-every 7
    spoiled = [dataclasses.replace(r, analytic=dataclasses.replace(r.analytic, drift=drift))] + list(results[1:])
    got = decoded(write_log(spoiled, scenario=sc, log_dir=tmp_path, decimate=7))
    assert [m[4] for m in got["messages"]] != [m[4] for m in want["logs"]["7"]["messages"]]


def test_fixture_covers_what_can_go_wrong(pinned):
    """The fixture is not trivial: claimed runs, a prismatic joint, floats in exponent notation, both schedules,
    and its input is the shape of today's check of the same scenario (same cases, runs and array shapes)."""
    from eqcheck.sim.check import check_scenario

    sc, results, want = pinned
    texts = [m[4] for log in want["logs"].values() for m in log["messages"]]
    assert len(texts) > 300
    assert any("/claimed/" in m[0] for m in want["logs"]["auto"]["messages"])
    assert any("e-" in t for t in texts), "small numbers in exponent notation"
    assert any(j.kind == "prismatic" for r in results for j in r.arm.joints)
    assert math.isfinite(sum(len(t) for t in texts))
    fresh = check_scenario(sc)
    assert [r.case.name for r in fresh] == [r.case.name for r in results]
    for a, b in zip(fresh, results):
        assert (a.claimed is None) == (b.claimed is None)
        for x, y in ((a.analytic, b.analytic), (a.claimed, b.claimed)):
            if x is not None:
                assert x.q.shape == y.q.shape and x.drift.shape == y.drift.shape
                assert x.verdict.verdict == y.verdict.verdict


if __name__ == "__main__":
    if sys.argv[1:] != ["--regenerate"]:
        raise SystemExit(f"usage: python {sys.argv[0]} --regenerate   (see the module docstring first)")
    regenerate()
    print(f"wrote {FIXTURE}")
