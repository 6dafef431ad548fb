"""The topic contract: names, types, frames, QoS and its Markdown rendering."""

from __future__ import annotations

import re

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from msgs_py.contract import (
    ACTIONS,
    ARM_JOINTS,
    BASE_FRAME,
    CAMERAS,
    FINGER_JOINTS,
    GROUND_TRUTH_PREFIX,
    JOINT_NAMES,
    LATCHED_QOS,
    SENSOR_QOS,
    SERVICES,
    TOPICS,
    TOPICS_BY_NAME,
    Durability,
    Provider,
    Reliability,
    camera_topics,
    color_topic,
    contract_markdown,
    depth_topic,
    info_topic,
    optical_frame,
    pose_topic,
)
from msgs_py.messages import msg_class

TOPIC_NAME = re.compile(r"(/[a-z][a-z0-9_]*)+")


def test_topic_names_are_unique_and_well_formed():
    names = [t.name for t in TOPICS]
    assert names
    assert len(names) == len(set(names))
    assert set(TOPICS_BY_NAME) == set(names)
    assert all(TOPICS_BY_NAME[t.name] is t for t in TOPICS)
    for name in names:
        assert TOPIC_NAME.fullmatch(name), name
    service_names = [s.name for s in SERVICES]
    assert service_names
    assert len(service_names) == len(set(service_names))
    assert set(service_names).isdisjoint(names)


@pytest.mark.parametrize("topic", TOPICS, ids=lambda t: t.name)
def test_topic_type_resolves_to_a_real_message_class(topic):
    pkg, kind, name = topic.type.split("/")
    assert kind == "msg"
    cls = msg_class(topic.type)
    assert isinstance(cls, type)
    assert cls.__name__ == name
    assert cls.__module__.split(".")[0] == pkg
    # A real rosidl message: it has a type support and survives CDR serialization.
    instance = cls()
    assert hasattr(cls, "get_fields_and_field_types")
    assert deserialize_message(serialize_message(instance), cls) == instance


@pytest.mark.parametrize("entry", [*SERVICES, *ACTIONS], ids=lambda e: e.name)
def test_service_and_action_types_resolve_to_real_classes(entry):
    pkg, kind, name = entry.type.split("/")
    assert kind == ("srv" if entry in SERVICES else "action")
    cls = msg_class(entry.type)
    assert cls.__name__ == name
    assert cls.__module__.split(".")[0] == pkg
    parts = (cls.Request, cls.Response) if kind == "srv" else (cls.Goal, cls.Result, cls.Feedback)
    for part in parts:
        assert deserialize_message(serialize_message(part()), part) == part()
    assert TOPIC_NAME.fullmatch(entry.name)
    assert entry.name not in TOPICS_BY_NAME


def test_msg_class_rejects_malformed_and_unknown_types():
    with pytest.raises(ValueError, match="not enough values to unpack"):
        msg_class("std_msgs/String")
    with pytest.raises(ModuleNotFoundError):
        msg_class("no_such_pkg/msg/Thing")
    with pytest.raises(AttributeError):
        msg_class("std_msgs/msg/NoSuchType")


def test_cameras():
    assert CAMERAS == ("table", "wrist")


@pytest.mark.parametrize("camera", CAMERAS)
def test_camera_topics_exist_with_the_right_types_and_frames(camera):
    frame = optical_frame(camera)
    assert frame == f"{camera}_camera_color_optical_frame"
    expected = {
        color_topic(camera): ("sensor_msgs/msg/Image", frame),
        depth_topic(camera): ("sensor_msgs/msg/Image", frame),
        info_topic(camera): ("sensor_msgs/msg/CameraInfo", frame),
        pose_topic(camera): ("geometry_msgs/msg/PoseStamped", BASE_FRAME),
    }
    assert len(expected) == 4
    for name, (type_name, frame_id) in expected.items():
        assert name.startswith(f"/camera/{camera}/")
        topic = TOPICS_BY_NAME[name]
        assert topic.type == type_name
        assert topic.frame_id == frame_id
        assert not topic.is_ground_truth
    assert {t.name for t in camera_topics(camera)} == set(expected)
    assert set(camera_topics(camera)) <= set(TOPICS)


def test_camera_topic_names():
    assert color_topic("table") == "/camera/table/color/image_raw"
    assert depth_topic("table") == "/camera/table/depth/image_raw"
    assert info_topic("wrist") == "/camera/wrist/color/camera_info"
    assert pose_topic("wrist") == "/camera/wrist/pose"


def test_camera_pose_qos_and_providers():
    table = TOPICS_BY_NAME[pose_topic("table")]
    wrist = TOPICS_BY_NAME[pose_topic("wrist")]
    assert table.qos == LATCHED_QOS
    assert table.provider is Provider.CAMERA
    assert wrist.qos == SENSOR_QOS
    assert wrist.provider is Provider.ROBOT
    for camera in CAMERAS:
        for name in (color_topic(camera), depth_topic(camera), info_topic(camera)):
            assert TOPICS_BY_NAME[name].qos == SENSOR_QOS
            assert TOPICS_BY_NAME[name].provider is Provider.CAMERA


def test_every_camera_topic_is_in_the_contract():
    camera_names = {t.name for t in TOPICS if t.name.startswith("/camera/")}
    assert camera_names == {t.name for c in CAMERAS for t in camera_topics(c)}
    assert len(camera_names) == 4 * len(CAMERAS)


def test_ground_truth_topics_are_exactly_those_under_sim():
    assert GROUND_TRUTH_PREFIX == "/sim/"
    ground_truth = {t.name for t in TOPICS if t.is_ground_truth}
    assert ground_truth == {"/sim/scene", "/sim/objects"}
    for t in TOPICS:
        assert t.is_ground_truth == t.name.startswith("/sim/"), t.name
        if t.is_ground_truth:
            assert t.provider is Provider.SIM


def test_core_topics():
    expected = {
        "/clock": "rosgraph_msgs/msg/Clock",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/ee_pose": "geometry_msgs/msg/PoseStamped",
        "/arm/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
        "/gripper/command": "std_msgs/msg/Float64",
        "/craft/instruction": "std_msgs/msg/String",
        "/craft/stage": "std_msgs/msg/String",
        "/craft/episode": "std_msgs/msg/String",
        "/sim/scene": "std_msgs/msg/String",
        "/sim/objects": "visualization_msgs/msg/MarkerArray",
    }
    for name, type_name in expected.items():
        assert TOPICS_BY_NAME[name].type == type_name, name
    assert TOPICS_BY_NAME["/ee_pose"].frame_id == BASE_FRAME
    assert TOPICS_BY_NAME["/sim/objects"].frame_id == BASE_FRAME


def test_latched_topics_are_transient_local_and_reliable():
    for name in ("/craft/instruction", "/craft/stage", "/sim/scene"):
        qos = TOPICS_BY_NAME[name].qos
        assert qos.durability is Durability.TRANSIENT_LOCAL
        assert qos.reliability is Reliability.RELIABLE
        assert qos.depth == 1
    for t in TOPICS:
        assert t.qos.reliability is Reliability.RELIABLE, t.name
        assert t.qos.depth >= 1


def test_joint_names():
    assert tuple(f"panda_joint{i}" for i in range(1, 8)) == ARM_JOINTS
    assert FINGER_JOINTS == ("panda_finger_joint1", "panda_finger_joint2")
    assert JOINT_NAMES == (
        "panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4", "panda_joint5",
        "panda_joint6", "panda_joint7", "panda_finger_joint1", "panda_finger_joint2",
    )


def test_contract_markdown_has_one_row_per_topic_service_and_action():
    lines = contract_markdown().splitlines()
    assert lines[0] == "| topic | type | QoS | provided by | meaning |"
    assert lines[1] == "|---|---|---|---|---|"
    rows = lines[2:]
    assert TOPICS
    assert SERVICES
    assert len(rows) == len(TOPICS) + len(SERVICES) + len(ACTIONS)
    assert all(r.startswith("| `") and r.endswith(" |") for r in rows)
    for row, topic in zip(rows, TOPICS, strict=False):
        assert row.startswith(f"| `{topic.name}` | `{topic.type}` | "), row
        q = topic.qos
        assert f"| {q.reliability.value}, {q.durability.value}, depth {q.depth} |" in row
        assert f"| {topic.provider.value} |" in row
        assert topic.description.replace("|", "\\|") in row
        # Exactly five cells: pipes inside descriptions are escaped.
        assert len(re.split(r"(?<!\\)\|", row)) == 7, row
    services = rows[len(TOPICS):len(TOPICS) + len(SERVICES)]
    for row, service in zip(services, SERVICES, strict=True):
        assert row.startswith(f"| `{service.name}` (service) | `{service.type}` | "), row
        assert service.description in row
    for row, action in zip(rows[len(TOPICS) + len(SERVICES):], ACTIONS, strict=True):
        assert row.startswith(f"| `{action.name}` (action) | `{action.type}` | "), row
        assert action.description in row
    for t in TOPICS:
        assert sum(f"`{t.name}`" in r for r in rows) == 1, t.name
