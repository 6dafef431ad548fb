"""Still frames: table-camera frames in which nothing the policy commands moves.

A frame is still when the end-effector moves less than `eps_m` (default 0.5 mm) to the next
frame and the fingertip opening changes by less than `eps_m` too (the gripper's own actions
are motion, not stillness). The last frame has no next frame and is not counted. The still
runs at the two ends of an episode (before the arm first moves, after everything has stopped)
can be left out with `trim_ends`: they are recording artefacts (settling, the final wait), not
part of any motion, and training may trim them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.errors import CraftError
from craft_ros.mixing.episodes import STAGE_CODES, Trajectory, load_trajectory
from craft_ros.types import Stage

STILL_EPS_M = 5e-4


class StillnessError(CraftError, ValueError):
    """Inputs of a still-frame count are malformed."""


@dataclass(frozen=True)
class StillStats:
    """Still frames among the counted frames of one or more episodes."""

    frames: int
    still: int

    @property
    def fraction(self) -> float:
        """still / frames (0 when no frame was counted)."""
        return self.still / self.frames if self.frames else 0.0

    def __add__(self, other: StillStats) -> StillStats:
        return StillStats(self.frames + other.frames, self.still + other.still)


def still_frames(ee_pos: ArrayLike, gripper_width: ArrayLike | None = None,
                 eps_m: float = STILL_EPS_M) -> NDArray[np.bool_]:
    """(T,) True where neither the TCP nor the fingers move eps_m to the next frame; the last
    frame (no next one) is False."""
    p = np.asarray(ee_pos, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise StillnessError(f"ee_pos must be (T, 3), got shape {p.shape}")
    if eps_m <= 0:
        raise StillnessError(f"eps_m must be > 0, got {eps_m}")
    out = np.zeros(len(p), bool)
    if len(p) < 2:
        return out
    still = np.linalg.norm(np.diff(p, axis=0), axis=1) < eps_m
    if gripper_width is not None:
        w = np.asarray(gripper_width, dtype=np.float64).reshape(-1)
        if len(w) != len(p):
            raise StillnessError(f"gripper_width has {len(w)} frames, ee_pos {len(p)}")
        still &= np.abs(np.diff(w)) < eps_m
    out[:-1] = still
    return out


def moving_span(still: NDArray[np.bool_]) -> tuple[int, int]:
    """[first, end) from the first to the last frame that moves (the frame after it included:
    the move ends there); (0, 0) if nothing moves."""
    moving = np.flatnonzero(~still[:-1]) if len(still) > 1 else np.zeros(0, np.intp)
    if len(moving) == 0:
        return 0, 0
    return int(moving[0]), int(moving[-1]) + 2


def still_stats(ee_pos: ArrayLike, stages: ArrayLike, stage: Stage = Stage.SRP,
                gripper_width: ArrayLike | None = None, eps_m: float = STILL_EPS_M,
                trim_ends: bool = False) -> StillStats:
    """Still frames among the frames of `stage` (per-frame STAGE_CODES in `stages`), the last
    frame excluded; with trim_ends only frames inside moving_span count."""
    still = still_frames(ee_pos, gripper_width, eps_m)
    codes = np.asarray(stages).reshape(-1)
    if len(codes) != len(still):
        raise StillnessError(f"stages has {len(codes)} frames, ee_pos {len(still)}")
    counted = codes == STAGE_CODES[stage]
    counted[-1:] = False
    if trim_ends:
        a, b = moving_span(still)
        span = np.zeros(len(still), bool)
        span[a:max(a, b - 1)] = True  # the span's last frame has no motion to a next one
        counted &= span
    return StillStats(int(counted.sum()), int((still & counted).sum()))


def trajectory_still_stats(traj: Trajectory, stage: Stage = Stage.SRP,
                           eps_m: float = STILL_EPS_M, trim_ends: bool = False) -> StillStats:
    """still_stats of a loaded episode by its recorded stages; StillnessError without them."""
    if traj.stages is None:
        raise StillnessError(f"{traj.bag}: no recorded stage segments")
    return still_stats(traj.ee_pos, traj.stages, stage, traj.gripper_width, eps_m, trim_ends)


def bag_still_stats(bag: Path, stage: Stage = Stage.SRP, eps_m: float = STILL_EPS_M,
                    trim_ends: bool = False) -> StillStats:
    """trajectory_still_stats of an episode bag (images not decoded)."""
    return trajectory_still_stats(load_trajectory(Path(bag), images=False), stage, eps_m,
                                  trim_ends)


__all__ = [
    "STILL_EPS_M",
    "StillStats",
    "StillnessError",
    "bag_still_stats",
    "moving_span",
    "still_frames",
    "still_stats",
    "trajectory_still_stats",
]
