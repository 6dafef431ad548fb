"""Training steps of the state + detection policy, from episode trajectories.

A policy step is one control tick (`stride` moving table-camera frames, 0.1 s at 30 Hz and
stride 3). Frames are first reduced to those that act: a frame is kept when the TCP moves at
least `still_m` (or turns `still_deg`) by the next frame, or when the gripper command changes
there; the still frames while the fingers close or open, at rest-to-rest corners and at the
ends of an episode say nothing a policy should learn (the policy node waits for the gripper
instead, as a real gripper action would). A gripper change always ends a step, so the label
"close" falls on the step where the hand has arrived.

Labels of step k form a chunk of `chunk` future steps j = 1..chunk: the TCP pose at step k + j
relative to step k (position difference in the base frame, rotation R_{k+j} R_k^T as an
axis-angle vector) and the gripper command at step k + j (1 open, 0 closed). Past the end the
last pose repeats and the mask is False, so padding is never learned. Observations come from
craft_ros.observation (the builder the policy node uses) with the target estimate the detector
finds in the table frame of each step, held by TargetTracker exactly as in the node.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from craft_ros.catalog import get_object
from craft_ros.errors import CraftError
from craft_ros.mixing.episodes import Trajectory
from craft_ros.observation import TargetTracker, gripper_open_command, state_observation
from craft_ros.perception import ColourGeometryDetector, Detection, TargetDetector
from craft_ros.rotations import quat_angle, quat_conjugate, quat_multiply, quat_to_rotvec
from craft_ros.types import EpisodeKind
from msgs_py.contract import GRIPPER_OPEN_WIDTH

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]


class StepError(CraftError, ValueError):
    """Policy steps cannot be built as asked."""


@dataclass(frozen=True)
class StepConfig:
    """How trajectories become policy steps."""

    stride: int = 3  # moving frames per step
    chunk: int = 16  # future steps per label
    still_m: float = 0.0005
    still_deg: float = 0.25
    # SRP-only episodes: leave out the steps with fewer of their chunk labels inside the
    # episode (its arrival at g_app, where a full-stage demo goes on down); 0 keeps them all.
    srp_tail_min: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.stride <= 30 or not 1 <= self.chunk <= 128:
            raise StepError(f"need stride in 1..30 and chunk in 1..128, got {self.stride} "
                            f"and {self.chunk}")
        if self.still_m < 0 or self.still_deg < 0:
            raise StepError("still thresholds must be >= 0")
        if not 0 <= self.srp_tail_min <= self.chunk:
            raise StepError(f"need srp_tail_min in 0..chunk ({self.chunk}), "
                            f"got {self.srp_tail_min}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> StepConfig:
        """Inverse of to_dict."""
        try:
            return StepConfig(int(d["stride"]), int(d["chunk"]), float(d["still_m"]),
                              float(d["still_deg"]), int(d.get("srp_tail_min", 0)))
        except (KeyError, TypeError, ValueError) as e:
            raise StepError(f"bad step config {d!r}: {e}") from None


@dataclass(frozen=True)
class EpisodeSteps:
    """The steps of one episode (n of them)."""

    frames: NDArray[np.int64]  # (n,) table-camera frame of each step
    obs: F32  # (n, OBS_DIM)
    actions: F32  # (n, chunk, 7)
    mask: NDArray[np.bool_]  # (n, chunk) False on padding past the end
    still_fraction: float  # of the episode's frames, dropped as still


def commanded_open(traj: Trajectory) -> NDArray[np.bool_]:
    """Gripper command per frame (True open); open throughout without recorded commands."""
    if traj.command_width is None:
        return np.ones(traj.n_frames, np.bool_)
    return gripper_open_command(traj.command_width, GRIPPER_OPEN_WIDTH)


def acting_frames(pos: F64, quat: F64, grip_open: NDArray[np.bool_],
                  config: StepConfig) -> NDArray[np.bool_]:
    """Frames that move the TCP (to the next frame) or change the gripper command."""
    n = len(pos)
    keep = np.zeros(n, np.bool_)
    if n < 2:
        return keep
    moved = np.linalg.norm(np.diff(pos, axis=0), axis=1) >= config.still_m
    turned = quat_angle(quat[:-1], quat[1:]) >= math.radians(config.still_deg)
    changed = grip_open[1:] != grip_open[:-1]
    keep[:-1] = moved | turned | changed
    return keep


def step_frames(keep: NDArray[np.bool_], grip_open: NDArray[np.bool_],
                stride: int) -> NDArray[np.int64]:
    """Frames that start a step: every stride-th acting frame, restarting the count after
    each gripper change (whose frame is always a step), plus the episode's last frame."""
    out: list[int] = []
    count = 0
    n = len(keep)
    for t in np.flatnonzero(keep):
        change = t + 1 < n and grip_open[t + 1] != grip_open[t]
        if count % stride == 0 or change:
            out.append(int(t))
            count = 0
        count += 1
        if change:
            count = 0
    if n and (not out or out[-1] != n - 1):
        out.append(n - 1)
    return np.asarray(out, np.int64)


def chunk_labels(pos: F64, quat: F64, grip_open: NDArray[np.bool_], steps: NDArray[np.int64],
                 chunk: int) -> tuple[F32, NDArray[np.bool_]]:
    """(n, chunk, 7) labels and (n, chunk) mask of the steps (see the module docstring)."""
    n = len(steps)
    j = np.arange(n)[:, None] + np.arange(1, chunk + 1)[None, :]
    mask = j < n
    fut = steps[np.minimum(j, n - 1)]  # (n, chunk) frame of each future step
    cur = steps[:, None].repeat(chunk, axis=1)
    dpos = pos[fut] - pos[cur]
    drot = quat_to_rotvec(quat_multiply(quat[fut], quat_conjugate(quat[cur])))
    grip = grip_open[fut].astype(np.float64)[..., None]
    return np.concatenate([dpos, drot, grip], axis=-1).astype(np.float32), mask


def outside_tail(mask: NDArray[np.bool_], kind: EpisodeKind, tail_min: int) -> NDArray[np.bool_]:
    """Steps to keep under StepConfig.srp_tail_min: all of them but in an SRP-only episode,
    where a step needs at least tail_min of its chunk labels inside the episode."""
    if kind is not EpisodeKind.SRP or tail_min <= 0:
        return np.ones(len(mask), np.bool_)
    return np.asarray(mask.sum(axis=1) >= tail_min, np.bool_)


def detect_targets(traj: Trajectory, frames: NDArray[np.int64],
                   detector: TargetDetector | None = None) -> list[F64 | None]:
    """Detector result (object centre estimate or None) in the table frame of each step."""
    if traj.table is None or traj.table_depth is None or traj.table_k is None \
            or traj.table_pose is None:
        raise StepError(f"{traj.bag}: load the trajectory with images and depth to detect")
    det = detector or ColourGeometryDetector()
    obj = get_object(traj.summary.target)
    out: list[F64 | None] = []
    for f in frames:
        r = det.detect(traj.table[f], traj.table_depth[f], traj.table_k, traj.table_pose, obj)
        out.append(np.asarray(r.position, np.float64) if isinstance(r, Detection) else None)
    return out


def episode_steps(traj: Trajectory, config: StepConfig,
                  detector: TargetDetector | None = None) -> EpisodeSteps:
    """Observations and chunk labels of an episode; steps before the detector first finds
    the target are dropped (the node waits for a detection too)."""
    grip = commanded_open(traj)
    keep = acting_frames(traj.ee_pos, traj.ee_quat, grip, config)
    steps = step_frames(keep, grip, config.stride)
    actions, mask = chunk_labels(traj.ee_pos, traj.ee_quat, grip, steps, config.chunk)
    # The observed command is the one in force at the step (before its own label).
    tracker = TargetTracker()
    targets = [tracker.update(d, bool(grip[f]))
               for f, d in zip(steps, detect_targets(traj, steps, detector), strict=True)]
    seen = np.array([t is not None for t in targets], np.bool_)
    if not seen.any():
        raise StepError(f"{traj.bag}: the detector never found {traj.summary.target}")
    seen &= outside_tail(mask, traj.summary.kind, config.srp_tail_min)
    tgt = np.array([t if t is not None else np.full(3, np.nan) for t in targets])
    obs = state_observation(traj.ee_pos[steps], traj.ee_quat[steps], grip[steps], tgt)
    still = 1.0 - float(keep[:-1].mean()) if len(keep) > 1 else 0.0
    return EpisodeSteps(steps[seen], obs[seen], actions[seen], mask[seen], still)
