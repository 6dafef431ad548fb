"""The policy node's control math: chunks to gripper commands, IK waypoints and TCP targets."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from craft_ros.chunk_control import chunk_pose, ik_waypoints, state_command
from craft_ros.ensemble import PoseTarget, TemporalEnsembler
from craft_ros.geometry import Pose
from craft_ros.kinematics import IKOptions, fk_pose, pose_error
from craft_ros.scene import HOME_Q

IK = IKOptions(n_seeds=0, max_iterations=40)


def chunk(dx: float, n: int = 4, p_open: float = 1.0) -> np.ndarray:
    c = np.zeros((n, 7))
    c[:, 0] = dx * np.arange(1, n + 1)
    c[:, 6] = p_open
    return c


def test_the_next_ensembled_poses_become_waypoints_that_reach_them():
    q = np.array(HOME_Q)
    ee = fk_pose(q)
    cmd = state_command(TemporalEnsembler(), 0, ee, chunk(0.01), True, q, 2,
                        np.random.default_rng(0), IK)
    assert cmd.gripper_open is None
    assert len(cmd.waypoints) == 2
    for j, qj in enumerate(cmd.waypoints, 1):
        want = Pose(tuple(np.add(ee.position, (0.01 * j, 0, 0))), ee.orientation)
        assert np.linalg.norm(pose_error(qj, want)) < 1e-3


def test_a_gripper_change_is_commanded_alone_and_clears_the_ensemble():
    q = np.array(HOME_Q)
    ens = TemporalEnsembler()
    cmd = state_command(ens, 0, fk_pose(q), chunk(0.01, p_open=0.0), True, q, 2,
                        np.random.default_rng(0), IK)
    assert cmd.gripper_open is False
    assert cmd.waypoints == ()
    assert ens.target(1) is None
    # Within the hysteresis band nothing changes.
    cmd = state_command(ens, 1, fk_pose(q), chunk(0.01, p_open=0.47), True, q, 2,
                        np.random.default_rng(0), IK)
    assert cmd.gripper_open is None


def test_waypoints_stop_at_the_first_unreachable_target():
    q = np.array(HOME_Q)
    ee = fk_pose(q)
    near = PoseTarget(np.asarray(ee.position), np.asarray(ee.orientation), 1.0, 1)
    far = PoseTarget(np.array([3.0, 0, 0]), np.asarray(ee.orientation), 1.0, 1)
    out = ik_waypoints([near, far, near], q, np.random.default_rng(0), IK)
    assert len(out) == 1


def test_a_vision_chunk_composes_its_rotations_and_clamps_its_translation():
    ee = Pose((0.5, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0))
    c = np.zeros((3, 7))
    c[:, 0] = 0.02  # 0.06 m in three steps
    c[:2, 5] = 0.1  # two turns of 0.1 rad about z
    target = chunk_pose(ee, c, 2, max_step_m=0.03)
    np.testing.assert_allclose(target.position, (0.53, 0.0, 0.3), atol=1e-12)
    angle = Rotation.from_quat(target.orientation).magnitude()
    assert abs(angle - 0.2) < 1e-9
    assert chunk_pose(ee, c, 1, max_step_m=0.03).position[0] == 0.52
