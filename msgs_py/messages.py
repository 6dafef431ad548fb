"""Build and read contract messages (standard ROS 2 types) from plain values."""

from __future__ import annotations

import importlib
import json
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from numpy.typing import NDArray
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header, String


class MessageError(ValueError):
    """A message does not have the shape the contract promises."""


def msg_class(type_name: str) -> Any:
    """The Python class of "pkg/msg/Type" (or "pkg/srv/Type")."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def to_time(ns: int) -> Time:
    """builtin_interfaces/Time of nanoseconds."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def to_duration(ns: int) -> Duration:
    """builtin_interfaces/Duration of (non-negative) nanoseconds."""
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_time(t: Time) -> int:
    """Nanoseconds of builtin_interfaces/Time."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def header(ns: int, frame_id: str) -> Header:
    """std_msgs/Header at ns in frame_id."""
    return Header(stamp=to_time(ns), frame_id=frame_id)


def rgb_image(rgb: NDArray[np.uint8], ns: int, frame_id: str) -> Image:
    """sensor_msgs/Image rgb8 of an (h, w, 3) uint8 array."""
    h, w = rgb.shape[:2]
    return Image(header=header(ns, frame_id), height=h, width=w, encoding="rgb8",
                 is_bigendian=0, step=3 * w, data=np.ascontiguousarray(rgb, np.uint8).tobytes())


def depth_image(depth: NDArray[np.float32], ns: int, frame_id: str) -> Image:
    """sensor_msgs/Image 32FC1 (metres) of an (h, w) float array."""
    h, w = depth.shape
    return Image(header=header(ns, frame_id), height=h, width=w, encoding="32FC1",
                 is_bigendian=0, step=4 * w,
                 data=np.ascontiguousarray(depth, "<f4").tobytes())


def image_array(msg: Any) -> NDArray[Any]:
    """numpy view of an rgb8 or 32FC1 sensor_msgs/Image (deserialized by rclpy or rosbags)."""
    h, w, enc, step = int(msg.height), int(msg.width), msg.encoding, int(msg.step)
    buf = bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data.tobytes()
    dtype: np.dtype[Any]
    if enc == "rgb8":
        dtype, channels = np.dtype(np.uint8), 3
    elif enc == "32FC1":
        dtype, channels = np.dtype(">f4" if msg.is_bigendian else "<f4"), 1
    else:
        raise MessageError(f"unsupported image encoding {enc!r}")
    row = w * channels * dtype.itemsize
    if step < row or len(buf) < step * h:
        raise MessageError(f"{enc} image {w}x{h}: step {step} and {len(buf)} bytes do not fit")
    rows = np.frombuffer(buf, np.uint8, count=step * h).reshape(h, step)[:, :row]
    out = np.ascontiguousarray(rows).view(dtype).reshape((h, w, 3) if channels == 3 else (h, w))
    return out.astype(out.dtype.newbyteorder("=")) if dtype.byteorder == ">" else out


def camera_info(k: NDArray[np.float64], width: int, height: int, ns: int,
                frame_id: str) -> CameraInfo:
    """sensor_msgs/CameraInfo of a pinhole camera without distortion (P = [K | 0])."""
    p = np.zeros((3, 4))
    p[:, :3] = k
    return CameraInfo(
        header=header(ns, frame_id), height=height, width=width, distortion_model="plumb_bob",
        d=[0.0] * 5, k=[float(v) for v in k.ravel()], r=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
        p=[float(v) for v in p.ravel()],
    )


def pose_fields(msg: Any) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """(position, orientation xyzw) of a geometry_msgs/Pose or PoseStamped."""
    p = msg.pose if hasattr(msg, "pose") else msg
    return ((p.position.x, p.position.y, p.position.z),
            (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w))


def joint_state(names: tuple[str, ...], q: list[float], dq: list[float], effort: list[float],
                ns: int) -> JointState:
    """sensor_msgs/JointState."""
    return JointState(header=header(ns, ""), name=list(names), position=q, velocity=dq,
                      effort=effort)


def json_string(payload: dict[str, Any]) -> String:
    """std_msgs/String carrying compact JSON."""
    return String(data=json.dumps(payload, separators=(",", ":"), sort_keys=True))


def parse_json_string(msg: Any) -> dict[str, Any]:
    """The JSON object carried by a std_msgs/String."""
    try:
        value = json.loads(msg.data)
    except json.JSONDecodeError as e:
        raise MessageError(f"not JSON: {e}") from e
    if not isinstance(value, dict):
        raise MessageError("JSON payload is not an object")
    return value
