"""What every node shares: QoS from the contract, typed parameters, the message codec, and
main() (which also makes every node leave when its launcher is gone)."""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import enum
import math
import os
import signal
import sys
import threading
import time
import typing
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from craft_ros.codec import CodecError, Message
from craft_ros.errors import ConfigError, CraftError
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


_ARRAY_TYPES = {
    str: Parameter.Type.STRING_ARRAY,
    int: Parameter.Type.INTEGER_ARRAY,
    float: Parameter.Type.DOUBLE_ARRAY,
}
_INT_MAX = 2**63 - 1


def param(default: Any = dataclasses.MISSING, description: str = "", *,
          lo: float | None = None, hi: float | None = None, live: bool = False,
          default_factory: Any = dataclasses.MISSING) -> Any:
    """A config dataclass field carrying its ROS parameter descriptor.

    lo/hi give the descriptor's range (ints and floats); live=True marks a parameter the node
    applies while running (`ros2 param set`), every other one is read-only. Plain fields work
    too: their description is their name and type, and they are read-only.
    """
    meta = {"description": description, "lo": lo, "hi": hi, "live": live}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def parameter_descriptor(f: dataclasses.Field[Any], hint: Any) -> ParameterDescriptor:
    """The descriptor of one config field: description, range, allowed values, read-only."""
    meta = f.metadata
    name = getattr(hint, "__name__", str(hint)).replace("typing.", "")
    d = ParameterDescriptor(description=meta.get("description") or f"{f.name} ({name})",
                            read_only=not meta.get("live", False))
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        d.additional_constraints = "one of: " + ", ".join(str(m.value) for m in hint)
    lo, hi = meta.get("lo"), meta.get("hi")
    if (lo is not None or hi is not None) and hint is int:
        d.integer_range = [IntegerRange(from_value=int(-_INT_MAX if lo is None else lo),
                                        to_value=int(_INT_MAX if hi is None else hi), step=0)]
    elif lo is not None or hi is not None:
        d.floating_point_range = [FloatingPointRange(
            from_value=float(-math.inf if lo is None else lo),
            to_value=float(math.inf if hi is None else hi), step=0.0)]
    return d


def _typed(name: str, hint: Any, value: Any, default: Any) -> Any:
    """A parameter's value as the dataclass field's type; ConfigError if it is not one."""
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(value)
        except ValueError:
            allowed = ", ".join(str(m.value) for m in hint)
            raise ConfigError(f"parameter {name}={value!r} is not one of: {allowed}") from None
    if typing.get_origin(hint) is tuple:
        item = typing.get_args(hint)[0]
        value = default if value is None else value
        return tuple(item(v) for v in (value or ()))
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, hint):
        raise ConfigError(f"parameter {name}={value!r} has type {type(value).__name__}, "
                          f"expected {hint.__name__}")
    return value


def declare_config(node: Node, cls: type[C], attr: str = "config") -> C:
    """Declare one parameter per field of a frozen dataclass and build it from their values.

    Enum fields are declared as their string value, tuple fields as arrays; each parameter
    gets its descriptor from the field (see param()). The dataclass validates itself (its
    __post_init__ raises ConfigError). Afterwards, changes to read-only parameters are refused;
    a change to a live one is validated the same way and then replaces node.<attr>.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    defaults: dict[str, Any] = {}
    values: dict[str, Any] = {}
    for f in fields.values():
        hint = hints[f.name]
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            raise TypeError(f"{cls.__name__}.{f.name} needs a default to be a parameter")
        defaults[f.name] = default
        descriptor = parameter_descriptor(f, hint)
        if isinstance(hint, type) and issubclass(hint, enum.Enum):
            initial: Any = default.value
        elif typing.get_origin(hint) is tuple:
            # An empty list cannot carry its type, so declare by type and default afterwards.
            initial = list(default) or _ARRAY_TYPES[typing.get_args(hint)[0]]
        else:
            initial = default
        try:
            value = node.declare_parameter(f.name, initial, descriptor).value
        except InvalidParameterValueException:
            # Out of the descriptor's range; declared without it, the value can be named.
            bad = node.declare_parameter(f.name, initial, ParameterDescriptor()).value
            lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
            raise ConfigError(f"parameter {f.name}={bad!r} is out of range "
                              f"[{'-inf' if lo is None else lo}, "
                              f"{'inf' if hi is None else hi}]") from None
        except InvalidParameterTypeException:
            raise ConfigError(f"parameter {f.name} has the wrong type, expected "
                              f"{getattr(hint, '__name__', hint)}") from None
        values[f.name] = _typed(f.name, hint, value, default)
    config = cls(**values)

    def changes(params: list[Parameter]) -> dict[str, Any]:
        return {p.name: _typed(p.name, hints[p.name], p.value, defaults[p.name])
                for p in params if p.name in fields}

    def check(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name in fields and not fields[p.name].metadata.get("live", False):
                return SetParametersResult(
                    successful=False, reason=f"{p.name} is read-only: it is applied at start-up "
                    "(restart the node with the new value)")
        try:
            dataclasses.replace(getattr(node, attr, config), **changes(params))  # type: ignore[type-var]
        except ConfigError as e:
            return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def apply(params: list[Parameter]) -> None:
        new = changes(params)
        if new:
            setattr(node, attr, dataclasses.replace(getattr(node, attr, config), **new))  # type: ignore[type-var]

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(apply)
    return config


class LoopNode(Node):
    """A node that drives its own loop (sequenced work with blocking waits on sim time).

    The waits spin this node's executor, so callbacks keep running while a sequence waits.
    """

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.executor_ = SingleThreadedExecutor()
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
    """An error no restart of the graph can fix (the node exits with EXIT_FATAL)."""


EXIT_CONFIG = 2  # bad parameters: nothing ran
EXIT_FATAL = 3  # FatalNodeError: e.g. the recorder cannot write
EXIT_ORPHANED = 4  # the launcher died and the node did not stop on SIGINT in time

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
        os._exit(EXIT_ORPHANED)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def main_for(make_node: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """Standard node main: init, build, spin, shut down.

    Errors a user or the machine causes end in one line, never a traceback: config errors
    exit EXIT_CONFIG, FatalNodeError EXIT_FATAL, any other CraftError 1.
    """
    watch_parent()
    rclpy.init(args=args)
    node: Node | None = None
    try:
        try:
            node = make_node()
        except ConfigError as e:
            print(f"error: {name}: {e}", file=sys.stderr, flush=True)
            return EXIT_CONFIG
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
        return EXIT_FATAL if isinstance(e, FatalNodeError) else 1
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
