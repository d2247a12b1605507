"""Foxglove: the embedded schemas are Foxglove's published ones (structurally), every logged message
validates against its schema, and the shipped layout opens a real log's topics in panels that exist.

No network: ``tests/data/foxglove_schemas.json`` holds a normalised fingerprint of the published files
(repository, path and commit in its ``source``), made with `fingerprint` below.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from eqcheck.sim.mcap_log.schemas import DELETION_TYPE, LINE_TYPE, SCHEMAS

DATA = Path(__file__).parent / "data" / "foxglove_schemas.json"
FIXTURES = Path(__file__).parent / "fixtures_logs"
FOXGLOVE = ("foxglove.SceneUpdate", "foxglove.FrameTransforms", "foxglove.JointStates")

ORDER = ("title", "type", "minimum", "maximum", "contentEncoding", "const", "oneOf", "required")
IGNORED = {"description", "$comment", "properties", "items"}


def describe(node: dict) -> str:
    """One schema node's structure as text: title, type, bounds, encoding, enum constants, sorted required;
    any other key is named UNKNOWN (so that nothing structural is silently ignored)."""
    extra = sorted(set(node) - IGNORED - set(ORDER))
    parts = []
    for k in ORDER + tuple(extra):
        if k not in node:
            continue
        v = node[k]
        if k == "oneOf":
            v = [[c.get("title"), c.get("const")] for c in v]
        elif k == "required":
            v = sorted(v)
        elif k in extra:
            k = "UNKNOWN:" + k
        parts.append(f"{k}={json.dumps(v, separators=(',', ':'))}")
    return " ".join(parts)


def fingerprint(node: dict, path: str = "") -> dict:
    """{path: describe(node)} over the whole tree ('/field', '[]' for array items), sorted by path."""
    out = {path or "/": describe(node)}
    for name, sub in node.get("properties", {}).items():
        out.update(fingerprint(sub, f"{path}/{name}"))
    if "items" in node:
        out.update(fingerprint(node["items"], f"{path}[]"))
    return dict(sorted(out.items()))


@pytest.fixture(scope="module")
def published():
    return json.loads(DATA.read_text())


# ---------------------------------------------------------------------------------- the schemas
@pytest.mark.parametrize("name", FOXGLOVE)
def test_embedded_schema_is_foxgloves_published_one(name, published):
    want = published["schemas"][name]
    got = fingerprint(SCHEMAS[name])
    missing = sorted(set(want) - set(got))
    extra = sorted(set(got) - set(want))
    differ = [f"{p}: {got[p]}  (published: {want[p]})" for p in want if p in got and got[p] != want[p]]
    assert not (missing or extra or differ), (f"missing {missing[:8]}; extra {extra[:8]}; differ {differ[:8]}; "
                                              f"source {published['source']['files'][name]}")


def test_the_fingerprint_records_where_it_came_from(published):
    files = published["source"]["files"]
    assert set(files) == set(FOXGLOVE) == set(published["schemas"])
    for f in files.values():
        assert f["path"].startswith("schemas/jsonschema/") and len(f["commit"]) == 40
    scene = published["schemas"]["foxglove.SceneUpdate"]
    # what the issue asked for is in the published structure (so in ours): complete primitives, enums, bounds
    for prim in ("cubes", "cylinders", "triangles", "models", "texts", "lines", "arrows", "spheres"):
        assert "required=" in scene[f"/entities[]/{prim}[]"]
    assert '"LINE_LIST",2' in scene["/entities[]/lines[]/type"]
    assert '"ALL",1' in scene["/deletions[]/type"]
    assert scene["/entities[]/lifetime/nsec"].endswith("minimum=0 maximum=999999999")


@pytest.mark.parametrize("change", ["drop nsec bound", "drop a required field", "change an enum constant",
                                    "bare primitive", "unknown keyword", "rename a field"])
def test_the_comparison_catches_a_structural_difference(change, published):
    """Negative controls: each change to SceneUpdate's structure changes its fingerprint."""
    s = copy.deepcopy(SCHEMAS["foxglove.SceneUpdate"])
    entity = s["properties"]["entities"]["items"]
    if change == "drop nsec bound":
        del entity["properties"]["lifetime"]["properties"]["nsec"]["maximum"]
    elif change == "drop a required field":
        entity["properties"]["cubes"]["items"]["required"].remove("size")
    elif change == "change an enum constant":
        entity["properties"]["lines"]["items"]["properties"]["type"]["oneOf"][2]["const"] = 3
    elif change == "bare primitive":
        entity["properties"]["models"]["items"] = {"title": "foxglove.ModelPrimitive", "type": "object"}
    elif change == "unknown keyword":
        entity["properties"]["frame_id"]["minLength"] = 1
    else:
        props = entity["properties"]["cylinders"]["items"]["properties"]
        props["bottom"] = props.pop("bottom_scale")
    assert fingerprint(s) != published["schemas"]["foxglove.SceneUpdate"]
    assert fingerprint(SCHEMAS["foxglove.SceneUpdate"]) == published["schemas"]["foxglove.SceneUpdate"]


def test_enum_constants_are_exported():
    assert LINE_TYPE == {"LINE_STRIP": 0, "LINE_LOOP": 1, "LINE_LIST": 2}
    assert DELETION_TYPE == {"MATCHING_ID": 0, "ALL": 1}


# ---------------------------------------------------------------------------------- the messages
@pytest.fixture(scope="module")
def log_file(tmp_path_factory):
    from eqcheck.models.scenario import load_scenario
    from eqcheck.sim.check import check_scenario
    from eqcheck.sim.mcap_log import write_log

    sc = load_scenario(FIXTURES / "scenario.toml")
    return write_log(check_scenario(sc), scenario=sc, log_dir=tmp_path_factory.mktemp("logs"))


def _messages(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {sid: json.loads(s.data) for sid, s in summary.schemas.items()}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            yield channel.topic, schemas[schema.id], json.loads(message.data)


def test_every_logged_message_validates_against_its_schema(log_file):
    jsonschema = pytest.importorskip("jsonschema")
    seen = set()
    validators = {}
    for topic, schema, msg in _messages(log_file):
        v = validators.setdefault(schema["title"], jsonschema.Draft202012Validator(schema))
        errors = sorted(v.iter_errors(msg), key=str)
        assert not errors, f"{topic}: {errors[0].message} at {list(errors[0].absolute_path)}"
        seen.add(schema["title"])
    assert set(FOXGLOVE) <= seen


PENDULUM = Path(__file__).resolve().parent.parent / "models" / "pendulum.toml"


@pytest.fixture(scope="module")
def diverged_log(tmp_path_factory):
    """A log whose claimed run diverges: 1e9 N m on a pendulum, MuJoCo stops it (NaN from there on)."""
    from eqcheck.models.scenario import load_scenario
    from eqcheck.sim.check import check_scenario
    from eqcheck.sim.mcap_log import write_log

    d = tmp_path_factory.mktemp("diverged")
    (d / "s.toml").write_text(f'model = "{PENDULUM.as_posix()}"\n[units]\nangle = "deg"\n[check]\nduration = 3.0\n'
                              '[[case]]\nname = "fling"\nq = [30]\ntau_claimed = [1e9]\n')
    sc = load_scenario(d / "s.toml")
    (r,) = check_scenario(sc)
    assert not np.isfinite(r.claimed.q).all(), "the fixture diverges"
    return r, write_log([r], scenario=sc, log_dir=d)


def test_a_diverged_run_validates_against_foxgloves_schemas(diverged_log):
    """JointState's position/velocity/effort are optional numbers (never null): a non-finite value is left out;
    a transform whose pose is not finite is not published; the drift topic keeps its documented null."""
    jsonschema = pytest.importorskip("jsonschema")
    from eqcheck.analysis.drift_log import load_log

    r, path = diverged_log
    by_topic: dict = {}
    for topic, schema, msg in _messages(path):
        errors = list(jsonschema.Draft202012Validator(schema).iter_errors(msg))
        assert not errors, f"{topic}: {errors[0].message} at {list(errors[0].absolute_path)}"
        by_topic.setdefault(topic, []).append(msg)
    states = by_topic["/fling/claimed/joint_states"]
    left_out = [m for m in states if "position" not in m["joints"][0]]
    assert left_out and all(set(m["joints"][0]) == {"name", "effort"} for m in left_out)
    assert all(isinstance(m["joints"][0]["position"], float) for m in states if m not in left_out)
    assert any(m["joints"][0]["drift"] is None for m in by_topic["/fling/claimed/drift"]), "drift: null kept"
    t_nan = float(np.asarray(r.claimed.time)[~np.isfinite(r.claimed.q).all(axis=1)][0])
    tf_times = [m["transforms"][0]["timestamp"]["sec"] + 1e-9 * m["transforms"][0]["timestamp"]["nsec"]
                for m in by_topic["/fling/claimed/tf"]]
    assert len(tf_times) > 2 and max(tf_times) < t_nan < float(r.claimed.time[-1]), \
        "transforms while the run moves, none once it diverged (not even the last step)"
    # read back: a left-out value is NaN, as a null was
    rl = load_log(path)["fling"].claimed
    q = np.asarray(r.claimed.q)[rl.step]
    assert np.array_equal(rl.q, q, equal_nan=True) and np.isnan(rl.q).any()
    assert np.array_equal(rl.qdot, np.asarray(r.claimed.qdot)[rl.step], equal_nan=True)


def test_foxgloves_joint_state_refuses_null(diverged_log):
    """Negative control: the representation used before (null for a diverged value) does not validate."""
    jsonschema = pytest.importorskip("jsonschema")
    _, path = diverged_log
    msg = next(m for t, _, m in _messages(path) if t == "/fling/claimed/joint_states")
    v = jsonschema.Draft202012Validator(SCHEMAS["foxglove.JointStates"])
    assert v.is_valid(msg)
    msg["joints"][0]["position"] = None
    assert not v.is_valid(msg)


def test_the_schemas_refuse_what_foxglove_refuses(log_file):
    """Negative controls of the validation: a line type that is not a LineType, an nsec of a whole second,
    a cube without its size."""
    jsonschema = pytest.importorskip("jsonschema")
    scene = next(msg for topic, schema, msg in _messages(log_file) if schema["title"] == "foxglove.SceneUpdate")
    v = jsonschema.Draft202012Validator(SCHEMAS["foxglove.SceneUpdate"])
    assert v.is_valid(scene)
    bad = copy.deepcopy(scene)
    line = next(e for e in bad["entities"] if e["lines"])["lines"][0]
    assert line["type"] == LINE_TYPE["LINE_LIST"]
    line["type"] = 7
    assert not v.is_valid(bad)
    bad = copy.deepcopy(scene)
    bad["entities"][0]["lifetime"]["nsec"] = 1_000_000_000
    assert not v.is_valid(bad)
    bad = copy.deepcopy(scene)
    bad["entities"][0]["cubes"] = [{"pose": line["pose"], "color": {"r": 1, "g": 0, "b": 0, "a": 1}}]
    assert not v.is_valid(bad)


# ---------------------------------------------------------------------------------- the layout
REPO = Path(__file__).resolve().parent.parent
LAYOUT = REPO / "docs" / "foxglove" / "eqcheck-layout.json"
SHIPPED_SCENARIO = REPO / "models" / "scenarios" / "seed_report.toml"
# Foxglove's built-in panel types (foxglove/studio, packages/studio-base/src/panels/index.ts: `type` of each
# PanelInfo): what a layout's panel ids ("<type>!<suffix>") may start with
FOXGLOVE_PANEL_TYPES = {"3D", "DiagnosticStatusPanel", "DiagnosticSummary", "ImageViewPanel", "Indicator", "Gauge",
                        "Teleop", "map", "Parameters", "Plot", "Publish", "RawMessages", "RosOut",
                        "StateTransitions", "Table", "URDFViewer", "TopicGraph", "SourceInfo",
                        "GlobalVariableSliderPanel", "NodePlayground", "Tab", "website"}
_STEP = __import__("re").compile(r'\.(\w+)|\[:\]|\[(\d+)\]|\{(\w+)==("(?:[^"\\]|\\.)*"|-?\d+(?:\.\d+)?)\}')


def _resolve(path: str, topics) -> tuple[str, str]:
    """A message path's topic (the longest logged topic it starts with) and the rest."""
    best = max((t for t in topics if path == t or path.startswith(t + ".")), key=len, default=None)
    assert best is not None, f"{path}: no logged topic"
    return best, path[len(best):]


def _evaluate(rest: str, message) -> list:
    """Evaluate the message-path subset the layout uses (.field, [:], [i], {field==value}) on a message."""
    values, pos = [message], 0
    while pos < len(rest):
        m = _STEP.match(rest, pos)
        assert m, f"unsupported message path syntax at {rest[pos:]!r}"
        field, index, key, literal = m.groups()
        if field is not None:
            values = [v[field] for v in values if isinstance(v, dict) and field in v]
        elif m.group(0) == "[:]":
            values = [x for v in values if isinstance(v, list) for x in v]
        elif index is not None:
            values = [v[int(index)] for v in values if isinstance(v, list) and int(index) < len(v)]
        else:
            want = json.loads(literal)
            values = [v for v in values if isinstance(v, dict) and v.get(key) == want]
        pos = m.end()
    return values


def _panels(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    assert set(tree) <= {"first", "second", "direction", "splitPercentage"} and tree["direction"] in ("row",
                                                                                                       "column")
    return _panels(tree["first"]) + _panels(tree["second"])


@pytest.fixture(scope="module")
def shipped_log(tmp_path_factory):
    """A log of the shipped seed-report scenario (what `eqcheck run` writes by default), decoded by topic."""
    from eqcheck.models.scenario import load_scenario
    from eqcheck.sim.check import check_scenario
    from eqcheck.sim.mcap_log import write_log

    sc = load_scenario(SHIPPED_SCENARIO)
    path = write_log(check_scenario(sc), scenario=sc, log_dir=tmp_path_factory.mktemp("seed"))
    by_topic: dict = {}
    for topic, schema, msg in _messages(path):
        by_topic.setdefault(topic, (schema["title"], []))[1].append(msg)
    return sc, path, by_topic


def layout_problems(doc: dict, by_topic: dict) -> list[str]:
    """What in a layout does not match a log: unknown panels, topics or message paths that are not there."""
    out = []
    for key in ("configById", "layout", "globalVariables", "userNodes", "playbackConfig"):
        if key not in doc:
            out.append(f"no {key}")
    ids = _panels(doc["layout"])
    if sorted(ids) != sorted(doc["configById"]):
        out.append(f"panels in the tree {ids} != configured {list(doc['configById'])}")
    for pid, cfg in doc["configById"].items():
        kind = pid.split("!")[0]
        if kind not in FOXGLOVE_PANEL_TYPES:
            out.append(f"{pid}: no Foxglove panel type {kind!r}")
        if kind == "3D":
            for topic in cfg["topics"]:
                if topic not in by_topic:
                    out.append(f"{pid}: topic {topic} is not in the log")
                elif by_topic[topic][0] not in ("foxglove.SceneUpdate", "foxglove.FrameTransforms"):
                    out.append(f"{pid}: {topic} is {by_topic[topic][0]}, not a 3D topic")
            parents = {t["parent_frame_id"] for title, msgs in by_topic.values() if title == "foxglove.FrameTransforms"
                       for m in msgs for t in m["transforms"]}
            if cfg["followTf"] not in parents:
                out.append(f"{pid}: display frame {cfg['followTf']} is no frame of the log")
            children = {t["child_frame_id"] for title, msgs in by_topic.values()
                        if title == "foxglove.FrameTransforms" for m in msgs for t in m["transforms"]}
            for topic, setting in cfg["topics"].items():
                if setting.get("visible") and by_topic.get(topic, ("",))[0] == "foxglove.SceneUpdate":
                    lost = {e["frame_id"] for m in by_topic[topic][1] for e in m["entities"]} - children
                    if lost:
                        out.append(f"{pid}: {topic} draws in frames no transform gives: {sorted(lost)[:3]}")
        elif kind == "Plot":
            for p in cfg["paths"]:
                try:
                    topic, rest = _resolve(p["value"], by_topic)
                except AssertionError as e:
                    out.append(f"{pid}: {e}")
                    continue
                for msg in by_topic[topic][1][:3]:
                    vals = _evaluate(rest, msg)
                    if len(vals) != 1 or not isinstance(vals[0], (int, float)) or isinstance(vals[0], bool):
                        out.append(f"{pid}: {p['value']} gives {vals!r}, not one number")
                        break
        elif kind == "RawMessages":
            if cfg["topicPath"] not in by_topic:
                out.append(f"{pid}: topic {cfg['topicPath']} is not in the log")
    return out


def test_the_shipped_layout_opens_the_shipped_scenarios_log(shipped_log):
    from eqcheck.report.foxglove import PANEL_TYPES

    sc, _, by_topic = shipped_log
    doc = json.loads(LAYOUT.read_text())
    assert layout_problems(doc, by_topic) == []
    kinds = {pid.split("!")[0] for pid in doc["configById"]}
    assert kinds == set(PANEL_TYPES) == {"3D", "Plot", "RawMessages"}
    three_d = next(c for p, c in doc["configById"].items() if p.startswith("3D!"))
    first = sc.cases[0].name
    assert {f"/{first}/tf", f"/{first}/scene"} <= {t for t, s in three_d["topics"].items() if s["visible"]}
    plot = next(c for p, c in doc["configById"].items() if p.startswith("Plot!"))
    values = [p["value"] for p in plot["paths"]]
    joints = sc.arm(sc.cases[0]).joint_names
    for j in joints:  # each joint's drift, by name, and the running max and the tolerance
        assert f'/{first}/drift.joints[:]{{name=="{j}"}}.drift' in values
    assert f"/{first}/drift.max_abs" in values and f"/{first}/drift.tolerance" in values


def test_the_shipped_layout_is_what_the_code_makes():
    """docs/foxglove/eqcheck-layout.json is `layout` of the shipped scenario's first case (regenerate it with
    eqcheck.report.foxglove.layout_text(layout(SHIPPED_CASE, SHIPPED_JOINTS)) when the code changes)."""
    from eqcheck.models.scenario import load_scenario
    from eqcheck.report.foxglove import SHIPPED_CASE, SHIPPED_JOINTS, layout, layout_text

    sc = load_scenario(SHIPPED_SCENARIO)
    assert sc.cases[0].name == SHIPPED_CASE and tuple(sc.arm(sc.cases[0]).joint_names) == SHIPPED_JOINTS
    assert LAYOUT.read_text() == layout_text(layout(SHIPPED_CASE, SHIPPED_JOINTS))


def test_a_layout_for_any_case_of_a_log(shipped_log, tmp_path):
    """write_layout: the P-R arm's ex2-p5 (a slider and a hinge) gets a layout that matches the log too."""
    from eqcheck.report.foxglove import write_layout

    _, path, by_topic = shipped_log
    doc = json.loads(write_layout(path, "ex2-p5", tmp_path / "l.json").read_text())
    assert layout_problems(doc, by_topic) == []
    assert "/ex2-p5/scene" in json.dumps(doc) and "/ex1-p1/" not in json.dumps(doc)


@pytest.mark.parametrize("damage", ["joint name", "topic", "panel type", "display frame"])
def test_the_layout_check_catches_what_would_not_open(shipped_log, damage):
    """Negative controls: a joint the log does not have, a topic it does not have, a panel Foxglove does not
    have, a display frame that is not in the transforms."""
    _, _, by_topic = shipped_log
    doc = json.loads(LAYOUT.read_text())
    cfg = doc["configById"]
    if damage == "joint name":
        cfg["Plot!eqcheck"]["paths"][0]["value"] = cfg["Plot!eqcheck"]["paths"][0]["value"].replace("joint1", "elbow")
    elif damage == "topic":
        cfg["RawMessages!eqcheck"]["topicPath"] = "/ex1-p1/joint_state"
    elif damage == "panel type":
        cfg["3D Panel!eqcheck"] = cfg.pop("3D!eqcheck")
        doc["layout"]["first"] = "3D Panel!eqcheck"
    else:
        cfg["3D!eqcheck"]["followTf"] = "map"
    assert layout_problems(doc, by_topic)
