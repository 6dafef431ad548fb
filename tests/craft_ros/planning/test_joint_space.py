"""Joint-space planning: RRTConnect around obstacles, the work budgets and their determinism,
plans to a pose, and the failure reasons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from craft_ros import kinematics as kin
from craft_ros.collision import CollisionChecker, PlanningScene
from craft_ros.errors import CraftError
from craft_ros.geometry import Pose
from craft_ros.planning.joint_space import interpolate_path, plan_joint_path, plan_to_pose
from craft_ros.planning.options import PlanInfo, PlannerOptions, PlanningError, PlanningFailure
from craft_ros.planning.timing import time_parameterize
from tests.craft_ros.planning.helpers import DOWN, FINE, HOME


def test_plan_around_an_obstacle(wall):
    checker, start, goal = wall
    infos: list[PlanInfo] = []
    path = plan_joint_path(start, goal, checker, np.random.default_rng(1), info=infos.append)
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)
    assert len(path) >= 3
    assert checker.valid(interpolate_path(path, FINE)).all()
    assert infos[0].seed > 0
    assert 1 <= infos[0].iterations <= PlannerOptions().max_iterations
    assert infos[0].simplify_steps > 0
    assert not infos[0].simplify_hit_limit  # it converged within its budget


def test_same_seed_gives_the_same_trajectory(wall):
    checker, start, goal = wall
    a = plan_joint_path(start, goal, checker, np.random.default_rng(7))
    plan_joint_path(start, goal, checker, np.random.default_rng(8))  # unrelated plan in between
    b = plan_joint_path(start, goal, checker, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    ta, tb = time_parameterize(a), time_parameterize(b)
    np.testing.assert_array_equal(ta.times, tb.times)
    np.testing.assert_array_equal(ta.positions, tb.positions)


def test_free_straight_motion_needs_no_sampling():
    checker = CollisionChecker(PlanningScene())
    goal = HOME + np.array([0.3, 0.1, 0.0, -0.1, 0.0, 0.1, 0.0])
    path = plan_joint_path(HOME, goal, checker, np.random.default_rng(0))
    np.testing.assert_array_equal(path, np.stack([HOME, goal]))


def test_plan_to_pose_reaches_the_pose(wall):
    checker, start, _ = wall
    target = Pose((0.5, -0.2, 0.2), DOWN)
    path = plan_to_pose(start, target, checker, np.random.default_rng(2))
    pos, ang = kin.pose_error(path[-1], target)
    assert pos <= 1e-3
    assert ang <= math.radians(0.5)
    assert checker.valid(interpolate_path(path, FINE)).all()


def test_unreachable_pose_is_no_ik(wall):
    checker, start, _ = wall
    with pytest.raises(PlanningError, match="no_ik") as info:
        plan_to_pose(start, Pose((1.5, 0.0, 0.3), DOWN), checker, np.random.default_rng(6))
    assert info.value.reason is PlanningFailure.NO_IK
    assert isinstance(info.value, CraftError)


def test_pose_inside_an_obstacle_is_goal_in_collision(wall):
    checker, start, _ = wall
    with pytest.raises(PlanningError, match="goal_in_collision") as info:
        plan_to_pose(start, Pose((0.45, 0.0, 0.2), DOWN), checker, np.random.default_rng(7),
                     ik_options=kin.IKOptions(n_seeds=4, max_reseeds=4))
    assert info.value.reason is PlanningFailure.GOAL_IN_COLLISION


def test_colliding_goal_configuration(wall):
    checker, start, _ = wall
    # Fingertips in the middle of the mug (IK without the collision filter).
    bad = kin.solve_ik(Pose((0.6, 0.3, 0.05), DOWN), HOME, np.random.default_rng(8))
    with pytest.raises(PlanningError, match="goal_in_collision") as info:
        plan_joint_path(start, bad, checker, np.random.default_rng(8))
    assert info.value.reason is PlanningFailure.GOAL_IN_COLLISION
    assert "mug" in {c.obstacle for c in info.value.contacts}


def test_colliding_start_and_limits_are_reported(wall):
    checker, start, goal = wall
    with pytest.raises(PlanningError, match="start_in_collision") as info:
        plan_joint_path(goal, start, CollisionChecker(PlanningScene(table_height=0.3)),
                        np.random.default_rng(9))
    assert info.value.reason is PlanningFailure.START_IN_COLLISION
    out = goal.copy()
    out[3] = 0.2
    with pytest.raises(PlanningError, match="goal_out_of_limits") as info:
        plan_joint_path(start, out, checker, np.random.default_rng(9))
    assert info.value.reason is PlanningFailure.GOAL_OUT_OF_LIMITS
    with pytest.raises(PlanningError, match="invalid_request") as info:
        plan_joint_path(start, goal[:6], checker, np.random.default_rng(9))
    assert info.value.reason is PlanningFailure.INVALID_REQUEST


class IsolatedGoal(CollisionChecker):
    """Every configuration in a shell around the goal is invalid: no path can reach it."""

    def __init__(self, goal: np.ndarray) -> None:
        super().__init__(PlanningScene())
        self.goal = goal

    def valid(self, q):
        qa = np.atleast_2d(np.asarray(q, dtype=np.float64))
        d = np.max(np.abs(qa - self.goal), axis=1)
        return super().valid(qa) & ~((d > 0.05) & (d < 0.5))


ISOLATED = HOME + np.array([1.0, 0.3, 0.0, 0.3, 0.0, -0.3, 0.0])


def test_the_iteration_budget_ends_a_plan_that_cannot_succeed():
    checker = IsolatedGoal(ISOLATED)
    assert checker.is_valid(ISOLATED)
    counted = CountingChecker(checker)
    with pytest.raises(PlanningError, match=r"^iteration_limit: no path within 40 RRTConnect "
                                            r"iterations \(\d+\.\d\d s\)$") as info:
        plan_joint_path(HOME, ISOLATED, counted, np.random.default_rng(10),
                        PlannerOptions(max_iterations=40))
    assert info.value.reason is PlanningFailure.ITERATION_LIMIT
    # Work, not time: the same seed checks the same states again, and a larger budget does
    # proportionally more of it.
    first = counted.calls
    with pytest.raises(PlanningError, match="iteration_limit"):
        plan_joint_path(HOME, ISOLATED, counted, np.random.default_rng(10),
                        PlannerOptions(max_iterations=40))
    assert counted.calls == 2 * first
    with pytest.raises(PlanningError, match="no path within 80 RRTConnect iterations"):
        plan_joint_path(HOME, ISOLATED, counted, np.random.default_rng(10),
                        PlannerOptions(max_iterations=80))
    assert counted.calls - 2 * first > first  # the same 40 iterations, then 40 more


def test_the_wall_clock_cap_is_a_timeout_that_says_so():
    """A cap far below the time the budget needs ends RRTConnect first: TIMEOUT, naming the cap
    and the iterations done (how many depends on the machine, so only its form is checked)."""
    with pytest.raises(PlanningError, match=r"^timeout: the 0\.00 s safety cap ended RRTConnect "
                                            r"after \d+ iterations in \d+\.\d\d s \(budget "
                                            r"1000000\)") as info:
        plan_joint_path(HOME, ISOLATED, IsolatedGoal(ISOLATED), np.random.default_rng(10),
                        PlannerOptions(max_iterations=1_000_000, timeout=1e-9))
    assert info.value.reason is PlanningFailure.TIMEOUT


class CountingChecker(CollisionChecker):
    """Another checker, counting the configurations it is asked about."""

    def __init__(self, inner: CollisionChecker) -> None:
        super().__init__(PlanningScene())
        self.inner = inner
        self.calls = 0

    def valid(self, q):
        qa = np.atleast_2d(np.asarray(q, dtype=np.float64))
        self.calls += len(qa)
        return self.inner.valid(qa)


def test_same_seed_gives_a_bit_identical_path_and_the_same_counts(wall):
    """Budgets count work: two plans from the same seed do the same iterations and simplifier
    steps and end in the same bytes, with other plans (and their RNGs) in between."""
    checker, start, goal = wall
    runs = []
    for seed in (3, 4, 3):
        infos: list[PlanInfo] = []
        path = plan_joint_path(start, goal, checker, np.random.default_rng(seed),
                               info=infos.append)
        runs.append((path, infos[0]))
    (a, ia), (_, ib), (c, ic) = runs
    assert a.tobytes() == c.tobytes()
    assert (ia.seed, ia.iterations, ia.simplify_steps, ia.raw_waypoints, ia.waypoints) == \
        (ic.seed, ic.iterations, ic.simplify_steps, ic.raw_waypoints, ic.waypoints)
    assert ia.seed != ib.seed


def test_a_simplifier_budget_of_zero_keeps_the_raw_path(wall):
    checker, start, goal = wall
    infos: list[PlanInfo] = []
    raw = plan_joint_path(start, goal, checker, np.random.default_rng(1),
                          PlannerOptions(simplify_steps=0), info=infos.append)
    assert infos[0].simplify_steps == 0
    assert len(raw) == infos[0].raw_waypoints
    # A budget too small to converge ends the simplifier, deterministically, and says so.
    short: list[PlanInfo] = []
    cut = [plan_joint_path(start, goal, checker, np.random.default_rng(1),
                           PlannerOptions(simplify_steps=2), info=short.append)
           for _ in range(2)]
    assert short[0].simplify_hit_limit
    assert short[0].simplify_steps == 2
    assert cut[0].tobytes() == cut[1].tobytes()
