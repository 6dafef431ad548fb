"""Message builders and readers, also across real CDR serialization (no ROS graph needed)."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import String

from msgs_py.messages import (
    MessageError,
    camera_info,
    depth_image,
    from_time,
    header,
    image_array,
    joint_state,
    json_string,
    parse_json_string,
    rgb_image,
    to_time,
)

NS = 1_234_567_890_123_456_789


def cdr_round_trip(msg, cls):
    data = serialize_message(msg)
    assert isinstance(data, bytes)
    assert len(data) > 0
    return deserialize_message(data, cls)


def random_rgb(h: int, w: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def random_depth(h: int, w: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.1, 5.0, (h, w)).astype(np.float32)
    d[rng.random((h, w)) < 0.1] = np.nan  # no reading
    d[0, 0] = np.inf
    return d


# --- images ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("h", "w"), [(1, 1), (4, 7), (48, 64), (7, 4)])
def test_rgb_image_fields_and_round_trip(h, w):
    rgb = random_rgb(h, w, seed=h * w)
    msg = rgb_image(rgb, NS, "table_camera_color_optical_frame")
    assert isinstance(msg, Image)
    assert (msg.height, msg.width) == (h, w)
    assert msg.encoding == "rgb8"
    assert msg.is_bigendian == 0
    assert msg.step == 3 * w
    assert len(msg.data) == h * msg.step
    assert msg.header.frame_id == "table_camera_color_optical_frame"
    assert from_time(msg.header.stamp) == NS
    out = image_array(msg)
    assert out.dtype == np.uint8
    assert out.shape == (h, w, 3)
    np.testing.assert_array_equal(out, rgb)


def test_rgb_image_channel_order_is_preserved():
    rgb = np.zeros((1, 2, 3), np.uint8)
    rgb[0, 0] = (255, 0, 0)
    rgb[0, 1] = (0, 0, 7)
    msg = rgb_image(rgb, 0, "f")
    assert bytes(msg.data) == bytes([255, 0, 0, 0, 0, 7])


def test_rgb_image_of_non_contiguous_array():
    big = random_rgb(10, 20, seed=3)
    view = big[::2, 1::3]
    assert not view.flags.c_contiguous
    np.testing.assert_array_equal(image_array(rgb_image(view, 0, "f")), view)


def test_rgb_image_survives_cdr_serialization():
    rgb = random_rgb(30, 40, seed=5)
    msg = cdr_round_trip(rgb_image(rgb, NS, "wrist_camera_color_optical_frame"), Image)
    assert msg.encoding == "rgb8"
    assert msg.step == 120
    assert msg.header.frame_id == "wrist_camera_color_optical_frame"
    assert from_time(msg.header.stamp) == NS
    np.testing.assert_array_equal(image_array(msg), rgb)


@pytest.mark.parametrize(("h", "w"), [(1, 1), (5, 3), (48, 64)])
def test_depth_image_fields_and_round_trip_with_nan(h, w):
    depth = random_depth(h, w, seed=h + w)
    msg = depth_image(depth, NS, "table_camera_color_optical_frame")
    assert msg.encoding == "32FC1"
    assert msg.is_bigendian == 0
    assert msg.step == 4 * w
    assert len(msg.data) == h * msg.step
    out = image_array(msg)
    assert out.dtype == np.dtype("<f4")
    assert out.shape == (h, w)
    np.testing.assert_array_equal(out, depth)  # NaN positions must match too


def test_depth_image_bytes_are_little_endian_float32():
    msg = depth_image(np.array([[1.0, -2.5]], np.float32), 0, "f")
    assert bytes(msg.data) == np.array([1.0, -2.5], "<f4").tobytes()


def test_depth_image_from_float64_and_big_endian_input():
    d64 = np.array([[0.5, 1.25], [np.nan, 3.0]], np.float64)
    np.testing.assert_array_equal(image_array(depth_image(d64, 0, "f")), d64.astype(np.float32))
    dbe = d64.astype(">f4")
    np.testing.assert_array_equal(image_array(depth_image(dbe, 0, "f")), d64.astype(np.float32))


def test_depth_image_survives_cdr_serialization():
    depth = random_depth(24, 32, seed=9)
    msg = cdr_round_trip(depth_image(depth, NS, "f"), Image)
    assert msg.encoding == "32FC1"
    out = image_array(msg)
    assert np.isnan(out).sum() == np.isnan(depth).sum() > 0
    np.testing.assert_array_equal(out, depth)


def test_image_array_accepts_numpy_data_as_rosbags_gives_it():
    rgb = random_rgb(3, 5, seed=1)
    fake = SimpleNamespace(height=3, width=5, encoding="rgb8", step=15, is_bigendian=0,
                           data=np.frombuffer(rgb.tobytes(), np.uint8))
    np.testing.assert_array_equal(image_array(fake), rgb)
    depth = random_depth(2, 4, seed=2)
    fake = SimpleNamespace(height=2, width=4, encoding="32FC1", step=16, is_bigendian=0,
                           data=np.frombuffer(depth.astype("<f4").tobytes(), np.uint8))
    np.testing.assert_array_equal(image_array(fake), depth)


@pytest.mark.parametrize("encoding", ["bgr8", "16UC1", "mono8", ""])
def test_image_array_rejects_other_encodings(encoding):
    msg = Image(height=1, width=1, encoding=encoding, step=3, data=bytes(3))
    with pytest.raises(MessageError, match=f"unsupported image encoding '{encoding}'"):
        image_array(msg)


def test_message_error_is_a_value_error():
    assert issubclass(MessageError, ValueError)


# --- camera info ----------------------------------------------------------------------------


def test_camera_info_p_is_k_with_zero_column():
    k = np.array([[525.0, 0.0, 319.5], [0.0, 526.0, 239.5], [0.0, 0.0, 1.0]])
    info = camera_info(k, 640, 480, NS, "table_camera_color_optical_frame")
    assert isinstance(info, CameraInfo)
    assert (info.width, info.height) == (640, 480)
    assert info.distortion_model == "plumb_bob"
    np.testing.assert_array_equal(np.asarray(info.d), np.zeros(5))
    np.testing.assert_array_equal(np.asarray(info.k).reshape(3, 3), k)
    np.testing.assert_array_equal(np.asarray(info.r).reshape(3, 3), np.eye(3))
    p = np.asarray(info.p).reshape(3, 4)
    np.testing.assert_array_equal(p[:, :3], k)
    np.testing.assert_array_equal(p[:, 3], np.zeros(3))
    assert info.header.frame_id == "table_camera_color_optical_frame"
    assert from_time(info.header.stamp) == NS


def test_camera_info_survives_cdr_serialization():
    k = np.array([[100.5, 0.0, 32.0], [0.0, 101.0, 24.0], [0.0, 0.0, 1.0]])
    info = cdr_round_trip(camera_info(k, 64, 48, 7, "f"), CameraInfo)
    p = np.asarray(info.p).reshape(3, 4)
    np.testing.assert_array_equal(p, np.c_[k, np.zeros(3)])
    np.testing.assert_array_equal(np.asarray(info.k).reshape(3, 3), k)
    assert (info.width, info.height) == (64, 48)
    assert from_time(info.header.stamp) == 7


# --- time -----------------------------------------------------------------------------------


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 1_000_000_001,
                                1_700_000_000_123_456_789, 2**31 * 1_000_000_000 - 1])
def test_to_time_fields_and_round_trip(ns):
    t = to_time(ns)
    assert isinstance(t, Time)
    assert 0 <= t.nanosec < 1_000_000_000
    assert t.sec == ns // 1_000_000_000
    assert t.nanosec == ns % 1_000_000_000
    assert from_time(t) == ns
    assert from_time(cdr_round_trip(t, Time)) == ns


def test_time_round_trip_at_ns_precision_on_random_values():
    rng = np.random.default_rng(21)
    values = rng.integers(0, 2**31 * 1_000_000_000, 500, dtype=np.int64)
    assert len(values) == 500
    for v in values:
        ns = int(v)
        assert from_time(to_time(ns)) == ns
        assert from_time(to_time(ns + 1)) == ns + 1  # adjacent ns stay distinct


def test_from_time_returns_int():
    assert from_time(Time(sec=3, nanosec=4)) == 3_000_000_004
    assert isinstance(from_time(Time(sec=3, nanosec=4)), int)


def test_header():
    h = header(NS, "panda_link0")
    assert h.frame_id == "panda_link0"
    assert from_time(h.stamp) == NS


# --- poses and joint states -----------------------------------------------------------------


def test_joint_state():
    names = ("a", "b")
    msg = cdr_round_trip(joint_state(names, [1.0, 2.0], [0.5, -0.5], [0.0, 3.0], NS), JointState)
    assert list(msg.name) == ["a", "b"]
    assert list(msg.position) == [1.0, 2.0]
    assert list(msg.velocity) == [0.5, -0.5]
    assert list(msg.effort) == [0.0, 3.0]
    assert msg.header.frame_id == ""
    assert from_time(msg.header.stamp) == NS


# --- JSON strings ---------------------------------------------------------------------------


def test_json_string_is_compact_sorted_and_round_trips():
    payload = {"b": [1, 2.5, None], "a": {"z": True, "y": "ü"}, "event": "begin"}
    msg = json_string(payload)
    assert isinstance(msg, String)
    assert msg.data == '{"a":{"y":"\\u00fc","z":true},"b":[1,2.5,null],"event":"begin"}'
    assert parse_json_string(msg) == payload
    assert parse_json_string(cdr_round_trip(msg, String)) == payload


def test_json_string_of_empty_object():
    assert json_string({}).data == "{}"
    assert parse_json_string(json_string({})) == {}


def test_json_string_floats_round_trip_exactly():
    payload = {"x": math.pi, "y": 1e-300, "z": -0.1}
    assert parse_json_string(json_string(payload)) == payload


@pytest.mark.parametrize("data", ["", "not json", "{", "{'a': 1}", "{\"a\": }"])
def test_parse_json_string_rejects_non_json(data):
    with pytest.raises(MessageError, match=r"^not JSON: "):
        parse_json_string(String(data=data))


@pytest.mark.parametrize("value", [[1, 2], "text", 3, 2.5, None, True])
def test_parse_json_string_rejects_non_objects(value):
    with pytest.raises(MessageError, match="JSON payload is not an object"):
        parse_json_string(String(data=json.dumps(value)))


def test_image_array_honours_row_padding_and_big_endian():
    padded = SimpleNamespace(height=2, width=3, encoding="rgb8", step=12, is_bigendian=0,
                             data=bytes(range(24)))
    out = image_array(padded)
    assert out.shape == (2, 3, 3)
    np.testing.assert_array_equal(out[1, 0], [12, 13, 14])
    big = SimpleNamespace(height=1, width=2, encoding="32FC1", step=8, is_bigendian=1,
                          data=np.array([1.0, 2.0], ">f4").tobytes())
    np.testing.assert_array_equal(image_array(big), [[1.0, 2.0]])


def test_image_array_refuses_short_data():
    short = SimpleNamespace(height=2, width=3, encoding="rgb8", step=9, is_bigendian=0,
                            data=bytes(10))
    with pytest.raises(MessageError, match="do not fit"):
        image_array(short)
