"""Malformed messages on every JSON String topic a node reads, and malformed goals to every
craft action and service: each node logs and drops (or rejects) them, and lives on.

A real collection graph (sim, recorder, planner, grasp executor, task manager, plus the
approach sampler) records one episode while a probe floods every JSON topic with garbage and
sends malformed Move and Grasp goals and SampleApproach requests. The episode must still
complete and verify, no node may die, every subscriber must have logged the drop with the
topic's name, every malformed goal must be rejected (the reason logged by its server), and
the sampler must still answer a valid request.
"""

from __future__ import annotations

import io
import json
import time

import pytest
from craft_msgs.action import Grasp, Move
from craft_msgs.srv import SampleApproach
from geometry_msgs.msg import Pose
from rclpy.action import ActionClient
from std_msgs.msg import String

from craft_ros.bags.reader import verify_bag
from craft_ros.types import EpisodeKind
from launch_py.description import LaunchDescription, NodeSpec
from launch_py.graphs import collect_full_graph
from launch_py.launcher import ExitReason
from msgs_py import contract as c
from nodes.common import qos_profile
from runs.collection import CollectConfig, ensure_labels
from tests.conftest import subscribed_topics_when_up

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
    "task_manager": (c.RECORDER_STATUS,),
    "approach_sampler": (c.DETECTION,),
}
NAN = float("nan")


def pose(x: float = 0.4, w: float = 1.0) -> Pose:
    p = Pose()
    p.position.x, p.position.z, p.orientation.w = x, 0.3, w
    return p


BAD_MOVES = (
    Move.Goal(kind="teleport", target=pose()),
    Move.Goal(kind="", target=pose()),
    Move.Goal(kind="free", target=pose(x=NAN)),
    Move.Goal(kind="free", target=pose(w=0.0)),  # zero quaternion
    Move.Goal(kind="linear", target=pose(), speed=0.0),
    Move.Goal(kind="linear", target=pose(), speed=NAN),
    Move.Goal(kind="free", target=pose(), joint_goal=[0.0, 1.0, 2.0]),
    Move.Goal(kind="free", target=pose(), joint_goal=[float("inf")] * 7),
    Move.Goal(kind="free", target=pose(), gripper_width=-1.0),
)
BAD_GRASPS = (
    Grasp.Goal(grasp=pose(x=NAN), target="red_cube"),
    Grasp.Goal(grasp=pose(), target=""),
    Grasp.Goal(grasp=pose(), target="red_cube", lift_height=-1.0),
    Grasp.Goal(grasp=pose(), target="red_cube", close_width=NAN),
)
BAD_SAMPLES = (SampleApproach.Request(seed=[-1]),)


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
    move = ActionClient(probe.node, Move, c.MOVE.name)
    grasp = ActionClient(probe.node, Grasp, c.GRASP.name)
    sampler = probe.node.create_client(SampleApproach, c.SAMPLE_APPROACH.name)
    servers = ("planner", "grasp_executor", "approach_sampler")
    assert probe.spin_until(lambda: move.server_is_ready() and grasp.server_is_ready()
                            and sampler.service_is_ready() and all(
                                subscribed_topics_when_up(launcher, n) for n in servers), 120)
    goals: list = []
    answers: list = []
    deadline = time.monotonic() + 600
    rounds = 0
    while launcher.poll() is None and time.monotonic() < deadline:
        if rounds < 3:  # a few floods during the episode; then let it finish
            for topic in topics:
                for text in GARBAGE:
                    pubs[topic.name].publish(String(data=text))
            goals += [move.send_goal_async(g) for g in BAD_MOVES]
            goals += [grasp.send_goal_async(g) for g in BAD_GRASPS]
            answers += [sampler.call_async(r) for r in BAD_SAMPLES]
            rounds += 1
            if rounds == 3:  # the sampler still serves a valid request after the garbage
                valid = sampler.call_async(SampleApproach.Request())
        probe.spin_for(1.0)
    reason = launcher.poll()
    assert reason is ExitReason.CLEAN, "\n".join(launcher.events[-3:])
    alive = {n for n, p in launcher.processes.items() if p.returncode is None}
    assert alive == {"sim", "recorder", "planner", "grasp_executor", "approach_sampler"}, \
        launcher.events
    bag = out / "ep_train_000000"
    assert verify_bag(bag).ok, verify_bag(bag).problems
    assert probe.spin_until(lambda: all(f.done() for f in (valid, *goals, *answers)), 60)
    assert not [f for f in goals if f.result().accepted]
    assert not [f for f in answers if f.result().ok]
    assert all("malformed request" in f.result().reason for f in answers)
    assert valid.result().reason  # answered (no detector here: no detection to sample from)
    for node, node_topics in SUBSCRIBERS.items():
        log = (launcher.log_dir / f"{node}.log").read_text()
        assert "Traceback" not in log, (node, log[-2000:])
        for topic in node_topics:
            assert f"dropped malformed message on {topic.name}" in log, (node, topic.name)
    for node, problem in (("planner", f"rejected goal on {c.MOVE.name}"),
                          ("grasp_executor", f"rejected goal on {c.GRASP.name}"),
                          ("approach_sampler", f"refused request on {c.SAMPLE_APPROACH.name}")):
        log = (launcher.log_dir / f"{node}.log").read_text()
        assert "Traceback" not in log, (node, log[-2000:])
        assert log.count(problem) >= 3, (node, problem)
