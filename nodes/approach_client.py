"""The approach sampler as the task side sees it: a SampleApproach call for an approach pose
sampled from perception."""

from __future__ import annotations

from craft_msgs.srv import SampleApproach

from craft_ros.approach import ApproachResult
from craft_ros.codec import CodecError
from msgs_py import contract as c
from nodes.common import LoopNode
from nodes.goal_messages import approach_result, sample_request


class ApproachClient:
    """Calls the sampler's service and reads its answer."""

    def __init__(self, node: LoopNode, timeout_s: float = 60.0) -> None:
        self.node = node
        self.timeout_s = timeout_s
        self.client = node.create_client(SampleApproach, c.SAMPLE_APPROACH.name)

    def wait_served(self, timeout_s: float) -> None:
        """Wait until the sampler serves requests."""
        self.node.spin_until(self.client.service_is_ready, timeout_s,
                             f"a server of {c.SAMPLE_APPROACH.name}")

    def sample(self, after_ns: int, seed: int) -> ApproachResult:
        """An approach pose from detections newer than after_ns, drawn with seed (ok false
        with the reason when there is none)."""
        response = self.node.call(self.client, sample_request(after_ns, seed), self.timeout_s)
        try:
            return approach_result(response)
        except CodecError as e:
            return ApproachResult("", False, reason=f"malformed answer of the sampler: {e}")
