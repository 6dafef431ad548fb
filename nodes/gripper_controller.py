"""The sim's gripper as franka_gripper's gripper_action offers it: control_msgs GripperCommand,
command.position = half the fingertip opening (one finger's joint), stepped by the sim node.

A goal ends at the physics step the fingers reach the position (within goal_tolerance) or stop
short of it against an object (stalled: still for stall_s); both succeed, with reached_goal
and stalled saying which. Fingers still moving after timeout_s abort it, and a new goal
preempts the running one (aborted).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from control_msgs.action import GripperCommand
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node

from msgs_py import contract as c
from nodes.goals import Ending, GoalServer


@dataclass
class _Goal:
    handle: ServerGoalHandle
    position: float  # one finger's joint position (m)
    start_ns: int
    still_since_ns: int = -1


class GripperController:
    """GripperCommand for the two fingers; `update` after each physics step."""

    def __init__(self, node: Node, now_ns: Callable[[], int], command: Callable[[float], None],
                 finger: Callable[[], tuple[float, float]], goal_tolerance: float = 0.001,
                 stall_velocity: float = 0.001, stall_s: float = 0.1,
                 timeout_s: float = 2.0) -> None:
        self.command = command  # fingertip opening (m)
        self.finger = finger  # (position, velocity) of one finger joint
        self.goal_tolerance = goal_tolerance
        self.stall_velocity = stall_velocity
        self.stall_ns = round(stall_s * 1e9)
        self.timeout_ns = round(timeout_s * 1e9)
        self.now_ns = now_ns
        self.active: _Goal | None = None
        self.server = GoalServer(node, GripperCommand, c.GRIPPER_ACTION.name, self._on_accepted)

    def _on_accepted(self, handle: ServerGoalHandle) -> None:
        self.preempt()
        position = float(handle.request.command.position)
        if not math.isfinite(position):
            self._finish(handle, Ending.ABORT, False, False)  # the fingers keep their command
            return
        position = min(max(position, 0.0), c.GRIPPER_OPEN_WIDTH / 2)
        self.command(2 * position)
        self.active = _Goal(handle, position, self.now_ns())

    def preempt(self) -> None:
        """Abort the running goal, if any."""
        if self.active is not None:
            self._finish(self.active.handle, Ending.ABORT, False, False)
            self.active = None

    def _finish(self, handle: ServerGoalHandle, how: Ending, reached: bool,
                stalled: bool) -> None:
        position, _ = self.finger()
        self.server.finish(handle, how, GripperCommand.Result(
            position=position, effort=0.0, stalled=stalled, reached_goal=reached))

    def update(self, now_ns: int) -> bool:
        """After a physics step: whether the running goal ended at this step."""
        goal = self.active
        if goal is None:
            return False
        position, velocity = self.finger()
        reached = abs(position - goal.position) <= self.goal_tolerance
        if abs(velocity) < self.stall_velocity:
            goal.still_since_ns = now_ns if goal.still_since_ns < 0 else goal.still_since_ns
        else:
            goal.still_since_ns = -1
        stalled = not reached and goal.still_since_ns >= 0 \
            and now_ns - goal.still_since_ns >= self.stall_ns
        if goal.handle.is_cancel_requested:
            how = Ending.CANCEL
        elif reached or stalled:
            how = Ending.SUCCEED
        elif now_ns - goal.start_ns > self.timeout_ns:
            how = Ending.ABORT  # still moving: neither there nor stopped against something
        else:
            return False
        self.active = None
        self._finish(goal.handle, how, reached, stalled)
        return True

    def destroy(self) -> None:
        self.server.destroy()
