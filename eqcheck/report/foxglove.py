"""A Foxglove layout for an eqcheck log: the 3D panel, a Plot of the drift and a Raw Messages panel.

Foxglove's layout file (Layouts > Import from file) is a JSON object: ``configById`` (panel id ->
the panel's settings; an id is ``<panel type>!<suffix>``), ``layout`` (the panel tree: an id, or
``{"first", "second", "direction": "row" | "column", "splitPercentage"}``), ``globalVariables``,
``userNodes`` and ``playbackConfig``. The panels used here are Foxglove's built-in ``3D``, ``Plot`` and
``RawMessages``.

A layout names topics, and eqcheck's topics are per case (``/<case>/drift``...): `layout` makes the
layout of one case from the same topic and frame names the writer uses (`analysis.drift_log`);
``docs/foxglove/eqcheck-layout.json`` is ``layout("ex1-p1", ["joint1", "joint2"])``, the first case
of the shipped seed-report scenario, and `write_layout` makes one for any case of a log.
"""

from __future__ import annotations

import json
from pathlib import Path

from eqcheck.analysis import drift_log as L

__all__ = ["PANEL_TYPES", "layout", "layout_for_log", "write_layout", "SHIPPED_CASE", "SHIPPED_JOINTS"]

PANEL_TYPES = ("3D", "Plot", "RawMessages")  # Foxglove's built-in panel types this layout uses
SHIPPED_CASE, SHIPPED_JOINTS = "ex1-p1", ("joint1", "joint2")  # docs/foxglove/eqcheck-layout.json
PLOT_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")


def _plot_path(value: str, label: str, color: str | None = None, **extra) -> dict:
    path = {"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": label}
    if color:
        path["color"] = color
    path.update(extra)
    return path


def _joint(topic: str, name: str, field: str) -> str:
    """A message path to one joint's field of an eqcheck.Drift message, by joint name (never by position)."""
    return f'{topic}.joints[:]{{name=={json.dumps(name)}}}.{field}'


def layout(prefix: str, joints, *, claimed: bool = True) -> dict:
    """The layout of case ``prefix`` (its topic prefix: the case name made topic-safe) with joint names ``joints``.

    3D: display frame ``world``, the case's ``tf`` and ``scene`` (and, ``claimed``, the claimed run's scene,
    hidden: switch it on to watch the claimed torques). Plot: each joint's drift (rad | m), the running
    ``max_abs`` and the ``tolerance`` of the analytic run, and the claimed run's joint drifts (dashed). Raw
    Messages: the case's joint states.
    """
    tf = L.topic(prefix, "analytic", L.TRANSFORMS)
    scene = L.topic(prefix, "analytic", L.SCENE)
    drift = L.topic(prefix, "analytic", L.DRIFT)
    topics = {tf: {"visible": True}, scene: {"visible": True}}
    paths = [_plot_path(_joint(drift, j, "drift"), f"{j} drift (tau_eq)", PLOT_COLORS[k % len(PLOT_COLORS)])
             for k, j in enumerate(joints)]
    paths += [_plot_path(f"{drift}.max_abs", "max |drift| so far (every step)", "#000000"),
              _plot_path(f"{drift}.tolerance", "tolerance", "#b22222", lineSize=1)]
    if claimed:
        ctf = L.topic(prefix, "claimed", L.TRANSFORMS)
        cscene = L.topic(prefix, "claimed", L.SCENE)
        cdrift = L.topic(prefix, "claimed", L.DRIFT)
        topics.update({ctf: {"visible": False}, cscene: {"visible": False}})
        paths += [_plot_path(_joint(cdrift, j, "drift"), f"{j} drift (claimed)", PLOT_COLORS[k % len(PLOT_COLORS)],
                             showLine=True, lineSize=1)
                  for k, j in enumerate(joints)]
    three_d = {
        "foxglovePanelTitle": f"3D: case {prefix}",
        "followTf": L.WORLD_FRAME,
        "followMode": "follow-none",
        "cameraState": {"perspective": True, "distance": 4.0, "phi": 15.0, "thetaOffset": 90.0,
                        "target": [0.0, 0.0, 0.0], "targetOffset": [0.0, 0.0, 0.0],
                        "targetOrientation": [0.0, 0.0, 0.0, 1.0], "fovy": 45.0, "near": 0.01, "far": 1000.0},
        "scene": {"transforms": {"showLabel": False, "axisScale": 0.5}},
        "transforms": {},
        "topics": topics,
        "layers": {"grid": {"layerId": "foxglove.Grid", "instanceId": "grid", "label": "Grid", "visible": True,
                            "frameLocked": True,
                            "frameId": L.WORLD_FRAME, "size": 4, "divisions": 8, "lineWidth": 1,
                            "color": "#248eff", "position": [0, 0, 0], "rotation": [0, 0, 0]}},
        "publish": {"type": "point", "poseTopic": "", "pointTopic": "", "poseEstimateTopic": "",
                    "poseEstimateXDeviation": 0.5, "poseEstimateYDeviation": 0.5,
                    "poseEstimateThetaDeviation": 0.26179939},
        "imageMode": {},
    }
    plot = {
        "foxglovePanelTitle": f"Drift q(t) - q0 of case {prefix} (rad | m)",
        "paths": paths,
        "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "top",
        "showPlotValuesInLegend": True, "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240,
    }
    raw = {"foxglovePanelTitle": f"Joint states of case {prefix}", "topicPath": L.topic(prefix, "analytic",
                                                                                          L.JOINT_STATES),
           "diffEnabled": False, "diffMethod": "custom", "diffTopicPath": "", "showFullMessageForDiff": False}
    ids = {"3D": "3D!eqcheck", "Plot": "Plot!eqcheck", "RawMessages": "RawMessages!eqcheck"}
    return {
        "configById": {ids["3D"]: three_d, ids["Plot"]: plot, ids["RawMessages"]: raw},
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": {"first": ids["3D"], "second": {"first": ids["Plot"], "second": ids["RawMessages"],
                                                  "direction": "column", "splitPercentage": 65},
                   "direction": "row", "splitPercentage": 55},
    }


def layout_for_log(log, case: str) -> dict:
    """The layout of one case of a log (`analysis.drift_log.Log` or a path): its topic prefix and joints."""
    if not isinstance(log, L.Log):
        log = L.load_log(log)
    c = log[case]
    return layout(c.meta.get("topic_prefix") or L.topic_prefix(c.name), c.joints, claimed="claimed" in c.runs)


def layout_text(doc: dict) -> str:
    return json.dumps(doc, indent=2) + "\n"


def write_layout(log, case: str, out) -> Path:
    """Write the layout of ``case`` of ``log`` to ``out`` (JSON, to import in Foxglove; atomic: the file
    appears only when complete). Returns the path."""
    from eqcheck.models.outfile import check_output_file, write_atomic

    out = check_output_file(out)
    return write_atomic(out, layout_text(layout_for_log(log, case)))
