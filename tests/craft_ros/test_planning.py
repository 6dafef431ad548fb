"""Planning: RRTConnect around obstacles, Cartesian lines, toppra and ruckig retiming, failure
reasons."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from craft_ros import kinematics as kin
from craft_ros.collision import (
    Box,
    CollisionChecker,
    PlanningScene,
    fingers_may_touch,
)
from craft_ros.errors import CraftError
from craft_ros.geometry import Pose, quat_from_euler
from craft_ros.planning import (
    SAMPLE_HZ,
    Limits,
    PlanInfo,
    PlannerOptions,
    PlanningError,
    PlanningFailure,
    Timing,
    TimingInfo,
    cartesian_deviation,
    interpolate_path,
    plan_cartesian,
    plan_joint_path,
    plan_to_pose,
    smooth_time_parameterize,
    solve_goal,
    time_parameterize,
)
from craft_ros.scene import HOME_Q
from craft_ros.trajectory import JointTrajectory
from msgs_py.contract import ARM_JOINTS

DOWN = quat_from_euler(math.pi, 0.0, 0.0)
HOME = np.array(HOME_Q)
FINE = math.radians(0.25)
WALL_SCENE = PlanningScene((Box.on_table("wall", (0.4, 0.04, 0.35), 0.45, 0.0),
                            Box.on_table("mug", (0.08, 0.08, 0.1), 0.6, 0.3)))


@pytest.fixture(scope="module")
def wall() -> tuple[CollisionChecker, np.ndarray, np.ndarray]:
    """A wall between a start left of it and a goal right of it."""
    checker = CollisionChecker(WALL_SCENE, margin=0.01)
    rng = np.random.default_rng(0)
    start = solve_goal(Pose((0.45, 0.25, 0.15), DOWN), HOME, checker, rng)
    goal = solve_goal(Pose((0.45, -0.25, 0.15), DOWN), HOME, checker, rng)
    assert not checker.motion_valid(start, goal, FINE)  # the straight motion is blocked
    return checker, start, goal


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


def test_trajectory_respects_limits_and_rests_at_the_ends(wall):
    checker, start, goal = wall
    path = plan_joint_path(start, goal, checker, np.random.default_rng(1))
    traj = time_parameterize(path)
    assert traj.joint_names == ARM_JOINTS
    np.testing.assert_allclose(np.diff(traj.times), 1 / SAMPLE_HZ, atol=1e-12)
    assert traj.times[0] == 0.0
    np.testing.assert_array_equal(traj.positions[0], start)
    np.testing.assert_array_equal(traj.positions[-1], goal)
    assert traj.velocities is not None
    np.testing.assert_array_equal(traj.velocities[0], np.zeros(7))
    np.testing.assert_array_equal(traj.velocities[-1], np.zeros(7))
    assert_within_limits(traj, Limits())
    # The samples stay on the checked path.
    assert checker.valid(traj.positions).all()
    # Reported velocities agree with the motion.
    v, _ = finite_differences(traj)
    mid = 0.5 * (traj.velocities[1:] + traj.velocities[:-1])
    assert np.max(np.abs(mid - v)) < 0.05 * float(np.max(kin.V_MAX))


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


def test_cartesian_line_stays_on_the_line():
    scene = PlanningScene((Box.on_table("target", (0.06, 0.06, 0.06), 0.5, 0.1),))
    checker = CollisionChecker(scene, margin=0.01, allowed=fingers_may_touch("target"))
    rng = np.random.default_rng(3)
    above, grasp = (0.5, 0.1, 0.2), (0.5, 0.1, 0.045)
    pre = solve_goal(Pose(above, DOWN), HOME, checker, rng)
    path = plan_cartesian(pre, Pose(grasp, DOWN), checker, rng)
    traj = time_parameterize(path)
    assert cartesian_deviation(traj, above, grasp) < 0.005
    _, ang = kin.pose_error(traj.positions, Pose(above, DOWN))
    assert float(np.max(ang)) < math.radians(1.0)
    pos, _ = kin.pose_error(traj.positions[-1], Pose(grasp, DOWN))
    assert pos <= 1e-3
    assert_within_limits(traj, Limits())
    # Without the allowed contact the fingers touch the (wide) target at the grasp.
    strict = CollisionChecker(scene, margin=0.01)
    with pytest.raises(PlanningError, match="cartesian_collision") as info:
        plan_cartesian(pre, Pose(grasp, DOWN), strict, rng)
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


@pytest.mark.parametrize(("options", "message"), [
    ({"max_iterations": 0}, r"^max_iterations must be an integer >= 1, got 0$"),
    ({"max_iterations": 2.5}, r"^max_iterations must be an integer >= 1, got 2\.5$"),
    ({"max_iterations": True}, r"^max_iterations must be an integer >= 1, got True$"),
    ({"simplify_steps": -1}, r"^simplify_steps must be an integer >= 0, got -1$"),
    ({"timeout": 0.0}, r"^timeout must be > 0 s, got 0\.0$"),
    ({"timeout": float("nan")}, r"^timeout must be > 0 s, got nan$"),
    ({"resolution": -0.1}, r"^resolution must be > 0 rad, got -0\.1$"),
    ({"range": -1.0}, r"^range must be >= 0 rad, got -1\.0$"),
])
def test_planner_options_are_validated(options, message):
    with pytest.raises(ValueError, match=message):
        PlannerOptions(**options)


def test_scaled_limits_are_respected_and_slower():
    path = np.stack([HOME, HOME + 0.5, HOME + np.array([0.8, 0.2, 0.5, 0.3, 0.5, 0.5, 0.1])])
    full = time_parameterize(path)
    slow_limits = Limits().scaled(0.3, 0.2, 0.1)
    slow = time_parameterize(path, slow_limits)
    assert slow.duration > 2 * full.duration
    assert_within_limits(slow, slow_limits)
    assert_within_limits(full, Limits())
    # Straight pieces stay straight: every sample of the first piece lies on the segment.
    first = slow.positions[: int(np.argmax(np.all(slow.positions == HOME + 0.5, axis=1))) + 1]
    off = first - HOME
    np.testing.assert_allclose(off, off[:, :1] * np.ones((1, 7)), atol=1e-12)
    with pytest.raises(ValueError, match="scaling"):
        Limits().scaled(0.0)


def test_degenerate_paths():
    still = time_parameterize(np.stack([HOME, HOME]))
    assert still.duration == 0.0
    assert len(still.times) == 1
    with pytest.raises(PlanningError, match="invalid_request"):
        time_parameterize(np.zeros((3, 6)))


def interior_stops(traj: JointTrajectory) -> int:
    """Times the arm (nearly) comes to rest between the start and the end: runs of samples under
    5% of the peak joint-space speed that touch neither end."""
    speed = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1)
    slow = np.concatenate([[True], speed < 0.05 * speed.max(), [True]]).astype(np.int8)
    # every slow run but the one at the end is followed by a fast sample; one is the start's
    return int(np.sum(np.diff(slow) == -1)) - 1


def test_smooth_timing_is_one_profile_through_the_waypoints(wall):
    checker, start, goal = wall
    path = plan_joint_path(start, goal, checker, np.random.default_rng(1))
    assert len(path) >= 3
    limits = Limits().scaled(0.5, 0.5, 0.5)
    infos: list[TimingInfo] = []
    traj = smooth_time_parameterize(path, checker, limits, info=infos.append)
    assert infos == [TimingInfo(Timing.SPLINE, 0)]
    np.testing.assert_allclose(np.diff(traj.times), 1 / SAMPLE_HZ, atol=1e-12)
    np.testing.assert_array_equal(traj.positions[0], start)
    np.testing.assert_array_equal(traj.positions[-1], goal)
    assert traj.velocities is not None
    np.testing.assert_array_equal(traj.velocities[[0, -1]], np.zeros((2, 7)))
    assert_within_limits(traj, limits)
    assert checker.valid(interpolate_path(traj.positions, FINE)).all()
    # The piecewise timing rests at every corner; the spline nowhere but the ends, and the
    # motion takes no longer.
    piecewise = time_parameterize(path, limits)
    assert interior_stops(piecewise) >= len(path) - 2
    assert interior_stops(traj) == 0
    assert traj.duration <= piecewise.duration + 1 / SAMPLE_HZ
    # The spline passes through every waypoint.
    for q in path[1:-1]:
        assert float(np.min(np.max(np.abs(traj.positions - q), axis=1))) < 0.02
    # The same path gives the same trajectory.
    again = smooth_time_parameterize(path.copy(), checker, limits)
    np.testing.assert_array_equal(again.positions, traj.positions)
    np.testing.assert_array_equal(again.times, traj.times)


def test_smooth_timing_of_a_cartesian_line_stays_on_the_line():
    scene = PlanningScene((Box.on_table("target", (0.06, 0.06, 0.06), 0.5, 0.1),))
    checker = CollisionChecker(scene, margin=0.01, allowed=fingers_may_touch("target"))
    rng = np.random.default_rng(3)
    above, grasp = (0.5, 0.1, 0.2), (0.5, 0.1, 0.045)
    pre = solve_goal(Pose(above, DOWN), HOME, checker, rng)
    path = plan_cartesian(pre, Pose(grasp, DOWN), checker, rng)
    infos: list[TimingInfo] = []
    traj = smooth_time_parameterize(path, checker, info=infos.append)
    assert infos[0].timing is Timing.SPLINE
    assert cartesian_deviation(traj, above, grasp) < 0.002
    pos, _ = kin.pose_error(traj.positions[-1], Pose(grasp, DOWN))
    assert pos <= 1e-3
    assert_within_limits(traj, Limits())
    assert interior_stops(traj) == 0


# A joint-space corner whose natural spline swings 7 cm (at the TCP) outside the polyline,
# and a 2 cm cube there: the polyline is free, the unrefined spline is not.
CORNER = HOME + np.array([[0.0] * 7, [0.6, 0, 0, 0, 0, 0, 0], [0.6, 1.2, 0, 0, 0, 0, 0]])
BUMP = PlanningScene((Box("bump", (0.01, 0.01, 0.01), Pose((0.269, 0.375, 0.327))),),
                     table_height=None)


def test_a_spline_leaving_the_corridor_is_refined_or_falls_back():
    checker = CollisionChecker(BUMP, margin=0.0)
    assert checker.valid(interpolate_path(CORNER, FINE)).all()
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(CORNER, axis=0), axis=1))])
    spline = CubicSpline(chord, CORNER, bc_type="natural")(np.linspace(0.0, chord[-1], 400))
    assert not checker.valid(spline).all()
    infos: list[TimingInfo] = []
    traj = smooth_time_parameterize(CORNER, checker, info=infos.append)
    assert infos[0].timing is Timing.SPLINE
    assert infos[0].refinements >= 1
    assert checker.valid(interpolate_path(traj.positions, FINE)).all()
    assert interior_stops(traj) == 0
    # Without refinement it falls back to the rest-to-rest timing on the polyline.
    infos.clear()
    fallback = smooth_time_parameterize(CORNER, checker, max_refinements=0, info=infos.append)
    assert infos[0].timing is Timing.PIECEWISE
    assert "leaves the free corridor" in infos[0].reason
    np.testing.assert_array_equal(fallback.positions, time_parameterize(CORNER).positions)


def test_smooth_timing_of_degenerate_paths():
    checker = CollisionChecker(PlanningScene())
    infos: list[TimingInfo] = []
    still = smooth_time_parameterize(np.stack([HOME, HOME]), checker, info=infos.append)
    assert still.duration == 0.0
    assert infos[0] == TimingInfo(Timing.PIECEWISE, 0, "the path does not move")
    with pytest.raises(PlanningError, match="invalid_request"):
        smooth_time_parameterize(np.zeros((3, 6)), checker)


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
