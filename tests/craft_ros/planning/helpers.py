"""Scenes, poses and limit checks shared by the planning tests."""

from __future__ import annotations

import math

import numpy as np

from craft_ros.collision import Box, CollisionChecker, PlanningScene, fingers_may_touch
from craft_ros.geometry import Pose, quat_from_euler
from craft_ros.planning.cartesian import plan_cartesian
from craft_ros.planning.joint_space import solve_goal
from craft_ros.planning.options import Limits
from craft_ros.planning.timing import SAMPLE_HZ
from craft_ros.scene import HOME_Q
from craft_ros.trajectory import JointTrajectory

DOWN = quat_from_euler(math.pi, 0.0, 0.0)
HOME = np.array(HOME_Q)
FINE = math.radians(0.25)
WALL_SCENE = PlanningScene((Box.on_table("wall", (0.4, 0.04, 0.35), 0.45, 0.0),
                            Box.on_table("mug", (0.08, 0.08, 0.1), 0.6, 0.3)))
# A small box to grasp, and the TCP positions above it and at the grasp.
TARGET_SCENE = PlanningScene((Box.on_table("target", (0.06, 0.06, 0.06), 0.5, 0.1),))
ABOVE, GRASP = (0.5, 0.1, 0.2), (0.5, 0.1, 0.045)


def descent() -> tuple[CollisionChecker, np.random.Generator, np.ndarray, np.ndarray]:
    """The straight descent from ABOVE to GRASP: a checker letting the fingers touch the target,
    the generator the plans drew from, the joints above the target and the line's waypoints."""
    checker = CollisionChecker(TARGET_SCENE, margin=0.01, allowed=fingers_may_touch("target"))
    rng = np.random.default_rng(3)
    pre = solve_goal(Pose(ABOVE, DOWN), HOME, checker, rng)
    return checker, rng, pre, plan_cartesian(pre, Pose(GRASP, DOWN), checker, rng)


def finite_differences(traj: JointTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations of the samples, at rest before and after."""
    hz = SAMPLE_HZ
    v = np.diff(traj.positions, axis=0) * hz
    a = np.diff(np.vstack([np.zeros(7), v, np.zeros(7)]), axis=0) * hz
    return v, a


def assert_within_limits(traj: JointTrajectory, limits: Limits) -> None:
    v, a = finite_differences(traj)
    assert np.all(np.abs(v) <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(a) <= limits.acceleration * (1 + 1e-6))
