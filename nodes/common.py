"""What every node shares: QoS from the contract, typed parameters, and main()."""

from __future__ import annotations

import dataclasses
import enum
import sys
import typing
from collections.abc import Callable
from typing import Any, Protocol, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from craft_ros.errors import ConfigError
from msgs_py.contract import Durability, QoS, Reliability, Topic
from msgs_py.messages import msg_class

C = TypeVar("C")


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


class Runnable(Protocol):
    """A node that can drive its own loop instead of rclpy.spin."""

    def run(self) -> None: ...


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
