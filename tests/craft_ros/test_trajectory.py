"""JointTrajectory: validation and time sampling."""

from __future__ import annotations

import numpy as np
import pytest

from craft_ros.errors import CraftError
from craft_ros.trajectory import JointTrajectory, TrajectoryError

NAMES = ("j1", "j2")


def traj(times, positions, velocities=None) -> JointTrajectory:
    return JointTrajectory(
        NAMES,
        np.asarray(times, np.float64),
        np.asarray(positions, np.float64),
        None if velocities is None else np.asarray(velocities, np.float64),
    )


def simple() -> JointTrajectory:
    return traj([0.0, 1.0, 3.0], [[0.0, 10.0], [1.0, 8.0], [5.0, 8.0]])


def test_duration_is_last_time():
    t = simple()
    assert t.duration == 3.0
    assert isinstance(t.duration, float)


def test_sample_at_waypoints_returns_them():
    t = simple()
    for time, expected in zip(t.times, t.positions, strict=True):
        q, _dq = t.sample(float(time))
        np.testing.assert_array_equal(q, expected)


@pytest.mark.parametrize(("time", "q", "dq"), [
    (0.25, [0.25, 9.5], [1.0, -2.0]),
    (0.5, [0.5, 9.0], [1.0, -2.0]),
    (0.999, [0.999, 8.002], [1.0, -2.0]),
    (1.0, [1.0, 8.0], [2.0, 0.0]),  # a waypoint starts the next segment
    (2.0, [3.0, 8.0], [2.0, 0.0]),
    (2.5, [4.0, 8.0], [2.0, 0.0]),
])
def test_sample_interpolates_linearly_with_finite_difference_velocity(time, q, dq):
    got_q, got_dq = simple().sample(time)
    np.testing.assert_allclose(got_q, q, atol=1e-12)
    np.testing.assert_allclose(got_dq, dq, atol=1e-12)


def test_sample_matches_numpy_interp_on_random_trajectories():
    rng = np.random.default_rng(11)
    for _ in range(20):
        n = int(rng.integers(2, 12))
        times = np.cumsum(rng.uniform(0.05, 1.0, n)) - 0.05
        pos = rng.normal(size=(n, 2))
        t = traj(times, pos)
        for s in rng.uniform(times[0], times[-1], 25):
            q, _ = t.sample(float(s))
            expected = [np.interp(s, times, pos[:, j]) for j in range(2)]
            np.testing.assert_allclose(q, expected, atol=1e-12)


@pytest.mark.parametrize("time", [3.0, 3.0001, 10.0, 1e9])
def test_sample_holds_last_point_with_zero_velocity_after_the_end(time):
    vel = [[0.0, 0.0], [1.0, 1.0], [7.0, -7.0]]
    for t in (simple(), traj([0.0, 1.0, 3.0], simple().positions, vel)):
        q, dq = t.sample(time)
        np.testing.assert_array_equal(q, [5.0, 8.0])
        np.testing.assert_array_equal(dq, [0.0, 0.0])
        assert dq.shape == (2,)


def test_sample_before_first_point_holds_it():
    t = traj([0.5, 1.5], [[1.0, 2.0], [3.0, 4.0]])
    q, dq = t.sample(0.0)
    np.testing.assert_array_equal(q, [1.0, 2.0])
    np.testing.assert_array_equal(dq, [0.0, 0.0])


def test_sample_uses_given_velocities_interpolated():
    vel = [[0.0, 0.0], [4.0, -2.0], [0.0, 0.0]]
    t = traj([0.0, 1.0, 3.0], simple().positions, vel)
    q, dq = t.sample(0.25)
    np.testing.assert_allclose(q, [0.25, 9.5], atol=1e-12)  # positions still linear
    np.testing.assert_allclose(dq, [1.0, -0.5], atol=1e-12)
    _, dq = t.sample(2.0)
    np.testing.assert_allclose(dq, [2.0, -1.0], atol=1e-12)
    _, dq = t.sample(1.0)
    np.testing.assert_allclose(dq, [4.0, -2.0], atol=1e-12)


def test_single_point_trajectory_holds():
    t = traj([0.0], [[1.0, -1.0]])
    assert t.duration == 0.0
    for time in (0.0, 1.0):
        q, dq = t.sample(time)
        np.testing.assert_array_equal(q, [1.0, -1.0])
        np.testing.assert_array_equal(dq, [0.0, 0.0])


def test_sample_does_not_alias_internal_arrays():
    t = simple()
    q, _ = t.sample(10.0)
    q[:] = 99.0
    q0, _ = t.sample(-1.0)
    q0[:] = 99.0
    np.testing.assert_array_equal(t.positions[-1], [5.0, 8.0])
    np.testing.assert_array_equal(t.positions[0], [0.0, 10.0])


def test_trajectory_error_is_a_craft_value_error():
    assert issubclass(TrajectoryError, CraftError)
    assert issubclass(TrajectoryError, ValueError)


def test_empty_trajectory_is_rejected():
    with pytest.raises(TrajectoryError, match="no points"):
        traj(np.zeros(0), np.zeros((0, 2)))


@pytest.mark.parametrize("times", [
    [0.0, 1.0, 1.0],
    [0.0, 2.0, 1.0],
    [1.0, 0.5],
    [-0.1, 1.0],
])
def test_non_increasing_or_negative_times_are_rejected(times):
    with pytest.raises(TrajectoryError, match=">= 0 and strictly increasing"):
        traj(times, np.zeros((len(times), 2)))


@pytest.mark.parametrize("shape", [(3, 1), (3, 3), (2, 2), (4, 2), (3,)])
def test_position_shape_mismatch_is_rejected(shape):
    with pytest.raises(TrajectoryError, match=r"positions have shape .*expected \(3, 2\)"):
        traj([0.0, 1.0, 2.0], np.zeros(shape))


@pytest.mark.parametrize("shape", [(3, 1), (2, 2), (3, 3)])
def test_velocity_shape_mismatch_is_rejected(shape):
    with pytest.raises(TrajectoryError, match="velocities and positions differ in shape"):
        traj([0.0, 1.0, 2.0], np.zeros((3, 2)), np.zeros(shape))
