"""Time parameterisation: ruckig's rest-to-rest pieces and toppra's one profile along a spline,
within the limits, at rest at the ends."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from craft_ros import kinematics as kin
from craft_ros.collision import Box, CollisionChecker, PlanningScene
from craft_ros.geometry import Pose
from craft_ros.planning.cartesian import cartesian_deviation
from craft_ros.planning.joint_space import interpolate_path, plan_joint_path
from craft_ros.planning.options import Limits, PlanningError
from craft_ros.planning.timing import (
    SAMPLE_HZ,
    Timing,
    TimingInfo,
    smooth_time_parameterize,
    time_parameterize,
)
from craft_ros.trajectory import JointTrajectory
from msgs_py.contract import ARM_JOINTS
from tests.craft_ros.planning.helpers import (
    ABOVE,
    DOWN,
    FINE,
    GRASP,
    HOME,
    assert_within_limits,
    descent,
    finite_differences,
)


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
    checker, _, _, path = descent()
    infos: list[TimingInfo] = []
    traj = smooth_time_parameterize(path, checker, info=infos.append)
    assert infos[0].timing is Timing.SPLINE
    assert cartesian_deviation(traj, ABOVE, GRASP) < 0.002
    pos, _ = kin.pose_error(traj.positions[-1], Pose(GRASP, DOWN))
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
