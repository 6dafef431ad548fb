"""Malformed messages on every JSON String topic: each node logs and drops them, and lives on.

A real collection graph (sim, recorder, planner, grasp executor, task manager, plus the
approach sampler) records one episode while a probe floods every JSON topic with garbage.
The episode must still complete and verify, no node may die, every subscriber must have
logged the drop with the topic's name, and the sampler must still answer a valid request.
"""

from __future__ import annotations

import contextlib
import io
import json
import time

import pytest
from std_msgs.msg import String

from craft_ros.approach import ApproachRequest, ApproachResult
from craft_ros.bags.reader import verify_bag
from craft_ros.codec import CodecError
from craft_ros.types import EpisodeKind
from launch_py.description import LaunchDescription, NodeSpec
from launch_py.graphs import collect_full_graph
from launch_py.launcher import ExitReason
from msgs_py import contract as c
from nodes.common import qos_profile
from runs.collection import CollectConfig, ensure_labels

pytestmark = pytest.mark.graph

GARBAGE = (
    "", "not json", "[]", "null", "{}", '{"request_id": 5}', "[" * 5000, "\uffff\u2603",
    '{"request_id": "x", "kind": "free", "target": {"position": [NaN, 0, 0], '
    '"orientation": [0, 0, 0, 1]}}',
    '{"request_id": "x", "state": "succeeded", "planning_s": "fast"}',
    '{"event": "begin", "episode_id": "../../etc/passwd", "kind": "full", "seed": 1, '
    '"split": "train"}',
    '{"event": "end", "episode_id": "ep_train_000000", "score": [1]}',
    '{"state": "idle", "episode_id": 3}',
    '{"stamp_ns": 1e30, "target": "red_cube", "found": true}',
    json.dumps({"request_id": "x", "ok": True}),
    "{" + '"a": 1, ' * 20000 + '"b": 2}',
)

# Who must log a drop for each topic (node name -> topics it subscribes to).
SUBSCRIBERS = {
    "recorder": (c.EPISODE,),
    "planner": (c.MOTION_REQUEST,),
    "grasp_executor": (c.GRASP_REQUEST,),
    "task_manager": (c.MOTION_STATUS, c.GRASP_STATUS, c.APPROACH_RESULT, c.RECORDER_STATUS),
    "approach_sampler": (c.APPROACH_REQUEST, c.DETECTION),
}


def answered(results: list[String]) -> set[str]:
    ids = set()
    for m in results:
        with contextlib.suppress(CodecError):  # the probe hears its own garbage too
            ids.add(ApproachResult.from_json(m.data).request_id)
    return ids


@pytest.mark.timeout(900)
def test_every_node_drops_malformed_messages_and_keeps_working(tmp_path, launch,
                                                               probe_factory):
    out = tmp_path / "bags"
    cfg = CollectConfig(mode=EpisodeKind.FULL, episodes=1, out=out)
    ensure_labels(cfg, echo=io.StringIO())
    full = collect_full_graph(str(out), episodes=1, first_seed=0,
                              grasp_cache=str(cfg.grasp_cache.resolve()))
    desc = LaunchDescription("fuzz", (*full.nodes,
                                      NodeSpec("nodes.approach_sampler_node",
                                               "approach_sampler",
                                               parameters={"detection_timeout_s": 2.0})))
    launcher = launch(desc)
    probe = probe_factory(launcher.domain_id)
    topics = [t for ts in SUBSCRIBERS.values() for t in ts]
    pubs = {t.name: probe.node.create_publisher(String, t.name, qos_profile(t.qos))
            for t in topics}
    results = probe.subscribe(c.APPROACH_RESULT)
    probe.spin_for(3.0)  # discovery
    deadline = time.monotonic() + 600
    rounds = 0
    while launcher.poll() is None and time.monotonic() < deadline:
        if rounds < 3:  # a few floods during the episode; then let it finish
            for topic in topics:
                for text in GARBAGE:
                    pubs[topic.name].publish(String(data=text))
            rounds += 1
            if rounds == 3:  # the sampler still serves a valid request after the garbage
                pubs[c.APPROACH_REQUEST.name].publish(
                    String(data=ApproachRequest("probe-1").to_json()))
        probe.spin_for(1.0)
    reason = launcher.poll()
    assert reason is ExitReason.CLEAN, "\n".join(launcher.events[-3:])
    alive = {n for n, p in launcher.processes.items() if p.returncode is None}
    assert alive == set(SUBSCRIBERS) - {"task_manager"} | {"sim"}, launcher.events
    bag = out / "ep_train_000000"
    assert verify_bag(bag).ok, verify_bag(bag).problems
    assert probe.spin_until(lambda: "probe-1" in answered(results), 60)
    for node, node_topics in SUBSCRIBERS.items():
        log = (launcher.log_dir / f"{node}.log").read_text()
        assert "Traceback" not in log, (node, log[-2000:])
        for topic in node_topics:
            assert f"dropped malformed message on {topic.name}" in log, (node, topic.name)
