"""The live view: which contract topics a Foxglove client can watch, and how each reaches it.

The viewer node (nodes/viewer_node.py) serves these channels over the Foxglove WebSocket
protocol. Channels carry ROS 2 messages (`ros2msg` schemas, CDR) under the topics'
own names, so a layout made for this viewer works with foxglove_bridge on a real robot too;
the status is JSON. Everything here is pure: the message conversions the node applies, the
rate gate, the status the episode events fold into, and which channels are on offer.

A channel is offered only while its source topic has a publisher (show what is there: a robot
has no /sim/... topics), and the viewer subscribes to a source
only while a client is subscribed to its channel, so with no client it costs next to nothing.
"""

from __future__ import annotations

import contextlib
import json
import math
import socket
import struct
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import cv2
import numpy as np

from craft_ros.errors import ConfigError
from craft_ros.kinematics import fk
from craft_ros.perception import DetectionReport
from craft_ros.types import Stage
from msgs_py import contract as c
from msgs_py.contract import LATCHED_QOS, Topic

HOST = "127.0.0.1"  # the view is for this machine only
DEFAULT_PORT = 8765
STATUS_CHANNEL = "/craft/view/status"
DETECTION_CHANNEL = "/craft/view/detection"
PATH_CHANNEL = "/craft/view/path"



def url(port: int) -> str:
    """Where a Foxglove client connects."""
    return f"ws://{HOST}:{port}"


def compressed_topic(camera: str) -> str:
    """The channel of a camera's colour image, JPEG-compressed (image_transport's name)."""
    return f"{c.color_topic(camera)}/compressed"


class Feed(StrEnum):
    """How a channel is made from its source topics."""

    RAW = "raw"  # the serialized ROS message as it is (CDR)
    IMAGE = "image"  # sensor_msgs/Image to sensor_msgs/CompressedImage (JPEG)
    DETECTION = "detection"  # the detector's JSON report to a MarkerArray
    PATH = "path"  # the accepted arm trajectory to a MarkerArray line of TCP positions
    STATUS = "status"  # stage, instruction, episode events, recorder state: one JSON object


@dataclass(frozen=True)
class ViewChannel:
    """One channel a client can subscribe to."""

    name: str  # the channel's topic on the wire
    schema: str  # the ROS message type it carries ("" for JSON)
    feed: Feed
    sources: tuple[Topic, ...]
    max_hz: float = 0.0  # at most this many messages per wall second (0: every one)

    @property
    def latched(self) -> bool:
        """Its source replays the last message to late joiners (the viewer does too)."""
        return self.sources[0].qos.durability is LATCHED_QOS.durability


def view_channels(cameras: Sequence[str] = c.CAMERAS, image_hz: float = 10.0
                  ) -> tuple[ViewChannel, ...]:
    """Every channel the viewer offers (each while its sources have publishers)."""
    raw = [c.JOINT_STATES, c.TF, c.TF_STATIC, c.SIM_OBJECTS, c.ROBOT_DESCRIPTION]
    out = [ViewChannel(t.name, t.type, Feed.RAW, (t,)) for t in raw]
    for cam in cameras:
        source = next(t for t in c.camera_topics(cam) if t.name == c.color_topic(cam))
        out.append(ViewChannel(compressed_topic(cam), "sensor_msgs/msg/CompressedImage",
                               Feed.IMAGE, (source,), image_hz))
    out += [
        ViewChannel(DETECTION_CHANNEL, "visualization_msgs/msg/MarkerArray", Feed.DETECTION,
                    (c.DETECTION,), image_hz),
        ViewChannel(PATH_CHANNEL, "visualization_msgs/msg/MarkerArray", Feed.PATH,
                    (c.ARM_GOAL,)),
        ViewChannel(STATUS_CHANNEL, "", Feed.STATUS, STATUS_SOURCES),
    ]
    return tuple(out)


STATUS_SOURCES = (c.STAGE, c.INSTRUCTION, c.EPISODE, c.RECORDER_STATUS)


def offered(channels: Iterable[ViewChannel], publishers: Mapping[str, int]) -> list[ViewChannel]:
    """The channels to advertise now: those whose first source has a publisher (the status
    always: it says what there is, even nothing)."""
    return [ch for ch in channels
            if ch.feed is Feed.STATUS or publishers.get(ch.sources[0].name, 0) > 0]


class RateGate:
    """Lets a message through at most every 1/hz wall seconds (hz 0: every one)."""

    def __init__(self, hz: float) -> None:
        self.period = 1.0 / hz if hz > 0 else 0.0
        self.next = -math.inf

    def due(self, now: float | None = None) -> bool:
        """Whether a message now may pass; if so the gate closes for a period."""
        now = time.monotonic() if now is None else now
        if now < self.next:
            return False
        self.next = now + self.period
        return True


# Where the first header stamp sits in a CDR message (after the 4-byte encapsulation):
# messages that start with std_msgs/Header at once, sequences of them after their length.
HEADER_FIRST = frozenset({"sensor_msgs/msg/JointState", "sensor_msgs/msg/Image",
                          "sensor_msgs/msg/CompressedImage"})
SEQUENCE_OF_HEADER_FIRST = frozenset({"tf2_msgs/msg/TFMessage",
                                      "visualization_msgs/msg/MarkerArray"})


def cdr_stamp_ns(data: bytes, msgtype: str) -> int | None:
    """The first header stamp of a serialized message, in ns; None if it has none (or the
    message is too short or not CDR)."""
    if msgtype in HEADER_FIRST:
        offset = 4
    elif msgtype in SEQUENCE_OF_HEADER_FIRST:
        offset = 8
    else:
        return None
    if len(data) < offset + 8 or data[0] != 0 or data[1] not in (0, 1):
        return None
    order = "<" if data[1] == 1 else ">"
    if msgtype in SEQUENCE_OF_HEADER_FIRST and struct.unpack_from(order + "I", data, 4)[0] == 0:
        return None
    sec, nsec = struct.unpack_from(order + "iI", data, offset)
    return sec * 1_000_000_000 + nsec


def image_array(height: int, width: int, encoding: str, step: int, data: Any) -> np.ndarray:
    """An 8-bit colour or mono image (data: any buffer) as a BGR or grey array, as OpenCV
    encodes it."""
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}.get(encoding)
    if channels is None:
        raise ValueError(f"cannot compress {encoding} images")
    rows = np.frombuffer(memoryview(data), dtype=np.uint8).reshape(height, step)
    img = rows[:, :width * channels].reshape(height, width, channels)
    if encoding == "rgb8":
        return np.ascontiguousarray(img[..., ::-1])
    if encoding in ("rgba8", "bgra8"):
        code = cv2.COLOR_RGBA2BGR if encoding == "rgba8" else cv2.COLOR_BGRA2BGR
        return np.asarray(cv2.cvtColor(img, code))
    return img if channels == 3 else img[..., 0]


def encode_jpeg(image: np.ndarray, quality: int = 80) -> bytes:
    """JPEG bytes of a BGR or grey image."""
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return bytes(buf.tobytes())


@dataclass(frozen=True)
class Shape:
    """A marker, as the node turns it into a visualization_msgs/Marker in the base frame."""

    ns: str
    kind: str  # "sphere", "text" or "line_strip"
    points: tuple[tuple[float, float, float], ...]  # one for a sphere or text
    rgba: tuple[float, float, float, float]
    scale: float  # diameter, text height or line width (m)
    text: str = ""


DETECTION_RGBA = (0.1, 0.9, 0.2, 0.8)
PATH_RGBA = (1.0, 0.6, 0.0, 1.0)


def detection_shapes(report: DetectionReport) -> tuple[Shape, ...]:
    """A sphere at the detected position with its label; nothing (clear it) when not found."""
    if not report.found:
        return ()
    p = tuple(float(v) for v in report.position)
    assert len(p) == 3
    label = f"{report.target} {report.confidence:.2f}"
    above = (p[0], p[1], p[2] + 0.06)
    return (Shape("detection", "sphere", (p,), DETECTION_RGBA, 0.04),
            Shape("detection_label", "text", (above,), DETECTION_RGBA, 0.03, label))


def path_shapes(joint_names: Sequence[str], positions: Sequence[Sequence[float]]
                ) -> tuple[Shape, ...]:
    """The TCP's positions along a joint trajectory of the arm, as one line."""
    index = {n: i for i, n in enumerate(joint_names)}
    if not positions or any(j not in index for j in c.ARM_JOINTS):
        return ()
    q = np.array([[p[index[j]] for j in c.ARM_JOINTS] for p in positions], dtype=np.float64)
    xyz = fk(q)[:, :3, 3]
    points = tuple((float(x), float(y), float(z)) for x, y, z in xyz)
    return (Shape("planned_path", "line_strip", points, PATH_RGBA, 0.006),)


@dataclass(frozen=True)
class ViewStatus:
    """What the status channel says: the task's state, folded from its topics."""

    stage: str = ""
    instruction: str = ""
    episode_id: str = ""
    target: str = ""
    seed: int | None = None
    begun: int = 0
    ended: int = 0
    succeeded: int = 0
    total: int = 0  # episodes this graph is to record (0: not known)
    last_outcome: dict[str, Any] = field(default_factory=dict)
    recorder: dict[str, Any] = field(default_factory=dict)

    def fold(self, topic: str, text: str) -> ViewStatus:
        """The status after one message of a status source (a malformed one changes nothing)."""
        if topic == c.STAGE.name:
            return replace(self, stage=text) if text in {s.value for s in Stage} else self
        if topic == c.INSTRUCTION.name:
            return replace(self, instruction=text)
        try:
            body = json.loads(text)
        except (json.JSONDecodeError, RecursionError):
            return self
        if not isinstance(body, dict):
            return self
        if topic == c.RECORDER_STATUS.name:
            keep = ("state", "episode_id", "bag", "reason", "messages", "holes")
            return replace(self, recorder={k: body[k] for k in keep if k in body})
        if topic != c.EPISODE.name:
            return self
        event = body.get("event")
        if event == "begin":
            seed = body.get("seed")
            return replace(self, episode_id=str(body.get("episode_id", "")),
                           target=str(body.get("target", "")), begun=self.begun + 1,
                           seed=seed if isinstance(seed, int) else None)
        if event == "end":
            success = body.get("success") is True
            outcome = {k: body.get(k) for k in ("episode_id", "success", "score")}
            return replace(self, ended=self.ended + 1, succeeded=self.succeeded + success,
                           last_outcome=outcome)
        return self

    def to_dict(self) -> dict[str, Any]:
        """The JSON message of the status channel."""
        progress = f"{self.ended}/{self.total}" if self.total else str(self.ended)
        return {"stage": self.stage, "instruction": self.instruction,
                "episode": {"id": self.episode_id, "target": self.target, "seed": self.seed},
                "episodes": {"begun": self.begun, "ended": self.ended,
                             "succeeded": self.succeeded, "total": self.total,
                             "progress": progress},
                "last_outcome": self.last_outcome, "recorder": self.recorder}


STATUS_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "craft view status",
    "properties": {
        "stage": {"type": "string", "description": "IDLE | SRP | PIP"},
        "instruction": {"type": "string"},
        "episode": {"type": "object", "properties": {
            "id": {"type": "string"}, "target": {"type": "string"},
            "seed": {"type": ["integer", "null"]}}},
        "episodes": {"type": "object", "properties": {
            k: {"type": "integer"} for k in ("begun", "ended", "succeeded", "total")}
            | {"progress": {"type": "string"}}},
        "last_outcome": {"type": "object"},
        "recorder": {"type": "object"},
    },
}


def check_ports(first: int, count: int = 1) -> list[int]:
    """The ports first..first+count-1 on HOST, each free to listen on; ConfigError naming the
    first one in use (or out of range)."""
    ports = list(range(first, first + count))
    if first < 1 or ports[-1] > 65535:
        raise ConfigError(f"--view port must be in 1..65535, got {first}"
                          + (f" (with {count} graphs up to {ports[-1]})" if count > 1 else ""))
    for port in ports:
        with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((HOST, port))
            except OSError as e:
                raise ConfigError(f"--view: port {port} on {HOST} is in use ({e.strerror}); "
                                  f"pick another with --view PORT") from None
    return ports
