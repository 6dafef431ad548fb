"""The grasp executor as the task side sees it: PIP requests out, their outcomes back."""

from __future__ import annotations

from craft_ros.grasp_planning import GraspPlan
from craft_ros.motion import GraspRequest, GraspStatus, MotionState, RequestIds
from craft_ros.task import EpisodeFailedError
from msgs_py import contract as c
from nodes.common import LoopNode
from nodes.request_channel import RequestChannel


class GraspClient:
    """Sends /craft/grasp/request and waits for the executor's status."""

    def __init__(self, node: LoopNode, ids: RequestIds, timeout_s: float = 180.0) -> None:
        self.channel = RequestChannel(node, ids, c.GRASP_REQUEST, c.GRASP_STATUS, GraspStatus,
                                      lambda s: s.request_id, timeout_s)

    def grasp(self, plan: GraspPlan) -> GraspStatus:
        """PIP: the executor takes it from g_app to the lift; EpisodeFailedError if it
        failed."""
        status = self.channel.ask(lambda rid: GraspRequest(rid, plan.grasp, plan.target),
                                  "grasp")
        if status.state is MotionState.FAILED:
            raise EpisodeFailedError(f"grasp failed: {status.reason}")
        return status
