"""An episode bag as a view: both cameras, joint and gripper plots, the stage bands, the
detector's boxes, the arm, TCP, target and objects in 3D, the events, and the episode summary.

Every record is on the bag's own time: a message's header stamp where it has one (the sim
time it was taken at), else the bag time it was recorded at.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from craft_ros.bags.reader import BagInfo, bag_info, decoded
from craft_ros.codec import CodecError
from craft_ros.episode import EpisodeMessage, segments_from_transitions
from craft_ros.perception import DetectionReport
from craft_ros.types import Stage
from craft_ros.viewing.records import (
    DETECTION_CONFIDENCE,
    EVENTS,
    GRIPPER_COMMAND,
    GRIPPER_WIDTH,
    OBJECTS,
    ROBOT,
    STAGE_LOG,
    SUMMARY,
    TARGET,
    TCP,
    TF,
    Boxes,
    Document,
    Image,
    Level,
    Log,
    Points,
    Record,
    RobotModel,
    Scalar,
    Series,
    Transform,
    View,
    ViewError,
    camera_entity,
    detection_entity,
    joint_entity,
    plot_styles,
    stage_band_points,
)
from msgs_py import contract as c

TIMELINE = "sim_time"
PLOTS = ("joints", "gripper", "stage", "detection")
DETECTION_COLOUR = (60, 220, 60)
TARGET_COLOUR = (230, 40, 40)
TCP_COLOUR = (250, 200, 30)
OBJECT_COLOUR = (170, 170, 190)
VIEWED_TOPICS: tuple[str, ...] = (
    *(c.color_topic(cam) for cam in c.CAMERAS), c.JOINT_STATES.name, c.EE_POSE.name,
    c.GRIPPER_COMMAND.name, c.GRIPPER_GOAL.name, c.STAGE.name, c.INSTRUCTION.name,
    c.EPISODE.name, c.DETECTION.name, c.TARGET.name, c.SIM_OBJECTS.name, c.TF.name,
    c.TF_STATIC.name, c.ROBOT_DESCRIPTION.name,
)


def bag_styles() -> list[Series]:
    """The plotted series' names and colours."""
    return [*plot_styles(), Series(DETECTION_CONFIDENCE, "confidence", DETECTION_COLOUR)]


def stamp_ns(msg: Any, log_ns: int) -> int:
    """A message's header stamp, or its bag time when it has no header."""
    header = getattr(msg, "header", None)
    if header is None:
        return log_ns
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def rgb_array(msg: Any) -> np.ndarray:
    """The pixels of an rgb8 sensor_msgs/Image."""
    if msg.encoding != "rgb8":
        raise ViewError(f"unsupported image encoding {msg.encoding!r} (rgb8 expected)")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    rows = np.frombuffer(bytes(msg.data), np.uint8)[:h * step].reshape(h, step)
    return rows[:, :3 * w].reshape(h, w, 3)


def _vec(p: Any) -> tuple[float, float, float]:
    return float(p.x), float(p.y), float(p.z)


def _transforms(msg: Any, static: bool) -> list[Record]:
    out: list[Record] = []
    for t in msg.transforms:
        r = t.transform.rotation
        out.append(Transform(f"{TF}/{t.child_frame_id}", None if static else stamp_ns(t, 0),
                             t.header.frame_id, t.child_frame_id, _vec(t.transform.translation),
                             (float(r.x), float(r.y), float(r.z), float(r.w))))
    return out


def _joint_records(msg: Any, t: int) -> list[Record]:
    pos = dict(zip(msg.name, (float(q) for q in msg.position), strict=False))
    out: list[Record] = [Scalar(joint_entity(j), t, pos[j]) for j in c.JOINT_NAMES if j in pos]
    if all(j in pos for j in c.FINGER_JOINTS):
        out.append(Scalar(GRIPPER_WIDTH, t, sum(pos[j] for j in c.FINGER_JOINTS)))
    return out


def _detection_records(text: str, log_ns: int) -> list[Record]:
    try:
        d = DetectionReport.from_json(text)
    except CodecError as e:
        return [Log(EVENTS, log_ns, f"unreadable detection: {e}", Level.WARN)]
    t = d.stamp_ns or log_ns
    boxes = (d.box,) if d.found else ()
    labels = (f"{d.target} {d.confidence:.2f}",) if d.found else ()
    return [Boxes(detection_entity(), t, boxes, labels, DETECTION_COLOUR),
            Scalar(DETECTION_CONFIDENCE, t, d.confidence if d.found else 0.0)]


def _episode_log(text: str, log_ns: int) -> Log:
    try:
        e = EpisodeMessage.from_json(text)
    except CodecError as err:
        return Log(EVENTS, log_ns, f"unreadable episode event: {err}", Level.WARN)
    line = f"{e.event.value} {e.episode_id}"
    if e.success is not None:
        line += f": {'success' if e.success else 'failure'}, score {e.score}"
    return Log(EVENTS, log_ns, line, Level.INFO if e.success is not False else Level.WARN)


def message_records(topic: str, log_ns: int, msg: Any) -> list[Record]:
    """What the view shows of one bag message (deserialized), at its stamp."""
    t = stamp_ns(msg, log_ns)
    for cam in c.CAMERAS:
        if topic == c.color_topic(cam):
            return [Image(camera_entity(cam), t, rgb_array(msg))]
    if topic == c.JOINT_STATES.name:
        return _joint_records(msg, t)
    if topic == c.EE_POSE.name:
        return [Points(TCP, t, (_vec(msg.pose.position),), ("tcp",), TCP_COLOUR)]
    if topic in (c.GRIPPER_COMMAND.name, c.GRIPPER_GOAL.name):
        return [Scalar(GRIPPER_COMMAND, t, float(msg.data))]
    if topic == c.STAGE.name:
        return [Log(STAGE_LOG, t, f"stage {msg.data}")]
    if topic == c.INSTRUCTION.name:
        return [Log(EVENTS, t, f"instruction: {msg.data}")]
    if topic == c.EPISODE.name:
        return [_episode_log(msg.data, t)]
    if topic == c.DETECTION.name:
        return _detection_records(msg.data, t)
    if topic == c.TARGET.name:
        return [Points(TARGET, t, (_vec(msg.point),), ("target",), TARGET_COLOUR, 0.015)]
    if topic == c.SIM_OBJECTS.name:
        markers = list(msg.markers)
        return [Points(OBJECTS, t, tuple(_vec(m.pose.position) for m in markers),
                       tuple(str(m.text) for m in markers), OBJECT_COLOUR)]
    if topic in (c.TF.name, c.TF_STATIC.name):
        return _transforms(msg, static=topic == c.TF_STATIC.name)
    if topic == c.ROBOT_DESCRIPTION.name:
        return [RobotModel(ROBOT, str(msg.data))]
    return []


def summary_markdown(info: BagInfo) -> str:
    """The episode summary and the bag's topics as a Markdown document."""
    s = info.summary
    lines = [f"# {s.episode_id if s else info.path.name}", ""]
    if s is not None:
        outcome = "-" if s.success is None else ("success" if s.success else "failure")
        t0 = s.start_ns
        stages = ", ".join(f"{seg.stage.value} {(seg.start_ns - t0) / 1e9:.2f}-"
                           f"{(seg.end_ns - t0) / 1e9:.2f} s" for seg in s.segments) or "-"
        lines += ["| | |", "|---|---|", f"| instruction | {s.instruction} |",
                  f"| kind | {s.kind.value} |", f"| target | {s.target} |",
                  f"| seed, split | {s.seed}, {s.split.value} |",
                  f"| outcome | {outcome}, score {s.score} |", f"| status | {s.status.value} |",
                  f"| stages | {stages} |"]
    else:
        lines += ["No episode summary in metadata.yaml (an unfinished recording).", "", "| | |",
                  "|---|---|"]
    lines += [f"| duration | {info.duration_s:.2f} s sim time |", f"| bag | `{info.path}` |",
              "", "| topic | messages | Hz |", "|---|---:|---:|"]
    lines += [f"| `{t.name}` | {t.count} | {t.rate_hz:.1f} |" for t in info.topics]
    return "\n".join(lines) + "\n"


def bag_view(bag: Path) -> View:
    """The view of one episode bag (BagError if it is no readable bag)."""
    info = bag_info(Path(bag))
    name = info.summary.episode_id if info.summary else Path(bag).name
    return View(name, TIMELINE, _records(info), PLOTS)


def _records(info: BagInfo) -> Iterator[Record]:
    yield Document(SUMMARY, summary_markdown(info))
    yield from bag_styles()
    transitions: list[tuple[int, Stage]] = []
    for topic, log_ns, msg in decoded(info.path, VIEWED_TOPICS):
        if topic == c.STAGE.name:
            with contextlib.suppress(ValueError):  # an unknown stage is only logged
                transitions.append((log_ns, Stage(msg.data)))
        yield from message_records(topic, log_ns, msg)
    start, end = (info.summary.start_ns, info.summary.end_ns) if info.summary else (0, 0)
    start, end = start or info.start_ns, end or info.end_ns
    segments = segments_from_transitions(transitions, start, end)
    yield from stage_band_points([(s.start_ns, s.end_ns, s.stage) for s in segments])

