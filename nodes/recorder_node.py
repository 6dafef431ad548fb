"""recorder node: one rosbag2/MCAP bag per episode, serialized CDR in compressed chunks.

Episodes open and close on /craft/episode events. Every message is logged at sim time (never
wall clock): a sensor message at its own header stamp (when it was published, however late a
loaded machine served it here), anything else at the time it arrived. A bag holds the sensor
messages stamped from its BEGIN on: one stamped earlier but served late is left out, one
stamped at BEGIN itself is in even if it was served first, so what a bag holds does not depend
on how loaded the machine was. The latest message of each latched topic (instruction, stage,
static camera pose) is written at the start of each bag, so every bag stands alone. The
status confirms each stage transition (the task side waits for it while the sim holds).

A bag with a hole in a periodic sensor topic (craft_ros.bags.continuity) closes as
incomplete, never as complete, and the status tells the task side.

Its progress (the last /clock recorded) paces the sim and the replay: lossless recording.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from functools import partial
from typing import Any

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from craft_ros.bags.continuity import ContinuityTracker, holes_reason
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import SHUT_DOWN, open_out_dir
from craft_ros.bags.reader import cdr_stamp_ns
from craft_ros.bags.writer import EpisodeBagWriter, arrival_ns
from craft_ros.codec import CodecError
from craft_ros.episode import (
    EpisodeError,
    EpisodeEvent,
    EpisodeMessage,
    RecorderState,
    RecorderStatus,
    closing_outcome,
    opening_summary,
    segments_from_transitions,
)
from craft_ros.types import Stage
from msgs_py import contract as c
from msgs_py.messages import msg_class, to_time
from nodes.common import main_for, publish_message, publisher, qos_profile
from nodes.parameters import declare_config
from nodes.recorder_config import RecorderConfig


class RecorderNode(Node):
    """Subscribes raw to the recorded topics and writes episode bags."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self.config = declare_config(self, RecorderConfig)
        self.out_dir, warnings = open_out_dir(self.config.out_dir)
        for warning in warnings:
            self.get_logger().warning(warning)
        self.topics = self.config.recorded
        self.writer: EpisodeBagWriter | None = None  # the open episode's bag
        self._latched: dict[str, bytes] = {}
        self._transitions: list[tuple[int, Stage]] = []
        self._stage = Stage.IDLE
        self._status = RecorderStatus(RecorderState.IDLE)
        self._recorded_clock_ns = -1  # stamp of the last /clock message taken here
        self._pending: bytes | None = None  # BEGIN waiting for sim time
        self._last: dict[str, tuple[int, bytes]] = {}  # volatile sensor topic -> (stamp, data)
        self.continuity = ContinuityTracker(self.config.periodic)
        self.pub_status = publisher(self, c.RECORDER_STATUS)
        self.pub_progress = publisher(self, c.RECORDER_PROGRESS)
        for topic in self.topics:
            self.create_subscription(msg_class(topic.type), topic.name,
                                     partial(self.on_message, topic), qos_profile(topic.qos),
                                     raw=True)
        self.create_timer(self.config.progress_period_s, self.publish_progress)
        self.create_timer(0.5, self.publish_progress,  # wall s, in case a held sim stops time
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.publish_status("idle")
        self.get_logger().info(
            f"recording {len(self.topics)} topics into {self.out_dir} "
            f"(compression {self.config.compression.value})")

    def now_ns(self) -> int:  # sim time (the node runs with use_sim_time)
        return int(self.get_clock().now().nanoseconds)

    def publish_status(self, state: str, **extra: Any) -> None:
        """Latched recorder status (with the current stage)."""
        fields: dict[str, Any] = {k: "" if v is None else v for k, v in extra.items()}
        self._status = RecorderStatus(RecorderState(state), **fields, stage=self._stage)
        publish_message(self.pub_status, self._status)

    def publish_progress(self) -> None:
        """Tell the sim (or a replay) how far the recorder has got."""
        done = self._recorded_clock_ns if self._recorded_clock_ns >= 0 else self.now_ns()
        self.pub_progress.publish(Clock(clock=to_time(done)))

    # --- data ---------------------------------------------------------------------------
    def on_message(self, topic: c.Topic, data: bytes) -> None:
        # The latest /clock, whether this node's clock or the raw /clock subscription got it
        # first (a replayed BEGIN right after its tick).
        now = max(self.now_ns(), self._recorded_clock_ns)
        if topic.name in self.continuity.topics:  # periodic, stamped sensor topics
            now = arrival_ns(now, cdr_stamp_ns(data), topic.name == c.CLOCK.name)
            if topic.name == c.CLOCK.name:
                self._recorded_clock_ns = now
                pending, self._pending = self._pending, None
                if pending is not None:  # a BEGIN that came before any sim time
                    self.on_episode(pending, now)
            self._last[topic.name] = (now, data)
            if self.writer is not None:
                if now < self.writer.summary.start_ns:
                    return  # stamped before this episode began
                self.continuity.add(topic.name, now)
        if topic.name == c.EPISODE.name:
            self.on_episode(data, now)
            return
        if topic.name == c.STAGE.name:
            self.on_stage(data, now)
        if topic.qos.durability is c.Durability.TRANSIENT_LOCAL:
            self._latched[topic.name] = data
        if self.writer is not None:
            self._write(topic.name, now, data)

    def _write(self, topic: str, now: int, data: bytes) -> None:
        assert self.writer is not None
        try:
            self.writer.write(topic, now, data)
        except BagError as e:
            self.fail(str(e))

    def on_stage(self, data: bytes, now: int) -> None:
        msg = deserialize_message(data, String)
        try:
            self._stage = Stage(msg.data)
        except ValueError:
            self.get_logger().error(f"ignoring unknown stage {msg.data!r}")
            return
        if self.writer is not None:
            self._transitions.append((now, self._stage))
        if self._status.stage is not self._stage:
            self._status = replace(self._status, stage=self._stage)
            publish_message(self.pub_status, self._status)

    def on_episode(self, data: bytes, now: int) -> None:
        msg = deserialize_message(data, String)
        try:
            event = EpisodeMessage.from_json(msg.data)
        except CodecError as e:
            self.get_logger().error(f"dropped malformed message on {c.EPISODE.name}: {e}")
            return
        body = event.to_dict()
        if event.event is EpisodeEvent.BEGIN and now <= 0:
            self._pending = data  # no sim time yet (a restarted recorder): open at the first
        elif event.event is EpisodeEvent.BEGIN:
            self.begin(body, now, data)
        else:
            if self.writer is not None:
                self._write(c.EPISODE.name, now, data)
            self.end(body, now)

    def begin(self, body: dict[str, Any], now: int, event: bytes) -> None:
        """Open the bag of a new episode."""
        if self.writer is not None:
            old = self.writer.summary.episode_id
            self.writer.abort(f"superseded by episode {body['episode_id']}")
            self.get_logger().warning(f"{old}: no END before the next BEGIN; marked incomplete")
            self.writer = None
        try:
            summary = opening_summary(body, now)
        except EpisodeError as e:
            self.get_logger().error(f"ignoring BEGIN: {e}")
            self.publish_status("error", episode_id=body.get("episode_id"), reason=str(e))
            return
        path = self.out_dir / summary.episode_id
        try:
            self.writer = EpisodeBagWriter(
                path, summary, [(t.name, t.type, t.qos) for t in self.topics],
                compression=self.config.compression)
        except BagError as e:
            self.get_logger().error(str(e))
            self.publish_status("error", episode_id=summary.episode_id, reason=str(e))
            return
        self._transitions = [(now, self._stage)]
        self.continuity.reset()
        for name, data in self._latched.items():
            self._write(name, now, data)
        self._write(c.EPISODE.name, now, event)
        for name, (stamp, data) in self._last.items():
            if stamp == now:  # published at BEGIN but served before it
                self._write(name, now, data)
                self.continuity.add(name, now)
        self.publish_status("recording", episode_id=summary.episode_id, bag=str(path))
        self.get_logger().info(f"{summary.episode_id}: recording")

    def end(self, body: dict[str, Any], now: int) -> None:
        """Close the bag of the current episode with its outcome."""
        writer = self.writer
        if writer is None or writer.summary.episode_id != body["episode_id"]:
            self.get_logger().error(f"END of {body['episode_id']} without its BEGIN; ignored")
            return
        self.writer = None
        summary = writer.summary
        segments = segments_from_transitions(self._transitions, summary.start_ns, now)
        holes = self.continuity.holes(summary.start_ns)
        reason = holes_reason(holes, summary.start_ns)
        final, status = closing_outcome(summary, body, segments, now,
                                        [h.to_dict() for h in holes], reason)
        if holes:
            self.get_logger().error(f"{summary.episode_id}: {reason}; kept as incomplete")
        try:
            closed = writer.close(final, self.out_dir if self.config.index else None, status)
        except BagError as e:
            self.fail(str(e))
            return
        total = sum(writer.counts.values())
        self.publish_status("idle", episode_id=closed.episode_id, bag=str(writer.path),
                            messages=total, holes=len(holes), reason=reason)
        self.get_logger().info(f"{closed.episode_id}: closed, {total} messages, "
                               f"{writer.bytes / 1e6:.1f} MB, stages "
                               f"{'/'.join(s.stage.value for s in segments) or '-'}")

    def fail(self, reason: str) -> None:
        """A write failed: keep what is on disk, mark the bag incomplete, report one line."""
        writer, self.writer = self.writer, None
        if writer is not None:
            writer.abort(reason)
        self.get_logger().error(reason)
        self.publish_status("error", episode_id=writer.summary.episode_id if writer else None,
                            reason=reason)

    def destroy_node(self) -> None:
        if self.writer is not None:
            self.writer.abort(SHUT_DOWN)
            self.writer = None
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(RecorderNode, "recorder", args))


if __name__ == "__main__":
    main()
