"""Foxglove: the embedded schemas are Foxglove's published ones (structurally), every logged message
validates against its schema, and the shipped layout opens a real log's topics in panels that exist.

No network: ``tests/data/foxglove_schemas.json`` holds a normalised fingerprint of the published files
(repository, path and commit in its ``source``), made with `fingerprint` below.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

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
