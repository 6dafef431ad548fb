"""What every node shares: QoS from the contract, typed parameters, and main()."""

from __future__ import annotations

import dataclasses
import enum
import sys
import time
import typing
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from craft_ros.errors import ConfigError, CraftError
from msgs_py.contract import Durability, QoS, Reliability, Topic
from msgs_py.messages import msg_class

C = TypeVar("C")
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


_ARRAY_TYPES = {
    str: Parameter.Type.STRING_ARRAY,
    int: Parameter.Type.INTEGER_ARRAY,
    float: Parameter.Type.DOUBLE_ARRAY,
}


def declare_config(node: Node, cls: type[C]) -> C:
    """Declare one parameter per field of a frozen dataclass and build it from their values.

    Enum fields are declared as their string value, tuple fields as arrays. The dataclass
    validates itself (its __post_init__ raises ConfigError).
    """
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        hint = hints[f.name]
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            raise TypeError(f"{cls.__name__}.{f.name} needs a default to be a parameter")
        if isinstance(hint, type) and issubclass(hint, enum.Enum):
            value = node.declare_parameter(f.name, default.value).value
            try:
                values[f.name] = hint(value)
            except ValueError:
                allowed = ", ".join(str(m.value) for m in hint)
                raise ConfigError(
                    f"parameter {f.name}={value!r} is not one of: {allowed}") from None
        elif typing.get_origin(hint) is tuple:
            item = typing.get_args(hint)[0]
            # An empty list cannot carry its type, so declare by type and default afterwards.
            value = node.declare_parameter(f.name, list(default) or _ARRAY_TYPES[item]).value
            value = default if value is None else value
            values[f.name] = tuple(item(v) for v in (value or ()))
        else:
            value = node.declare_parameter(f.name, default).value
            if hint is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if not isinstance(value, hint):
                raise ConfigError(
                    f"parameter {f.name}={value!r} has type {type(value).__name__}, "
                    f"expected {hint.__name__}")
            values[f.name] = value
    return cls(**values)


class LoopNode(Node):
    """A node that drives its own loop (sequenced work with blocking waits on sim time).

    The waits spin this node's executor, so callbacks keep running while a sequence waits.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.executor_ = SingleThreadedExecutor()
        self.executor_.add_node(self)

    def now_ns(self) -> int:
        """Node time: sim time when use_sim_time is set."""
        return int(self.get_clock().now().nanoseconds)

    def spin_until(self, done: Callable[[], bool], timeout_s: float,
                   what: str = "condition") -> None:
        """Spin until done() holds; NodeTimeoutError after timeout_s wall seconds."""
        end = time.monotonic() + timeout_s
        while not done():
            if not self.context.ok():
                raise ExternalShutdownException()
            if time.monotonic() > end:
                raise NodeTimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
            self.executor_.spin_once(timeout_sec=0.01)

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


def main_for(make_node: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """Standard node main: init, build (config errors: one line, exit 2), spin, shut down."""
    rclpy.init(args=args)
    node: Node | None = None
    try:
        try:
            node = make_node()
        except ConfigError as e:
            print(f"error: {name}: {e}", file=sys.stderr, flush=True)
            return 2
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
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
