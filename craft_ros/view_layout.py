"""The Foxglove layout shipped for the live view (configs/foxglove/craft_layout.json).

Panel configurations come from the Foxglove SDK's layout types (their field names are the
app's); the envelope is the one the app exports and imports (Layouts -> Import from file).
Regenerate with `python -m craft_ros.view_layout configs/foxglove/craft_layout.json`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import foxglove.layouts as fl

from craft_ros.view import (
    DETECTION_CHANNEL,
    PATH_CHANNEL,
    STATUS_CHANNEL,
    compressed_topic,
)
from msgs_py import contract as c

LAYOUT_PATH = Path("configs/foxglove/craft_layout.json")


def _config(model: Any) -> dict[str, Any]:
    out = json.loads(model.to_json())
    assert isinstance(out, dict)
    return out


def panels() -> dict[str, dict[str, Any]]:
    """Each panel's id and configuration."""
    topics: dict[str, fl.BaseRendererTopicSettings] = {
        name: fl.BaseRendererRosMarkerTopicSettings(visible=True)
        for name in (DETECTION_CHANNEL, PATH_CHANNEL, c.SIM_OBJECTS.name)}
    topics[c.ROBOT_DESCRIPTION.name] = fl.BaseRendererUrdfTopicSettings(visible=True)
    three_d = fl.ThreeDeeConfig(
        follow_tf=c.BASE_FRAME, follow_mode="follow-pose",
        layers={"grid": fl.BaseRendererGridLayerSettings(
            visible=True, instance_id="grid", layer_id="foxglove.Grid", frame_id=c.BASE_FRAME,
            size=2, divisions=20)},
        topics=topics)
    plot = fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"{c.JOINT_STATES.name}.position[{i}]", enabled=True,
                             label=name, timestamp_method="receiveTime")
               for i, name in enumerate(c.ARM_JOINTS)],
        show_legend=True, x_axis_val="timestamp", following_view_width=10)
    out = {"3D!craft": _config(three_d), "Plot!joints": _config(plot),
           "RawMessages!status": _config(fl.RawMessagesConfig(topic_path=STATUS_CHANNEL,
                                                              expansion="all"))}
    for cam in c.CAMERAS:
        out[f"Image!{cam}"] = _config(fl.ImageConfig(
            image_mode=fl.ImageModeConfig(image_topic=compressed_topic(cam))))
    return out


def layout() -> dict[str, Any]:
    """The whole layout: the 3D scene over the joint plot on the left; both cameras and the
    status on the right."""
    left = {"first": "3D!craft", "second": "Plot!joints", "direction": "column",
            "splitPercentage": 62}
    cams = {"first": "Image!table", "second": "Image!wrist", "direction": "row"}
    right = {"first": cams, "second": "RawMessages!status", "direction": "column",
             "splitPercentage": 55}
    return {"configById": panels(), "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1},
            "layout": {"first": left, "second": right, "direction": "row",
                       "splitPercentage": 55}}


def layout_text() -> str:
    """The layout file's text."""
    return json.dumps(layout(), indent=2, sort_keys=True) + "\n"


def topics_named(config: Any) -> set[str]:
    """Every topic a layout's panels name (the keys of 3D topics, image topics, message
    paths up to their first field)."""
    out: set[str] = set()
    for panel in config["configById"].values():
        out |= set(panel.get("topics", {}))
        if "imageMode" in panel:
            out.add(panel["imageMode"]["imageTopic"])
        for path in [p["value"] for p in panel.get("paths", [])] + \
                [panel.get("topicPath", "")]:
            if path:
                out.add(path.split(".", 1)[0])
    return out


if __name__ == "__main__":
    Path(sys.argv[1] if len(sys.argv) > 1 else LAYOUT_PATH).write_text(layout_text())
