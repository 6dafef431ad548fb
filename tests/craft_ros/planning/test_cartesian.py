"""Cartesian lines: the TCP stays on the line, and the failure reasons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from craft_ros import kinematics as kin
from craft_ros.collision import CollisionChecker, PlanningScene
from craft_ros.geometry import Pose
from craft_ros.planning.cartesian import cartesian_deviation, plan_cartesian
from craft_ros.planning.options import Limits, PlanningError, PlanningFailure
from craft_ros.planning.timing import time_parameterize
from tests.craft_ros.planning.helpers import (
    ABOVE,
    DOWN,
    GRASP,
    HOME,
    TARGET_SCENE,
    assert_within_limits,
    descent,
)


def test_cartesian_line_stays_on_the_line():
    _, rng, pre, path = descent()
    traj = time_parameterize(path)
    assert cartesian_deviation(traj, ABOVE, GRASP) < 0.005
    _, ang = kin.pose_error(traj.positions, Pose(ABOVE, DOWN))
    assert float(np.max(ang)) < math.radians(1.0)
    pos, _ = kin.pose_error(traj.positions[-1], Pose(GRASP, DOWN))
    assert pos <= 1e-3
    assert_within_limits(traj, Limits())
    # Without the allowed contact the fingers touch the (wide) target at the grasp.
    strict = CollisionChecker(TARGET_SCENE, margin=0.01)
    with pytest.raises(PlanningError, match="cartesian_collision") as info:
        plan_cartesian(pre, Pose(GRASP, DOWN), strict, rng)
    assert info.value.reason is PlanningFailure.CARTESIAN_COLLISION
    assert {c.obstacle for c in info.value.contacts} == {"target"}


def test_cartesian_discontinuity_is_reported():
    checker = CollisionChecker(PlanningScene())
    rng = np.random.default_rng(4)
    with pytest.raises(PlanningError, match="cartesian_discontinuity") as info:
        plan_cartesian(HOME, Pose((0.42, 0.0, 0.3), DOWN), checker, rng, max_joint_step=1e-4)
    assert info.value.reason is PlanningFailure.CARTESIAN_DISCONTINUITY


def test_cartesian_unreachable_waypoint_is_no_ik():
    checker = CollisionChecker(PlanningScene())
    with pytest.raises(PlanningError, match="no_ik") as info:
        plan_cartesian(HOME, Pose((1.4, 0.0, 0.3), DOWN), checker, np.random.default_rng(5))
    assert info.value.reason is PlanningFailure.NO_IK


def test_cartesian_waypoint_missed_by_the_seeded_ik_is_retried_on_the_same_branch():
    checker = CollisionChecker(PlanningScene())
    target = Pose((0.45, 0.15, 0.25), DOWN)
    # One iteration per waypoint from the previous solution is too few at 5 cm steps.
    with pytest.raises(PlanningError, match="no_ik") as info:
        plan_cartesian(HOME, target, checker, np.random.default_rng(6), step=0.05,
                       ik_iterations=1, retry_seeds=0)
    assert info.value.reason is PlanningFailure.NO_IK
    path = plan_cartesian(HOME, target, checker, np.random.default_rng(6), step=0.05,
                          ik_iterations=1)
    pos, _ = kin.pose_error(path[-1], target)
    assert pos <= 1e-3
    assert float(np.max(np.abs(np.diff(path, axis=0)))) <= 0.15  # no branch flip
