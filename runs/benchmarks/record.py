"""`craft bench record`: what the recorder sustains without loss, against the raw-writer bound,
and what each chunk compression costs (bytes per sim second, recorder CPU) side by side."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from craft_ros.bags.reader import bag_info, cdr_stamp_ns, iter_raw, verify_bag
from craft_ros.bags.writer import Compression, EpisodeBagWriter
from craft_ros.episode import EpisodeSummary, begin_event, end_event
from craft_ros.errors import CraftError
from craft_ros.types import EpisodeKind, Split, Stage
from launch_py.graphs import record_graph
from launch_py.launcher import Launcher
from msgs_py import contract as c
from msgs_py.messages import from_time, json_string, msg_class
from nodes.common import qos_profile

PERIOD_STEPS = {c.CLOCK.name: 1, c.JOINT_STATES.name: 2, c.EE_POSE.name: 2,
                **{t: 8 for cam in c.CAMERAS
                   for t in (c.color_topic(cam), c.depth_topic(cam), c.info_topic(cam))}}


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class _TaskClient:
    """Minimal task side: announces one episode and waits for the recorder."""

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("bench_task", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.pub = {t.name: self.node.create_publisher(String, t.name, qos_profile(t.qos))
                    for t in (c.STAGE, c.INSTRUCTION, c.EPISODE)}
        self.status: list[Any] = []
        self.clock: list[Any] = []
        for topic, store in ((c.RECORDER_STATUS, self.status), (c.CLOCK, self.clock)):
            self.node.create_subscription(msg_class(topic.type), topic.name, store.append,
                                          qos_profile(topic.qos))

    def spin_until(self, done: Any, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                raise CraftError("benchmark graph did not respond in time")
            self.executor.spin_once(timeout_sec=0.05)
            if len(self.clock) > 1000:
                del self.clock[:-10]

    def state(self) -> dict[str, Any]:
        return dict(json.loads(self.status[-1].data)) if self.status else {}

    def now(self) -> int:
        return from_time(self.clock[-1].clock) if self.clock else 0

    def episode(self, episode_id: str, sim_seconds: float) -> float:
        """Record one episode of sim_seconds; wall seconds between BEGIN and closed bag."""
        self.spin_until(lambda: bool(self.status) and len(self.clock) > 5, 120)
        summary = EpisodeSummary(episode_id, EpisodeKind.SRP, 0, Split.TRAIN, "red_cube",
                                 "pick up the red cube")
        self.pub[c.INSTRUCTION.name].publish(String(data=summary.instruction))
        self.pub[c.STAGE.name].publish(String(data=Stage.SRP.value))
        t0 = time.monotonic()
        self.pub[c.EPISODE.name].publish(json_string(begin_event(summary)))
        self.spin_until(lambda: self.state().get("state") == "recording", 60)
        start = self.now()
        self.spin_until(lambda: self.now() - start >= sim_seconds * 1e9, 600)
        self.pub[c.EPISODE.name].publish(json_string(end_event(episode_id, True, 1.0)))
        self.spin_until(lambda: self.state().get("state") == "idle"
                        and self.state().get("episode_id") == episode_id, 60)
        return time.monotonic() - t0

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _losses(bag: Path) -> dict[str, int]:
    """Missing messages per fixed-rate stream, from gaps in their stamps."""
    stamps: dict[str, list[int]] = {t: [] for t in PERIOD_STEPS}
    for m in iter_raw(bag, tuple(PERIOD_STEPS)):
        stamps[m.topic].append(cdr_stamp_ns(m.data))
    step = 1_000_000_000 // 240
    out = {}
    for topic, s in stamps.items():
        if len(s) < 2:
            continue
        period = PERIOD_STEPS[topic] * step
        out[topic] = round((s[-1] - s[0]) / period) + 1 - len(s)
    return out


def _raw_writer_bound(bag: Path, scratch: Path, compression: Compression) -> dict[str, float]:
    """The same messages written by the bag writer in one process, nothing else running."""
    messages = list(iter_raw(bag))
    info = bag_info(bag)
    topics = [(t.name, t.type, c.TOPICS_BY_NAME[t.name].qos if t.name in c.TOPICS_BY_NAME
               else c.SENSOR_QOS) for t in info.topics]
    assert info.summary is not None
    t0 = time.perf_counter()
    writer = EpisodeBagWriter(scratch / f"bound_{compression.value}", info.summary, topics,
                              compression=compression)
    for m in messages:
        writer.write(m.topic, m.log_ns, m.data)
    writer.close(info.summary)
    wall = time.perf_counter() - t0
    total = sum(len(m.data) for m in messages)
    return {"messages_per_s": len(messages) / wall, "mb_per_s": total / 1e6 / wall}


def bench_record(sim_seconds: float = 10.0, cameras: bool = True,
                 compression: Compression = Compression.ZSTD) -> dict[str, Any]:
    """Record one episode with the sim at full speed; loss, rates, CPU, bytes, bound."""
    scratch = Path(tempfile.mkdtemp(prefix="craft-bench-record-"))
    try:
        desc = record_graph(str(scratch / "bags")).with_overrides(
            "sim", cameras_enabled=cameras, real_time_factor=0.0).with_overrides(
            "recorder", compression=compression.value)
        launcher = Launcher(desc, log_dir=scratch / "logs").start()
        client = _TaskClient(launcher.domain_id)
        try:
            client.spin_until(lambda: bool(client.status), 120)
            pid = launcher.processes["recorder"].popen.pid
            cpu0 = _cpu_seconds(pid)
            wall = client.episode("bench_record", sim_seconds)
            cpu = _cpu_seconds(pid) - cpu0
        finally:
            client.close()
            launcher.shutdown(grace=3.0)
        bag = scratch / "bags" / "bench_record"
        report = verify_bag(bag)
        info = bag_info(bag)
        n = sum(t.count for t in info.topics)
        payload = sum(len(m.data) for m in iter_raw(bag))
        losses = _losses(bag)
        bound = _raw_writer_bound(bag, scratch, compression)
        mb_s = payload / 1e6 / wall
        return {
            "benchmark": "record",
            "compression": compression.value,
            "chunk_compression_seen": info.compression,
            "cameras": cameras,
            "sim_seconds": sim_seconds,
            "wall_seconds": wall,
            "realtime_factor": sim_seconds / wall,
            "messages": n,
            "messages_lost": sum(losses.values()),
            "losses_by_topic": losses,
            "bag_verifies": report.ok,
            "messages_per_s": n / wall,
            "mb_per_s": mb_s,
            "recorder_cpu_share": cpu / wall,
            "recorder_cpu_s_per_sim_s": cpu / sim_seconds,
            "bytes_per_episode": info.size_bytes,
            "payload_bytes": payload,
            "bytes_per_sim_second": info.size_bytes / sim_seconds,
            "raw_writer_bound": bound,
            "ratio_mb_per_s_to_bound": mb_s / bound["mb_per_s"],
            "ratio_messages_per_s_to_bound": n / wall / bound["messages_per_s"],
            "topic_rates_hz": {t.name: round(t.rate_hz, 2) for t in info.topics if t.count > 1},
        }
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def bench_record_modes(modes: tuple[Compression, ...], sim_seconds: float = 10.0,
                       cameras: bool = True) -> dict[str, Any]:
    """bench_record once per compression mode in one run, and each against the first
    (uncompressed, when "none" is among the modes): size ratio and CPU difference."""
    runs = {m.value: bench_record(sim_seconds, cameras, m) for m in modes}
    ref_name = Compression.NONE.value if Compression.NONE.value in runs else modes[0].value
    ref = runs[ref_name]
    table = {}
    for name, r in runs.items():
        table[name] = {
            "bytes_per_sim_second": round(r["bytes_per_sim_second"]),
            "recorder_cpu_share": round(r["recorder_cpu_share"], 4),
            "recorder_cpu_s_per_sim_s": round(r["recorder_cpu_s_per_sim_s"], 4),
            "realtime_factor": round(r["realtime_factor"], 3),
            "smaller_than_" + ref_name: round(ref["bytes_per_sim_second"]
                                              / r["bytes_per_sim_second"], 2),
            "cpu_pp_vs_" + ref_name: round(100 * (r["recorder_cpu_share"]
                                                  - ref["recorder_cpu_share"]), 2),
            "messages_lost": r["messages_lost"],
            "bag_verifies": r["bag_verifies"],
            "raw_writer_mb_per_s": round(r["raw_writer_bound"]["mb_per_s"], 1),
        }
    return {"benchmark": "record_modes", "reference": ref_name, "cameras": cameras,
            "sim_seconds": sim_seconds, "table": table, "runs": runs,
            "goal": {"smaller_at_least": 3.0, "cpu_pp_at_most": 5.0}}
