"""The state observation of the state + detection policy: one builder for training and the node.

The policy sees what a real robot offers, never simulator ground truth: the hand (TCP) pose,
the last gripper command it gave, the target position estimated by the detector on the table
camera, and the instruction (tokenised elsewhere). `state_observation` turns these into the
vector the network reads, for one step (the policy node) or for a whole episode at once (the
training cache); `TargetTracker` decides which detection that vector holds at each step.

Layout (OBS_FIELDS): TCP position (3), the first two columns of its rotation matrix (6; a
continuous representation, unlike a quaternion's sign), last gripper command (1 = open,
0 = closed), target estimate (3), target minus TCP (3).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.rotations import quat_to_matrix

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

OBS_FIELDS: tuple[str, ...] = (
    "ee_x", "ee_y", "ee_z", "r_xx", "r_yx", "r_zx", "r_xy", "r_yy", "r_zy", "gripper_cmd",
    "target_x", "target_y", "target_z", "rel_x", "rel_y", "rel_z")
OBS_DIM = len(OBS_FIELDS)


def state_observation(ee_pos: ArrayLike, ee_quat: ArrayLike, gripper_open: ArrayLike,
                      target: ArrayLike) -> F32:
    """(..., OBS_DIM) observations of (..., 3) TCP positions, (..., 4) quaternions (x, y, z, w),
    (...) last gripper commands (1 open, 0 closed) and (..., 3) target estimates."""
    pos = np.asarray(ee_pos, np.float64)
    quat = np.asarray(ee_quat, np.float64)
    grip = np.asarray(gripper_open, np.float64)
    tgt = np.asarray(target, np.float64)
    mats = quat_to_matrix(quat)
    rot6 = np.concatenate([mats[..., :, 0], mats[..., :, 1]], axis=-1)
    out = np.concatenate([pos, rot6, grip[..., None], tgt, tgt - pos], axis=-1)
    return out.astype(np.float32)


@dataclass
class TargetTracker:
    """The target estimate the policy sees: the latest detection while the gripper is
    commanded open; held (not updated) while it is commanded closed, when the object is in
    the hand and the detector sees it badly or not at all. None until the first detection."""

    position: F64 | None = None
    detections: int = field(default=0)

    def update(self, detection: ArrayLike | None, gripper_open: bool) -> F64 | None:
        """Take one detector result (None: not found) at the current gripper command."""
        if detection is not None and gripper_open:
            self.position = np.asarray(detection, np.float64).reshape(3).copy()
            self.detections += 1
        return self.position

    def reset(self) -> None:
        """Forget the target (a new episode)."""
        self.position = None
        self.detections = 0


def gripper_open_command(width_cmd: ArrayLike, open_width: float) -> NDArray[np.bool_]:
    """Whether each commanded fingertip opening means open (above half the open width)."""
    return np.asarray(np.asarray(width_cmd, np.float64) >= open_width / 2, np.bool_)
