"""The viewer node's parameters and the ROS side of its channels: the QoS it subscribes with
and the markers its shapes (craft_ros.view) go out as."""

from __future__ import annotations

from dataclasses import dataclass

from geometry_msgs.msg import Point
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from craft_ros.errors import ConfigError
from craft_ros.view import DEFAULT_PORT, HOST, Shape
from msgs_py import contract as c
from msgs_py.contract import SENSOR_QOS, Topic
from msgs_py.messages import header
from nodes.common import qos_profile
from nodes.parameters import param


@dataclass(frozen=True)
class ViewerConfig:
    """Parameters of the viewer node."""

    port: int = param(DEFAULT_PORT, f"WebSocket port on {HOST}", lo=1, hi=65535)
    image_hz: float = param(10.0, "at most this many images per camera (and detections) "
                            "per wall second", lo=0.1, hi=120.0)
    jpeg_quality: int = param(80, "JPEG quality of the camera images", lo=1, hi=100)
    episodes: int = param(0, "episodes the graph is to record, for the status's progress "
                          "(0: not known)", lo=0)
    poll_s: float = param(1.0, "wall seconds between looks for topics that came or went",
                          lo=0.1, hi=10.0)

    def __post_init__(self) -> None:
        if not 1 <= self.port <= 65535:
            raise ConfigError(f"port must be in 1..65535, got {self.port}")
        if not 0.1 <= self.image_hz <= 120.0:
            raise ConfigError(f"image_hz must be in [0.1, 120], got {self.image_hz}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ConfigError(f"jpeg_quality must be in 1..100, got {self.jpeg_quality}")
        if self.episodes < 0:
            raise ConfigError(f"episodes must be >= 0, got {self.episodes}")
        if not 0.1 <= self.poll_s <= 10.0:
            raise ConfigError(f"poll_s must be in [0.1, 10], got {self.poll_s}")


def view_qos(topic: Topic) -> QoSProfile:
    """Sensor streams best effort and shallow (a viewer may drop frames, and the publisher
    keeps no history for it); everything else as the contract says (latched replays)."""
    if topic.qos == SENSOR_QOS:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                          reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
    return qos_profile(topic.qos)


_MARKER_TYPES = {"sphere": Marker.SPHERE, "text": Marker.TEXT_VIEW_FACING,
                 "line_strip": Marker.LINE_STRIP}


def marker_array(shapes: tuple[Shape, ...], stamp_ns: int) -> MarkerArray:
    """The shapes as markers in the base frame, after one that clears the previous ones."""
    markers = [Marker(header=header(stamp_ns, c.BASE_FRAME), action=Marker.DELETEALL)]
    for i, s in enumerate(shapes):
        m = Marker(header=header(stamp_ns, c.BASE_FRAME), ns=s.ns, id=i,
                   type=_MARKER_TYPES[s.kind], action=Marker.ADD, text=s.text,
                   color=ColorRGBA(r=s.rgba[0], g=s.rgba[1], b=s.rgba[2], a=s.rgba[3]))
        m.pose.orientation.w = 1.0
        if s.kind == "line_strip":
            m.points = [Point(x=x, y=y, z=z) for x, y, z in s.points]
            m.scale.x = s.scale
        else:
            m.pose.position.x, m.pose.position.y, m.pose.position.z = s.points[0]
            m.scale.x = m.scale.y = m.scale.z = s.scale
        markers.append(m)
    return MarkerArray(markers=markers)
