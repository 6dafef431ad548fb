"""Action labels: state and target-pose subtraction, rotations, chunks, gripper."""

from __future__ import annotations

import math

import numpy as np
import pytest

from craft_ros.geometry import Pose, quat_from_euler
from craft_ros.mixing.actions import (
    ACTION_DIM,
    GRIPPER_CLOSED,
    GRIPPER_OPEN,
    ActionConfig,
    ActionError,
    ActionMode,
    Rotation,
    action_labels,
    chunk_actions,
    quat_to_rotvec,
    quat_to_rpy,
    rotation_delta,
)
from tests.craft_ros.mixing.synthetic import trajectory


def yaw_ramp(n: int, step: float) -> tuple[np.ndarray, np.ndarray]:
    pos = np.cumsum(np.tile([0.01, -0.02, 0.005], (n, 1)), axis=0)
    quat = np.array([quat_from_euler(math.pi, 0.0, k * step) for k in range(n)])
    return pos, quat


def test_state_subtraction_is_next_minus_current_in_the_base_frame():
    pos, quat = yaw_ramp(6, 0.1)
    width = np.full(6, 0.08)
    acts = action_labels(trajectory(pos, quat, width), ActionConfig(chunk=1))
    assert acts.shape == (6, 1, ACTION_DIM)
    assert acts.dtype == np.float32
    np.testing.assert_allclose(acts[:5, 0, :3], np.diff(pos, axis=0), atol=1e-7)
    # R_next R^T = Rz(yaw + 0.1) Rx(pi) (Rz(yaw) Rx(pi))^T = Rz(0.1): about the base z axis.
    np.testing.assert_allclose(acts[:5, 0, 3:6], np.tile([0, 0, 0.1], (5, 1)), atol=1e-6)
    np.testing.assert_array_equal(acts[:, 0, 6], GRIPPER_OPEN)
    np.testing.assert_array_equal(acts[5, 0, :6], 0.0)  # the last frame has no next state


def test_rotation_delta_matches_pose_composition():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(20, 4))
    b = rng.normal(size=(20, 4))
    d = rotation_delta(a, b)
    for qa, qb, qd in zip(a, b, d, strict=True):
        pa = Pose(orientation=tuple(qa / np.linalg.norm(qa)))
        pb = Pose(orientation=tuple(qb / np.linalg.norm(qb)))
        want = (pb * pa.inverse()).matrix()[:3, :3]
        got = Pose(orientation=tuple(qd)).matrix()[:3, :3]
        np.testing.assert_allclose(got, want, atol=1e-9)
    assert np.all(d[:, 3] >= 0)


def test_rotvec_and_rpy_of_known_rotations():
    q = np.array([quat_from_euler(0.3, 0, 0), quat_from_euler(0, 0, -0.7),
                  quat_from_euler(0.1, 0.2, 0.3), [0, 0, 0, 1.0]])
    np.testing.assert_allclose(quat_to_rotvec(q[:2]), [[0.3, 0, 0], [0, 0, -0.7]], atol=1e-12)
    np.testing.assert_allclose(quat_to_rotvec(q[3:]), [[0, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(quat_to_rpy(q[2:3]), [[0.1, 0.2, 0.3]], atol=1e-12)
    pos, quat = yaw_ramp(4, 0.05)
    acts = action_labels(trajectory(pos, quat, np.full(4, 0.08)),
                         ActionConfig(chunk=1, rotation=Rotation.RPY))
    np.testing.assert_allclose(acts[:3, 0, 3:6], np.tile([0, 0, 0.05], (3, 1)), atol=1e-6)


def test_chunks_hold_future_actions_and_pad_with_zero_deltas_and_last_gripper():
    per = np.arange(4 * ACTION_DIM, dtype=float).reshape(4, ACTION_DIM)  # actions of 5 frames
    chunks = chunk_actions(per, GRIPPER_CLOSED, 3)
    assert chunks.shape == (5, 3, ACTION_DIM)
    np.testing.assert_array_equal(chunks[0], per[:3])
    np.testing.assert_array_equal(chunks[2, :2], per[2:4])
    for t, k in ((2, 2), (3, 1), (3, 2), (4, 0), (4, 1), (4, 2)):
        np.testing.assert_array_equal(chunks[t, k, :6], 0.0)
        assert chunks[t, k, 6] == GRIPPER_CLOSED


def test_gripper_is_binary_from_the_measured_width():
    pos, quat = yaw_ramp(8, 0.0)
    width = np.array([0.08, 0.08, 0.07, 0.05, 0.045, 0.045, 0.06, 0.08])
    acts = action_labels(trajectory(pos, quat, width), ActionConfig(chunk=2))
    # action t carries the state of frame t+1: closed from frame 2 to 5, open again at 6.
    np.testing.assert_array_equal(acts[:, 0, 6], [1, 0, 0, 0, 0, 1, 1, 1])
    assert set(np.unique(acts[..., 6])) <= {GRIPPER_OPEN, GRIPPER_CLOSED}


def test_target_pose_subtraction_uses_the_commanded_pose():
    n = 5
    pos, quat = yaw_ramp(n, 0.0)
    cmd_q = np.zeros((n, 7))
    cmd_q[:, 0] = np.arange(n) * 0.1  # fake kinematics: x = q0, fixed orientation

    def fk(q: np.ndarray) -> np.ndarray:
        m = np.tile(Pose(orientation=quat_from_euler(math.pi, 0, 0)).matrix(), (len(q), 1, 1))
        m[:, 0, 3] = q[:, 0]
        return m

    width_cmd = np.array([0.08, 0.08, 0.0, 0.0, 0.0])
    traj = trajectory(pos, quat, np.full(n, 0.08), command_q=cmd_q, command_width=width_cmd)
    acts = action_labels(traj, ActionConfig(ActionMode.TARGET, chunk=1), fk=fk)
    np.testing.assert_allclose(acts[:4, 0, 0], cmd_q[1:, 0] - pos[:4, 0], atol=1e-6)
    np.testing.assert_allclose(acts[:4, 0, 1:3], -pos[:4, 1:3], atol=1e-6)
    np.testing.assert_allclose(acts[:4, 0, 3:6], 0.0, atol=1e-6)
    np.testing.assert_array_equal(acts[:, 0, 6], [1, 0, 0, 0, 0])  # the commanded gripper
    state = action_labels(traj, ActionConfig(ActionMode.STATE, chunk=1))
    assert not np.allclose(state, acts)


def test_target_mode_without_commands_is_an_error():
    pos, quat = yaw_ramp(3, 0.0)
    with pytest.raises(ActionError, match="no"):
        action_labels(trajectory(pos, quat, np.full(3, 0.08)),
                      ActionConfig(ActionMode.TARGET), fk=lambda q: q)


def test_config_validation_and_round_trip():
    with pytest.raises(ActionError):
        ActionConfig(chunk=0)
    with pytest.raises(ActionError):
        ActionConfig(mode="state")  # type: ignore[arg-type]
    cfg = ActionConfig(ActionMode.TARGET, 8, Rotation.RPY)
    assert ActionConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ActionError):
        ActionConfig.from_dict({"mode": "sideways", "chunk": 1, "rotation": "rpy"})
