"""The interfaces built at install hash exactly like Jazzy's, as the middleware sees them.

Each type gets a publisher and the RIHS01 hash is read back from the ROS graph (what a real
robot's nodes compare). tf2_msgs/msg/TFMessage is held against rosbags' built-in Jazzy
typestore; the others against hashes that rosbags (an implementation independent of rosidl)
computed from the upstream definitions: control_msgs 5.8.0, franka_ros2's franka_msgs.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest
from rclpy.node import Node
from rosbags.typesys import Stores, get_typestore

UPSTREAM = Path(__file__).with_name("upstream_hashes.txt")
JAZZY = get_typestore(Stores.ROS2_JAZZY)


def expected_hashes() -> dict[str, str]:
    """Every type checked, with the hash Jazzy gives it."""
    rows = (line.split() for line in UPSTREAM.read_text().splitlines() if not line.startswith("#"))
    hashes = {name: f"RIHS01_{digest}" for name, digest in rows}
    for name in ("tf2_msgs/msg/TFMessage", "tf2_msgs/msg/TF2Error"):
        hashes[name] = JAZZY.hash_rihs01(name)
    return hashes


def python_class(type_name: str) -> type:
    """control_msgs/action/FollowJointTrajectory_Goal -> FollowJointTrajectory.Goal."""
    package, kind, name = type_name.split("/")
    module = importlib.import_module(f"{package}.{kind}")
    if kind == "action":
        action, part = name.rsplit("_", 1)
        return getattr(getattr(module, action), part)  # type: ignore[no-any-return]
    return getattr(module, name)  # type: ignore[no-any-return]


@pytest.mark.parametrize(("type_name", "expected"), sorted(expected_hashes().items()))
def test_wire_hash_equals_jazzy(node: Node, type_name: str, expected: str) -> None:
    topic = "/hash/" + type_name.replace("/", "_")
    node.create_publisher(python_class(type_name), topic, 1)
    (info,) = node.get_publishers_info_by_topic(topic)
    assert info.topic_type == type_name
    assert str(info.topic_type_hash) == expected


def test_action_endpoints_carry_the_control_msgs_names(node: Node) -> None:
    """A robot's client finds the server by these exact names and types."""
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionServer

    server = ActionServer(node, FollowJointTrajectory, "/probe_arm/follow_joint_trajectory",
                          lambda goal: FollowJointTrajectory.Result())
    try:
        types = dict(node.get_topic_names_and_types())
        assert types["/probe_arm/follow_joint_trajectory/_action/feedback"] == [
            "control_msgs/action/FollowJointTrajectory_FeedbackMessage"]
    finally:
        server.destroy()
