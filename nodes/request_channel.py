"""A request/result pair of JSON topics: requests out with an id, results matched back by it.

The task side's motion, grasp and approach clients each hold one (composition)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

from craft_ros.codec import Message
from craft_ros.motion import RequestIds
from msgs_py.contract import Topic
from nodes.common import LoopNode, message_subscription, publish_message, publisher

R = TypeVar("R", bound=Message)


class RequestChannel(Generic[R]):
    """Publishes requests on one topic and keeps the results of another by request id."""

    def __init__(self, node: LoopNode, ids: RequestIds, requests: Topic, results: Topic,
                 result_type: type[R], request_id: Callable[[R], str],
                 timeout_s: float) -> None:
        self.node = node
        self.ids = ids
        self.timeout_s = timeout_s
        self.results: dict[str, R] = {}
        self._request_id = request_id
        self._pub = publisher(node, requests)
        message_subscription(node, results, result_type, self._on_result)

    def _on_result(self, result: R) -> None:
        self.results[self._request_id(result)] = result

    def wait_served(self, timeout_s: float) -> None:
        """Wait until a node subscribes to the requests. Its other subscriptions (joint
        states) are matched in the same discovery, so it hears the sim before any hold."""
        topic = self._pub.topic_name
        self.node.spin_until(lambda: self._pub.get_subscription_count() > 0, timeout_s,
                             f"a node serving {topic}")

    def ask(self, request: Callable[[str], Message], what: str,
            final: Callable[[R], bool] = lambda _: True) -> R:
        """Send request(<new id>) and wait for its first result that is final."""
        rid = self.ids()
        publish_message(self._pub, request(rid))
        self.node.spin_until(lambda: rid in self.results and final(self.results[rid]),
                             self.timeout_s, f"{what} {rid}")
        return self.results[rid]
