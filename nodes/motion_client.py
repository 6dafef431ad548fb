"""The planner as the task side sees it: Move goals out, their results back."""

from __future__ import annotations

from craft_msgs.action import Move as MoveAction
from rclpy.action import ActionClient

from craft_ros.motion import MotionState, MotionStatus
from craft_ros.task import EpisodeFailedError, Move, Timings
from msgs_py import contract as c
from nodes.common import LoopNode
from nodes.goal_messages import motion_status, move_goal
from nodes.goals import goal_result, new_goal_id, send_goal


class MotionClient:
    """Sends Move goals to the planner and waits for their results; a goal it stops waiting
    for (a timeout) is canceled, so the planner does not go on with it."""

    def __init__(self, node: LoopNode, timeout_s: float = 180.0) -> None:
        self.node = node
        self.timeout_s = timeout_s
        self.client = ActionClient(node, MoveAction, c.MOVE.name)

    def wait_served(self, timeout_s: float) -> None:
        """Wait until the planner serves Move goals. Its other subscriptions (joint states)
        are matched in the same discovery, so it hears the sim before any hold."""
        self.node.spin_until(self.client.server_is_ready, timeout_s, f"a server of {c.MOVE.name}")

    def move(self, move: Move, timings: Timings) -> MotionStatus:
        """Ask the planner for a motion and wait for the outcome (planning time added to
        timings); EpisodeFailedError if it was rejected or did not succeed."""
        rid, uuid_msg = new_goal_id()
        handle = send_goal(self.node, self.client, move_goal(move.request(rid)), "the planner",
                           uuid_msg=uuid_msg)
        if handle is None:
            raise EpisodeFailedError(f"{move.kind.value} motion rejected by the planner "
                                     f"(its log says why)")
        status = motion_status(rid, *goal_result(self.node, handle, self.timeout_s,
                                                 f"motion {rid}"))
        timings.planning_s += status.planning_s
        if status.state is not MotionState.SUCCEEDED:
            raise EpisodeFailedError(f"{move.kind.value} motion {status.state.value}: "
                                     f"{status.reason}")
        return status
