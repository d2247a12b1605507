"""JSON Schemas of the log's topics: Foxglove's own (JointStates, FrameTransforms, SceneUpdate) and eqcheck's."""

from __future__ import annotations

_T = {"type": "object", "title": "time",
      "properties": {"sec": {"type": "integer", "minimum": 0},
                     "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_NUM = {"type": "number"}
_NUMN = {"type": ["number", "null"]}


def _xyz(title, keys="xyz"):
    return {"title": title, "type": "object", "properties": {k: _NUM for k in keys}, "required": list(keys)}


_VEC3, _QUAT, _COLOR = _xyz("foxglove.Vector3"), _xyz("foxglove.Quaternion", "xyzw"), _xyz("foxglove.Color", "rgba")
_POSE = {"title": "foxglove.Pose", "type": "object", "properties": {"position": _VEC3, "orientation": _QUAT},
         "required": ["position", "orientation"]}
_ARRAY3N = {"type": "array", "items": _NUMN, "minItems": 3, "maxItems": 3}

SCHEMAS = {
    "foxglove.JointStates": {
        "title": "foxglove.JointStates", "description": "The state of a set of joints at a given time.",
        "type": "object",
        "properties": {
            "timestamp": _T,
            "joints": {"type": "array", "items": {
                "title": "foxglove.JointState", "type": "object",
                "properties": {"name": {"type": "string"}, "position": _NUM, "velocity": _NUM,
                               "acceleration": _NUM, "effort": _NUM},
                "required": ["name"]}},
        },
        "required": ["timestamp", "joints"],
    },
    "foxglove.FrameTransforms": {
        "title": "foxglove.FrameTransforms", "type": "object",
        "properties": {"transforms": {"type": "array", "items": {
            "title": "foxglove.FrameTransform", "type": "object",
            "properties": {"timestamp": _T, "parent_frame_id": {"type": "string"},
                           "child_frame_id": {"type": "string"}, "translation": _VEC3, "rotation": _QUAT},
            "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]}}},
        "required": ["transforms"],
    },
    "foxglove.SceneUpdate": {
        "title": "foxglove.SceneUpdate", "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {
                "title": "foxglove.SceneEntityDeletion", "type": "object",
                "properties": {"timestamp": _T, "type": {"type": "integer"}, "id": {"type": "string"}},
                "required": ["timestamp", "type", "id"]}},
            "entities": {"type": "array", "items": {
                "title": "foxglove.SceneEntity", "type": "object",
                "properties": {
                    "timestamp": _T, "frame_id": {"type": "string"}, "id": {"type": "string"},
                    "lifetime": {"type": "object", "title": "duration",
                                 "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                    "frame_locked": {"type": "boolean"},
                    "metadata": {"type": "array", "items": {
                        "title": "foxglove.KeyValuePair", "type": "object",
                        "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
                        "required": ["key", "value"]}},
                    "arrows": {"type": "array", "items": {
                        "title": "foxglove.ArrowPrimitive", "type": "object",
                        "properties": {"pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM,
                                       "head_length": _NUM, "head_diameter": _NUM, "color": _COLOR},
                        "required": ["pose", "shaft_length", "shaft_diameter", "head_length", "head_diameter",
                                     "color"]}},
                    "spheres": {"type": "array", "items": {
                        "title": "foxglove.SpherePrimitive", "type": "object",
                        "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR},
                        "required": ["pose", "size", "color"]}},
                    "lines": {"type": "array", "items": {
                        "title": "foxglove.LinePrimitive", "type": "object",
                        "properties": {"type": {"type": "integer"}, "pose": _POSE, "thickness": _NUM,
                                       "scale_invariant": {"type": "boolean"},
                                       "points": {"type": "array", "items": _xyz("foxglove.Point3")},
                                       "color": _COLOR, "colors": {"type": "array", "items": _COLOR},
                                       "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}},
                        "required": ["type", "pose", "thickness", "scale_invariant", "points", "color", "colors",
                                     "indices"]}},
                    "texts": {"type": "array", "items": {
                        "title": "foxglove.TextPrimitive", "type": "object",
                        "properties": {"pose": _POSE, "billboard": {"type": "boolean"}, "font_size": _NUM,
                                       "scale_invariant": {"type": "boolean"}, "color": _COLOR,
                                       "text": {"type": "string"}},
                        "required": ["pose", "billboard", "font_size", "scale_invariant", "color", "text"]}},
                    "cubes": {"type": "array", "items": {"title": "foxglove.CubePrimitive", "type": "object"}},
                    "cylinders": {"type": "array", "items": {"title": "foxglove.CylinderPrimitive",
                                                             "type": "object"}},
                    "triangles": {"type": "array", "items": {"title": "foxglove.TriangleListPrimitive",
                                                             "type": "object"}},
                    "models": {"type": "array", "items": {"title": "foxglove.ModelPrimitive", "type": "object"}},
                },
                "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows",
                             "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"]}},
        },
        "required": ["deletions", "entities"],
    },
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
                },
                "required": ["body", "point_world", "force", "moment", "xfrc_applied"]}},
        },
        "required": ["timestamp", "loads"],
    },
}
