"""Synthetic trajectories for the pure mixing tests."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from craft_ros.episode import BagStatus, EpisodeSummary, Segment
from craft_ros.geometry import quat_from_euler
from craft_ros.mixing.episodes import CameraSpec, Trajectory, frame_stages
from craft_ros.types import EpisodeKind, Split, Stage

PERIOD_NS = 33_333_333
DOWN = quat_from_euler(math.pi, 0.0, 0.0)  # TCP z axis pointing down (-z of the base)


def pick_arrays(n_far: int = 10, n_near: int = 8, n_grasp: int = 6, n_lift: int = 6,
                n_after: int = 6) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """A top-down pick: far travel, descent within 0.2 m, close, lift, transfer.

    Frame layout: [0, n_far) far away; [n_far, n_far+n_near) near and facing the target;
    then the gripper closes over n_grasp frames; the target rises 1..8 cm over n_lift frames;
    then n_after frames of transfer. Returns the arrays and the frame indices where the near
    run starts, the gripper closes and the target is first lifted >= 5 cm.
    """
    n = n_far + n_near + n_grasp + n_lift + n_after
    target0 = np.array([0.5, 0.0, 0.02])
    ee = np.zeros((n, 3))
    target = np.tile(target0, (n, 1))
    width = np.full(n, 0.08)
    i0, i1 = n_far, n_far + n_near
    i2, i3 = i1 + n_grasp, i1 + n_grasp + n_lift
    ee[:i0] = np.linspace([0.2, 0.3, 0.6], [0.45, 0.05, 0.35], i0)
    ee[i0:i1] = np.linspace([0.5, 0.0, 0.20], [0.5, 0.0, 0.03], n_near)
    ee[i1:i2] = [0.5, 0.0, 0.03]
    width[i1:i2] = np.linspace(0.06, 0.045, n_grasp)
    width[i2:] = 0.045
    lift = np.linspace(0.01, 0.08, n_lift)
    ee[i2:i3] = np.array([0.5, 0.0, 0.03]) + np.outer(lift, [0, 0, 1])
    target[i2:i3] = target0 + np.outer(lift, [0, 0, 1])
    ee[i3:] = np.linspace([0.5, 0.0, 0.11], [0.3, -0.4, 0.2], n_after)
    target[i3:] = ee[i3:] - [0.0, 0.0, 0.01]
    quat = np.tile(DOWN, (n, 1))
    lifted = i2 + int(np.flatnonzero(lift >= 0.05)[0])
    arrays = {"ee_pos": ee, "ee_quat": quat, "target_pos": target, "width": width}
    return arrays, {"near": i0, "close": i1, "lifted": lifted, "n": n}


def trajectory(ee_pos: np.ndarray, ee_quat: np.ndarray, width: np.ndarray,
               target_pos: np.ndarray | None = None, segments: tuple[Segment, ...] = (),
               kind: EpisodeKind = EpisodeKind.FULL, command_q: np.ndarray | None = None,
               command_width: np.ndarray | None = None) -> Trajectory:
    """A Trajectory from arrays (no images)."""
    n = len(ee_pos)
    stamps = np.arange(n, dtype=np.int64) * PERIOD_NS
    summary = EpisodeSummary("synthetic", kind, 0, Split.TRAIN, "red_cube", "pick up the red cube",
                             segments=segments, start_ns=0, end_ns=n * PERIOD_NS,
                             status=BagStatus.COMPLETE)
    q = np.zeros((n, 9))
    q[:, 7] = q[:, 8] = width / 2
    return Trajectory(
        bag=Path("/synthetic"), summary=summary, stamps_ns=stamps, joint_pos=q, ee_pos=ee_pos,
        ee_quat=ee_quat, gripper_width=width,
        cameras={"table": CameraSpec(8, 8, 30.0), "wrist": CameraSpec(8, 8, 30.0)},
        stages=frame_stages(stamps, segments) if segments else None, target_pos=target_pos,
        command_q=command_q, command_width=command_width)


def segments_at(frames: list[tuple[int, Stage]], n: int) -> tuple[Segment, ...]:
    """Segments starting at frame indices (stamps of the synthetic clock)."""
    out = []
    for k, (start, stage) in enumerate(frames):
        stop = frames[k + 1][0] if k + 1 < len(frames) else n
        out.append(Segment(start * PERIOD_NS, stop * PERIOD_NS, stage))
    return tuple(out)
