"""Approach poses near a target: within 10 cm, facing it, reachable and collision-free."""

from __future__ import annotations

import numpy as np
import pytest

from craft_ros.approach import ApproachError, ApproachParams, facing, sample_approach
from craft_ros.collision import Box, CollisionChecker, PlanningScene
from craft_ros.geometry import Pose
from craft_ros.kinematics import fk_pose
from craft_ros.scene import HOME_Q

TARGET = np.array([0.5, 0.05, 0.025])


def checker() -> CollisionChecker:
    box = Box("target", (0.02, 0.02, 0.025), Pose(tuple(TARGET)))
    return CollisionChecker(PlanningScene((box,)), margin=0.01)


def test_facing_points_the_approach_axis_at_the_target():
    pose = facing(np.array([0.4, 0.0, 0.2]), TARGET, roll=0.3)
    z = pose.matrix()[:3, 2]
    to_target = (TARGET - np.array(pose.position)) / np.linalg.norm(TARGET - pose.position)
    np.testing.assert_allclose(z, to_target, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_samples_are_near_facing_reachable_and_free(seed):
    chk = checker()
    ap = sample_approach(TARGET, HOME_Q, chk, np.random.default_rng(seed))
    p = np.array(ap.pose.position)
    assert 0.05 <= np.linalg.norm(p - TARGET) <= 0.10 + 1e-9
    z = ap.pose.matrix()[:3, 2]
    assert np.dot(z, (TARGET - p) / np.linalg.norm(TARGET - p)) > 0.999
    assert chk.is_valid(np.array(ap.q))
    reached = fk_pose(np.array(ap.q))
    assert np.linalg.norm(np.array(reached.position) - p) < 1e-3


def test_same_seed_same_pose():
    a = sample_approach(TARGET, HOME_Q, checker(), np.random.default_rng(3))
    b = sample_approach(TARGET, HOME_Q, checker(), np.random.default_rng(3))
    assert a == b


def test_unreachable_target_raises_with_reason():
    far = np.array([2.0, 0.0, 0.05])
    with pytest.raises(ApproachError, match="no reachable, collision-free pose"):
        sample_approach(far, HOME_Q, checker(), np.random.default_rng(0),
                        ApproachParams(max_tries=5))
