"""joint_trajectory_controller's rules: which goals are refused with which code, how a goal is
laid out in the controller's joints, and when a running goal succeeds or aborts."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from craft_ros.controller import (
    PREEMPTED,
    SUCCEEDED,
    Execution,
    GoalRejectedError,
    JointTolerance,
    Outcome,
    TrajectoryErrorCode,
    TrajectoryGoal,
    validate_goal,
)

Code = TrajectoryErrorCode
JOINTS = ("j1", "j2", "j3")
S = 1_000_000_000  # ns
T0 = 10 * S  # start of every execution below


def goal(**kw: object) -> TrajectoryGoal:
    """From (0, 0, 0) at 0 s to (1, 2, 3) at 1 s, in the controller's joint order."""
    base = TrajectoryGoal(JOINTS, (0.0, 1.0), ((0.0, 0.0, 0.0), (1.0, 2.0, 3.0)))
    return replace(base, **kw)


def execution(g: TrajectoryGoal, q_now=(0.0, 0.0, 0.0), **kw: float) -> Execution:
    return Execution(g, JOINTS, T0, np.asarray(q_now, float), **kw)


def failed(out: Outcome | None, code: Code) -> str:
    """The message of an outcome that must have failed with code."""
    assert out is not None
    assert out.code is code
    assert not out.succeeded
    return out.message


def test_error_codes_are_follow_joint_trajectory_s():
    assert [int(c) for c in Code] == [0, -1, -2, -3, -4, -5]
    assert SUCCEEDED.succeeded
    assert SUCCEEDED.code is Code.SUCCESSFUL
    assert not PREEMPTED.succeeded
    assert PREEMPTED.code is Code.INVALID_GOAL
    assert not Outcome(Code.PATH_TOLERANCE_VIOLATED, "x").succeeded


@pytest.mark.parametrize(("g", "code", "match"), [
    (goal(joint_names=("j1", "j2", "x9")), Code.INVALID_JOINTS, "unknown joints x9"),
    (goal(joint_names=("j1", "j1", "j2")), Code.INVALID_JOINTS, "repeated joint names"),
    (goal(joint_names=("j1", "j2"), positions=((0, 0), (1, 2))), Code.INVALID_JOINTS,
     "goal names 2 joints, the controller has 3: j1, j2, j3"),
    (goal(times=(), positions=()), Code.INVALID_GOAL, "empty trajectory"),
    (goal(times=(0.0, 1.0, 1.0), positions=((0, 0, 0),) * 3), Code.INVALID_GOAL,
     r"points 1 and 2 is not strictly increasing \(1.0 s, 1.0 s\)"),
    (goal(times=(0.5, 2.0, 1.0), positions=((0, 0, 0),) * 3), Code.INVALID_GOAL,
     "points 1 and 2 is not strictly increasing"),
    (goal(velocities=((0, 0, 0), (0, 0.1, 0))), Code.INVALID_GOAL,
     "velocity of the last point of j2 is not zero: 0.1"),
    (goal(start_ns=1 * S), Code.OLD_HEADER_TIMESTAMP,
     r"start time 1.000 s ends in the past \(2.000 s < now 2.500 s\)"),
    (goal(positions=((0, 0, 0), (1, 2))), Code.INVALID_GOAL,
     "3 joint names but 2 positions at point 1"),
    (goal(positions=((0, 0, 0),)), Code.INVALID_GOAL, "3 joint names but 0 positions at point 1"),
    (goal(velocities=((0, 0), (0, 0, 0))), Code.INVALID_GOAL,
     "3 joint names but 2 velocities at point 0"),
    (goal(accelerations=((), (0, 0, 0, 0))), Code.INVALID_GOAL,
     "3 joint names but 4 accelerations at point 1"),
    (goal(efforts=((), (1, 1, 1))), Code.INVALID_GOAL, "effort fields need an effort command"),
])
def test_rejections_name_their_code(g, code, match):
    with pytest.raises(GoalRejectedError, match=match) as e:
        validate_goal(g, JOINTS, now_ns=int(2.5 * S))
    assert e.value.code is code


def test_partial_goals_only_when_allowed():
    partial = goal(joint_names=("j3", "j1"), positions=((0, 0), (1, 2)))
    with pytest.raises(GoalRejectedError, match="goal names 2 joints") as e:
        validate_goal(partial, JOINTS, 0)
    assert e.value.code is Code.INVALID_JOINTS
    validate_goal(partial, JOINTS, 0, allow_partial=True)
    with pytest.raises(GoalRejectedError, match="unknown joints x9"):
        validate_goal(replace(partial, joint_names=("j3", "x9")), JOINTS, 0, allow_partial=True)
    with pytest.raises(GoalRejectedError, match="empty joint names") as e:
        validate_goal(goal(joint_names=(), positions=((), ())), JOINTS, 0, allow_partial=True)
    assert e.value.code is Code.INVALID_JOINTS


def test_accepted_goals():
    now = 100 * S
    validate_goal(goal(), JOINTS, now)  # stamp 0 = start now: never too old
    validate_goal(goal(start_ns=99 * S), JOINTS, now)  # ends exactly now
    validate_goal(goal(velocities=((), ()), accelerations=((), ()), efforts=((), ())),
                  JOINTS, now)  # empty rows are "not given"
    validate_goal(goal(velocities=((0, 0, 0), (0, 1e-9, 0))), JOINTS, now)  # below float eps


def test_goal_in_another_joint_order_is_reordered():
    g = goal(joint_names=("j3", "j1", "j2"), positions=((3, 1, 2), (30, 10, 20)),
             velocities=((0.3, 0.1, 0.2), (0, 0, 0)))
    ex = execution(g)
    np.testing.assert_array_equal(ex.trajectory.positions, [[1, 2, 3], [10, 20, 30]])
    np.testing.assert_array_equal(ex.trajectory.velocities, [[0.1, 0.2, 0.3], [0, 0, 0]])
    q, _ = ex.desired(T0 + S)
    np.testing.assert_array_equal(q, [10, 20, 30])
    assert ex.end_ns == T0 + S


def test_partial_goal_holds_the_other_joints_at_q_now():
    g = goal(joint_names=("j2",), positions=((5,), (6,)))
    ex = execution(g, q_now=(1.0, 2.0, 3.0))
    np.testing.assert_array_equal(ex.trajectory.positions, [[1, 5, 3], [1, 6, 3]])
    q, dq = ex.desired(T0 + S // 2)
    np.testing.assert_allclose(q, [1, 5.5, 3])
    np.testing.assert_allclose(dq, [0, 1, 0])


def test_first_point_after_zero_starts_from_q_now():
    ex = execution(goal(times=(2.0,), positions=((2, 4, 6),)), q_now=(1.0, 1.0, 1.0))
    np.testing.assert_array_equal(ex.trajectory.times, [0, 2])
    np.testing.assert_array_equal(ex.trajectory.positions, [[1, 1, 1], [2, 4, 6]])
    assert ex.end_ns == T0 + 2 * S
    q, dq = ex.desired(T0 + S)
    np.testing.assert_allclose(q, [1.5, 2.5, 3.5])
    np.testing.assert_allclose(dq, [0.5, 1.5, 2.5])


def test_desired_holds_the_start_before_it():
    ex = execution(goal(times=(1.0, 2.0), positions=((1, 1, 1), (2, 2, 2))), q_now=(7, 8, 9))
    for now in (0, T0 - S, T0 - 1):
        q, dq = ex.desired(now)
        np.testing.assert_array_equal(q, [7, 8, 9])
        np.testing.assert_array_equal(dq, [0, 0, 0])
    q, dq = ex.desired(T0)  # at the start: on the way to the first point
    np.testing.assert_array_equal(q, [7, 8, 9])
    np.testing.assert_array_equal(dq, [-6, -7, -8])
    np.testing.assert_array_equal(ex.desired(T0 + 5 * S)[0], [2, 2, 2])  # held after the end


def test_path_tolerance_violation_aborts_before_the_end():
    g = goal(path_tolerance={"j2": JointTolerance(position=0.1, velocity=0.5)})
    ex = execution(g)
    mid, v = T0 + S // 2, np.array([1.0, 2.0, 3.0])  # desired: (0.5, 1, 1.5), v
    assert ex.check(mid, [0.5, 1.09, 1.5], v) is None
    assert ex.check(mid, [9.0, 1.0, -9.0], v) is None  # j1 and j3 are not checked
    assert "(j2: +0.2000 rad, +0.0000 rad/s)" in failed(
        ex.check(mid, [0.5, 1.2, 1.5], v), Code.PATH_TOLERANCE_VIOLATED)
    assert "(j2: +0.0000 rad, +0.6000 rad/s)" in failed(
        ex.check(mid, [0.5, 1.0, 1.5], [1.0, 2.6, 3.0]), Code.PATH_TOLERANCE_VIOLATED)
    # Before a future start the arm holds still: no velocity error against the first segment.
    later = Execution(g, JOINTS, T0 + S, np.zeros(3))
    assert later.check(T0, [0.0, 0.0, 0.0], np.zeros(3)) is None


def test_success_only_at_or_after_the_end_within_the_goal_tolerance():
    g = goal(goal_tolerance={j: JointTolerance(position=0.01) for j in JOINTS})
    ex, final, still = execution(g), np.array([1.0, 2.0, 3.0]), np.zeros(3)
    assert ex.check(ex.end_ns - 1, final, still) is None  # already there, but not yet ended
    assert ex.check(ex.end_ns, final + 0.009, still) is SUCCEEDED
    assert ex.check(ex.end_ns + S, final - 0.009, still) is SUCCEEDED


def test_outside_the_goal_tolerance_waits_then_aborts_after_goal_time_tolerance():
    g = goal(goal_tolerance={"j3": JointTolerance(position=0.01)}, goal_time_tolerance_s=0.5)
    ex, off, still = execution(g), np.array([1.0, 2.0, 3.05]), np.zeros(3)
    for late in (0, S // 4, S // 2):
        assert ex.check(ex.end_ns + late, off, still) is None
    assert "exceeding by 0.100000 seconds (j3 outside the goal tolerance)" in failed(
        ex.check(ex.end_ns + S // 2 + S // 10, off, still), Code.GOAL_TOLERANCE_VIOLATED)
    assert ex.check(ex.end_ns + S, [1.0, 2.0, 3.0], still) is SUCCEEDED
    # No goal_time_tolerance: the controller waits for the goal tolerance for ever.
    forever = execution(replace(g, goal_time_tolerance_s=0.0))
    assert forever.check(forever.end_ns + 1000 * S, off, still) is None


def test_stopped_velocity_tolerance_is_checked_at_the_goal_by_default():
    final = np.array([1.0, 2.0, 3.0])
    moving, slow = np.array([0.0, 0.02, 0.0]), np.array([0.0, 0.009, 0.0])
    ex = execution(goal(goal_time_tolerance_s=0.1))
    assert [t.velocity for t in ex.goal] == [0.01] * 3
    assert ex.check(ex.end_ns, final, slow) is SUCCEEDED
    assert ex.check(ex.end_ns, final, moving) is None
    assert "(j2 outside the goal tolerance)" in failed(
        ex.check(ex.end_ns + S, final, moving), Code.GOAL_TOLERANCE_VIOLATED)
    assert execution(goal(), stopped_velocity_tolerance=0.05).check(
        T0 + S, final, moving) is SUCCEEDED
    # A goal's tolerance of 0 keeps the default (control_msgs/JointTolerance), -1 erases it.
    given = execution(goal(goal_tolerance={"j2": JointTolerance(position=0.01)}))
    assert given.goal[1] == JointTolerance(0.01, 0.01)
    assert given.check(given.end_ns, final, moving) is None
    erased = execution(goal(goal_tolerance={"j2": JointTolerance(0.01, velocity=-1.0)}))
    assert erased.check(erased.end_ns, final, moving) is SUCCEEDED


def test_joint_tolerance_checks_only_positive_values():
    assert not JointTolerance().violated(1e6, 1e6)
    assert not JointTolerance(-1.0, -1.0).violated(1e6, 1e6)
    tol = JointTolerance(0.1, 0.2)
    assert not tol.violated(-0.1, 0.2)  # on the boundary
    assert tol.violated(-0.11, 0.0)
    assert tol.violated(0.0, -0.21)


def test_a_goal_with_a_value_that_is_not_finite_is_refused():
    for bad in (math.nan, math.inf):
        g = TrajectoryGoal(joint_names=("a",), times=(1.0,), positions=((bad,),))
        with pytest.raises(GoalRejectedError, match="positions hold a value that is not finite"):
            validate_goal(g, ("a",), 0)
    g = TrajectoryGoal(joint_names=("a",), times=(1.0,), positions=((0.0,),),
                       velocities=((math.nan,),))
    with pytest.raises(GoalRejectedError, match="velocities") as info:
        validate_goal(g, ("a",), 0)
    assert info.value.code is TrajectoryErrorCode.INVALID_GOAL
