"""The sim's back-pressure: the nodes it must not outrun, and how it holds for them.

Nodes that must see every step (recorder, policy, motion nodes, detector) report the sim time
they reached; the sim never steps past a pacer's progress plus its lead. It never runs free of
a pacer that is still there: one whose topic lost every publisher (its node died) is let go,
one whose progress has not moved for stall_timeout_s while the sim holds for it is treated as
dead (StalledNodeError: the sim exits and the graph is restarted, so no bag is recorded with a
gap).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from craft_ros.sim_schedule import Pacer
from msgs_py import contract as c
from msgs_py import messages as m
from nodes.common import StalledNodeError, qos_profile, stall_message
from nodes.sim_config import SimNodeConfig


class PacerGate:
    """The pacers of one sim node (those with a lead > 0), subscribed on its node."""

    def __init__(self, node: Node, cfg: SimNodeConfig) -> None:
        self.node, self.cfg = node, cfg
        self.pacers = [Pacer(t.name, int(lead * 1e9)) for t, lead in (
            (c.RECORDER_PROGRESS, cfg.recorder_lead_s), (c.POLICY_PROGRESS, cfg.policy_lead_s),
            (c.MOTION_PROGRESS, cfg.motion_lead_s), (c.DETECTOR_PROGRESS, cfg.detector_lead_s))
            if lead > 0]
        for pacer in self.pacers:
            node.create_subscription(Clock, pacer.topic, functools.partial(_progress, pacer),
                                     qos_profile(c.RECORDER_PROGRESS.qos))
        self.wait_s = 0.0  # wall time spent holding

    def hold(self, executor: SingleThreadedExecutor, next_ns: int, step_ns: int,
             paused: Callable[[], bool]) -> None:
        """Hold while stepping to next_ns would take the sim past a live pacer's lead
        (StalledNodeError for a stalled one); return at once when paused."""
        log = self.node.get_logger()
        for pacer in self.pacers:
            since = time.monotonic()  # silence counts from here: a long pause is no silence
            warned = False
            while pacer.behind(next_ns, step_ns) and self.node.context.ok() and not paused():
                silent = time.monotonic() - max(pacer.wall, since)
                if silent > self.cfg.pacer_warn_s and not warned:
                    warned = True
                    if self.node.count_publishers(pacer.topic) == 0:
                        log.warning(f"{pacer.topic} has no publisher left; not waiting for it")
                        pacer.progress_ns = -1
                        break
                    log.warning(f"holding at {next_ns / 1e9:.3f} s for {pacer.topic}, stuck "
                                f"at {pacer.progress_ns / 1e9:.3f} s for {silent:.1f} s")
                if silent > self.cfg.stall_timeout_s:
                    names = sorted({i.node_name for i in
                                    self.node.get_publishers_info_by_topic(pacer.topic)})
                    raise StalledNodeError(stall_message(names, pacer.topic, silent,
                                                         pacer.progress_ns))
                t0 = time.perf_counter()
                executor.spin_once(timeout_sec=0.05)  # returns at the pacer's next message
                self.wait_s += time.perf_counter() - t0


def _progress(pacer: Pacer, msg: Clock) -> None:
    pacer.on_progress(m.from_time(msg.clock))
