"""Action labels: end-effector deltas in the base frame plus a binary gripper, in chunks.

STATE (the default, the paper's better choice): next end-effector state minus the current one,
with the commanded gripper (the measured width only when a bag has no gripper commands).
TARGET: the commanded pose (forward kinematics of the recorded /arm/joint_trajectory reference
at the next frame) minus the current state, with the commanded gripper.
Each action is [dx, dy, dz, r1, r2, r3, gripper] where r is the rotation taking the current
orientation to the next, R_next R^T, as an axis-angle vector or roll-pitch-yaw (fixed axes,
R = Rz Ry Rx), and gripper is 1 (open) or 0 (closed). A chunk of length K at frame t holds the
actions of frames t..t+K-1; past the end it is padded with zero deltas and the last gripper
state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from craft_ros.errors import CraftError
from craft_ros.geometry import matrix_to_quat
from craft_ros.mixing.episodes import Trajectory
from craft_ros.mixing.segment import gripper_closed
from craft_ros.observation import gripper_open_command
from craft_ros.rotations import quat_conjugate, quat_multiply, quat_to_rotvec, quat_to_rpy
from msgs_py.contract import GRIPPER_OPEN_WIDTH

F64 = NDArray[np.float64]
ForwardKinematics = Callable[[F64], F64]  # (T, 7) joints -> (T, 4, 4) TCP poses

GRIPPER_OPEN = 1.0
GRIPPER_CLOSED = 0.0
ACTION_FIELDS: tuple[str, ...] = ("dx", "dy", "dz", "r1", "r2", "r3", "gripper")
ACTION_DIM = len(ACTION_FIELDS)


class ActionError(CraftError, ValueError):
    """Action labels cannot be computed as asked."""


class ActionMode(Enum):
    """What an action is relative to."""

    STATE = "state"  # next state minus current state
    TARGET = "target"  # commanded (control target) pose minus current state


class Rotation(Enum):
    """Representation of the rotation delta."""

    AXIS_ANGLE = "axis_angle"
    RPY = "rpy"


@dataclass(frozen=True)
class ActionConfig:
    """How action labels are made."""

    mode: ActionMode = ActionMode.STATE
    chunk: int = 4
    rotation: Rotation = Rotation.AXIS_ANGLE
    close_eps_m: float = 0.004  # width hysteresis of the measured gripper state

    def __post_init__(self) -> None:
        if not isinstance(self.mode, ActionMode) or not isinstance(self.rotation, Rotation):
            raise ActionError("mode and rotation must be ActionMode and Rotation members")
        if self.chunk < 1:
            raise ActionError(f"chunk length must be >= 1, got {self.chunk}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"mode": self.mode.value, "chunk": self.chunk, "rotation": self.rotation.value,
                "close_eps_m": self.close_eps_m}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ActionConfig:
        """Inverse of to_dict."""
        try:
            return ActionConfig(ActionMode(d["mode"]), int(d["chunk"]), Rotation(d["rotation"]),
                                float(d.get("close_eps_m", 0.004)))
        except (KeyError, ValueError, TypeError) as e:
            raise ActionError(f"bad action config {d!r}: {e}") from None


def rotation_delta(q_from: F64, q_to: F64) -> F64:
    """Unit quaternion of R_to R_from^T (base frame), w >= 0."""
    qf = q_from / np.linalg.norm(q_from, axis=-1, keepdims=True)
    qt = q_to / np.linalg.norm(q_to, axis=-1, keepdims=True)
    d = quat_multiply(qt, quat_conjugate(qf))
    return np.where(d[..., 3:4] < 0, -d, d)


def step_actions(pos: F64, quat: F64, next_pos: F64, next_quat: F64, gripper: F64,
                 rotation: Rotation = Rotation.AXIS_ANGLE) -> F64:
    """(n, 7) actions from current to next poses, with gripper labels (n,)."""
    d = rotation_delta(quat, next_quat)
    rot = quat_to_rotvec(d) if rotation is Rotation.AXIS_ANGLE else quat_to_rpy(d)
    return np.concatenate([next_pos - pos, rot, gripper[:, None]], axis=1)


def gripper_labels(width: F64, eps: float = 0.004) -> F64:
    """Measured gripper state per frame: GRIPPER_OPEN or GRIPPER_CLOSED (width hysteresis)."""
    return np.where(gripper_closed(width, eps), GRIPPER_CLOSED, GRIPPER_OPEN)


def command_labels(width_cmd: F64) -> F64:
    """Commanded gripper per frame: closed below half the open width."""
    return np.where(gripper_open_command(width_cmd, GRIPPER_OPEN_WIDTH), GRIPPER_OPEN,
                    GRIPPER_CLOSED)


def chunk_actions(actions: F64, last_gripper: float, chunk: int) -> NDArray[np.float32]:
    """(T, chunk, 7) chunks of per-frame actions (T-1, 7), padded after the end."""
    n = len(actions) + 1
    pad = np.zeros((chunk, ACTION_DIM))
    pad[:, -1] = last_gripper
    ext = np.concatenate([actions, pad], axis=0)  # (T-1+chunk, 7)
    idx = np.arange(n)[:, None] + np.arange(chunk)[None, :]
    return ext[idx].astype(np.float32)


def default_fk() -> ForwardKinematics:
    """The Panda's forward kinematics to the TCP (craft_ros.kinematics, imported on use)."""
    from craft_ros.kinematics import fk

    return fk


def action_labels(traj: Trajectory, config: ActionConfig | None = None,
                  fk: ForwardKinematics | None = None) -> NDArray[np.float32]:
    """(T, chunk, 7) float32 action chunks of a trajectory."""
    config = config or ActionConfig()
    n = traj.n_frames
    if n == 0:
        return np.zeros((0, config.chunk, ACTION_DIM), np.float32)
    measured = gripper_labels(traj.gripper_width, config.close_eps_m)
    # The gripper label is what was commanded (a policy commands it too); the measured width
    # lags the command and relaxes while holding, so it only stands in when no command exists.
    grip = (command_labels(traj.command_width) if traj.command_width is not None
            else measured)
    if config.mode is ActionMode.STATE:
        per = step_actions(traj.ee_pos[:-1], traj.ee_quat[:-1], traj.ee_pos[1:],
                           traj.ee_quat[1:], grip[1:], config.rotation)
        return chunk_actions(per, float(grip[-1]), config.chunk)
    if traj.command_q is None:
        raise ActionError(f"{traj.bag}: target-pose labels need /arm/joint_trajectory "
                          "commands, and the bag has none")
    mats = (fk or default_fk())(traj.command_q)
    cmd_pos = mats[:, :3, 3]
    cmd_quat = np.array([matrix_to_quat(m[:3, :3]) for m in mats], np.float64).reshape(n, 4)
    per = step_actions(traj.ee_pos[:-1], traj.ee_quat[:-1], cmd_pos[1:], cmd_quat[1:],
                       grip[1:], config.rotation)
    return chunk_actions(per, float(grip[-1]), config.chunk)
