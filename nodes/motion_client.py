"""The planner as the task side sees it: move requests out, their outcomes back."""

from __future__ import annotations

from craft_ros.motion import MotionState, MotionStatus, RequestIds
from craft_ros.task import EpisodeFailedError, Move, Timings
from msgs_py import contract as c
from nodes.common import LoopNode, message_subscription, publish_message, publisher


class MotionClient:
    """Sends /craft/motion/request and waits for the planner's final status."""

    def __init__(self, node: LoopNode, ids: RequestIds, timeout_s: float = 180.0) -> None:
        self.node = node
        self.ids = ids
        self.timeout_s = timeout_s
        self.status: dict[str, MotionStatus] = {}
        self._pub = publisher(node, c.MOTION_REQUEST)
        message_subscription(node, c.MOTION_STATUS, MotionStatus, self._on_status)

    def _on_status(self, status: MotionStatus) -> None:
        self.status[status.request_id] = status

    def move(self, move: Move, timings: Timings) -> MotionStatus:
        """Ask the planner for a motion and wait for the outcome (planning time added to
        timings); EpisodeFailedError if it failed."""
        rid = self.ids()
        publish_message(self._pub, move.request(rid))
        self.node.spin_until(lambda: rid in self.status and self.status[rid].state
                             is not MotionState.ACCEPTED, self.timeout_s, f"motion {rid}")
        status = self.status[rid]
        timings.planning_s += status.planning_s
        if status.state is MotionState.FAILED:
            raise EpisodeFailedError(f"{move.kind.value} motion failed: {status.reason}")
        return status
