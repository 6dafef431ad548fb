"""Episode bags as typed in-memory trajectories, one row per table-camera frame.

Frames are the table camera's colour images (header stamps); the nearest-in-time wrist image,
joint state and end-effector pose are aligned to each. Stages come from the episode summary's
segments, the target position from the /sim/objects ground truth (marker text = the
summary's target) when the bag has it. Read with rosbags' AnyReader only.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError

from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import CUSTOM_DATA_KEY, read_sidecar
from craft_ros.bags.memo import remembered
from craft_ros.bags.reader import cdr_stamp_ns
from craft_ros.bags.writer import typestore
from craft_ros.episode import EpisodeError, EpisodeSummary, Segment
from craft_ros.errors import CraftError
from craft_ros.geometry import Pose
from craft_ros.trajectory import JointTrajectory, TrajectoryError
from craft_ros.types import Stage
from msgs_py import contract as c

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]

# Per-frame stage codes (int8 arrays everywhere in mixing and in the cache).
STAGE_CODES: dict[Stage, int] = {Stage.SRP: 0, Stage.PIP: 1}
CODE_STAGES: dict[int, Stage] = {v: k for k, v in STAGE_CODES.items()}
UNTAGGED = -1

_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when available
_READ_ERRORS = (AnyReaderError, ReaderError, OSError, KeyError, ValueError, struct.error,
                IndexError, AttributeError, TypeError)


class EpisodeLoadError(CraftError, ValueError):
    """An episode bag cannot be turned into a trajectory; the message names the bag."""


@dataclass(frozen=True)
class CameraSpec:
    """Native image size and frame rate of one camera in a bag."""

    width: int
    height: int
    rate_hz: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"width": self.width, "height": self.height, "rate_hz": self.rate_hz}


@dataclass(frozen=True)
class Trajectory:
    """One episode, aligned on the table camera's frames (T of them)."""

    bag: Path
    summary: EpisodeSummary
    stamps_ns: NDArray[np.int64]  # (T,) table camera header stamps
    joint_pos: F64  # (T, 9) contract JOINT_NAMES order
    ee_pos: F64  # (T, 3) TCP in the base frame
    ee_quat: F64  # (T, 4) x, y, z, w; z axis = approach direction
    gripper_width: F64  # (T,) fingertip opening = sum of the finger joints
    cameras: dict[str, CameraSpec]
    stages: NDArray[np.int8] | None = None  # (T,) STAGE_CODES; None without recorded tags
    target_pos: F64 | None = None  # (T, 3) ground truth, NaN where unseen
    table: U8 | None = None  # (T, h, w, 3) rgb
    wrist: U8 | None = None  # (T, h, w, 3) rgb
    command_q: F64 | None = None  # (T, 7) commanded arm joints (/arm/joint_trajectory)
    command_width: F64 | None = None  # (T,) last /gripper/command at each frame
    table_depth: NDArray[np.float32] | None = None  # (T, H, W) metres, native size
    table_k: F64 | None = None  # (3, 3) table camera intrinsics
    table_pose: Pose | None = None  # table camera optical frame in the base frame
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return len(self.stamps_ns)

    @property
    def episode_id(self) -> str:
        """Episode id of the summary."""
        return self.summary.episode_id

    @property
    def instruction(self) -> str:
        """Language instruction of the episode."""
        return self.summary.instruction


def stage_codes(stages: Iterable[Stage]) -> NDArray[np.int8]:
    """int8 codes of stages (IDLE -> UNTAGGED)."""
    return np.array([STAGE_CODES.get(s, UNTAGGED) for s in stages], np.int8)


def frame_segments(stamps_ns: NDArray[np.int64], segments: Sequence[Segment]) -> NDArray[np.int32]:
    """Index of the segment each frame falls in; frames outside all segments take the nearest
    earlier one (the first one before it starts); -1 everywhere if there are no segments."""
    if not segments:
        return np.full(len(stamps_ns), -1, np.int32)
    starts = np.array([s.start_ns for s in segments], np.int64)
    idx = np.searchsorted(starts, stamps_ns, side="right") - 1
    return np.clip(idx, 0, len(segments) - 1).astype(np.int32)


def frame_stages(stamps_ns: NDArray[np.int64], segments: Sequence[Segment]) -> NDArray[np.int8]:
    """Stage code per frame from recorded segments (see frame_segments)."""
    seg = frame_segments(stamps_ns, segments)
    if not segments:
        return np.full(len(stamps_ns), UNTAGGED, np.int8)
    codes = stage_codes(s.stage for s in segments)
    return codes[seg]


def nearest(src_ns: NDArray[np.int64], query_ns: NDArray[np.int64]) -> NDArray[np.intp]:
    """Index into sorted src of the stamp nearest to each query."""
    if len(src_ns) == 0:
        raise ValueError("no stamps to match")
    i = np.searchsorted(src_ns, query_ns)
    i = np.clip(i, 1, max(1, len(src_ns) - 1))
    if len(src_ns) == 1:
        return np.zeros(len(query_ns), np.intp)
    left = src_ns[i - 1]
    right = src_ns[i]
    take_left = (query_ns - left) <= (right - query_ns)
    return np.where(take_left, i - 1, i).astype(np.intp)


def _stamp(msg: Any) -> int:
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _rgb(msg: Any, bag: Path, topic: str) -> U8:
    if msg.encoding != "rgb8":
        raise EpisodeLoadError(f"{bag}: {topic}: encoding {msg.encoding!r}, expected rgb8")
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, np.uint8)
    step = int(msg.step) or 3 * w
    if data.size < h * step:
        raise EpisodeLoadError(f"{bag}: {topic}: image data shorter than {h}x{step} bytes")
    return data[: h * step].reshape(h, step)[:, : 3 * w].reshape(h, w, 3)


def read_summary(bag: Path) -> EpisodeSummary:
    """The bag's episode summary: metadata.yaml custom_data, else its sidecar."""
    try:
        meta = yaml.load((bag / "metadata.yaml").read_text(), Loader=_YAML_LOADER)
        custom = meta["rosbag2_bagfile_information"].get("custom_data") or {}
        text = custom.get(CUSTOM_DATA_KEY) if isinstance(custom, dict) else None
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        text = None
    try:
        return EpisodeSummary.from_json(str(text)) if text is not None else read_sidecar(bag)
    except (BagError, EpisodeError) as e:
        raise EpisodeLoadError(f"{bag}: {e}" if str(bag) not in str(e) else str(e)) from None


def _rate(stamps: NDArray[np.int64]) -> float:
    if len(stamps) < 2 or stamps[-1] <= stamps[0]:
        return 0.0
    return round(float((len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9)), 3)


@dataclass(frozen=True)
class BagScan:
    """What mixing needs to know of a bag before loading it: cameras and frame stamps."""

    bag: Path
    cameras: dict[str, CameraSpec]
    stamps_ns: NDArray[np.int64]  # table camera frames


def scan_bag(bag: Path) -> BagScan:
    """Camera sizes and rates and the table frame stamps, without decoding images."""
    return remembered("scan", bag, (), lambda: _scan_bag(Path(bag)))


def _scan_bag(bag: Path) -> BagScan:
    topics = {c.color_topic(cam): cam for cam in c.CAMERAS}
    stamps: dict[str, list[int]] = {cam: [] for cam in c.CAMERAS}
    sizes: dict[str, tuple[int, int]] = {}
    try:
        with AnyReader([bag], default_typestore=typestore()) as reader:
            conns = [x for x in reader.connections if x.topic in topics]
            for conn, _t, raw in reader.messages(connections=conns):
                cam = topics[conn.topic]
                stamps[cam].append(cdr_stamp_ns(raw))
                if cam not in sizes:
                    msg: Any = reader.deserialize(raw, conn.msgtype)
                    sizes[cam] = (int(msg.width), int(msg.height))
    except _READ_ERRORS as e:
        raise EpisodeLoadError(f"{bag}: unreadable: {_reason(e)}") from None
    missing = [cam for cam in c.CAMERAS if not stamps[cam]]
    if missing:
        raise EpisodeLoadError(f"{bag}: no images from camera(s) {', '.join(missing)}")
    arrays = {cam: np.array(v, np.int64) for cam, v in stamps.items()}
    if np.any(np.diff(arrays["table"]) <= 0):
        raise EpisodeLoadError(f"{bag}: table camera stamps are not strictly increasing")
    cams = {cam: CameraSpec(sizes[cam][0], sizes[cam][1], _rate(arrays[cam])) for cam in c.CAMERAS}
    return BagScan(bag, cams, arrays["table"])


def _reason(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


Resize = Callable[[U8], U8]


def _depth(msg: Any, bag: Path, topic: str) -> NDArray[np.float32]:
    if msg.encoding != "32FC1":
        raise EpisodeLoadError(f"{bag}: {topic}: encoding {msg.encoding!r}, expected 32FC1")
    h, w = int(msg.height), int(msg.width)
    data = np.frombuffer(bytes(msg.data), np.float32)
    if data.size < h * w:
        raise EpisodeLoadError(f"{bag}: {topic}: depth data shorter than {h}x{w} floats")
    return data[: h * w].reshape(h, w).copy()


def load_trajectory(bag: Path, *, images: bool = True, resize: Resize | None = None,
                    summary: EpisodeSummary | None = None, depth: bool = False) -> Trajectory:
    """Load an episode bag; images=False skips decoding the cameras (segmentation).

    resize is applied to every decoded image (e.g. to the cache size) so long episodes need
    not be held at native size. depth=True also decodes the table camera's depth (aligned to
    its colour frames), intrinsics and pose, for running a detector offline.
    """
    bag = Path(bag)
    summary = summary if summary is not None else read_summary(bag)
    table_t, wrist_t = c.color_topic("table"), c.color_topic("wrist")
    depth_t, info_t, pose_t = (t.name for t in c.camera_topics("table")[1:])
    commanded = {c.ARM_TRAJECTORY.name, c.ARM_GOAL.name}  # the topic, the action's record
    gripped = {c.GRIPPER_COMMAND.name, c.GRIPPER_GOAL.name}
    wanted = {c.JOINT_STATES.name, c.EE_POSE.name, c.SIM_OBJECTS.name, table_t,
              wrist_t} | commanded | gripped
    if depth:
        wanted |= {depth_t, info_t, pose_t}
    depth_frames: dict[int, NDArray[np.float32]] = {}
    table_k: F64 | None = None
    table_pose: Pose | None = None
    cam_stamps: dict[str, list[int]] = {table_t: [], wrist_t: []}
    cam_frames: dict[str, list[U8]] = {table_t: [], wrist_t: []}
    cam_size: dict[str, tuple[int, int]] = {}
    js_t: list[int] = []
    js_q: list[F64] = []
    ee_t: list[int] = []
    ee_v: list[list[float]] = []
    obj_t: list[int] = []
    obj_p: list[list[float]] = []
    trajs: list[tuple[int, JointTrajectory]] = []
    grip: list[tuple[int, float]] = []
    js_index: dict[tuple[str, ...], list[int]] = {}
    try:
        with AnyReader([bag], default_typestore=typestore()) as reader:
            conns = [x for x in reader.connections if x.topic in wanted]
            for conn, t, raw in reader.messages(connections=conns):
                topic = conn.topic
                if topic in cam_stamps:
                    cam_stamps[topic].append(cdr_stamp_ns(raw))
                    if not images and topic in cam_size:
                        continue
                    msg: Any = reader.deserialize(raw, conn.msgtype)
                    size = (int(msg.width), int(msg.height))
                    if cam_size.setdefault(topic, size) != size:
                        raise EpisodeLoadError(
                            f"{bag}: {topic}: image size changes from "
                            f"{cam_size[topic][0]}x{cam_size[topic][1]} to {size[0]}x{size[1]}")
                    if images:
                        rgb = _rgb(msg, bag, topic)
                        cam_frames[topic].append(resize(rgb) if resize else rgb.copy())
                    continue
                msg = reader.deserialize(raw, conn.msgtype)
                if topic == depth_t:
                    depth_frames[_stamp(msg)] = _depth(msg, bag, topic)
                elif topic == info_t:
                    table_k = np.asarray(msg.k, np.float64).reshape(3, 3)
                elif topic == pose_t and table_pose is None:
                    pp, oo = msg.pose.position, msg.pose.orientation
                    table_pose = Pose((pp.x, pp.y, pp.z), (oo.x, oo.y, oo.z, oo.w))
                elif topic == c.JOINT_STATES.name:
                    names = tuple(msg.name)
                    if names not in js_index:
                        missing = [j for j in c.JOINT_NAMES if j not in names]
                        if missing:
                            raise EpisodeLoadError(
                                f"{bag}: /joint_states lacks {', '.join(missing)}")
                        js_index[names] = [names.index(j) for j in c.JOINT_NAMES]
                    js_t.append(_stamp(msg))
                    js_q.append(np.asarray(msg.position, np.float64)[js_index[names]])
                elif topic == c.EE_POSE.name:
                    p, o = msg.pose.position, msg.pose.orientation
                    ee_t.append(_stamp(msg))
                    ee_v.append([p.x, p.y, p.z, o.x, o.y, o.z, o.w])
                elif topic == c.SIM_OBJECTS.name:
                    for mk in msg.markers:
                        if mk.text == summary.target:
                            pp = mk.pose.position
                            obj_t.append(_stamp(mk))
                            obj_p.append([pp.x, pp.y, pp.z])
                            break
                elif topic in commanded:
                    start = max(_stamp(msg), int(t))
                    try:
                        trajs.append((start, _joint_trajectory(msg)))
                    except TrajectoryError:
                        continue  # the sim rejected it too
                elif topic in gripped:
                    grip.append((int(t), float(msg.data)))
    except EpisodeLoadError:
        raise
    except _READ_ERRORS as e:
        raise EpisodeLoadError(f"{bag}: unreadable: {_reason(e)}") from None
    for name, got in ((table_t, cam_stamps[table_t]), (wrist_t, cam_stamps[wrist_t]),
                      (c.JOINT_STATES.name, js_t), (c.EE_POSE.name, ee_t)):
        if not got:
            raise EpisodeLoadError(f"{bag}: no messages on {name}")
    stamps = np.array(cam_stamps[table_t], np.int64)
    if np.any(np.diff(stamps) <= 0):
        raise EpisodeLoadError(f"{bag}: table camera stamps are not strictly increasing")
    wrist_stamps = np.array(cam_stamps[wrist_t], np.int64)
    js_order, ee_order = np.argsort(js_t, kind="stable"), np.argsort(ee_t, kind="stable")
    js_ts = np.array(js_t, np.int64)[js_order]
    ee_ts = np.array(ee_t, np.int64)[ee_order]
    q = np.array(js_q)[js_order][nearest(js_ts, stamps)]
    ee = np.array(ee_v, np.float64)[ee_order][nearest(ee_ts, stamps)]
    wrist_idx = nearest(wrist_stamps, stamps)
    target = None
    if obj_t:
        o_order = np.argsort(obj_t, kind="stable")
        o_ts = np.array(obj_t, np.int64)[o_order]
        target = np.array(obj_p, np.float64)[o_order][nearest(o_ts, stamps)]
    cams = {cam: CameraSpec(*cam_size[c.color_topic(cam)],
                            _rate(np.array(cam_stamps[c.color_topic(cam)], np.int64)))
            for cam in c.CAMERAS}
    skew = {
        "joint_states": int(np.max(np.abs(js_ts[nearest(js_ts, stamps)] - stamps))),
        "wrist": int(np.max(np.abs(wrist_stamps[wrist_idx] - stamps))),
    }
    table_depth = None
    if depth:
        if table_k is None or table_pose is None or not depth_frames:
            raise EpisodeLoadError(f"{bag}: table depth, camera info or camera pose missing")
        d_ts = np.array(sorted(depth_frames), np.int64)
        table_depth = np.stack([depth_frames[int(d_ts[i])] for i in nearest(d_ts, stamps)])
    table_img = wrist_img = None
    if images:
        table_img = np.stack(cam_frames[table_t])
        wrist_img = np.stack(cam_frames[wrist_t])[wrist_idx]
    return Trajectory(
        bag=bag, summary=summary, stamps_ns=stamps, joint_pos=q, ee_pos=ee[:, :3],
        ee_quat=ee[:, 3:], gripper_width=q[:, 7] + q[:, 8], cameras=cams,
        stages=frame_stages(stamps, summary.segments) if summary.segments else None,
        target_pos=target, table=table_img, wrist=wrist_img,
        command_q=_commanded_joints(trajs, stamps, q[:, :7]) if trajs else None,
        command_width=_commanded_width(grip, stamps) if grip else None,
        table_depth=table_depth, table_k=table_k, table_pose=table_pose,
        info={"max_skew_ns": skew},
    )


def _joint_trajectory(msg: Any) -> JointTrajectory:
    names = list(msg.joint_names)
    missing = [j for j in c.ARM_JOINTS if j not in names]
    if missing or not msg.points:
        raise TrajectoryError("trajectory lacks arm joints or points")
    idx = [names.index(j) for j in c.ARM_JOINTS]
    times = np.array([int(p.time_from_start.sec) + int(p.time_from_start.nanosec) / 1e9
                      for p in msg.points])
    pos = np.array([np.asarray(p.positions, np.float64)[idx] for p in msg.points])
    return JointTrajectory(c.ARM_JOINTS, times, pos)


def _commanded_joints(trajs: list[tuple[int, JointTrajectory]], stamps: NDArray[np.int64],
                      measured: F64) -> F64:
    """The commanded arm joints at each frame: the latest trajectory's reference; the measured
    joints before the first command."""
    out = measured.copy()
    trajs = sorted(trajs, key=lambda x: x[0])
    starts = np.array([s for s, _ in trajs], np.int64)
    which = np.searchsorted(starts, stamps, side="right") - 1
    for i, k in enumerate(which):
        if k >= 0:
            start, traj = trajs[k]
            out[i] = traj.sample((int(stamps[i]) - start) / 1e9)[0]
    return out


def _commanded_width(grip: list[tuple[int, float]], stamps: NDArray[np.int64]) -> F64:
    """Last gripper command at or before each frame (open before the first one)."""
    ts = np.array([t for t, _ in grip], np.int64)
    vals = np.array([v for _, v in grip], np.float64)
    k = np.searchsorted(ts, stamps, side="right") - 1
    return np.where(k >= 0, vals[np.clip(k, 0, None)], c.GRIPPER_OPEN_WIDTH)
