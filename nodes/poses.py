"""Poses to and from geometry_msgs: where the core's Pose meets the contract's messages."""

from __future__ import annotations

from typing import Any

from geometry_msgs.msg import PoseStamped

from craft_ros.geometry import Pose
from msgs_py.messages import header, pose_fields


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
