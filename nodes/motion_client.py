"""The planner as the task side sees it: move requests out, their outcomes back."""

from __future__ import annotations

from craft_ros.motion import MotionState, MotionStatus, RequestIds
from craft_ros.task import EpisodeFailedError, Move, Timings
from msgs_py import contract as c
from nodes.common import LoopNode
from nodes.request_channel import RequestChannel


class MotionClient:
    """Sends /craft/motion/request and waits for the planner's final status."""

    def __init__(self, node: LoopNode, ids: RequestIds, timeout_s: float = 180.0) -> None:
        self.channel = RequestChannel(node, ids, c.MOTION_REQUEST, c.MOTION_STATUS,
                                      MotionStatus, lambda s: s.request_id, timeout_s)

    def move(self, move: Move, timings: Timings) -> MotionStatus:
        """Ask the planner for a motion and wait for the outcome (planning time added to
        timings); EpisodeFailedError if it failed."""
        status = self.channel.ask(move.request, "motion",
                                  lambda s: s.state is not MotionState.ACCEPTED)
        timings.planning_s += status.planning_s
        if status.state is MotionState.FAILED:
            raise EpisodeFailedError(f"{move.kind.value} motion failed: {status.reason}")
        return status
