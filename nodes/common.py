"""What every node shares: QoS from the contract, the message codec, LoopNode, and main()
(which also makes every node leave when its launcher is gone). Typed parameters live in
nodes/parameters.py."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from craft_ros.codec import CodecError, Message
from craft_ros.errors import ConfigError, CraftError, NodeExit
from msgs_py.contract import Durability, QoS, Reliability, Topic
from msgs_py.messages import msg_class

C = TypeVar("C")
M = TypeVar("M", bound=Message)
UP_MARK = "node up, subscribed to"  # logged once a node is constructed, then "<N> topics"


def qos_profile(qos: QoS) -> QoSProfile:
    """rclpy QoSProfile of a contract QoS."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE
        if qos.reliability is Reliability.RELIABLE
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if qos.durability is Durability.TRANSIENT_LOCAL
        else DurabilityPolicy.VOLATILE,
    )


def publisher(node: Node, topic: Topic) -> Any:
    """A publisher on a contract topic with its type and QoS."""
    return node.create_publisher(msg_class(topic.type), topic.name, qos_profile(topic.qos))


def subscription(node: Node, topic: Topic, callback: Callable[[Any], None],
                 raw: bool = False) -> Any:
    """A subscription to a contract topic with its type and QoS."""
    return node.create_subscription(msg_class(topic.type), topic.name, callback,
                                    qos_profile(topic.qos), raw=raw)


def message_subscription(node: Node, topic: Topic, cls: type[M],
                         callback: Callable[[M], None]) -> Any:
    """A subscription to a JSON String topic: each message checked by the codec; a malformed
    one is logged with its topic and dropped, so no message can crash the node."""

    def on_message(msg: Any) -> None:
        try:
            value = cls.from_json(msg.data)
        except CodecError as e:
            node.get_logger().error(f"dropped malformed message on {topic.name}: {e}")
            return
        callback(value)

    return subscription(node, topic, on_message)


def publish_message(pub: Any, message: Message) -> None:
    """Publish a codec message as std_msgs/String."""
    pub.publish(String(data=message.to_json()))


EXECUTOR_ENV = "CRAFT_EXECUTOR"  # "wait_set": rclpy's SingleThreadedExecutor everywhere


def make_executor() -> Any:
    """The executor of a node that drives its own loop (the sim, the task side, the motion
    nodes): rclpy's EventsExecutor, which takes each message as an event instead of rebuilding
    a wait set per spin. On 2 cores it cut a full-stage episode from 21.0 to 14.9 s of wall
    and an SRP-only one from 10.3 to 7.4 s (`craft bench collect`). Nodes that only react
    (recorder, detector) keep the SingleThreadedExecutor: the recorder's sim-time timer and
    latched status did not survive the EventsExecutor of rclpy 7.1.6."""
    if os.environ.get(EXECUTOR_ENV) == "wait_set":
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


class LoopNode(Node):
    """A node that drives its own loop (sequenced work with blocking waits on sim time).

    The waits spin this node's executor, so callbacks keep running while a sequence waits.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.executor_ = make_executor()
        self.executor_.add_node(self)
        # Checked before every test of a wait's condition; one raises to stop every wait
        # (a recorder that failed mid-episode, say: see nodes/recorder_client.py).
        self.wait_guards: list[Callable[[], None]] = []

    def now_ns(self) -> int:
        """Node time: sim time when use_sim_time is set."""
        return int(self.get_clock().now().nanoseconds)

    def spin_until(self, done: Callable[[], bool], timeout_s: float,
                   what: str = "condition") -> None:
        """Spin until done() holds; NodeTimeoutError after timeout_s wall seconds."""
        end = time.monotonic() + timeout_s
        while not self._holds(done):
            if not self.context.ok():
                raise ExternalShutdownException()
            if time.monotonic() > end:
                raise NodeTimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
            self.executor_.spin_once(timeout_sec=0.01)

    def _holds(self, done: Callable[[], bool]) -> bool:
        for guard in self.wait_guards:
            guard()
        return done()

    def call(self, client: Any, request: Any, timeout_s: float = 30.0) -> Any:
        """Call a service, waiting for it to exist and answer."""
        self.spin_until(client.service_is_ready, timeout_s, f"service {client.srv_name}")
        future = client.call_async(request)
        self.spin_until(future.done, timeout_s, f"answer of {client.srv_name}")
        return future.result()

    def run(self) -> None:
        """Spin and call tick() until shutdown."""
        while self.context.ok():
            self.executor_.spin_once(timeout_sec=0.01)
            self.tick()

    def tick(self) -> None:
        """One step of the node's own work (default: nothing)."""


class NodeTimeoutError(CraftError):
    """A node waited too long for the graph."""


class FatalNodeError(CraftError):
    """An error no restart of the graph can fix (the node exits with NodeExit.FATAL)."""




class StalledNodeError(CraftError):
    """A node the graph waits for is still there but silent: treat it as dead."""


_STALLED = "stalled: "


def stall_message(nodes: list[str], topic: str, silent_s: float, at_ns: int = -1) -> str:
    """The one line of a StalledNodeError; stalled_node() reads the node back from it.

    nodes: the topic's publishers. With several (every motion node reports on one topic)
    the stalled one cannot be told apart: the line names the topic's role instead, e.g.
    "motion", and lists them."""
    known = [n for n in nodes if n and not n.startswith("_")]  # _NODE_NAME_UNKNOWN_
    if len(nodes) == 1 and known:
        who, which = known[0], ""
    else:
        parts = topic.strip("/").split("/")
        who = parts[1] if len(parts) > 2 else topic
        which = f"; one of {', '.join(known + ['?'] * (len(nodes) - len(known))) or '?'}"
    at = f" at {at_ns / 1e9:.3f} s" if at_ns >= 0 else ""
    return (f"{_STALLED}{who} ({topic} stuck{at} for {silent_s:.1f} s while the sim held "
            f"for it{which}); treating it as dead")


def stalled_node(line: str) -> str | None:
    """The node (or role) a stall_message names, or None."""
    if _STALLED not in line:
        return None
    return line.split(_STALLED, 1)[1].split(" ", 1)[0]

# Set by launch_py.launcher in every node's environment: the pid of the launching process.
PARENT_PID_ENV = "CRAFT_PARENT_PID"
_PR_SET_PDEATHSIG = 1


def watch_parent(grace_s: float = 5.0, period_s: float = 0.5) -> None:
    """Leave when the launcher is gone, however it ended (SIGKILL included).

    The kernel sends SIGINT when the parent dies (prctl PR_SET_PDEATHSIG), which shuts rclpy
    down cleanly; a watchdog thread backs that up by polling the parent pid, and hard-exits a
    node that has not stopped grace_s after the signal. No-op outside a launcher.
    """
    expected = os.environ.get(PARENT_PID_ENV, "")
    if not expected.isdigit():
        return
    parent = int(expected)
    armed = False
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGINT, 0, 0, 0) == 0
    # A parent that died before prctl took effect sends nothing: the watchdog signals then.
    armed = armed and os.getppid() == parent

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period_s)
        if not armed:
            # Never a second SIGINT after the kernel's: it would interrupt the node's
            # shutdown (a recorder marking its bag incomplete) half-way.
            os.kill(os.getpid(), signal.SIGINT)
        time.sleep(grace_s)
        print("error: launcher gone and the node did not stop; exiting", file=sys.stderr,
              flush=True)
        os._exit(NodeExit.ORPHANED)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def main_for(make_node: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """Standard node main: init, build, spin, shut down.

    Errors a user or the machine causes end in one line, never a traceback, with their
    NodeExit: a ConfigError CONFIG, FatalNodeError FATAL, StalledNodeError STALLED, any other
    CraftError ERROR.
    """
    watch_parent()
    rclpy.init(args=args)
    node: Node | None = None
    try:
        try:
            node = make_node()
        except ConfigError as e:
            print(f"error: {name}: {e}", file=sys.stderr, flush=True)
            return NodeExit.CONFIG
        # Constructed: every subscription exists. Tests wait on this line, not on sleeps.
        topics = {sub.topic_name for sub in node.subscriptions}
        node.get_logger().info(f"{UP_MARK} {len(topics)} topics")
        runner = getattr(node, "run", None)
        if callable(runner):
            runner()
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except CraftError as e:
        print(f"error: {name}: {e}", file=sys.stderr, flush=True)
        if isinstance(e, StalledNodeError):
            return NodeExit.STALLED
        return NodeExit.FATAL if isinstance(e, FatalNodeError) else NodeExit.ERROR
    finally:
        # Shutting down (a recorder closing its bag) must not be cut short by another Ctrl-C;
        # SIGTERM and SIGKILL from the launcher still end a node that hangs here.
        previous = None
        with contextlib.suppress(ValueError):  # not the main thread: nothing to guard
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
    return 0
