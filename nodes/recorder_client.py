"""Episodes as the task side announces them: instruction, stage, BEGIN/END, and the recorder's
confirmation of each."""

from __future__ import annotations

from typing import Any

from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from craft_ros.episode import (
    EpisodeSummary,
    RecorderState,
    RecorderStatus,
    begin_event,
    end_event,
)
from craft_ros.types import Stage
from msgs_py import contract as c
from msgs_py.messages import from_time, json_string
from nodes.common import (
    FatalNodeError,
    LoopNode,
    message_subscription,
    publisher,
    subscription,
)


class RecorderError(FatalNodeError):
    """The recorder cannot open or write a bag (a full disk, say): collecting more is futile."""


class RecorderClient:
    """Publishes /craft/instruction, /craft/stage and /craft/episode; with record (a recorder
    in the graph), BEGIN and END wait until the recorder confirms, and a recorder that fails
    mid-episode stops every wait of the node (its bag is already marked incomplete, and
    further motions would record nothing)."""

    def __init__(self, node: LoopNode, timeout_s: float, record: bool = True) -> None:
        self.node = node
        self.timeout_s = timeout_s
        self.record = record
        self.stage = Stage.IDLE
        self.status = RecorderStatus(RecorderState.IDLE)
        self.pub_stage = publisher(node, c.STAGE)
        self.pub_instruction = publisher(node, c.INSTRUCTION)
        self.pub_episode = publisher(node, c.EPISODE)
        message_subscription(node, c.RECORDER_STATUS, RecorderStatus, self._on_status)
        self.progress_ns = 0
        subscription(node, c.RECORDER_PROGRESS, self._on_progress)
        self._open = ""  # the episode the recorder is writing
        node.wait_guards.append(self.check)

    def _on_status(self, status: RecorderStatus) -> None:
        self.status = status

    def _on_progress(self, msg: Clock) -> None:
        self.progress_ns = max(self.progress_ns, from_time(msg.clock))

    def wait_hearing_sim(self) -> None:
        """With record, wait until the recorder has sim time: one that came up late, after
        the sim was held, would otherwise open an episode at time 0."""
        if self.record:
            self.node.spin_until(lambda: self.progress_ns > 0, 60.0,
                                 "the recorder to hear the sim")

    def check(self) -> None:
        """RecorderError if the recorder failed while writing the open episode."""
        r = self.status
        if self._open and r.state is RecorderState.ERROR and r.episode_id == self._open:
            raise RecorderError(f"recorder could not write {self._open}: {r.reason}")

    def listeners(self) -> tuple[int, int]:
        """How many subscribers /craft/episode and /craft/instruction have matched."""
        return (self.pub_episode.get_subscription_count(),
                self.pub_instruction.get_subscription_count())

    def set_stage(self, stage: Stage) -> None:
        """Publish a stage transition; with record, wait until the recorder has taken it.

        Called while the sim holds, so the transition lands at the same sim time in every
        run however late the recorder serves it.
        """
        self.stage = stage
        self.pub_stage.publish(String(data=stage.value))
        if self.record:
            self.node.spin_until(lambda: self.status.stage is stage, self.timeout_s,
                                 f"the recorder to enter {stage.value}")

    def announce(self, instruction: str) -> None:
        """Publish the next episode's instruction ahead of it (latched; the bag starts with
        it): the detector grounds it before anything is recorded."""
        self.pub_instruction.publish(String(data=instruction))

    def begin(self, summary: EpisodeSummary) -> None:
        """Publish the instruction, enter SRP and announce the episode; with record, wait
        until the recorder records it."""
        self.pub_instruction.publish(String(data=summary.instruction))
        self.set_stage(Stage.SRP)
        self.pub_episode.publish(json_string(begin_event(summary)))
        if not self.record:
            return
        eid = summary.episode_id
        self.node.spin_until(lambda: self.status.episode_id == eid
                             and self.status.state is not RecorderState.IDLE,
                             self.timeout_s, f"the recorder to open {eid}")
        if self.status.state is RecorderState.ERROR:
            raise RecorderError(f"recorder refused {eid}: {self.status.reason}")
        self._open = eid

    def end(self, summary: EpisodeSummary, success: bool | None, score: float | None,
            **info: Any) -> RecorderStatus:
        """Close the episode with its outcome; with record, wait until the recorder has
        written it. The recorder's status: `holes` > 0 when data went missing (the bag is
        kept as incomplete and the scene should be collected again)."""
        eid = summary.episode_id
        self._open = ""
        self.pub_episode.publish(json_string(end_event(eid, success, score, **info)))
        if not self.record:
            self.set_stage(Stage.IDLE)
            return RecorderStatus(RecorderState.IDLE, eid)
        self.node.spin_until(lambda: self.status.episode_id == eid
                             and self.status.state is not RecorderState.RECORDING,
                             self.timeout_s, f"the recorder to close {eid}")
        closed = self.status
        self.set_stage(Stage.IDLE)
        if closed.state is RecorderState.ERROR:
            raise RecorderError(f"recorder could not write {eid}: {closed.reason}")
        if closed.holes:
            self.node.get_logger().warning(f"{eid}: {closed.reason}; collecting it again")
        return closed
