"""The approach sampler as the task side sees it: a request for an approach pose sampled
from perception, and its result."""

from __future__ import annotations

from craft_ros.approach import ApproachRequest, ApproachResult
from craft_ros.motion import RequestIds
from msgs_py import contract as c
from nodes.common import LoopNode, message_subscription, publish_message, publisher


class ApproachClient:
    """Sends /craft/approach/request and waits for the sampler's result."""

    def __init__(self, node: LoopNode, ids: RequestIds, timeout_s: float = 60.0) -> None:
        self.node = node
        self.ids = ids
        self.timeout_s = timeout_s
        self.results: dict[str, ApproachResult] = {}
        self._pub = publisher(node, c.APPROACH_REQUEST)
        message_subscription(node, c.APPROACH_RESULT, ApproachResult, self._on_result)

    def _on_result(self, result: ApproachResult) -> None:
        self.results[result.request_id] = result

    def sample(self, after_ns: int, seed: int) -> ApproachResult:
        """An approach pose from detections newer than after_ns, drawn with seed."""
        rid = self.ids()
        publish_message(self._pub, ApproachRequest(rid, after_ns, seed))
        self.node.spin_until(lambda: rid in self.results, self.timeout_s, f"approach {rid}")
        return self.results[rid]
