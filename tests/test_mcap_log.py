"""MCAP logs: exact round trip, a file the mcap reader validates, Foxglove shapes, atomic writing."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from eqcheck.analysis import drift_log as L
from eqcheck.analysis.drift_analysis import stability
from eqcheck.analysis.drift_log import load_log
from eqcheck.models.errors import InputError
from eqcheck.models.scenario import load_scenario

FIXTURES = Path(__file__).parent / "fixtures_logs"
SCENARIO = FIXTURES / "scenario.toml"


def _strict_json(data: bytes):
    """json.loads that refuses NaN / Infinity (JSON has neither)."""
    def bad(name):
        raise ValueError(f"non-JSON constant {name}")
    return json.loads(data, parse_constant=bad)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def results(scenario):
    from eqcheck.sim.check import check_scenario

    return check_scenario(scenario)


@pytest.fixture(scope="module")
def log_path(results, scenario, tmp_path_factory):
    from eqcheck.sim.mcap_log import write_log

    return write_log(results, scenario=scenario, log_dir=tmp_path_factory.mktemp("logs"), decimate=1)


def _runs(r):
    return [(label, run) for label, run in (("analytic", r.analytic), ("claimed", r.claimed)) if run is not None]


# -- round trip ----------------------------------------------------------------------------------------------------
def test_round_trip_is_exact(results, log_path):
    log = load_log(log_path)
    assert log.complete and not log.problems
    assert list(log.cases) == [r.case.name for r in results]
    for r in results:
        c = log[r.case.name]
        assert set(c.runs) == {label for label, _ in _runs(r)}
        for label, run in _runs(r):
            rl = c.runs[label]
            nt = len(run.time)
            assert np.array_equal(rl.step, np.arange(nt)), "every step present"
            for name in ("time", "q", "qdot", "effort", "drift"):
                got, want = getattr(rl, name), np.asarray(getattr(run, name))
                assert got.shape == want.shape, name
                assert np.array_equal(got.view(np.int64), want.view(np.int64)), f"{label} {name} not bit-exact"
            assert np.array_equal(rl.max_abs, np.maximum.accumulate(np.abs(run.drift), axis=0))
            assert rl.tau.tolist() == list(run.tau)
            assert rl.verdict["passed"] == run.verdict.passed
        # what the linear analysis needs, exactly
        assert np.array_equal(c.M, r.M) and np.array_equal(c.K, r.K)
        assert np.array_equal(c.K_simulated, r.K_simulated)
        assert c.tau_eq.tolist() == list(r.tau_eq)
        assert c.q0.tolist() == list(r.case.q)
        assert c.joints == list(r.joints)
        assert c.joint_types == [j.kind for j in r.arm.joints]
        assert c.tolerance == r.case.tolerance and c.timestep == r.case.timestep
        assert c.horizon == r.analytic.verdict.horizon
        assert c.resolution.tolist() == list(r.analytic.verdict.resolution)
        assert c.meta["stability"]["kind"] == r.stability.kind
        assert c.integrator == "Euler"
        assert c.meta["mujoco_version"] == mujoco.__version__
        assert len(c.meta["model_sha256"]) == 64
        if r.case.tau_claimed is not None:
            assert c.tau_claimed.tolist() == list(r.case.tau_claimed)
    assert log.meta["format"] == L.FORMAT
    assert len(log.meta["scenario_sha256"]) == 64
    assert {"scenario.toml", "arm_rr.toml", "arm_pr.toml"} <= set(log.attachments)


def test_residual_sentence_names_the_joint_in_its_own_unit(log_path, results):
    """The log's t = 0 residual sentence is the --json's: the joint named, N for a slider and N m for a hinge
    (it used to say 'joint #0' and N m for every joint)."""
    log = load_log(log_path)
    named = set()
    for r in results:
        for label, run in _runs(r):
            text = log[r.case.name].meta["runs"][label]["verdict"]["residual_text"]
            assert text == r.residual_text(run.verdict)
            if label == "analytic":
                assert text == r.to_json()["residual_text"]
            assert "joint #" not in text, text
            for j in r.arm.joints:
                if f"(joint {j.name})" in text:  # a residual above the floor names its joint
                    unit = "N" if j.kind == "prismatic" else "N m"
                    floor = run.verdict.residual_floor[r.arm.joint_names.index(j.name)]
                    assert f"floor {floor:.1e} {unit} (joint {j.name})" in text, text
                    named.add(j.kind)
    assert named == {"revolute"}, "a sentence naming a hinge was checked"
    # a slider's residual above its floor (the log writes what residual_text says: the equality above)
    r = next(r for r in results if r.arm.joints[0].kind == "prismatic")
    v = dataclasses.replace(r.analytic.verdict, residual=(2.5,) + tuple(r.analytic.verdict.residual[1:]))
    slider = r.arm.joints[0].name
    assert f"residual 2.5 N above the round-off floor {v.residual_floor[0]:.1e} N (joint {slider})" in r.residual_text(v)


def test_notebook_accessors(log_path, results):
    log = load_log(log_path)
    c = log["reach"]
    r = results[1]
    assert np.array_equal(c.time, r.analytic.time) and np.array_equal(c.drift, r.analytic.drift)
    assert c.claimed is not None and c.claimed.passed is False
    with pytest.raises(KeyError, match="no case"):
        log["nope"]


# -- the file as MCAP ----------------------------------------------------------------------------------------------
def test_file_validates_with_the_mcap_reader(log_path, results):
    from mcap.reader import NonSeekingReader, make_reader

    with open(log_path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.chunk_indexes, "chunk indexes present"
        assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes), "message indexes present"
        names = {s.name for s in summary.schemas.values()}
        assert names == {"foxglove.JointStates", "foxglove.FrameTransforms", "foxglove.SceneUpdate",
                         "eqcheck.Drift", "eqcheck.Wrenches"}
        assert all(s.encoding == "jsonschema" for s in summary.schemas.values())
        for s in summary.schemas.values():
            assert json.loads(s.data)["title"] == s.name
        assert all(ch.message_encoding == "json" for ch in summary.channels.values())
        counts = summary.statistics.channel_message_counts
        by_topic = {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}
        expected = {}
        kinds = set()
        for r in results:
            prefix = L.topic_prefix(r.case.name)
            expected[L.topic(prefix, "analytic", L.WRENCHES)] = 1  # the loads: once per case
            for label, run in _runs(r):
                nt = len(run.time)
                for kind in L.PER_STEP:
                    expected[L.topic(prefix, label, kind)] = nt
                expected[L.topic(prefix, label, L.SCENE)] = 1
                # transforms at 100 Hz (every 10th step of 1 ms, and the last), or only at the first and the last
                # step for an arm that does not visibly move
                tf = L.topic(prefix, label, L.TRANSFORMS)
                full = len(set(range(0, nt, 10)) | {nt - 1})
                drift = float(np.max(np.abs(run.drift)))
                assert by_topic[tf] in (2, full)
                if drift == 0 or drift > 1e-3:
                    assert by_topic[tf] == (2 if drift == 0 else full), (tf, drift)
                kinds.add(by_topic[tf] == 2)
                expected[tf] = by_topic[tf]
        assert kinds == {True, False}, "both kinds of run are in the fixture"
        assert by_topic == expected
        assert summary.statistics.message_count == sum(expected.values())
        # every message, chunk CRCs checked; times simulated, never the wall clock
        n = 0
        last = -1
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert message.log_time == message.publish_time
            assert message.log_time >= last, "written in time order"
            last = message.log_time
            n += 1
        assert n == sum(expected.values())
        assert summary.statistics.message_start_time == 0
        assert summary.statistics.message_end_time == int(round(results[0].case.duration * 1e9))
        meta = {m.name for m in reader.iter_metadata()}
        assert meta == {L.RUN_METADATA, L.CASE_METADATA}
        for m in reader.iter_metadata():
            for v in m.metadata.values():
                _strict_json(v.encode())
    from mcap.decoder import DecoderFactory

    class Json(DecoderFactory):  # mcap ships no JSON decoder: the standard way to add one
        def decoder_for(self, message_encoding, schema):
            return _strict_json if message_encoding == "json" and schema.encoding == "jsonschema" else None

    with open(log_path, "rb") as f:
        decoded = list(make_reader(f, decoder_factories=[Json()]).iter_decoded_messages())
    assert len(decoded) == n and all(isinstance(m, dict) for *_, m in decoded)
    with open(log_path, "rb") as f:  # a linear pass checks the data-section CRC too
        assert sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False)) == n
    assert not list(log_path.parent.glob(".*partial")), "no partial file left"


def test_messages_are_foxglove_shaped_and_timed(log_path, results):
    from mcap.reader import make_reader

    r = results[2]  # the prismatic case with a load and a moment
    prefix = L.topic_prefix(r.case.name)
    assert prefix == "slide_lift"
    model = mujoco.MjModel.from_xml_string(_mjcf(r))
    data = mujoco.MjData(model)
    seen = {}
    with open(log_path, "rb") as f:
        for _, ch, msg in make_reader(f).iter_messages(topics=[L.topic(prefix, "analytic", k) for k in
                                                             L.TOPICS]):
            body = _strict_json(msg.data)
            kind = ch.topic.rsplit("/", 1)[-1]
            if kind != L.SCENE:
                ts = body["timestamp"] if "timestamp" in body else body["transforms"][0]["timestamp"]
                assert ts["sec"] * 1_000_000_000 + ts["nsec"] == msg.log_time
            if msg.sequence == 0 or kind == L.SCENE:
                seen[kind] = body
    js = seen[L.JOINT_STATES]
    assert [j["name"] for j in js["joints"]] == list(r.joints)
    assert set(js["joints"][0]) == {"name", "position", "velocity", "effort"}
    assert [j["position"] for j in js["joints"]] == list(r.case.q)
    dr = seen[L.DRIFT]
    assert dr["time"] == 0.0 and dr["step"] == 0 and dr["within_horizon"] is True
    assert dr["tolerance"] == r.case.tolerance
    # frame transforms at t = 0 equal MuJoCo's body poses (quaternion x, y, z, w vs MuJoCo's w, x, y, z)
    data.qpos[:] = r.case.q
    mujoco.mj_kinematics(model, data)
    tf = {t["child_frame_id"]: t for t in seen[L.TRANSFORMS]["transforms"]}
    for i, b in enumerate(r.arm.bodies):
        t = tf[f"{prefix}/{b.name}"]
        assert t["parent_frame_id"] == "world"
        p = [t["translation"][k] for k in "xyz"]
        qx = np.array([t["rotation"][k] for k in "xyzw"])
        np.testing.assert_allclose(p, data.xpos[i + 1], atol=1e-12)
        mq = data.xquat[i + 1]
        mq = np.array([mq[1], mq[2], mq[3], mq[0]])
        assert min(np.abs(qx - mq).max(), np.abs(qx + mq).max()) < 1e-12
    assert f"{prefix}/load0" in tf
    # the scene: entities with every field Foxglove requires; an arrow for the force and one for the moment
    required = {"timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows", "cubes", "spheres",
                "cylinders", "lines", "triangles", "texts", "models"}
    sc = seen[L.SCENE]
    assert set(sc) == {"deletions", "entities"}
    for e in sc["entities"]:
        assert required <= set(e) and e["frame_locked"] is True
        assert e["frame_id"] in tf
    load = next(e for e in sc["entities"] if e["id"] == "load0")
    assert len(load["arrows"]) == 2
    # wrenches: the xfrc_applied each load became, equal to what the check applied
    from eqcheck.sim.check import prepare_case
    from eqcheck.sim.model import prepare

    cm = prepare(r.arm, path=r.case.model_path, timestep=r.case.timestep)
    xfrc = prepare_case(r.case, r.arm, cm).xfrc
    w = seen[L.WRENCHES]["loads"][0]
    assert w["body"] == "arm" and w["mujoco_body"] == r.mujoco_bodies[r.loads[0].body]
    got = np.array(w["xfrc_applied"]["force"] + w["xfrc_applied"]["torque"])
    assert np.array_equal(got, xfrc[r.loads[0].body + 1])
    np.testing.assert_allclose(w["point_world"], data.xpos[r.loads[0].body + 1]
                               + data.xmat[r.loads[0].body + 1].reshape(3, 3) @ np.array(r.loads[0].point),
                               atol=1e-12)


def _mjcf(r) -> str:
    from eqcheck.models.mjcf import build_spec

    return build_spec(r.arm).to_xml()


# -- options and edge cases ----------------------------------------------------------------------------------------
def test_decimation_keeps_first_and_last(results, scenario, tmp_path):
    from eqcheck.sim.mcap_log import write_log

    p = write_log(results, scenario=scenario, log_dir=tmp_path, decimate=7)
    log = load_log(p)
    for r in results:
        for label, run in _runs(r):
            nt = len(run.time)
            want = sorted(set(range(0, nt, 7)) | {nt - 1})
            rl = log[r.case.name].runs[label]
            assert rl.step.tolist() == want
            assert np.array_equal(rl.q, run.q[want]) and np.array_equal(rl.drift, run.drift[want])
            full = np.maximum.accumulate(np.abs(run.drift), axis=0)
            assert np.array_equal(rl.max_abs, full[want]), "running max covers the unlogged steps too"
    assert log.meta["decimate"] == 7
    with pytest.raises(ValueError, match="decimate"):
        write_log(results, scenario=scenario, log_dir=tmp_path, decimate=0)


def test_default_log_schedule_keeps_the_physics(results, scenario, tmp_path):
    """decimate="auto" (write_log's and eqcheck run's default): about AUTO_FRAMES frames per run, the first steps
    at growing spacing, the running max over every step, the exact verdict figures, the loads once per case."""
    from mcap.reader import make_reader

    from eqcheck.sim.mcap_log import AUTO_FRAMES, log_steps, write_log

    p = write_log(results, scenario=scenario, log_dir=tmp_path)
    log = load_log(p)
    assert log.meta["decimate"] == "auto" and log.meta["auto_frames"] == AUTO_FRAMES
    for r in results:
        c = log[r.case.name]
        assert c.meta["verdict"]["max_drift"] == r.analytic.verdict.max_drift  # judged over every step
        assert c.meta["verdict"]["max_drift_full"] == r.analytic.verdict.max_drift_full
        for label, run in _runs(r):
            nt = len(run.time)
            d = round((nt - 1) / AUTO_FRAMES)
            rl = c.runs[label]
            head = [2 ** k for k in range(20) if 2 ** k < d]  # the first steps at doubling spacing
            assert head[:4] == [1, 2, 4, 8]
            assert rl.step.tolist() == sorted(set(range(0, nt, d)) | set(head) | {nt - 1})
            assert rl.step.tolist() == log_steps(nt, "auto")[0].tolist()
            assert AUTO_FRAMES <= len(rl.step) <= AUTO_FRAMES + len(head) + 2
            assert np.array_equal(rl.q, run.q[rl.step]) and np.array_equal(rl.drift, run.drift[rl.step])
            full = np.maximum.accumulate(np.abs(run.drift), axis=0)
            assert np.array_equal(rl.max_abs, full[rl.step]), "running max covers the unlogged steps too"
            assert np.array_equal(rl.max_abs[-1], np.max(np.abs(run.drift), axis=0))
            assert c.runs[label].meta["max_drift_per_joint_full"] == np.max(np.abs(run.drift), axis=0).tolist()
    with open(p, "rb") as f:
        summary = make_reader(f).get_summary()
    wrenches = [cid for cid, ch in summary.channels.items() if ch.topic.endswith("/wrenches")]
    assert len(wrenches) == len(results), "the loads: one topic per case"
    assert all(summary.statistics.channel_message_counts[cid] == 1 for cid in wrenches), "and one message"


def test_non_finite_values_are_null(results, scenario, tmp_path):
    from mcap.reader import make_reader

    from eqcheck.sim.mcap_log import write_log

    r = results[0]
    q = np.array(r.analytic.q)
    drift = np.array(r.analytic.drift)
    q[5:, 0] = np.nan
    drift[5:, 0] = np.inf
    bad = dataclasses.replace(r, analytic=dataclasses.replace(r.analytic, q=q, drift=drift))
    p = write_log([bad], scenario=scenario, log_dir=tmp_path)
    with open(p, "rb") as f:
        for _, ch, msg in make_reader(f, validate_crcs=True).iter_messages():
            _strict_json(msg.data)  # valid JSON everywhere
    log = load_log(p)
    rl = log[r.case.name].analytic  # the default (auto) schedule: steps 0, 1, 2, 4 before the NaN
    late = rl.step >= 5
    assert late.any() and np.isnan(rl.q[late, 0]).all() and np.isnan(rl.drift[late, 0]).all()
    assert (~late).sum() >= 3
    assert np.array_equal(rl.q[~late], q[rl.step[~late]]) and np.array_equal(rl.q[:, 1], q[rl.step, 1])


def test_interrupted_write_leaves_no_complete_looking_file(results, scenario, tmp_path, monkeypatch):
    import zstandard

    from eqcheck.sim.mcap_log import write_log

    original = zstandard.compress
    calls = {"n": 0}
    during = {}

    def failing(*a, **k):  # the crash comes while compressing the third chunk: two are on disk
        calls["n"] += 1
        if calls["n"] == 3:
            during["files"] = sorted(x.name for x in tmp_path.iterdir())
            partial = next(tmp_path.iterdir())
            during["size"] = partial.stat().st_size
            with pytest.raises(InputError):
                load_log(partial)  # the file being written does not read as a log
            raise RuntimeError("simulated crash mid-write")
        return original(*a, **k)

    monkeypatch.setattr(zstandard, "compress", failing)
    with pytest.raises(RuntimeError, match="simulated crash"):
        write_log(results, scenario=scenario, log_dir=tmp_path, decimate=1, chunk_size=32 * 1024)
    assert calls["n"] == 3 and during["size"] > 2 * 4096, "the crash came mid-write, after two chunks"
    assert len(during["files"]) == 1
    name = during["files"][0]
    assert name.startswith(".") and name.endswith(".mcap.partial")
    assert list(tmp_path.iterdir()) == [], "the partial file is removed, no .mcap appears"


def test_two_logs_never_collide(results, scenario, tmp_path):
    from eqcheck.sim.mcap_log import write_log

    a = write_log(results[:1], scenario=scenario, log_dir=tmp_path, name="same.mcap")
    b = write_log(results[:1], scenario=scenario, log_dir=tmp_path, name="same.mcap")
    assert a != b and a.exists() and b.exists()
    assert a.name.startswith(SCENARIO.stem) is False  # explicit name kept
    c = write_log(results[:1], scenario=scenario, log_dir=tmp_path)
    assert c.name.startswith("scenario-") and c.suffix == ".mcap"


# -- damaged files ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("cut", [0.5, 0.999, 40, -1])
def test_truncated_log_is_input_error(log_path, tmp_path, cut):
    data = log_path.read_bytes()
    n = int(len(data) * cut) if isinstance(cut, float) else (cut if cut > 0 else len(data) + cut)
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[:n])
    with pytest.raises(InputError, match="truncated|not completely written|corrupt") as e:
        load_log(p)
    assert "\n" not in str(e.value) and str(p) in str(e.value)


def test_corrupt_byte_is_input_error_and_partial_reads_the_rest(log_path, tmp_path):
    data = bytearray(log_path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    p = tmp_path / "flip.mcap"
    p.write_bytes(bytes(data))
    with pytest.raises(InputError, match="CRC"):
        load_log(p)
    part = load_log(p, partial=True)
    assert not part.complete and part.problems


def test_truncated_log_partial_read_keeps_intact_chunks(results, scenario, tmp_path):
    from eqcheck.sim.mcap_log import write_log

    p = write_log(results, scenario=scenario, log_dir=tmp_path, chunk_size=64 * 1024)
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    log = load_log(cut, partial=True)
    assert not log.complete
    got = [rl for c in log for rl in c.runs.values()]
    assert got, "something was recovered"
    for c in log:
        r = next(x for x in results if x.case.name == c.name)
        for label, rl in c.runs.items():
            run = dict(_runs(r))[label]
            assert np.array_equal(rl.q, run.q[rl.step]), "what is read is right"


def test_not_an_mcap_or_not_ours(tmp_path, results, scenario):
    p = tmp_path / "x.mcap"
    p.write_text("hello")
    with pytest.raises(InputError, match="not an MCAP"):
        load_log(p)
    with pytest.raises(InputError, match="cannot read|no such"):
        load_log(tmp_path / "missing.mcap")
    from mcap.writer import Writer

    q = tmp_path / "foreign.mcap"
    with open(q, "wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    with pytest.raises(InputError, match="not an eqcheck log"):
        load_log(q)


# -- analyses from the stored M and K ------------------------------------------------------------------------------
def test_stability_recomputed_from_log_agrees_with_simulator(log_path, results):
    log = load_log(log_path)
    kinds, differs = set(), set()
    for r in results:
        # the simulator judges with the stiffness of the loads as MuJoCo applies them (constant xfrc_applied)
        st = stability(log[r.case.name].M, log[r.case.name].K_simulated)
        assert st.kind == r.stability.kind
        assert st.growth_rate == pytest.approx(r.stability.growth_rate, rel=1e-9, abs=1e-12)
        kinds.add(st.kind)
        # with K (the loads following their points) a case with a force off its body's centre of mass differs
        st_k = stability(log[r.case.name].M, log[r.case.name].K)
        differs.add(abs(st_k.growth_rate - st.growth_rate) > 1e-3 * max(st.growth_rate, 1.0))
    assert kinds == {"stable", "unstable"}
    assert differs == {True, False}, "the fixture tells K and K_simulated apart"
    assert stability(np.eye(2), np.zeros((2, 2))).kind == "marginal"
    assert stability(np.eye(1), -4 * np.eye(1)).growth_rate == pytest.approx(2.0)


def test_rotation_to_foxglove_quaternion():
    from eqcheck.models.transforms import quat_to_mat
    from eqcheck.sim.mcap_log.scene import quat_from_x, quat_xyzw

    rng = np.random.default_rng(3)
    qs = rng.normal(size=(200, 4))
    qs[:4] = [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1e-9, 1, 1, 0]]  # half turns: w ~ 0
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    R = np.array([quat_to_mat(q) for q in qs])
    got = quat_xyzw(R)
    want = qs[:, [1, 2, 3, 0]]
    one_by_one = np.array([quat_xyzw(m[None])[0] for m in R])  # the plain-float path for few matrices
    assert np.abs(one_by_one - got).max() < 1e-15
    err = np.minimum(np.abs(got - want).max(axis=1), np.abs(got + want).max(axis=1))
    assert err.max() < 1e-9
    for v in ([1, 0, 0], [0, 2, 0], [-3, 0, 0], [1, -1, 2]):
        x, y, z, w = quat_from_x(v)
        rot = quat_to_mat([w, x, y, z])
        np.testing.assert_allclose(rot[:, 0], np.asarray(v) / np.linalg.norm(v), atol=1e-12)


# -- the JSON encoder: floats read back bit for bit, non-finite values as null -------------------------------------
def test_json_floats_round_trip_bit_for_bit():
    """orjson's shortest float text reads back as the same double for every kind of double: random bit patterns
    over all exponents, subnormals, the extremes, -0.0; NaN and Infinity are null (the log's contract)."""
    import struct

    from eqcheck.sim.mcap_log.text import json_bytes

    rng = np.random.default_rng(11)
    x = rng.integers(0, 2**64, size=300_000, dtype=np.uint64).view(np.float64)
    x = x[np.isfinite(x)]
    sub = rng.integers(1, 2**52, size=50_000, dtype=np.uint64).view(np.float64)  # every subnormal exponent
    tiny = np.finfo(float).smallest_subnormal
    edges = np.array([0.0, -0.0, tiny, -tiny, np.finfo(float).smallest_normal, np.nextafter(np.finfo(float).smallest_normal, 0),
                      np.finfo(float).max, -np.finfo(float).max, np.finfo(float).eps, 1e-5, 1e16, 1e22, 1e21, 0.1, 1 / 3,
                      2.0**53, 2.0**53 + 2, 123456789012345.0])
    x = np.concatenate([x, sub, -sub, edges])
    for encoded in (json_bytes(x), json_bytes(x.tolist())):  # a numpy array and plain floats
        back = json.loads(encoded)
        assert all(type(v) is float for v in back), "every double is written as a JSON number with a fraction or exponent"
        assert np.array_equal(np.array(back).view(np.uint64), x.view(np.uint64))
    assert struct.pack("<d", json.loads(json_bytes(-0.0))) == struct.pack("<d", -0.0)
    # non-finite: null, in arrays, lists, dicts and numpy scalars alike
    bad = [np.nan, np.inf, -np.inf]
    assert json.loads(json_bytes(bad)) == [None] * 3
    assert json.loads(json_bytes(np.array(bad))) == [None] * 3
    assert json.loads(json_bytes({"a": np.float64(np.nan), "b": np.float32(1.5), "c": np.int64(3)})) == {
        "a": None, "b": 1.5, "c": 3}
    assert b"NaN" not in json_bytes(bad) and b"Infinity" not in json_bytes(np.array(bad))
    # negative control: Python's repr text of a float is another spelling of the same value, never another value
    assert json_bytes(1e-5) == b"0.00001" and json.loads(json_bytes(1e-5)) == 1e-5
    # what orjson refuses (an int beyond 64 bits, a non-contiguous array) still becomes JSON
    assert json.loads(json_bytes({"n": 2**70, "a": np.arange(6.0)[::2]})) == {"n": 2**70, "a": [0.0, 2.0, 4.0]}


def test_writer_uses_only_mcap_public_api():
    """No private attribute of mcap's Writer (``_Writer__...``) is touched anywhere in the package."""
    import re

    import eqcheck.sim.mcap_log as pkg

    for path in Path(pkg.__file__).parent.glob("*.py"):
        text = path.read_text()
        assert not re.search(r"_Writer__|__chunk_builder|record_writer|message_indices", text), path.name


def test_collector_paused_while_writing_and_restored(results, scenario, tmp_path, monkeypatch):
    """The cyclic collector is off while the log is formatted and written, and as it was afterwards: on again
    after a log, after a failed log, and still off for a caller that had turned it off."""
    import gc

    import eqcheck.sim.mcap_log.write as W

    seen = []
    original = W.scene_bytes

    def spy(*a, **k):
        seen.append(gc.isenabled())
        if fail:
            raise RuntimeError("simulated failure mid-write")
        return original(*a, **k)

    monkeypatch.setattr(W, "scene_bytes", spy)
    assert gc.isenabled(), "the test starts with the collector on (the control: else no pause could be seen)"
    fail = False
    W.write_log(results[:2], scenario=scenario, log_dir=tmp_path / "a")
    assert seen and not any(seen) and gc.isenabled()
    fail = True
    with pytest.raises(RuntimeError, match="simulated failure"):
        W.write_log(results[:2], scenario=scenario, log_dir=tmp_path / "b")
    assert gc.isenabled() and list((tmp_path / "b").iterdir()) == []
    fail = False
    gc.disable()
    try:
        W.write_log(results[:2], scenario=scenario, log_dir=tmp_path / "c")
        assert not gc.isenabled(), "a caller's disabled collector is not turned on"
    finally:
        gc.enable()


def test_per_step_float_texts_round_trip_bit_for_bit():
    """`float_texts` / `texts_batch` (the per-step topics' numbers, one orjson pass): every double reads back bit
    for bit (random bit patterns of every exponent, subnormals, 1e-300, 1e22, -0.0, the extremes), NaN and
    Infinity are null as the old writer wrote them, each column of each matrix in its place, constant columns
    as one literal; a deliberately wrong value is told apart."""
    from eqcheck.sim.mcap_log.text import float_texts, lit, texts_batch

    rng = np.random.default_rng(5)
    x = rng.integers(0, 2**64, size=200_000, dtype=np.uint64).view(np.float64)
    x = x[np.isfinite(x)]
    sub = rng.integers(1, 2**52, size=20_000, dtype=np.uint64).view(np.float64)
    edges = np.array([0.0, -0.0, 1e-300, -1e-300, 1e22, 1e21, 1e16, 1e-5, 1e-7, 5e-324, np.finfo(float).max,
                      -np.finfo(float).max, np.finfo(float).smallest_normal, 0.1, 1 / 3, 2.0**53 + 2])
    x = np.concatenate([x, sub, -sub, edges])
    texts = float_texts(x)
    assert len(texts) == len(x)
    back = np.array([json.loads(t) for t in texts])
    assert back.dtype == float and np.array_equal(back.view(np.uint64), x.view(np.uint64))
    assert all(lit(v) == t for v, t in zip(x[-200:].tolist(), texts[-200:])), "one number spelled as in bulk"
    assert texts[len(x) - len(edges) + 1] == "-0.0"
    # non-finite: null, as the old writer's repr path wrote them
    assert float_texts(np.array([np.nan, np.inf, -np.inf, 1.0])) == ["null", "null", "null", "1.0"]
    assert lit(np.nan) == lit(np.inf) == lit(-np.inf) == "null" and float_texts(np.zeros(0)) == []
    # the batch: R x n x k, column j of matrix r in its place; constant columns (bit for bit) one literal
    V = x[:4 * 7 * 3].reshape(4, 7, 3).copy()
    V[1, :, 2] = -0.0
    V[2, :, 0] = np.nan
    V[3, 4, 1] = np.inf
    got = texts_batch(V)
    for r in range(4):
        for j in range(3):
            col = got[r][j]
            if r == 1 and j == 2:
                assert col == "-0.0"
            elif r == 2 and j == 0:
                assert col == "null"
            else:
                assert isinstance(col, list) and len(col) == 7
                vals = np.array([np.nan if t == "null" else json.loads(t) for t in col])
                want = np.where(np.isfinite(V[r, :, j]), V[r, :, j], np.nan)
                assert np.array_equal(vals, want, equal_nan=True)
                assert np.array_equal(vals[np.isfinite(vals)].view(np.uint64),
                                      want[np.isfinite(want)].view(np.uint64))
    assert got[3][1][4] == "null"
    # a constant column of 0.0 next to -0.0 rows is not constant (bits differ), and is kept exact
    W = np.zeros((1, 3, 1))
    W[0, 1, 0] = -0.0
    assert texts_batch(W)[0][0] == ["0.0", "-0.0", "0.0"]
    # negative control: the neighbouring double reads back as another value
    wrong = np.nextafter(x[:1000], np.inf)
    assert not np.array_equal(np.array([json.loads(t) for t in float_texts(wrong)]).view(np.uint64),
                              x[:1000].view(np.uint64))


def test_running_max_covers_unlogged_steps_and_nan(results, scenario, tmp_path):
    """The drift messages' running max of |drift| is over every step, the unlogged ones too, NaN (diverged)
    skipped; the metadata's max up to the horizon propagates NaN (null) and its full-run max skips it. A spike at
    an unlogged step and a NaN between logged steps; the control: the logged steps alone miss the spike."""
    from eqcheck.sim.mcap_log import write_log

    r = next(r for r in results if r.arm.nq >= 2)
    drift = np.array(r.analytic.drift)
    drift[10, 1] = -5.0  # not a multiple of 7: never logged with decimate=7
    drift[12:, 0] = np.nan
    bad = dataclasses.replace(r, analytic=dataclasses.replace(r.analytic, drift=drift))
    p = write_log([bad], scenario=scenario, log_dir=tmp_path, decimate=7)
    c = load_log(p)[r.case.name]
    rl = c.runs["analytic"]
    assert 10 not in rl.step.tolist() and 12 not in rl.step.tolist()
    absd = np.abs(drift)
    assert np.array_equal(rl.max_abs, np.fmax.accumulate(absd, axis=0)[rl.step])
    assert rl.max_abs[-1, 1] == 5.0 and np.isfinite(rl.max_abs[:, 0]).all()
    assert np.max(absd[rl.step, 1]) < 5.0, "control: sampling the logged steps would miss the spike"
    time = np.asarray(r.analytic.time)
    k_h = int(np.searchsorted(time, r.analytic.verdict.horizon + 1e-12, side="right"))
    want = np.maximum.accumulate(absd, axis=0)[k_h - 1]
    meta = c.runs["analytic"].meta
    assert [None if np.isnan(x) else x for x in want.tolist()] == meta["max_drift_per_joint"]
    assert k_h - 1 < 12 or meta["max_drift_per_joint"][0] is None
    assert meta["max_drift_per_joint_full"] == np.fmax.reduce(absd, axis=0).tolist()


def test_cases_sharing_loads_share_scene_text_but_not_names(results, scenario, tmp_path):
    """Cases with the same loads reuse one load-entity text (`scene._load_entities`, cached per arm and loads);
    each case's scene is the one it gets written alone, its own name in it. Control: loads that differ only by
    the sign of a zero (-0.0) are not taken for the same (their text differs)."""
    from mcap.reader import make_reader

    import eqcheck.sim.mcap_log.scene as S
    from eqcheck.sim.mcap_log import write_log

    r = next(r for r in results if r.loads and any(c == 0.0 for c in r.loads[0].force))
    twin = dataclasses.replace(r, case=dataclasses.replace(r.case, name=r.case.name + "_twin"))
    k = next(i for i, c in enumerate(r.loads[0].force) if c == 0.0)
    force = list(r.loads[0].force)
    force[k] = -0.0
    signed = dataclasses.replace(r, case=dataclasses.replace(r.case, name=r.case.name + "_signed"),
                                 loads=(dataclasses.replace(r.loads[0], force=tuple(force)),) + tuple(r.loads[1:]))

    def scenes(path):
        with open(path, "rb") as f:
            return {ch.topic: json.loads(m.data) for _, ch, m in make_reader(f).iter_messages()
                    if ch.topic.endswith("/scene")}

    built = []
    original = S._load_entities
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(S, "_load_entities", lambda *a: built.append(a[0].case.name) or original(*a))
        together = scenes(write_log([r, twin, signed], scenario=scenario, log_dir=tmp_path / "all", claimed=False))
    assert built == [r.case.name, signed.case.name], "the twin reuses the first case's text, the -0.0 one does not"
    for x in (r, twin, signed):
        alone = scenes(write_log([x], scenario=scenario, log_dir=tmp_path / x.case.name, claimed=False))
        (topic, scene), = alone.items()
        assert together[topic] == scene
        loads = [e for e in scene["entities"] if e["id"].startswith("load")]
        assert loads and all({"key": "case", "value": x.case.name} in e["metadata"] for e in scene["entities"])
    sign = [e for e in together[f"/{signed.case.name}/scene"]["entities"] if e["id"] == "load0"][0]
    assert {"key": "force_N", "value": str(force)} in sign["metadata"]


def test_metadata_texts_are_json_text_of_each_value():
    """`json_texts` (the metadata records' values) is `json_text` of every value, the fallback for what orjson
    refuses (an int beyond 64 bits) included; non-finite values null."""
    from eqcheck.sim.mcap_log.text import json_text, json_texts

    d = {"a": 1e-5, "b": [np.nan, 2.5], "c": np.arange(3.0), "d": {"x": None, 3: "y"}, "e": "t\u00e9xt"}
    assert json_texts(d) == {k: json_text(v) for k, v in d.items()}
    assert json_texts(d)["b"] == "[null,2.5]" and list(json_texts(d)) == list(d)
    big = dict(d, n=2**70)
    got = json_texts(big)
    assert got == {k: json_text(v) for k, v in big.items()} and json.loads(got["n"]) == 2**70
    assert json.loads(got["a"]) == 1e-5 and json.loads(got["c"]) == [0.0, 1.0, 2.0]


def test_max_drift_up_to_the_horizon_only(results, scenario, tmp_path):
    """The metadata's max |drift| per joint is over the steps up to the verdict's horizon (a spike just after it
    is left out, NaN before it is kept), the full-run max and the messages' running max over every step; a
    horizon at t = 0 gives the first state's."""
    from eqcheck.sim.mcap_log import write_log

    r = next(r for r in results if r.arm.nq >= 2)
    time = np.asarray(r.analytic.time)
    drift = np.array(r.analytic.drift)
    drift[12, 0] = np.nan
    drift[31, 1] = 7.0  # just after the horizon (step 30), not logged with decimate=7
    drift[29, 1] = -6.0  # just before it, not logged either
    cases = []
    for name, horizon in (("h30", time[30]), ("h0", 0.0)):
        v = dataclasses.replace(r.analytic.verdict, horizon=float(horizon))
        cases.append(dataclasses.replace(r, case=dataclasses.replace(r.case, name=name),
                                         analytic=dataclasses.replace(r.analytic, drift=drift, verdict=v)))
    log = load_log(write_log(cases, scenario=scenario, log_dir=tmp_path, decimate=7, claimed=False))
    meta = log["h30"].runs["analytic"].meta
    assert meta["max_drift_per_joint"] == [None, 6.0]
    assert meta["max_drift_per_joint_full"] == np.fmax.reduce(np.abs(drift), axis=0).tolist()
    assert meta["max_drift_per_joint_full"][1] == 7.0, "control: the full-run max sees the spike after the horizon"
    rl = log["h30"].runs["analytic"]
    assert np.array_equal(rl.max_abs, np.fmax.accumulate(np.abs(drift), axis=0)[rl.step])
    assert log["h0"].runs["analytic"].meta["max_drift_per_joint"] == np.abs(drift[0]).tolist()


def test_writing_a_log_imports_no_numpy_ma(tmp_path):
    """The log's own code never calls what imports numpy.ma (np.unique's first call: ~8 ms of every logged run).
    A fresh process checks and logs a scenario; the control: np.unique there does import it."""
    import subprocess
    import sys

    code = ("import sys\nfrom pathlib import Path\nfrom eqcheck.models.scenario import load_scenario\n"
            "from eqcheck.sim.check import check_scenario\nsc = load_scenario(Path(sys.argv[1]))\n"
            "res = check_scenario(sc)\nbefore = 'numpy.ma' in sys.modules\n"
            "from eqcheck.sim.mcap_log import write_log\nwrite_log(res, scenario=sc, log_dir=Path(sys.argv[2]))\n"
            "after = 'numpy.ma' in sys.modules\nimport numpy as np\nnp.unique(np.arange(3))\n"
            "print(before, after, 'numpy.ma' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-P", "-c", code, str(SCENARIO), str(tmp_path)], capture_output=True,
                         text=True, check=True).stdout.split()
    assert out == ["False", "False", "True"], out
