"""Panda kinematics: FK against PyBullet's panda.urdf, Jacobian, IK round trips and failures."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pybullet as pb
import pybullet_data
import pytest
from pybullet_utils.bullet_client import BulletClient

from craft_ros import kinematics as kin
from craft_ros.errors import CraftError
from craft_ros.geometry import Pose, quat_from_euler
from craft_ros.scene import HOME_Q

DOWN = quat_from_euler(math.pi, 0.0, 0.0)


@pytest.fixture(scope="module")
def panda() -> Iterator[tuple[BulletClient, int, dict[str, int]]]:
    client = BulletClient(connection_mode=pb.DIRECT)
    client.setAdditionalSearchPath(pybullet_data.getDataPath())
    robot = client.loadURDF("franka_panda/panda.urdf", (0, 0, 0), useFixedBase=True)
    links = {client.getJointInfo(robot, i)[12].decode(): i
             for i in range(client.getNumJoints(robot))}
    yield client, robot, links
    client.disconnect()


def angle_between(r1: np.ndarray, r2: np.ndarray) -> float:
    return float(np.linalg.norm(kin.rotation_error(r1, r2)))


def test_fk_matches_pybullet_link_frames(panda):
    client, robot, links = panda
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(kin.Q_MIN, kin.Q_MAX)
        for j in range(7):
            client.resetJointState(robot, j, q[j])
        frames = kin.fk_frames(q)
        for name in kin.LINK_NAMES[1:]:
            state = client.getLinkState(robot, links[name], computeForwardKinematics=1)
            pos = np.array(state[4])
            rot = np.array(client.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            mine = frames[kin.LINK_INDEX[name]]
            assert np.linalg.norm(mine[:3, 3] - pos) < 1e-4, name
            assert angle_between(mine[:3, :3], rot) < 1e-3, name


def test_fk_pose_is_the_tcp_and_batches_agree():
    rng = np.random.default_rng(1)
    qs = rng.uniform(kin.Q_MIN, kin.Q_MAX, size=(5, 7))
    batch = kin.fk(qs)
    for q, t in zip(qs, batch, strict=True):
        np.testing.assert_allclose(kin.fk(q), t, atol=1e-12)
        np.testing.assert_allclose(kin.fk_pose(q).matrix(), t, atol=1e-9)
    hand = kin.fk(qs, "panda_hand")
    # The TCP is 0.105 m along the hand's z axis.
    np.testing.assert_allclose(batch[:, :3, 3], hand[:, :3, 3] + 0.105 * hand[:, :3, 2],
                               atol=1e-12)


def test_fk_rejects_wrong_shape():
    with pytest.raises(ValueError, match="length 7"):
        kin.fk_frames(np.zeros(6))


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    q = rng.uniform(kin.Q_MIN, kin.Q_MAX)
    jac = kin.jacobian(q)
    t0 = kin.fk(q)
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        t1 = kin.fk(q + dq)
        np.testing.assert_allclose((t1[:3, 3] - t0[:3, 3]) / eps, jac[:3, i], atol=1e-5)
        np.testing.assert_allclose(kin.rotation_error(t1[:3, :3], t0[:3, :3]) / eps, jac[3:, i],
                                   atol=1e-5)


def test_rotation_error_handles_half_turns():
    r = np.diag([1.0, -1.0, -1.0])  # pi about x
    e = kin.rotation_error(r, np.eye(3))
    assert math.isclose(float(np.linalg.norm(e)), math.pi, rel_tol=1e-9)
    assert abs(abs(e[0]) - math.pi) < 1e-9


def test_limits_are_the_datasheet_values():
    np.testing.assert_allclose(kin.V_MAX, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(kin.A_MAX, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_allclose(kin.J_MAX, [7500, 3750, 5000, 6250, 7500, 10000, 10000])
    assert np.all(kin.Q_MIN < kin.Q_MAX)
    assert kin.within_limits(HOME_Q)
    assert not kin.within_limits(np.zeros(7))  # joint 4 must be negative


def test_ik_round_trip_on_poses_sampled_by_fk():
    rng = np.random.default_rng(3)
    for _ in range(30):
        q_true = rng.uniform(kin.Q_MIN, kin.Q_MAX)
        target = kin.fk(q_true)
        seed = np.clip(q_true + rng.normal(0.0, 0.3, 7), kin.Q_MIN, kin.Q_MAX)
        q = kin.solve_ik(target, seed, rng)
        pos, ang = kin.pose_error(q, target)
        assert pos <= 1e-3
        assert ang <= math.radians(0.5)
        assert kin.within_limits(q)


def test_ik_reaches_tabletop_poses_from_home():
    rng = np.random.default_rng(4)
    for x, y, z in [(0.5, 0.1, 0.1), (0.4, -0.2, 0.05), (0.65, 0.25, 0.2), (0.3, -0.45, 0.15)]:
        target = Pose((x, y, z), DOWN)
        q = kin.solve_ik(target, HOME_Q, rng)
        pos, ang = kin.pose_error(q, target)
        assert pos <= 1e-3
        assert ang <= math.radians(0.5)


def test_ik_returns_the_seed_when_it_already_solves():
    rng = np.random.default_rng(5)
    q = kin.solve_ik(kin.fk(HOME_Q), HOME_Q, rng)
    np.testing.assert_allclose(q, HOME_Q, atol=1e-6)


def test_ik_prefers_the_solution_nearest_the_seed():
    rng = np.random.default_rng(6)
    q_true = np.array(HOME_Q) + 0.1
    q = kin.solve_ik(kin.fk(q_true), q_true + 0.02, rng)
    assert np.max(np.abs(q - q_true)) < 0.1


def test_ik_is_deterministic_for_a_given_generator():
    target = Pose((0.45, 0.15, 0.12), DOWN)
    a = kin.solve_ik(target, HOME_Q, np.random.default_rng(7))
    b = kin.solve_ik(target, HOME_Q, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)


def test_ik_out_of_reach_fails_with_reason():
    with pytest.raises(kin.IKError, match="out_of_reach") as info:
        kin.solve_ik(Pose((1.5, 0.0, 0.3), DOWN), HOME_Q, np.random.default_rng(8))
    assert info.value.reason is kin.IKFailure.OUT_OF_REACH
    assert isinstance(info.value, CraftError)


def test_ik_unreachable_orientation_fails_to_converge():
    # Within the reach sphere, but pointing down from above the arm's top.
    with pytest.raises(kin.IKError, match="no_convergence") as info:
        kin.solve_ik(Pose((0.0, 0.0, 1.2), DOWN), HOME_Q, np.random.default_rng(9))
    assert info.value.reason is kin.IKFailure.NO_CONVERGENCE


def test_ik_filter_rejecting_everything_fails_with_reason():
    with pytest.raises(kin.IKError, match="rejected") as info:
        kin.solve_ik(Pose((0.5, 0.1, 0.1), DOWN), HOME_Q, np.random.default_rng(10),
                   accept=lambda q: False)
    assert info.value.reason is kin.IKFailure.REJECTED


def test_ik_filter_picks_an_accepted_solution():
    # Reject everything near the seed: the answer must come from a random restart.
    target = Pose((0.5, 0.0, 0.2), DOWN)
    home = np.array(HOME_Q)

    def far_from_home(q: np.ndarray) -> bool:
        return bool(np.linalg.norm(q - home) > 0.5)

    q = kin.solve_ik(target, home, np.random.default_rng(11), accept=far_from_home)
    assert far_from_home(q)
    pos, ang = kin.pose_error(q, target)
    assert pos <= 1e-3
    assert ang <= math.radians(0.5)
