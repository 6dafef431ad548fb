"""/craft/seed_queue: a Ray worker hands its graph one scene at a time (`--ray`).

SeedServer is not a node process of the graph: it runs inside the worker's Ray actor, with an
rclpy context of its own on the graph's domain (the caller sets localhost-only discovery in
the process environment), spun in a thread; `next_lease` answers from the cluster's one
queue. SeedQueueClient is the task manager's (or evaluator's) side.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Iterator
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from craft_ros.task import EpisodeIds
from msgs_py import contract as c
from nodes.common import LoopNode


class SeedServer:
    """Serves /craft/seed_queue on one domain: next_lease() -> (more, JSON message)."""

    def __init__(self, domain_id: int, next_lease: Callable[[], tuple[bool, str]]) -> None:
        self._next = next_lease
        self._context = Context()
        rclpy.init(context=self._context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node("seed_queue", context=self._context)
        self._node.create_service(Trigger, c.SEED_QUEUE.name, self._serve)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._spin, name="seed-queue", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception:  # the context was shut down under it (close)
            if self._context.ok():
                raise

    def _serve(self, request: Any, response: Any) -> Any:
        response.success, response.message = self._next()
        return response

    def close(self) -> None:
        """Stop serving and leave the domain."""
        self._executor.shutdown(timeout_sec=2.0)
        self._node.destroy_node()
        self._context.try_shutdown()
        self._thread.join(timeout=2.0)


class SeedQueueClient:
    """The graph's side: the seeds (and attempts) the worker hands out until it has no more."""

    def __init__(self, node: LoopNode) -> None:
        self.node = node
        self.client = node.create_client(Trigger, c.SEED_QUEUE.name)

    def seeds(self, ids: EpisodeIds | None = None) -> Iterator[int]:
        """Each leased seed in turn; its attempt number goes to ids."""
        while self.node.context.ok():
            answer = self.node.call(self.client, Trigger.Request(), timeout_s=120.0)
            if not answer.success:
                return
            lease = json.loads(answer.message)  # {} while others finish: ask again
            if "seed" in lease:
                if ids is not None:
                    ids.lease(int(lease["seed"]), int(lease["attempt"]))
                yield int(lease["seed"])
