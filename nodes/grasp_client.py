"""The grasp executor as the task side sees it: Grasp goals (PIP) out, their results back."""

from __future__ import annotations

from craft_msgs.action import Grasp
from rclpy.action import ActionClient

from craft_ros.grasp_planning import GraspPlan
from craft_ros.motion import GraspRequest, GraspStatus, MotionState
from craft_ros.task import EpisodeFailedError
from msgs_py import contract as c
from nodes.common import LoopNode
from nodes.goal_messages import grasp_goal, grasp_status
from nodes.goals import goal_result, new_goal_id, send_goal


class GraspClient:
    """Sends Grasp goals and waits for their results (canceled when it stops waiting)."""

    def __init__(self, node: LoopNode, timeout_s: float = 180.0) -> None:
        self.node = node
        self.timeout_s = timeout_s
        self.client = ActionClient(node, Grasp, c.GRASP.name)

    def wait_served(self, timeout_s: float) -> None:
        """Wait until the grasp executor serves Grasp goals."""
        self.node.spin_until(self.client.server_is_ready, timeout_s,
                             f"a server of {c.GRASP.name}")

    def grasp(self, plan: GraspPlan) -> GraspStatus:
        """PIP: the executor takes it from g_app to the lift; EpisodeFailedError if it was
        rejected or failed."""
        rid, uuid_msg = new_goal_id()
        goal = grasp_goal(GraspRequest(rid, plan.grasp, plan.target))
        handle = send_goal(self.node, self.client, goal, "the grasp executor",
                           uuid_msg=uuid_msg)
        if handle is None:
            raise EpisodeFailedError("grasp rejected by the grasp executor (its log says why)")
        status = grasp_status(rid, *goal_result(self.node, handle, self.timeout_s,
                                                f"grasp {rid}"))
        if status.state is not MotionState.SUCCEEDED:
            raise EpisodeFailedError(f"grasp {status.state.value}: {status.reason}")
        return status
