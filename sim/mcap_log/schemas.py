"""JSON Schemas of the log's topics: Foxglove's own (JointStates, FrameTransforms, SceneUpdate) and eqcheck's.

The Foxglove schemas are structurally Foxglove's published JSON schemas (foxglove/foxglove-sdk,
``schemas/jsonschema/*.json``): the same fields, types, titles, enum constants (``oneOf`` of
``const``), bounds (``nsec`` 0..999999999) and ``required`` lists; only the descriptions are left out.
They are built here from small parts (a Vector3, a Pose, a primitive...) as Foxglove's generator
composes them; ``tests/test_foxglove.py`` compares them with a fingerprint of the published files.
"""

from __future__ import annotations

__all__ = ["SCHEMAS", "LINE_TYPE", "DELETION_TYPE"]

_NUM = {"type": "number"}
_NUMN = {"type": ["number", "null"]}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_UINT = {"type": "integer", "minimum": 0}
_NSEC = {"type": "integer", "minimum": 0, "maximum": 999999999}
_T = {"type": "object", "title": "time", "properties": {"sec": _UINT, "nsec": _NSEC}}  # sec >= 0
_DURATION = {"type": "object", "title": "duration", "properties": {"sec": {"type": "integer"}, "nsec": _NSEC}}

LINE_TYPE = {"LINE_STRIP": 0, "LINE_LOOP": 1, "LINE_LIST": 2}  # foxglove.LineType
DELETION_TYPE = {"MATCHING_ID": 0, "ALL": 1}  # foxglove.SceneEntityDeletionType


def _message(title: str, fields: dict, required=None) -> dict:
    """An object schema; every field required unless ``required`` names the ones that are."""
    return {"title": title, "type": "object", "properties": fields,
            "required": list(fields) if required is None else list(required)}


def _array(items: dict) -> dict:
    return {"type": "array", "items": items}


def _enum(title: str, values: dict) -> dict:
    return {"title": title, "oneOf": [{"title": k, "const": v} for k, v in values.items()]}


_VEC3 = _message("foxglove.Vector3", {"x": _NUM, "y": _NUM, "z": _NUM})
_POINT3 = _message("foxglove.Point3", {"x": _NUM, "y": _NUM, "z": _NUM})
_QUAT = _message("foxglove.Quaternion", {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM})
_COLOR = _message("foxglove.Color", {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM})
_POSE = _message("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT})
_ARRAY3N = {"type": "array", "items": _NUMN, "minItems": 3, "maxItems": 3}

_PRIMITIVES = {  # SceneEntity's primitive lists, in Foxglove's order
    "arrows": _message("foxglove.ArrowPrimitive", {
        "pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM, "head_length": _NUM, "head_diameter": _NUM,
        "color": _COLOR}),
    "cubes": _message("foxglove.CubePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
    "spheres": _message("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
    "cylinders": _message("foxglove.CylinderPrimitive", {
        "pose": _POSE, "size": _VEC3, "bottom_scale": _NUM, "top_scale": _NUM, "color": _COLOR}),
    "lines": _message("foxglove.LinePrimitive", {
        "type": _enum("foxglove.LineType", LINE_TYPE), "pose": _POSE, "thickness": _NUM, "scale_invariant": _BOOL,
        "points": _array(_POINT3), "color": _COLOR, "colors": _array(_COLOR), "indices": _array(_UINT)}),
    "triangles": _message("foxglove.TriangleListPrimitive", {
        "pose": _POSE, "points": _array(_POINT3), "color": _COLOR, "colors": _array(_COLOR),
        "indices": _array(_UINT)}),
    "texts": _message("foxglove.TextPrimitive", {
        "pose": _POSE, "billboard": _BOOL, "font_size": _NUM, "scale_invariant": _BOOL, "color": _COLOR,
        "text": _STR}),
    "models": _message("foxglove.ModelPrimitive", {
        "pose": _POSE, "scale": _VEC3, "color": _COLOR, "override_color": _BOOL, "url": _STR, "media_type": _STR,
        "data": {"type": "string", "contentEncoding": "base64"}}),
}
_ENTITY = _message("foxglove.SceneEntity", {
    "timestamp": _T, "frame_id": _STR, "id": _STR, "lifetime": _DURATION, "frame_locked": _BOOL,
    "metadata": _array(_message("foxglove.KeyValuePair", {"key": _STR, "value": _STR})),
    **{k: _array(v) for k, v in _PRIMITIVES.items()}})
_DELETION = _message("foxglove.SceneEntityDeletion", {
    "timestamp": _T, "type": _enum("foxglove.SceneEntityDeletionType", DELETION_TYPE), "id": _STR})

SCHEMAS = {
    "foxglove.JointStates": {"title": "foxglove.JointStates",
                             "description": "The state of a set of joints at a given time.",
                             **_message("foxglove.JointStates", {
        "timestamp": _T,
        "joints": _array(_message("foxglove.JointState", {"name": _STR, "position": _NUM, "velocity": _NUM,
                                                          "acceleration": _NUM, "effort": _NUM}, required=["name"])),
    })},
    "foxglove.FrameTransforms": _message("foxglove.FrameTransforms", {"transforms": _array(_message(
        "foxglove.FrameTransform", {"timestamp": _T, "parent_frame_id": _STR, "child_frame_id": _STR,
                                    "translation": _VEC3, "rotation": _QUAT}))}),
    "foxglove.SceneUpdate": _message("foxglove.SceneUpdate", {"deletions": _array(_DELETION),
                                                             "entities": _array(_ENTITY)}),
    "eqcheck.Drift": {
        "title": "eqcheck.Drift",
        "description": "q(t) - q0 per joint (rad|m) and the running maximum of |q - q0| over every simulated "
                       "step so far; null = not finite (diverged)",
        "type": "object",
        "properties": {
            "timestamp": _T,
            "time": {"type": "number", "description": "simulated time, s (exact)"},
            "step": {"type": "integer", "description": "simulation step index"},
            "joints": {"type": "array", "items": {
                "type": "object",
                "properties": {"name": {"type": "string"}, "drift": _NUMN, "max_abs": _NUMN},
                "required": ["name", "drift", "max_abs"]}},
            "max_abs": dict(_NUMN, description="running max over joints and steps of |q - q0|"),
            "tolerance": _NUM,
            "within_horizon": {"type": "boolean", "description": "t is within the judged horizon"},
        },
        "required": ["timestamp", "time", "step", "joints", "max_abs", "tolerance", "within_horizon"],
    },
    "eqcheck.Wrenches": {
        "title": "eqcheck.Wrenches",
        "description": "The external loads: force (N) through a body point, free moment (N m), world axes; "
                       "and the MuJoCo xfrc_applied contribution ([force; torque] at the body's centre of mass, "
                       "computed at q0 and held constant during the run). Published once, at t = 0: the loads "
                       "are constant (point_world is the point at q0; where it is later: tf frame <case>/load<i>)",
        "type": "object",
        "properties": {
            "timestamp": _T,
            "loads": {"type": "array", "items": {
                "type": "object",
                "properties": {
                    "body": {"type": "string"}, "mujoco_body": {"type": "integer"},
                    "point_body": _ARRAY3N, "point_world": _ARRAY3N, "force": _ARRAY3N, "moment": _ARRAY3N,
                    "xfrc_applied": {"type": "object", "properties": {"force": _ARRAY3N, "torque": _ARRAY3N}},
                    "kind": {"type": "string", "enum": ["force", "payload"],
                             "description": "force: a given force and couple; payload: a mass whose weight "
                                            "(mass x gravity, zero with gravity off) is the force"},
                    "mass": {"type": ["number", "null"], "description": "payload mass, kg (null for a force)"},
                },
                "required": ["body", "point_world", "force", "moment", "xfrc_applied"]}},
        },
        "required": ["timestamp", "loads"],
    },
}
