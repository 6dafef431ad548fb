"""Poses to and from geometry_msgs, through CDR as on the wire."""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message, serialize_message

from craft_ros.geometry import Pose, quat_from_euler
from msgs_py.messages import from_time
from nodes.poses import pose_of, pose_stamped

NS = 1_234_567_890_123_456_789


def test_pose_stamped_round_trip():
    pose = Pose((0.5, -0.25, 1.125), quat_from_euler(0.1, -0.2, 2.0))
    msg = pose_stamped(pose, NS, "panda_link0")
    assert isinstance(msg, PoseStamped)
    assert msg.header.frame_id == "panda_link0"
    assert from_time(msg.header.stamp) == NS
    wire = deserialize_message(serialize_message(msg), PoseStamped)
    for m in (msg, wire):
        back = pose_of(m)
        assert back.position == pose.position
        assert back.orientation == pose.orientation
        assert pose_of(m.pose) == back  # a bare geometry_msgs/Pose too
