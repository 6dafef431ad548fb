"""The approach sampler as the task side sees it: a request for an approach pose sampled
from perception, and its result."""

from __future__ import annotations

from craft_ros.approach import ApproachRequest, ApproachResult
from craft_ros.motion import RequestIds
from msgs_py import contract as c
from nodes.common import LoopNode
from nodes.request_channel import RequestChannel


class ApproachClient:
    """Sends /craft/approach/request and waits for the sampler's result."""

    def __init__(self, node: LoopNode, ids: RequestIds, timeout_s: float = 60.0) -> None:
        self.channel = RequestChannel(node, ids, c.APPROACH_REQUEST, c.APPROACH_RESULT,
                                      ApproachResult, lambda r: r.request_id, timeout_s)

    def sample(self, after_ns: int, seed: int) -> ApproachResult:
        """An approach pose from detections newer than after_ns, drawn with seed."""
        return self.channel.ask(lambda rid: ApproachRequest(rid, after_ns, seed), "approach")
