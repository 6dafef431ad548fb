"""The grasp executor as the task side sees it: PIP requests out, their outcomes back."""

from __future__ import annotations

from craft_ros.grasp_planning import GraspPlan
from craft_ros.motion import GraspRequest, GraspStatus, MotionState, RequestIds
from craft_ros.task import EpisodeFailedError
from msgs_py import contract as c
from nodes.common import LoopNode, message_subscription, publish_message, publisher


class GraspClient:
    """Sends /craft/grasp/request and waits for the executor's status."""

    def __init__(self, node: LoopNode, ids: RequestIds, timeout_s: float = 180.0) -> None:
        self.node = node
        self.ids = ids
        self.timeout_s = timeout_s
        self.status: dict[str, GraspStatus] = {}
        self._pub = publisher(node, c.GRASP_REQUEST)
        message_subscription(node, c.GRASP_STATUS, GraspStatus, self._on_status)

    def _on_status(self, status: GraspStatus) -> None:
        self.status[status.request_id] = status

    def grasp(self, plan: GraspPlan) -> GraspStatus:
        """PIP: the executor takes it from g_app to the lift; EpisodeFailedError if it
        failed."""
        rid = self.ids()
        publish_message(self._pub, GraspRequest(rid, plan.grasp, plan.target))
        self.node.spin_until(lambda: rid in self.status, self.timeout_s, f"grasp {rid}")
        status = self.status[rid]
        if status.state is MotionState.FAILED:
            raise EpisodeFailedError(f"grasp failed: {status.reason}")
        return status
