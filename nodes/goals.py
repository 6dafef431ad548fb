"""Goals served by a node's own loop, and sent from one: the action and service plumbing of the
sim's controllers, the motion nodes, the approach sampler and the task side.

A LoopNode waits by spinning its executor, so it never waits inside a callback. The servers
here only check, queue or start work in their callbacks; the node's loop (or the sim's
physics step) decides the outcome and ends the goal, and only then is rclpy's execute
callback run, which hands that result back at once. The clients send a goal, wait for its
result, and cancel it when they stop waiting (a timeout, a node shutting down).
"""

from __future__ import annotations

import contextlib
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Generic, Protocol, TypeVar

from action_msgs.msg import GoalStatus
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.client import ActionClient, ClientGoalHandle
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node
from rclpy.service import Service
from unique_identifier_msgs.msg import UUID

from craft_ros.codec import CodecError, Message
from craft_ros.errors import CraftError
from msgs_py.contract import Topic
from nodes.common import LoopNode, publish_message, publisher

M = TypeVar("M", bound=Message)
CANCEL_WAIT_S = 5.0  # wall s a client that stops waiting gives the server to take its cancel


class Ending(StrEnum):
    """How a server ends a goal (the action's terminal states)."""

    SUCCEED = "succeed"
    ABORT = "abort"
    CANCEL = "cancel"


class GoalCanceledError(CraftError):
    """A goal was canceled before it ended on its own."""


def goal_id(handle: ServerGoalHandle | ClientGoalHandle) -> str:
    """A goal's UUID as 32 hex digits (the request_id of its records)."""
    return bytes(handle.goal_id.uuid).hex()


class GoalServer:
    """An action server whose goals end when its node says so (finish), never in a callback.

    check(goal) returns why a goal is refused (logged, and the goal rejected), or None."""

    def __init__(self, node: Node, action_type: Any, name: str,
                 on_accepted: Callable[[ServerGoalHandle], None],
                 check: Callable[[Any], str | None] = lambda _: None) -> None:
        self.node, self.name, self.check = node, name, check
        self._results: dict[bytes, tuple[Ending, Any]] = {}
        self.server = ActionServer(
            node, action_type, name, execute_callback=self._result,
            goal_callback=self._on_goal, handle_accepted_callback=on_accepted,
            cancel_callback=lambda _: CancelResponse.ACCEPT)

    def _on_goal(self, goal: Any) -> GoalResponse:
        reason = self.check(goal)
        if reason is not None:
            self.node.get_logger().error(f"rejected goal on {self.name}: {reason}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def finish(self, handle: ServerGoalHandle, ending: Ending, result: Any) -> None:
        """End a goal with a result (rclpy delivers it from the execute callback)."""
        self._results[bytes(handle.goal_id.uuid)] = (ending, result)
        handle.execute()

    def _result(self, handle: ServerGoalHandle) -> Any:
        ending, result = self._results.pop(bytes(handle.goal_id.uuid))
        if ending is Ending.CANCEL and handle.is_cancel_requested:
            handle.canceled()
        elif ending is Ending.SUCCEED:
            handle.succeed()
        else:
            handle.abort()
        return result

    def destroy(self) -> None:
        self.server.destroy()


class GoalQueue(Generic[M]):
    """The goals of one action, in order, for a node's loop to serve: each parsed on arrival
    (a malformed goal is rejected with the reason logged), recorded as JSON on its record
    topic when accepted (rosbag2 cannot record actions), and ended with finish()."""

    def __init__(self, node: Node, action_type: Any, name: str,
                 parse: Callable[[Any, str], M], record: Topic) -> None:
        self.parse = parse
        self.pending: deque[tuple[ServerGoalHandle, M]] = deque()
        self._record = publisher(node, record)
        self.server = GoalServer(node, action_type, name, self._on_accepted, self._check)

    def _check(self, goal: Any) -> str | None:
        try:
            self.parse(goal, "check")
        except CodecError as e:
            return str(e)
        return None

    def _on_accepted(self, handle: ServerGoalHandle) -> None:
        request = self.parse(handle.request, goal_id(handle))
        publish_message(self._record, request)
        self.pending.append((handle, request))

    def finish(self, handle: ServerGoalHandle, ending: Ending, result: Any) -> None:
        """End a goal (see GoalServer.finish)."""
        self.server.finish(handle, ending, result)


@dataclass
class PendingRequest(Generic[M]):
    """A service request waiting for its node's loop to answer it."""

    request: Any
    parsed: M | None  # None: malformed (why says why)
    why: str = ""
    header: Any = field(default=None, repr=False)


class LoopService(Generic[M]):
    """A service whose requests its node's loop answers (respond), in order.

    The callback only queues a request: a LoopNode must not spin inside it, and the
    EventsExecutor cannot await one (rclpy 7.1.6 hands an async callback's coroutine to
    send_response unawaited). rclpy sends a callback's return value with the request's header
    through the service's send_response; the queued request is returned instead, its header
    kept, and the answer sent with that header once the loop has it."""

    def __init__(self, node: Node, srv_type: Any, name: str,
                 parse: Callable[[Any, str], M], record: Topic) -> None:
        self.node, self.name, self.parse = node, name, parse
        self.pending: deque[PendingRequest[M]] = deque()
        self._record = publisher(node, record)
        self.service = node.create_service(srv_type, name, self._on_request)
        self.service.send_response = self._send  # type: ignore[method-assign]

    def _on_request(self, request: Any, _: Any) -> PendingRequest[M]:
        try:
            pending = PendingRequest(request, self.parse(request, uuid.uuid4().hex))
        except CodecError as e:
            self.node.get_logger().error(f"refused request on {self.name}: {e}")
            pending = PendingRequest(request, None, str(e))
        if pending.parsed is not None:
            publish_message(self._record, pending.parsed)
        self.pending.append(pending)
        return pending

    def _send(self, response: Any, header: Any) -> None:
        if isinstance(response, PendingRequest):
            response.header = header  # answered later, by respond()
            return
        Service.send_response(self.service, response, header)

    def respond(self, pending: PendingRequest[M], response: Any) -> None:
        """Answer a queued request."""
        Service.send_response(self.service, response, pending.header)


class Served(Protocol):
    """A task-side client of a server node."""

    def wait_served(self, timeout_s: float) -> None:
        """Wait until the server is there."""


def new_goal_id() -> tuple[str, UUID]:
    """A fresh goal id: its hex digits and the UUID message an action client sends."""
    u = uuid.uuid4()
    return u.hex, UUID(uuid=list(u.bytes))


def send_goal(node: LoopNode, client: ActionClient, goal: Any, what: str,
              timeout_s: float = 30.0, uuid_msg: UUID | None = None) -> ClientGoalHandle | None:
    """Send a goal once the server is there and wait for its answer; the handle, or None if
    it was rejected. A goal accepted after the client stopped waiting is canceled."""
    node.spin_until(client.server_is_ready, timeout_s, what)
    sent = client.send_goal_async(goal, goal_uuid=uuid_msg)
    try:
        node.spin_until(sent.done, timeout_s, f"{what} to answer a goal")
    except BaseException:
        sent.add_done_callback(_cancel_if_accepted)
        raise
    handle: ClientGoalHandle = sent.result()
    return handle if handle.accepted else None


def _cancel_if_accepted(sent: Any) -> None:
    handle = sent.result()
    if handle is not None and handle.accepted:
        handle.cancel_goal_async()


def goal_result(node: LoopNode, handle: ClientGoalHandle, timeout_s: float, what: str,
                stop: Callable[[], bool] = lambda: False) -> tuple[int, Any]:
    """Wait for an accepted goal's (status, result). When stop() comes true the goal is
    canceled and its end awaited; any exception while waiting (a timeout) cancels it."""
    done = handle.get_result_async()
    try:
        node.spin_until(lambda: done.done() or stop(), timeout_s, what)
        if not done.done():
            handle.cancel_goal_async()
            node.spin_until(done.done, timeout_s, f"{what} to end on cancel")
    except BaseException:
        with contextlib.suppress(Exception):  # best effort: the request is sent at once
            asked = handle.cancel_goal_async()
            node.spin_until(asked.done, CANCEL_WAIT_S, f"{what} to take a cancel")
        raise
    response = done.result()
    return int(response.status), response.result


def canceled(status: int) -> bool:
    """Whether a goal's final status says it was canceled."""
    return status == GoalStatus.STATUS_CANCELED
