"""The wall scene's start and goal, solved once per test module."""

from __future__ import annotations

import numpy as np
import pytest

from craft_ros.collision import CollisionChecker
from craft_ros.geometry import Pose
from craft_ros.planning.joint_space import solve_goal
from tests.craft_ros.planning.helpers import DOWN, FINE, HOME, WALL_SCENE


@pytest.fixture(scope="module")
def wall() -> tuple[CollisionChecker, np.ndarray, np.ndarray]:
    """A wall between a start left of it and a goal right of it."""
    checker = CollisionChecker(WALL_SCENE, margin=0.01)
    rng = np.random.default_rng(0)
    start = solve_goal(Pose((0.45, 0.25, 0.15), DOWN), HOME, checker, rng)
    goal = solve_goal(Pose((0.45, -0.25, 0.15), DOWN), HOME, checker, rng)
    assert not checker.motion_valid(start, goal, FINE)  # the straight motion is blocked
    return checker, start, goal
