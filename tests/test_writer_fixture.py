"""The MCAP writer against its own past: the log content of a fixed scenario, as the first writer wrote it.

``fixtures_logs/writer_v1.json.gz`` holds what the writer of mcap 1.x's private chunk attributes
(`BatchWriter`, before issue 15) wrote for ``fixtures_logs/scenario.toml`` with ``--log-every auto``
and ``7``: every message (topic, log and publish time, sequence, payload text) in file order, every
metadata record, the schemas and the attachments' names. The writer of today (mcap's public
``Writer`` API) must write the same: the same records in the same order, every message payload
decoding to exactly the same JSON values (floats bit for bit, ``null`` where they were null), and
the same bytes where the text format did not change (the per-step topics, whose floats are still
Python's ``repr``; metadata, scene and wrenches are orjson's since issue 15: ``0.00001`` where
``repr`` wrote ``1e-05``, the same double); metadata values the same except the ones that name the
moment or the machine (``created_utc``, file paths, versions).

The fixture pins the simulation's output through ``fingerprint``: a hash of every array the writer
reads (trajectories, verdicts, loads, the forward kinematics of the logged poses). A MuJoCo or numpy
release that moves a trajectory by one ulp changes it; the test then says so and skips, since the
comparison would be between different inputs.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

FIXTURES = Path(__file__).parent / "fixtures_logs"
FIXTURE = FIXTURES / "writer_v1.json.gz"
SAME_TEXT = {"joint_states", "drift", "tf"}  # per-step messages: their text format did not change (Python repr)
VOLATILE = {"created_utc", "scenario_file", "model_file", "mujoco_version", "mcap_version", "eqcheck_version"}


def fingerprint(results) -> str:
    """sha256 of every input of the log's content (see the module docstring)."""
    from eqcheck.analysis.kinematics import forward_kinematics

    h = hashlib.sha256()

    def add(*arrays):
        for a in arrays:
            h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())

    for r in results:
        add(r.tau_eq, r.tau_recursive, r.tau_mujoco, r.tau_scale, r.M, r.K, r.K_simulated, r.load_xfrc,
            [complex(e).real for e in r.stability.eigenvalues], [complex(e).imag for e in r.stability.eigenvalues])
        for run in (r.analytic, r.claimed):
            if run is None:
                continue
            v = run.verdict
            add(run.time, run.q, run.qdot, run.effort, run.drift, run.ctrl, [v.max_drift, v.max_drift_full, v.horizon],
                v.resolution, v.implied_error, v.final_drift)
            h.update(repr((v.passed, v.method, v.reasons)).encode())
            fk = forward_kinematics(r.arm, np.nan_to_num(np.asarray(run.q, float)))
            add(fk.origins, fk.rotations, fk.coms)
    return h.hexdigest()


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


# What was added to the log since the fixture was written (extensions: nothing renamed or removed). They are
# taken out of today's log before the comparison, so that everything the first writer wrote is still compared.
# Issue 14: each load says whether it is a force or a payload (kind, payload mass) in the wrenches messages,
# the scene's load entities and the case metadata (the schemas are compared with SCHEMAS below).
LOAD_EXTENSIONS = ("kind", "mass")
SCENE_EXTENSIONS = ("kind", "mass_kg")


def without_extensions(obj):
    """``obj`` (decoded JSON) with the keys added since the fixture removed (see LOAD_EXTENSIONS)."""
    if isinstance(obj, dict):
        if "xfrc_applied" in obj and "force" in obj:  # a load record
            obj = {k: v for k, v in obj.items() if k not in LOAD_EXTENSIONS}
        if isinstance(obj.get("metadata"), list) and str(obj.get("id", "")).startswith("load"):  # a load entity
            obj = dict(obj, metadata=[m for m in obj["metadata"] if m.get("key") not in SCENE_EXTENSIONS])
        return {k: without_extensions(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [without_extensions(v) for v in obj]
    return obj


@pytest.fixture(scope="module")
def pinned():
    from eqcheck.models.scenario import load_scenario
    from eqcheck.sim.check import check_scenario

    want = json.loads(gzip.decompress(FIXTURE.read_bytes()))
    sc = load_scenario(FIXTURES / "scenario.toml")
    results = check_scenario(sc)
    if fingerprint(results) != want["fingerprint"]:
        pytest.skip("the simulation's output differs from the fixture's (another MuJoCo or numpy release): the "
                    "writer cannot be compared on the same input")
    return sc, results, want


@pytest.mark.parametrize("decimate", ["auto", 7])
def test_log_content_is_what_the_first_writer_wrote(pinned, decimate, tmp_path):
    from eqcheck.sim.mcap_log import write_log

    sc, results, want = pinned
    want = want["logs"][str(decimate)]
    got = decoded(write_log(results, scenario=sc, log_dir=tmp_path, decimate=decimate))
    # the schema texts are sim.mcap_log.schemas.SCHEMAS (tests/test_foxglove.py compares them with Foxglove's
    # published ones; SceneUpdate became complete after the fixture): the same names and encodings, and those
    from eqcheck.sim.mcap_log.schemas import SCHEMAS

    assert [s[:2] for s in got["schemas"]] == [s[:2] for s in want["schemas"]]
    assert all(json.loads(s[2]) == SCHEMAS[s[0]] for s in got["schemas"])
    assert got["channels"] == want["channels"]
    assert got["attachments"] == want["attachments"]
    assert len(got["messages"]) == len(want["messages"])
    for k, (g, w) in enumerate(zip(got["messages"], want["messages"])):
        assert g[:4] == w[:4], f"message {k}: topic, times, sequence {g[:4]} != {w[:4]}"
        same_value(without_extensions(json.loads(g[4])), json.loads(w[4]), f"message {k} ({w[0]})")
        if w[0].rsplit("/", 1)[1] in SAME_TEXT:
            assert g[4] == w[4], f"message {k} ({w[0]}): the text changed"
    assert [m[0] for m in got["metadata"]] == [m[0] for m in want["metadata"]]
    for (name, g), (_, w) in zip(got["metadata"], want["metadata"]):
        assert list(g) == list(w)
        for key in g:
            if key not in VOLATILE:
                same_value(without_extensions(json.loads(g[key])), json.loads(w[key]), f"metadata {name}.{key}")
    assert got["chunks"] >= 1


def test_fixture_covers_what_can_go_wrong(pinned):
    """The fixture is not trivial: claimed runs, a prismatic joint, floats in exponent notation, both schedules."""
    _, results, want = pinned
    texts = [m[4] for log in want["logs"].values() for m in log["messages"]]
    assert len(texts) > 300
    assert any("/claimed/" in m[0] for m in want["logs"]["auto"]["messages"])
    assert any("e-" in t for t in texts), "small numbers in exponent notation"
    assert any(j.kind == "prismatic" for r in results for j in r.arm.joints)
    assert math.isfinite(sum(len(t) for t in texts))
