"""replay node: publishes a recorded bag back onto its topics, /clock included.

Messages go out as stored (CDR bytes, no re-serialization), paced by bag time / rate
(rate 0 = as fast as possible). Like the sim, it never runs more than recorder_lead_s ahead
of a live recorder, so replay followed by re-recording loses nothing. /craft/episode events
are barriers: before each, the recorder has recorded every /clock tick sent so far; after
each, the recorder has opened (or closed) that episode. With no recorder listening, nothing
waits.
"""

from __future__ import annotations

import itertools
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from craft_ros.bags.errors import BagError
from craft_ros.bags.reader import RawMessage, bag_info, iter_raw
from craft_ros.codec import CodecError
from craft_ros.episode import EpisodeEvent, EpisodeMessage, RecorderState, RecorderStatus
from craft_ros.errors import ConfigError
from msgs_py import contract as c
from msgs_py.messages import from_time, msg_class
from nodes.common import main_for, message_subscription, qos_profile, subscription
from nodes.parameters import declare_config, param

RECORDER_SILENT_S = 2.0  # a recorder this long without progress is taken to be gone
EVENT_TIMEOUT_S = 30.0  # at most this long for a recorder to take an episode event
ACK_TIMEOUT_S = 10.0  # at most this long, in all, for subscribers to acknowledge the tail


@dataclass(frozen=True)
class ReplayConfig:
    """Parameters of the replay node."""

    bag: str = param("", "bag directory to replay (required)")
    rate: float = param(1.0, "playback speed; 0 = as fast as possible", lo=0.0)
    loop: bool = param(False, "start over at the end")
    recorder_lead_s: float = param(
        0.25, "never run more bag seconds ahead of a live recorder; 0 = don't wait", lo=0.0)
    start_delay_s: float = param(
        3.0, "at most this long (s) for every topic to find a subscriber", lo=0.0)

    def __post_init__(self) -> None:
        if not self.bag:
            raise ConfigError("parameter bag is required")
        if self.rate < 0:
            raise ConfigError(f"rate must be >= 0, got {self.rate}")
        if self.recorder_lead_s < 0 or self.start_delay_s < 0:
            raise ConfigError("recorder_lead_s and start_delay_s must be >= 0")


class ReplayNode(Node):
    """Publishes a bag's messages on their topics."""

    def __init__(self) -> None:
        super().__init__("replay")
        self.config = declare_config(self, ReplayConfig)
        self.bag = Path(self.config.bag)
        try:
            self.info = bag_info(self.bag)
        except BagError as e:
            raise ConfigError(str(e)) from None
        self.publishers_by_topic = {}
        for t in self.info.topics:
            contract = c.TOPICS_BY_NAME.get(t.name)
            qos = qos_profile(contract.qos if contract else c.SENSOR_QOS)
            self.publishers_by_topic[t.name] = self.create_publisher(
                msg_class(t.type), t.name, qos)
        self._recorder_ns = -1
        self._recorder_wall = 0.0
        self._status: RecorderStatus | None = None
        self.published = 0
        if self.config.recorder_lead_s > 0:
            subscription(self, c.RECORDER_PROGRESS, self.on_progress)
            message_subscription(self, c.RECORDER_STATUS, RecorderStatus, self.on_status)

    def on_progress(self, msg: Clock) -> None:
        self._recorder_ns = from_time(msg.clock)
        self._recorder_wall = time.monotonic()

    def on_status(self, status: RecorderStatus) -> None:
        self._status = status

    def _recorder_live(self) -> bool:
        return (self._recorder_ns >= 0
                and time.monotonic() - self._recorder_wall < RECORDER_SILENT_S)

    def _spin_while(self, executor: SingleThreadedExecutor, waiting: Callable[[], bool],
                    timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while waiting() and self._recorder_live() and self.context.ok():
            if time.monotonic() > end:
                self.get_logger().warning("the recorder fell behind; replaying on")
                return
            executor.spin_once(timeout_sec=0.002)

    def _wait_recorder(self, executor: SingleThreadedExecutor, clock_ns: int,
                       lead_s: float) -> None:
        lead = int(lead_s * 1e9)
        self._spin_while(executor, lambda: clock_ns - self._recorder_ns > lead, EVENT_TIMEOUT_S)

    def _wait_event_taken(self, executor: SingleThreadedExecutor, data: bytes) -> None:
        """Until the recorder has opened (BEGIN) or closed (END) the event's episode."""
        try:
            event = EpisodeMessage.from_json(deserialize_message(data, String).data)
        except CodecError:
            return  # the recorder drops it too
        eid = event.episode_id

        def waiting() -> bool:
            s = self._status
            if s is None or s.episode_id != eid:
                return True
            if event.event is EpisodeEvent.BEGIN:
                return s.state is RecorderState.IDLE
            return s.state is RecorderState.RECORDING

        self._spin_while(executor, waiting, EVENT_TIMEOUT_S)

    def run(self) -> None:
        """Replay once (or forever with loop)."""
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        # Volatile messages published before discovery completes are lost: wait for matches.
        end = time.monotonic() + self.config.start_delay_s
        while time.monotonic() < end and self.context.ok():
            if all(p.get_subscription_count() > 0 for p in self.publishers_by_topic.values()):
                self._pause(executor, 0.2)
                break
            executor.spin_once(timeout_sec=0.05)
        while self.context.ok():
            self.replay_once(executor)
            if not self.config.loop:
                break
        # Reliable subscribers fetch the tail before the publishers go away (one deadline
        # for all of them; none after Ctrl-C).
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for pub in self.publishers_by_topic.values():
            left = deadline - time.monotonic()
            if left <= 0 or not self.context.ok():
                break
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        self.get_logger().info(f"replayed {self.published} messages from {self.bag}")

    def replay_once(self, executor: SingleThreadedExecutor) -> None:
        """Publish every message of the bag, paced by bag time."""
        rate = self.config.rate
        wall0 = time.monotonic()
        first = None
        clock_ns = 0
        for msg in clock_first(iter_raw(self.bag)):
            if not self.context.ok():
                return
            first = msg.log_ns if first is None else first
            if rate > 0:
                due = wall0 + (msg.log_ns - first) / 1e9 / rate
                while time.monotonic() < due:
                    executor.spin_once(timeout_sec=min(0.01, max(0.0, due - time.monotonic())))
            if msg.topic == c.CLOCK.name:
                clock_ns = msg.log_ns
                self._wait_recorder(executor, clock_ns, self.config.recorder_lead_s)
            if msg.topic == c.EPISODE.name:
                self._wait_recorder(executor, clock_ns, 0.0)
            self.publishers_by_topic[msg.topic].publish(msg.data)
            self.published += 1
            if msg.topic == c.EPISODE.name:
                self._wait_event_taken(executor, msg.data)
            else:
                executor.spin_once(timeout_sec=0.0)

    def _pause(self, executor: SingleThreadedExecutor, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and self.context.ok():
            executor.spin_once(timeout_sec=0.01)


def clock_first(messages: Iterable[RawMessage]) -> Iterator[RawMessage]:
    """Messages in bag order, but /clock first among those of one bag time: a recorder then
    has the time of an episode event before the event (a bag holds BEGIN before the tick of
    its own instant, which the recorder wrote after opening the episode)."""
    for _, same_time in itertools.groupby(messages, key=lambda m: m.log_ns):
        yield from sorted(same_time, key=lambda m: m.topic != c.CLOCK.name)


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(ReplayNode, "replay", args))


if __name__ == "__main__":
    main()
