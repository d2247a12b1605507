"""The drift-log reader validates what it takes from a log: a CRC-valid log whose metadata or messages
say nonsense (a wrong shape, a string where a number belongs, sizes that disagree, a step beyond the
run) is bad input naming the file, the record/field and the value, in `load_log`, `inspect` and
`plot`. Fuzzed (hypothesis) over truncations, byte flips and rewritten JSON values, strict and
--partial: the only outcomes are a valid, consistent Log (every analysis runs on it) or InputError."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from eqcheck.analysis.drift_analysis import discrete_response_at, residual_torque, roundoff_drift, summarize

from eqcheck.analysis.drift_log import load_log
from eqcheck.analysis.linear import discrete_response
from eqcheck.analysis.log_meta import Violation, check_case_meta
from eqcheck.cli.main import main
from eqcheck.models.errors import InputError
from eqcheck.models.scenario import load_scenario

FIXTURES = Path(__file__).parent / "fixtures_logs"


@pytest.fixture(scope="module")
def log_bytes(tmp_path_factory):
    from eqcheck.sim.check import check_scenario
    from eqcheck.sim.mcap_log import write_log

    sc = load_scenario(FIXTURES / "scenario.toml", overrides={"duration": 0.05})
    path = write_log(check_scenario(sc), scenario=sc, log_dir=tmp_path_factory.mktemp("logs"))
    return path.read_bytes()


def rewrite(data: bytes, *, case=None, run=None, message=None) -> bytes:
    """The same log written again by mcap's Writer (every CRC valid), its records edited on the way.

    ``case(i, meta) -> meta`` edits the decoded eqcheck.case records, ``run(meta) -> meta`` the
    eqcheck.run record, ``message(topic, sequence, bytes) -> bytes`` the messages.
    """
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    reader = make_reader(io.BytesIO(data))
    out = io.BytesIO()
    w = Writer(out, compression=CompressionType.ZSTD, enable_data_crcs=True)
    w.start(profile="", library="test rewrite")
    schemas, channels = {}, {}
    summary = reader.get_summary()
    for sid, s in summary.schemas.items():
        schemas[sid] = w.register_schema(s.name, s.encoding, s.data)
    for cid, ch in summary.channels.items():
        channels[cid] = w.register_channel(ch.topic, ch.message_encoding, schemas[ch.schema_id])
    k = 0
    for m in reader.iter_metadata():
        meta = {key: json.loads(v) for key, v in m.metadata.items()}
        if m.name == "eqcheck.case" and case is not None:
            meta = case(k, meta)
            k += 1
        if m.name == "eqcheck.run" and run is not None:
            meta = run(meta)
        w.add_metadata(m.name, {key: json.dumps(v) for key, v in meta.items()})
    for a in reader.iter_attachments():
        w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
    for schema, ch, msg in reader.iter_messages(log_time_order=False):
        payload = msg.data if message is None else message(ch.topic, msg.sequence, msg.data)
        w.add_message(channels[ch.id], msg.log_time, payload, msg.publish_time, msg.sequence)
    w.finish()
    return out.getvalue()


def edit_case(index: int, key_path: tuple, value):
    def edit(i, meta):
        if i == index:
            d = meta
            for k in key_path[:-1]:
                d = d[k]
            d[key_path[-1]] = value
        return meta
    return edit


def consistent(log) -> None:
    """What a returned Log promises: validated metadata, aligned arrays, every analysis runs."""
    assert log.complete == (not log.problems)
    for c in log:
        check_case_meta(c.meta)
        n = c.nq
        assert c.M.shape == c.K.shape == c.K_simulated.shape == (n, n) and c.q0.shape == (n,)
        for label, r in c.runs.items():
            m = len(r.step)
            assert m >= 1 and np.all(np.diff(r.step) > 0) and r.step[0] >= 0
            if r.meta.get("nt") is not None:
                assert r.step[-1] < r.meta["nt"]
            for arr in (r.q, r.qdot, r.effort, r.drift, r.max_abs):
                assert arr.shape == (m, n) and arr.dtype == float
            assert r.time.shape == (m,) and np.all(np.isfinite(r.time))
    json.dumps(summarize(log), allow_nan=False)


def outcome(data: bytes, tmp_path: Path, partial: bool):
    p = tmp_path / "x.mcap"
    p.write_bytes(data)
    try:
        log = load_log(p, partial=partial)
    except InputError as e:
        text = str(e)
        assert text.startswith(f"{p}: ") and "\n" not in text and len(text) < 2000, text
        event(f"partial={partial}: InputError")
        return e
    consistent(log)
    if not partial:
        assert log.complete
    event(f"partial={partial}: Log with {len(log)} cases, complete={log.complete}")
    return log


# --------------------------------------------------------------------------------------
# CRC-valid logs that say nonsense
# --------------------------------------------------------------------------------------
BAD_META = [
    ((1, ("M",), [[1.0, 0.0]]), "eqcheck.case[1] (case 'reach').M", "must be a 2 x 2 matrix"),
    ((1, ("M",), [[1.0, 0.0], [0.0, "x"]]), ".M[1][1]", "must be a number, got 'x'"),
    ((1, ("M",), [[1.0, 2.0], [2.0, 1.0]]), ".M", "not positive definite"),
    ((1, ("tolerance",), "1e-6"), ".tolerance", "must be a number, got '1e-6'"),
    ((1, ("timestep",), -1), ".timestep", "must be positive"),
    ((1, ("duration",), 1e300), ".duration", "is not a check"),
    ((1, ("q0",), [0.1]), ".q0", "must be a list of 2 numbers"),
    ((1, ("joints",), ["a", "b", "c"]), ".joint_types", "must have 3 entries"),
    ((1, ("joints",), []), ".joints", "is empty"),
    ((1, ("joint_types",), ["revolute", "ball"]), ".joint_types", "unknown joint type 'ball'"),
    ((1, ("K",), [[1e308, 0.0], [0.0, 1e308]]), ".K", "non-finite linear model"),
    ((1, ("tau_claimed",), [1.0]), ".tau_claimed", "must be a list of 2 numbers"),
    ((1, ("tau_scale",), [1.0, -1.0]), ".tau_scale", "must not be negative"),
    ((1, ("verdict", "horizon"), "long"), ".verdict.horizon", "must be a number"),
    ((1, ("verdict", "reasons"), [1, 2]), ".verdict.reasons", "must be a list of strings"),
    ((1, ("runs", "analytic", "nt"), "51"), ".runs.analytic.nt", "must be an integer"),
    ((1, ("runs", "analytic", "topics"), ["a"]), ".runs.analytic.topics", "must be a table"),
    ((1, ("runs", "sideways"), {}), ".runs", "unknown run 'sideways'"),
    ((1, ("name",), 7), "eqcheck.case[1].name", "must be a string"),
    ((1, ("stability",), "unstable"), ".stability", "must be a table"),
]


@pytest.mark.parametrize("edit,field,needle", BAD_META, ids=[".".join(map(str, f[1])) + "=" + repr(f[2])[:20] for f, _, _ in BAD_META])
def test_inconsistent_case_metadata_is_bad_input(log_bytes, tmp_path, capsys, edit, field, needle):
    data = rewrite(log_bytes, case=edit_case(*edit))
    p = tmp_path / "bad.mcap"
    p.write_bytes(data)
    with pytest.raises(InputError) as e:
        load_log(p)
    text = str(e.value)
    assert text.startswith(f"{p}: metadata ") and field in text and needle in text, text
    for argv in (["inspect", str(p)], ["inspect", str(p), "--json"], ["plot", str(p), "-o", str(tmp_path / "x.png")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err, err
    assert not (tmp_path / "x.png").exists()
    # --partial: the case is left out and said so; the others are read and every analysis runs
    log = load_log(p, partial=True)
    consistent(log)
    assert "reach" not in log.cases and {"hang", "slide lift"} <= set(log.cases)
    assert any(needle in x for x in log.problems)
    assert main(["inspect", str(p), "--partial"]) == 0
    assert main(["plot", str(p), "--partial", "-o", str(tmp_path / "y.png")]) == 0
    capsys.readouterr()


def test_the_rewrite_itself_keeps_a_valid_log(log_bytes, tmp_path):
    """Negative control for the above: rewritten unchanged, the log reads and equals the original."""
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    a.write_bytes(log_bytes)
    b.write_bytes(rewrite(log_bytes))
    la, lb = load_log(a), load_log(b)
    assert lb.complete and list(la.cases) == list(lb.cases)
    for c in la:
        np.testing.assert_array_equal(c.M, lb[c.name].M)
        np.testing.assert_array_equal(c.drift, lb[c.name].drift)


@pytest.mark.parametrize("kind,edit,needle", [
    ("run", lambda m: {**m, "scenario_sha256": 12345}, "scenario_sha256: must be a string"),
    ("run", lambda m: {**m, "decimate": "often"}, "decimate: must be 'auto' or an integer"),
    ("case", lambda i, m: {**m, "name": "hang"}, "is in the log twice"),
])
def test_run_record_and_duplicate_cases(log_bytes, tmp_path, kind, edit, needle):
    data = rewrite(log_bytes, **{kind: edit})
    p = tmp_path / "bad.mcap"
    p.write_bytes(data)
    with pytest.raises(InputError, match=needle):
        load_log(p)


@pytest.mark.parametrize("change,needle", [
    (lambda m: {**m, "joints": m["joints"][:1]}, "must be a list of 2 tables"),
    (lambda m: {**m, "joints": [{**j, "position": "0.1"} for j in m["joints"]]}, "position: must be a number"),
    (lambda m: {**m, "joints": [{**j, "drift": [0.1]} for j in m["joints"]]}, "drift: must be a number"),
    (lambda m: {**m, "time": "now"}, "time: must be a finite number"),
    (lambda m: [m], "must be a JSON object"),
])
def test_messages_that_do_not_fit_the_case(log_bytes, tmp_path, change, needle):
    def message(topic, seq, raw):
        if topic.startswith("/reach/") and (topic.endswith("/drift") or topic.endswith("/joint_states")) and seq == 4:
            m = json.loads(raw)
            if ("drift" in needle or "time" in needle) and not topic.endswith("/drift"):
                return raw
            if "position" in needle and not topic.endswith("/joint_states"):
                return raw
            return json.dumps(change(m)).encode()
        return raw

    p = tmp_path / "bad.mcap"
    p.write_bytes(rewrite(log_bytes, message=message))
    with pytest.raises(InputError) as e:
        load_log(p)
    assert needle in str(e.value) and "case 'reach', run analytic" in str(e.value) and "step 4" in str(e.value)
    log = load_log(p, partial=True)
    consistent(log)
    assert "analytic" not in log["reach"].runs


def test_steps_beyond_the_run_or_twice(log_bytes, tmp_path):
    def beyond(i, m):
        if m["name"] == "reach":
            m["runs"]["analytic"]["nt"] = 3
        return m

    p = tmp_path / "bad.mcap"
    p.write_bytes(rewrite(log_bytes, case=beyond))
    with pytest.raises(InputError, match="beyond the run's 3 states"):
        load_log(p)


# --------------------------------------------------------------------------------------
# the analyses on long runs: no loop over every step
# --------------------------------------------------------------------------------------
def test_discrete_response_at_equals_the_stepped_one():
    rng = np.random.default_rng(1)
    for integrator in ("Euler", "RK4"):
        A = rng.normal(size=(3, 3))
        M = A @ A.T + 3 * np.eye(3)
        K = rng.normal(size=(3, 3))
        G = discrete_response(M, K + K.T, 1e-3, 2000, integrator)
        consecutive = discrete_response_at(M, K + K.T, 1e-3, np.arange(60), integrator)
        # step by step it is the stepped model (which propagates in blocks of sqrt(n) steps: equal to round-off)
        np.testing.assert_allclose(consecutive, G[:60], rtol=1e-12, atol=1e-15 * np.max(np.abs(G[:60])))
        steps = np.sort(rng.choice(2001, 30, replace=False))
        np.testing.assert_allclose(discrete_response_at(M, K + K.T, 1e-3, steps, integrator), G[steps],
                                   rtol=1e-10, atol=1e-12 * np.max(np.abs(G)))


def test_roundoff_drift_of_a_long_run_is_immediate(log_bytes, tmp_path):
    """A case of 1e9 steps (the most a check allows): O(log n) products, not 1e9 iterations."""
    import time

    def long(i, m):
        m["duration"] = 1e6
        return m

    p = tmp_path / "long.mcap"
    p.write_bytes(rewrite(log_bytes, case=long))
    log = load_log(p)
    t0 = time.perf_counter()
    rd = [roundoff_drift(c) for c in log]
    assert time.perf_counter() - t0 < 2.0
    assert rd[0] >= 0 and all(np.isfinite(x) or x == np.inf for x in rd)
    json.dumps(summarize(log), allow_nan=False)
    for c in log:
        residual_torque(c)


# --------------------------------------------------------------------------------------
# fuzz: truncations, byte flips, rewritten JSON values; strict and partial
# --------------------------------------------------------------------------------------
# EQCHECK_FUZZ_EXAMPLES=2000 for a deep run (each test took 0 failures at 2000 when this was written)
FUZZ = settings(max_examples=int(os.environ.get("EQCHECK_FUZZ_EXAMPLES", "60")), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                      HealthCheck.too_slow])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=12)


@FUZZ
@given(data=st.data(), partial=st.booleans())
def test_fuzz_truncations_and_byte_flips(log_bytes, tmp_path, data, partial):
    b = bytearray(log_bytes)
    if data.draw(st.booleans(), label="truncate"):
        b = b[: data.draw(st.integers(0, len(b) - 1), label="length")]
    for _ in range(data.draw(st.integers(0 if len(b) < len(log_bytes) else 1, 3), label="flips")):
        if b:
            i = data.draw(st.integers(0, len(b) - 1), label="at")
            b[i] ^= data.draw(st.integers(1, 255), label="xor")
    got = outcome(bytes(b), tmp_path, partial)
    if not partial and bytes(b) != log_bytes:
        assert isinstance(got, InputError) or got.complete


@FUZZ
@given(data=st.data(), partial=st.booleans())
def test_fuzz_rewritten_metadata_values(log_bytes, tmp_path, data, partial):
    """Every CRC valid, one value of one record replaced by arbitrary JSON (or a key dropped)."""
    probe = load_log(_tmp(tmp_path, log_bytes))
    case_index = data.draw(st.integers(0, len(probe) - 1), label="case")
    meta = list(probe)[case_index].meta
    path = []
    node = meta
    while isinstance(node, (dict, list)) and node and data.draw(st.booleans(), label="deeper"):
        key = data.draw(st.sampled_from(sorted(node) if isinstance(node, dict) else list(range(len(node)))))
        path.append(key)
        node = node[key]
    if not path:
        path = [data.draw(st.sampled_from(sorted(meta)), label="key")]
    drop = data.draw(st.booleans(), label="drop") and isinstance(path[-1], str)
    value = None if drop else data.draw(json_values, label="value")

    def edit(i, m):
        if i == case_index:
            d = m
            for k in path[:-1]:
                d = d[k]
            if drop:
                del d[path[-1]]
            else:
                d[path[-1]] = value
        return m

    got = outcome(rewrite(log_bytes, case=edit), tmp_path, partial)
    if isinstance(got, InputError):
        assert "metadata eqcheck.case" in str(got) or "case " in str(got), str(got)


@FUZZ
@given(data=st.data(), partial=st.booleans())
def test_fuzz_rewritten_messages(log_bytes, tmp_path, data, partial):
    """One message of a per-step topic replaced by arbitrary JSON (CRC valid)."""
    target = data.draw(st.integers(0, 60), label="message")
    value = data.draw(json_values | st.fixed_dictionaries({"joints": st.lists(json_values, max_size=3)}))
    seen = [0]

    def message(topic, seq, raw):
        if topic.endswith("/drift") or topic.endswith("/joint_states"):
            seen[0] += 1
            if seen[0] == target:
                return json.dumps(value).encode()
        return raw

    outcome(rewrite(log_bytes, message=message), tmp_path, partial)


def _tmp(tmp_path: Path, data: bytes) -> Path:
    p = tmp_path / "probe.mcap"
    p.write_bytes(data)
    return p


def test_violation_is_not_a_leak():
    """Violation is the validator's own signal; the reader never lets it out (it is not an InputError)."""
    assert not issubclass(Violation, InputError)
