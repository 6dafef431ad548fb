"""Poses to and from geometry_msgs: where the core's Pose meets the contract's messages."""

from __future__ import annotations

from collections import deque
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from craft_ros.geometry import Pose
from craft_ros.ticks import newest_before
from msgs_py.contract import Topic
from msgs_py.messages import from_time, header, pose_fields
from nodes.common import subscription

HISTORY = 512  # samples kept by stamp: 17 s of 30 Hz poses


def pose_stamped(pose: Pose, ns: int, frame_id: str) -> PoseStamped:
    """geometry_msgs/PoseStamped of a Pose."""
    msg = PoseStamped(header=header(ns, frame_id))
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = pose.position
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = pose.orientation
    return msg


def pose_of(msg: Any) -> Pose:
    """Pose of a geometry_msgs/Pose or PoseStamped."""
    return Pose(*pose_fields(msg))


class LatestPose:
    """The latest pose on a PoseStamped contract topic (the measured TCP on /ee_pose, say),
    and the recent ones by stamp."""

    def __init__(self, node: Node, topic: Topic, history: int = HISTORY) -> None:
        self.pose: Pose | None = None
        self.stamp_ns = 0
        self.history: deque[tuple[int, Pose]] = deque(maxlen=history)
        subscription(node, topic, self._on_pose)

    def _on_pose(self, msg: Any) -> None:
        self.pose = pose_of(msg)
        self.stamp_ns = from_time(msg.header.stamp)
        self.history.append((self.stamp_ns, self.pose))

    def at(self, stamp_ns: int) -> Pose | None:
        """The newest pose stamped at or before stamp_ns that is still held."""
        return newest_before(self.history, stamp_ns + 1)
