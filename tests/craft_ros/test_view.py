"""The live view's pure part: channels, CDR stamps, image compression, markers, status."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from craft_ros.errors import ConfigError
from craft_ros.kinematics import fk
from craft_ros.perception import DetectionReport
from craft_ros.view import (
    DETECTION_CHANNEL,
    PATH_CHANNEL,
    STATUS_CHANNEL,
    Feed,
    RateGate,
    ViewStatus,
    cdr_stamp_ns,
    check_ports,
    compressed_topic,
    detection_shapes,
    encode_jpeg,
    image_array,
    offered,
    path_shapes,
    view_channels,
)
from craft_ros.view_layout import LAYOUT_PATH, layout_text, topics_named
from msgs_py import contract as c

ROOT = Path(__file__).resolve().parents[2]
STORE = get_typestore(Stores.ROS2_JAZZY)


def test_channels_cover_what_a_person_watches():
    by_name = {ch.name: ch for ch in view_channels()}
    for cam in c.CAMERAS:
        ch = by_name[compressed_topic(cam)]
        assert ch.feed is Feed.IMAGE
        assert ch.schema == "sensor_msgs/msg/CompressedImage"
        assert ch.sources[0].name == c.color_topic(cam)
        assert ch.max_hz == 10.0
    for topic in (c.JOINT_STATES, c.TF, c.TF_STATIC):
        assert by_name[topic.name].feed is Feed.RAW
        assert by_name[topic.name].schema == topic.type
    assert by_name[c.TF_STATIC.name].latched
    assert not by_name[c.TF.name].latched
    assert {DETECTION_CHANNEL, PATH_CHANNEL, STATUS_CHANNEL} <= set(by_name)
    assert len(by_name) == len(view_channels())


def test_only_topics_with_publishers_are_offered():
    """A robot has no /sim/... topics and the sim no /robot_description: neither is shown,
    nothing is required."""
    plan = view_channels()
    names = {ch.name for ch in offered(plan, {c.JOINT_STATES.name: 1, c.SIM_OBJECTS.name: 0})}
    assert names == {c.JOINT_STATES.name, STATUS_CHANNEL}
    assert {ch.name for ch in offered(plan, {})} == {STATUS_CHANNEL}


def test_rate_gate():
    gate = RateGate(10.0)
    assert [gate.due(t) for t in (0.0, 0.05, 0.1, 0.15, 0.21)] == [True, False, True, False,
                                                                   True]
    every = RateGate(0.0)
    assert all(every.due(0.0) for _ in range(3))


def _joint_state(sec: int, nsec: int) -> object:
    t = STORE.types
    stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    return t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=stamp, frame_id=""), name=["a"],
        position=np.zeros(1), velocity=np.zeros(0), effort=np.zeros(0))


@pytest.mark.parametrize("little_endian", [True, False])
def test_cdr_stamp_of_header_first_and_sequences(little_endian: bool):
    js = STORE.serialize_cdr(_joint_state(12, 345), "sensor_msgs/msg/JointState",
                             little_endian=little_endian)
    assert cdr_stamp_ns(bytes(js), "sensor_msgs/msg/JointState") == 12_000_000_345
    t = STORE.types
    stamp = t["builtin_interfaces/msg/Time"](sec=3, nanosec=7)
    tf = t["tf2_msgs/msg/TFMessage"](transforms=[t["geometry_msgs/msg/TransformStamped"](
        header=t["std_msgs/msg/Header"](stamp=stamp, frame_id="panda_link0"),
        child_frame_id="panda_link1",
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))])
    data = bytes(STORE.serialize_cdr(tf, "tf2_msgs/msg/TFMessage", little_endian=little_endian))
    assert cdr_stamp_ns(data, "tf2_msgs/msg/TFMessage") == 3_000_000_007
    empty = bytes(STORE.serialize_cdr(t["tf2_msgs/msg/TFMessage"](transforms=[]),
                                      "tf2_msgs/msg/TFMessage", little_endian=little_endian))
    assert cdr_stamp_ns(empty, "tf2_msgs/msg/TFMessage") is None
    assert cdr_stamp_ns(data, "std_msgs/msg/String") is None
    assert cdr_stamp_ns(b"\x00\x01", "sensor_msgs/msg/JointState") is None


def test_image_compression_keeps_colours_and_rows():
    rgb = np.zeros((8, 6, 3), dtype=np.uint8)
    rgb[:4] = (255, 0, 0)  # top half red
    rgb[4:] = (0, 0, 255)  # bottom half blue
    padded = np.zeros((8, 6 * 3 + 2), dtype=np.uint8)  # rows padded: step > width * 3
    padded[:, :18] = rgb.reshape(8, 18)
    bgr = image_array(8, 6, "rgb8", 20, padded.tobytes())
    out = cv2.imdecode(np.frombuffer(encode_jpeg(bgr, 95), np.uint8), cv2.IMREAD_COLOR)
    assert out.shape == (8, 6, 3)
    assert out[1, 2, 2] > 200
    assert out[1, 2, 0] < 60
    assert out[6, 2, 0] > 200
    assert out[6, 2, 2] < 60
    grey = image_array(2, 2, "mono8", 2, bytes([0, 50, 100, 150]))
    assert grey.shape == (2, 2)
    with pytest.raises(ValueError, match="32FC1"):
        image_array(2, 2, "32FC1", 8, bytes(16))


def test_detection_is_a_sphere_with_its_label_or_nothing():
    found = DetectionReport(5, "red_cube", True, (0.5, -0.1, 0.02), 0.87)
    sphere, label = detection_shapes(found)
    assert sphere.kind == "sphere"
    assert sphere.points == ((0.5, -0.1, 0.02),)
    assert label.kind == "text"
    assert label.text == "red_cube 0.87"
    assert label.points[0][2] > 0.02
    assert detection_shapes(DetectionReport(5, "red_cube", False, reason="occluded")) == ()


def test_path_is_the_tcp_through_the_trajectory():
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.5, 0.5, size=(4, 7))
    names = list(reversed(c.ARM_JOINTS))  # any order of the joints
    (line,) = path_shapes(names, [list(row[::-1]) for row in q])
    assert line.kind == "line_strip"
    assert len(line.points) == 4
    np.testing.assert_allclose(np.array(line.points), fk(q)[:, :3, 3], atol=1e-12)
    assert path_shapes(list(c.ARM_JOINTS[:6]), [[0.0] * 6]) == ()
    assert path_shapes(list(c.ARM_JOINTS), []) == ()


def test_status_folds_stage_instruction_episodes_and_recorder():
    s = ViewStatus(total=3)
    s = s.fold(c.STAGE.name, "SRP").fold(c.INSTRUCTION.name, "pick up the red cube")
    s = s.fold(c.EPISODE.name, json.dumps({"event": "begin", "episode_id": "ep_train_000001",
                                           "target": "red_cube", "seed": 1}))
    s = s.fold(c.EPISODE.name, json.dumps({"event": "end", "episode_id": "ep_train_000001",
                                           "success": True, "score": 1.0}))
    s = s.fold(c.RECORDER_STATUS.name, json.dumps({"state": "idle", "bag": "b", "x": 1}))
    before = s
    for topic, text in [(c.STAGE.name, "DANCING"), (c.EPISODE.name, "{not json"),
                        (c.EPISODE.name, "[1]"), (c.EPISODE.name, '{"event": "pause"}')]:
        s = s.fold(topic, text)
    assert s == before
    d = s.to_dict()
    assert d["stage"] == "SRP"
    assert d["instruction"] == "pick up the red cube"
    assert d["episode"] == {"id": "ep_train_000001", "target": "red_cube", "seed": 1}
    assert d["episodes"] == {"begun": 1, "ended": 1, "succeeded": 1, "total": 3,
                             "progress": "1/3"}
    assert d["last_outcome"]["success"] is True
    assert d["recorder"] == {"state": "idle", "bag": "b"}
    json.dumps(d)


def test_ports_in_use_or_out_of_range_are_one_line_errors():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ConfigError, match=f"port {port} on 127.0.0.1 is in use"):
            check_ports(port)
    with pytest.raises(ConfigError, match=r"1\.\.65535"):
        check_ports(65535, 2)
    with pytest.raises(ConfigError, match=r"1\.\.65535"):
        check_ports(0)


def test_shipped_layout_is_current_and_names_only_view_channels():
    shipped = (ROOT / LAYOUT_PATH).read_text()
    assert shipped == layout_text(), "regenerate: python -m craft_ros.view_layout"
    named = topics_named(json.loads(shipped))
    assert named <= {ch.name for ch in view_channels()}
    assert {compressed_topic("table"), compressed_topic("wrist"), c.JOINT_STATES.name,
            STATUS_CHANNEL, DETECTION_CHANNEL, PATH_CHANNEL} <= named
