"""The sim's arm as ros2_control offers it: a FollowJointTrajectory server with
joint_trajectory_controller's rules (craft_ros.controller), stepped by the sim node.

Goals are validated on arrival; an accepted goal starts at its header stamp (0 = now), a new
goal preempts the running one, a cancel holds the arm where it is. The outcome is decided at
the physics step the sim reaches it, and only then is the goal ended (nodes.goals.GoalServer),
so waiting for a goal costs the sim nothing per step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from control_msgs.action import FollowJointTrajectory
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectoryPoint

from craft_ros.controller import (
    PREEMPTED,
    Execution,
    GoalRejectedError,
    JointTolerance,
    Outcome,
    TrajectoryErrorCode,
    TrajectoryGoal,
    validate_goal,
)
from msgs_py import contract as c
from msgs_py import messages as m
from nodes.goals import Ending, GoalServer

FloatArray = np.ndarray
CANCELED = Outcome(TrajectoryErrorCode.SUCCESSFUL, "Goal canceled")


def goal_from_msg(goal: FollowJointTrajectory.Goal) -> TrajectoryGoal:
    """Plain values of a FollowJointTrajectory goal."""
    traj = goal.trajectory
    points = traj.points

    def tolerances(rows: list[Any]) -> dict[str, JointTolerance]:
        return {t.name: JointTolerance(t.position, t.velocity) for t in rows}

    return TrajectoryGoal(
        joint_names=tuple(traj.joint_names),
        times=tuple(m.from_time(p.time_from_start) / 1e9 for p in points),
        positions=tuple(tuple(p.positions) for p in points),
        velocities=tuple(tuple(p.velocities) for p in points),
        accelerations=tuple(tuple(p.accelerations) for p in points),
        efforts=tuple(tuple(p.effort) for p in points),
        start_ns=m.from_time(traj.header.stamp),
        path_tolerance=tolerances(goal.path_tolerance),
        goal_tolerance=tolerances(goal.goal_tolerance),
        goal_time_tolerance_s=m.from_time(goal.goal_time_tolerance) / 1e9)


def _point(q: FloatArray, dq: FloatArray) -> JointTrajectoryPoint:
    return JointTrajectoryPoint(positions=[float(v) for v in q], velocities=[float(v) for v in dq])


class ArmController:
    """FollowJointTrajectory for the arm joints; the sim node asks it for the arm's targets
    before each physics step and reports the measured state after it."""

    def __init__(self, node: Node, now_ns: Callable[[], int],
                 measured: Callable[[], tuple[FloatArray, FloatArray]],
                 reject_invalid: bool = False, feedback_hz: int = 20) -> None:
        self.node = node
        self.joints = c.ARM_JOINTS
        self.now_ns = now_ns
        self.measured = measured
        self.reject_invalid = reject_invalid
        self.feedback_period_ns = 1_000_000_000 // feedback_hz
        self.active: tuple[ServerGoalHandle, Execution] | None = None
        self._last_feedback_ns = -1
        self.server = GoalServer(node, FollowJointTrajectory, c.FOLLOW_JOINT_TRAJECTORY.name,
                                 self._on_accepted, self._refusal)

    def _refusal(self, goal: FollowJointTrajectory.Goal) -> str | None:
        if self.reject_invalid:
            try:
                validate_goal(goal_from_msg(goal), self.joints, self.now_ns())
            except GoalRejectedError as e:
                return f"{e.code.name}: {e}"
        return None

    def _on_accepted(self, handle: ServerGoalHandle) -> None:
        goal, now = goal_from_msg(handle.request), self.now_ns()
        try:
            validate_goal(goal, self.joints, now)
        except GoalRejectedError as e:
            self.node.get_logger().error(f"aborted goal ({e.code.name}): {e}")
            self._finish(handle, Outcome(e.code, str(e)))
            return
        self.preempt()
        q, _ = self.measured()
        self.active = (handle, Execution(goal, self.joints, goal.start_ns or now, q))

    def preempt(self) -> None:
        """Abort the running goal, if any (a new goal or a topic trajectory replaces it)."""
        if self.active is not None:
            self._finish(self.active[0], PREEMPTED)
            self.active = None

    def _finish(self, handle: ServerGoalHandle, outcome: Outcome) -> None:
        ending = (Ending.CANCEL if outcome is CANCELED
                  else Ending.SUCCEED if outcome.succeeded else Ending.ABORT)
        self.server.finish(handle, ending, FollowJointTrajectory.Result(
            error_code=int(outcome.code), error_string=outcome.message))

    def targets(self, now_ns: int) -> tuple[FloatArray, FloatArray] | None:
        """The arm's position and velocity targets for the next step, while a goal runs."""
        if self.active is None:
            return None
        return self.active[1].desired(now_ns)

    def update(self, now_ns: int) -> Outcome | None:
        """After a physics step: the running goal's outcome if it ended at this step."""
        if self.active is None:
            return None
        handle, execution = self.active
        q, dq = self.measured()
        if handle.is_cancel_requested:
            outcome: Outcome | None = CANCELED
        else:
            outcome = execution.check(now_ns, q, dq)
        if outcome is None:
            if now_ns - self._last_feedback_ns >= self.feedback_period_ns:
                self._last_feedback_ns = now_ns
                self._feedback(handle, execution, now_ns, q, dq)
            return None
        self.active = None
        self._finish(handle, outcome)
        return outcome

    def _feedback(self, handle: ServerGoalHandle, execution: Execution, now_ns: int,
                  q: FloatArray, dq: FloatArray) -> None:
        q_des, dq_des = execution.desired(now_ns)
        handle.publish_feedback(FollowJointTrajectory.Feedback(
            header=m.header(now_ns, c.BASE_FRAME), joint_names=list(self.joints),
            desired=_point(q_des, dq_des), actual=_point(q, dq),
            error=_point(q_des - q, dq_des - dq)))

    def destroy(self) -> None:
        self.server.destroy()
