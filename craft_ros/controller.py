"""The rules of ros2_controllers' joint_trajectory_controller (Jazzy), as pure functions.

What a FollowJointTrajectory server must do to behave like the controller a real arm runs:
which goals it refuses and with which error code, how it starts a trajectory whose first
point lies in the future, and when a running goal succeeds or aborts (path and goal
tolerances, goal_time_tolerance). The sim's action server is a thin shell around this.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from craft_ros.errors import CraftError
from craft_ros.trajectory import JointTrajectory

FloatArray = NDArray[np.float64]
FLOAT_EPS = float(np.finfo(np.float32).eps)  # the controller's "non-zero final velocity"


class TrajectoryErrorCode(IntEnum):
    """control_msgs/action/FollowJointTrajectory Result.error_code."""

    SUCCESSFUL = 0
    INVALID_GOAL = -1
    INVALID_JOINTS = -2
    OLD_HEADER_TIMESTAMP = -3
    PATH_TOLERANCE_VIOLATED = -4
    GOAL_TOLERANCE_VIOLATED = -5


class GoalRejectedError(CraftError):
    """A goal the controller refuses; code is the error code that names why."""

    def __init__(self, code: TrajectoryErrorCode, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class JointTolerance:
    """Tolerances of one joint, as in control_msgs/JointTolerance: > 0 checked, 0 = the
    controller's default (not checked, but for a goal's stopped velocity), -1 = "erased"
    (not checked)."""

    position: float = 0.0
    velocity: float = 0.0

    def over(self, default: JointTolerance) -> JointTolerance:
        """This tolerance given in a goal over the controller's: a 0 keeps the default."""
        return JointTolerance(self.position or default.position,
                              self.velocity or default.velocity)

    def violated(self, position_error: float, velocity_error: float) -> bool:
        """Whether these errors lie outside the tolerance."""
        return ((self.position > 0 and abs(position_error) > self.position)
                or (self.velocity > 0 and abs(velocity_error) > self.velocity))


@dataclass(frozen=True)
class TrajectoryGoal:
    """A FollowJointTrajectory goal as plain values (times in s from start_ns; start_ns 0 =
    start now). Per-point velocity, acceleration and effort rows may be empty."""

    joint_names: tuple[str, ...]
    times: tuple[float, ...]
    positions: tuple[tuple[float, ...], ...]
    velocities: tuple[tuple[float, ...], ...] = ()
    accelerations: tuple[tuple[float, ...], ...] = ()
    efforts: tuple[tuple[float, ...], ...] = ()
    start_ns: int = 0
    path_tolerance: dict[str, JointTolerance] = field(default_factory=dict)
    goal_tolerance: dict[str, JointTolerance] = field(default_factory=dict)
    goal_time_tolerance_s: float = 0.0


def validate_goal(goal: TrajectoryGoal, joints: tuple[str, ...], now_ns: int,
                  allow_partial: bool = False) -> None:
    """Raise GoalRejectedError where joint_trajectory_controller's validate_trajectory_msg
    would refuse the goal."""
    names = goal.joint_names
    if not allow_partial and len(names) != len(joints):
        raise GoalRejectedError(TrajectoryErrorCode.INVALID_JOINTS,
                                f"goal names {len(names)} joints, the controller has "
                                f"{len(joints)}: {', '.join(joints)}")
    if not names:
        raise GoalRejectedError(TrajectoryErrorCode.INVALID_JOINTS, "empty joint names")
    if not goal.times:
        raise GoalRejectedError(TrajectoryErrorCode.INVALID_GOAL, "empty trajectory")
    unknown = [n for n in names if n not in joints]
    if unknown or len(set(names)) != len(names):
        what = f"unknown joints {', '.join(unknown)}" if unknown else "repeated joint names"
        raise GoalRejectedError(TrajectoryErrorCode.INVALID_JOINTS, what)
    last_velocities = goal.velocities[-1] if len(goal.velocities) == len(goal.times) else ()
    for name, v in zip(names, last_velocities, strict=False):
        if abs(v) > FLOAT_EPS:
            raise GoalRejectedError(TrajectoryErrorCode.INVALID_GOAL,
                                    f"velocity of the last point of {name} is not zero: {v}")
    if goal.start_ns != 0:
        end_ns = goal.start_ns + round(goal.times[-1] * 1e9)
        if end_ns < now_ns:
            raise GoalRejectedError(
                TrajectoryErrorCode.OLD_HEADER_TIMESTAMP,
                f"trajectory with start time {goal.start_ns / 1e9:.3f} s ends in the past "
                f"({end_ns / 1e9:.3f} s < now {now_ns / 1e9:.3f} s)")
    for i, t in enumerate(goal.times):
        if i > 0 and t <= goal.times[i - 1]:
            raise GoalRejectedError(
                TrajectoryErrorCode.INVALID_GOAL,
                f"time between points {i - 1} and {i} is not strictly increasing "
                f"({goal.times[i - 1]} s, {t} s)")
    for label, rows, empty_ok in (("positions", goal.positions, False),
                                  ("velocities", goal.velocities, True),
                                  ("accelerations", goal.accelerations, True)):
        for i in range(len(goal.times)):
            row = rows[i] if i < len(rows) else ()
            if not (empty_ok and not row) and len(row) != len(names):
                raise GoalRejectedError(
                    TrajectoryErrorCode.INVALID_GOAL,
                    f"{len(names)} joint names but {len(row)} {label} at point {i}")
    for label, rows in (("positions", goal.positions), ("velocities", goal.velocities),
                        ("accelerations", goal.accelerations)):
        if not all(math.isfinite(v) for row in rows for v in row):
            raise GoalRejectedError(TrajectoryErrorCode.INVALID_GOAL,
                                    f"{label} hold a value that is not finite")
    if any(goal.efforts):
        raise GoalRejectedError(TrajectoryErrorCode.INVALID_GOAL,
                                "effort fields need an effort command interface")


@dataclass(frozen=True)
class Outcome:
    """How a goal ended."""

    code: TrajectoryErrorCode
    message: str

    @property
    def succeeded(self) -> bool:
        return self.code is TrajectoryErrorCode.SUCCESSFUL


SUCCEEDED = Outcome(TrajectoryErrorCode.SUCCESSFUL, "Goal successfully reached!")
PREEMPTED = Outcome(TrajectoryErrorCode.INVALID_GOAL,
                    "Current goal preempted by new incoming action.")


class Execution:
    """A goal being executed: the desired state at any time, and when it ends.

    The trajectory is reordered into the controller's joints (joints a partial goal leaves
    out hold where they are) and, when its first point lies after its start, begins at the
    measured state, as the controller does.
    """

    def __init__(self, goal: TrajectoryGoal, joints: tuple[str, ...], start_ns: int,
                 q_now: FloatArray, stopped_velocity_tolerance: float = 0.01) -> None:
        n = len(goal.times)
        index = [goal.joint_names.index(j) if j in goal.joint_names else -1 for j in joints]
        pos = np.tile(np.asarray(q_now, float), (n, 1))
        vel = np.zeros((n, len(joints)))
        has_vel = len(goal.velocities) == n and all(goal.velocities)
        for k, i in enumerate(index):
            if i >= 0:
                pos[:, k] = [row[i] for row in goal.positions]
                if has_vel:
                    vel[:, k] = [row[i] for row in goal.velocities]
        times = np.asarray(goal.times, float)
        if times[0] > 0:
            times = np.concatenate([[0.0], times])
            pos = np.vstack([np.asarray(q_now, float), pos])
            vel = np.vstack([np.zeros(len(joints)), vel])
        self.trajectory = JointTrajectory(joints, times, pos, vel if has_vel else None)
        self.start_ns = start_ns
        self.end_ns = start_ns + round(float(times[-1]) * 1e9)
        self.joints = joints
        default = JointTolerance(0.0, stopped_velocity_tolerance)
        self.path = [goal.path_tolerance.get(j, JointTolerance()) for j in joints]
        self.goal = [goal.goal_tolerance.get(j, default).over(default) for j in joints]
        self.goal_time_ns = round(goal.goal_time_tolerance_s * 1e9)

    def desired(self, now_ns: int) -> tuple[FloatArray, FloatArray]:
        """Desired positions and velocities at now_ns (held at the start before it)."""
        q, dq = self.trajectory.sample(max(0.0, (now_ns - self.start_ns) / 1e9))
        return q, (dq if now_ns >= self.start_ns else np.zeros_like(dq))

    def check(self, now_ns: int, q: FloatArray, dq: FloatArray) -> Outcome | None:
        """The outcome at now_ns given the measured state, or None while the goal runs."""
        q_des, dq_des = self.desired(now_ns)
        e_q, e_dq = np.asarray(q) - q_des, np.asarray(dq) - dq_des
        if now_ns < self.end_ns:
            for j, tol, eq, edq in zip(self.joints, self.path, e_q, e_dq, strict=True):
                if tol.violated(float(eq), float(edq)):
                    return Outcome(TrajectoryErrorCode.PATH_TOLERANCE_VIOLATED,
                                   f"Aborted due to path tolerance violation ({j}: "
                                   f"{eq:+.4f} rad, {edq:+.4f} rad/s)")
            return None
        outside = [j for j, tol, eq, edq in zip(self.joints, self.goal, e_q, e_dq, strict=True)
                   if tol.violated(float(eq), float(edq))]
        if not outside:
            return SUCCEEDED
        late = now_ns - self.end_ns
        if self.goal_time_ns > 0 and late > self.goal_time_ns:
            return Outcome(TrajectoryErrorCode.GOAL_TOLERANCE_VIOLATED,
                           f"Aborted due to goal_time_tolerance exceeding by "
                           f"{(late - self.goal_time_ns) / 1e9:.6f} seconds "
                           f"({', '.join(outside)} outside the goal tolerance)")
        return None
