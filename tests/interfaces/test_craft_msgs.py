"""craft_msgs, our own interface package built at install: every type loads, survives CDR
serialization unchanged, and shows on the ROS graph under its package's name."""

from __future__ import annotations

import pytest
from builtin_interfaces.msg import Time
from craft_msgs.action import Grasp, Move
from craft_msgs.srv import SampleApproach
from geometry_msgs.msg import Point, Pose
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

POSE = Pose()
POSE.position.x, POSE.position.z, POSE.orientation.w = 0.4, 0.2, 1.0

EXAMPLES = [
    Move.Goal(kind=Move.Goal.LINEAR, target=POSE, allow_contact=["red_cube"], speed=0.5,
              attached="red_cube", joint_goal=[0.1] * 7),
    Move.Result(reason="no IK", planning_s=0.5, duration_s=2.0, final_error=0.001),
    Move.Feedback(planning_s=0.5, duration_s=2.0),
    Grasp.Goal(grasp=POSE, target="red_cube", lift_height=0.12, close_width=0.01),
    Grasp.Result(grasped=True, width=0.03, lifted_at=Time(sec=4, nanosec=5)),
    Grasp.Feedback(phase=Grasp.Feedback.CLOSE),
    SampleApproach.Request(after=Time(sec=2), seed=[82]),
    SampleApproach.Response(ok=True, pose=POSE, q=[0.1] * 7, distance=0.07, tries=3,
                            target=Point(x=0.5, z=0.02), detection_stamp=Time(sec=2),
                            source="labels", label_index=12, object_yaw=[-0.4], grasp=[POSE]),
]


@pytest.mark.parametrize("msg", EXAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip_through_cdr(msg: object) -> None:
    assert deserialize_message(serialize_message(msg), type(msg)) == msg


def test_defaults_are_the_json_requests_defaults() -> None:
    from craft_ros.motion import GraspRequest, MotionRequest

    goal = Move.Goal()
    request = MotionRequest.__dataclass_fields__
    assert (goal.gripper_width, goal.speed) == (request["gripper_width"].default,
                                                request["speed"].default)
    grasp = Grasp.Goal()
    fields = GraspRequest.__dataclass_fields__
    assert (grasp.lift_height, grasp.close_width) == (fields["lift_height"].default,
                                                      fields["close_width"].default)
    assert list(SampleApproach.Request().seed) == []  # no seed: the sampler's own


def test_optional_fields_hold_at_most_one_value() -> None:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    with pytest.raises(_rclpy.RMWError, match="serialize"):  # the bound is checked in CDR
        serialize_message(SampleApproach.Request(seed=[1, 2]))


def test_the_graph_names_the_types_of_craft_msgs(node: Node) -> None:
    from rclpy.action import ActionServer

    server = ActionServer(node, Move, "/probe/move", lambda goal: Move.Result())
    service = node.create_service(SampleApproach, "/probe/sample", lambda req, resp: resp)
    try:
        types = dict(node.get_topic_names_and_types())
        assert types["/probe/move/_action/feedback"] == ["craft_msgs/action/Move_FeedbackMessage"]
        services = dict(node.get_service_names_and_types())
        assert services["/probe/sample"] == ["craft_msgs/srv/SampleApproach"]
    finally:
        server.destroy()
        node.destroy_service(service)
