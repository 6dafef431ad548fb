"""The planner's Move action against a real sim: a malformed goal is rejected with its reason
logged, a canceled goal stops the arm and says so, a task-side client that times out cancels
its goal, and a restarted planner starts with no goal (nothing replays an old request to it)."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
from action_msgs.msg import GoalStatus
from craft_msgs.action import Move
from rclpy.action import ActionClient

from craft_ros import task
from craft_ros.motion import MotionKind, MotionRequest, MotionState, MotionStatus
from launch_py.description import LaunchDescription, NodeSpec, OnExit
from launch_py.graphs import collection_sim
from launch_py.launcher import Launcher
from msgs_py import contract as c
from msgs_py.messages import from_time
from nodes.common import UP_MARK, LoopNode, NodeTimeoutError
from nodes.motion_client import MotionClient
from nodes.poses import pose_of
from tests.conftest import Probe

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


class Graph:
    """Sim and planner (restarted when it dies), and a probe as the planner's client."""

    def __init__(self, log_dir: Path) -> None:
        sim = collection_sim()
        sim = NodeSpec(sim.module, sim.name, parameter_files=sim.parameter_files,
                       parameters={**sim.parameters, "cameras_enabled": False,
                                   "real_time_factor": 1.0},  # a wall timeout to race
                       use_sim_time=False)
        planner = NodeSpec("nodes.planner_node", "planner", on_exit=OnExit.RESTART)
        self.launcher = Launcher(LaunchDescription("planner_goals", (sim, planner)),
                                 log_dir=log_dir).start()
        self.probe = Probe(self.launcher.domain_id, name="move_probe")
        self.client = ActionClient(self.probe.node, Move, c.MOVE.name)
        self.joints = self.probe.subscribe(c.JOINT_STATES)
        self.ee = self.probe.subscribe(c.EE_POSE)
        self.goal_records = self.probe.subscribe(c.MOTION_GOAL_RECORD)
        self.status_records = self.probe.subscribe(c.MOTION_STATUS_RECORD)
        assert self.probe.spin_until(
            lambda: bool(self.joints) and bool(self.ee) and self.client.server_is_ready(), 120)

    def log(self) -> str:
        return (self.launcher.log_dir / "planner.log").read_text()

    def q(self) -> list[float]:
        msg = self.joints[-1]
        index = {n: i for i, n in enumerate(msg.name)}
        return [float(msg.position[index[j]]) for j in c.ARM_JOINTS]

    def goal(self, delta: float, speed: float = 1.0, **fields: Any) -> Move.Goal:
        """A free motion turning joint 1 by delta (a known joint goal)."""
        q = self.q()
        q[0] += delta
        goal = Move.Goal(kind=Move.Goal.FREE, target=self.ee[-1].pose, joint_goal=q, speed=speed)
        for name, value in fields.items():
            setattr(goal, name, value)
        return goal

    def send(self, goal: Move.Goal, feedback: list[Any] | None = None) -> Any:
        """The goal handle once the planner answered (accepted or not)."""
        sent = self.client.send_goal_async(
            goal, feedback_callback=None if feedback is None else feedback.append)
        assert self.probe.spin_until(sent.done, 60)
        return sent.result()

    def result(self, handle: Any, timeout: float = 120) -> Any:
        done = handle.get_result_async()
        assert self.probe.spin_until(done.done, timeout)
        return done.result()

    def statuses(self, request_id: str) -> list[MotionStatus]:
        records = (MotionStatus.from_json(m.data) for m in self.status_records)
        return [s for s in records if s.request_id == request_id]

    def servers(self, topic: str) -> set[bytes]:
        """The endpoints publishing a topic, by gid."""
        return {bytes(i.endpoint_gid) for i in self.probe.node.get_publishers_info_by_topic(topic)}

    def close(self) -> None:
        self.probe.close()
        self.launcher.shutdown(grace=3.0)


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Graph]:
    g = Graph(tmp_path_factory.mktemp("planner_goals") / "logs")
    try:
        yield g
    finally:
        g.close()


def test_a_malformed_goal_is_rejected_with_its_reason_logged(graph: Graph) -> None:
    teleport = graph.send(graph.goal(0.2, kind="teleport"))
    too_fast = graph.send(graph.goal(0.2, speed=3.0))
    short = graph.send(graph.goal(0.2, joint_goal=[0.0, 0.1]))
    assert not teleport.accepted
    assert not too_fast.accepted
    assert not short.accepted
    assert graph.probe.spin_until(lambda: "joint_goal needs 7 values" in graph.log(), 30)
    log = graph.log()
    assert f"rejected goal on {c.MOVE.name}: MotionRequest.kind: 'teleport' is not one of" in log
    assert "speed must be in (0, 1], got 3.0" in log
    # The planner lives on and serves the next goal.
    handle = graph.send(graph.goal(0.2))
    assert handle.accepted
    done = graph.result(handle)
    assert done.status == GoalStatus.STATUS_SUCCEEDED, done.result.reason
    rid = bytes(handle.goal_id.uuid).hex()
    assert graph.probe.spin_until(lambda: len(graph.statuses(rid)) == 2, 30)
    assert [s.state for s in graph.statuses(rid)] == [MotionState.ACCEPTED,
                                                      MotionState.SUCCEEDED]
    assert "Traceback" not in graph.log()


def test_a_canceled_goal_stops_the_arm_and_says_canceled(graph: Graph) -> None:
    start = graph.q()[0]
    feedback: list[Any] = []
    handle = graph.send(graph.goal(1.2, speed=0.05), feedback)
    assert handle.accepted
    assert graph.probe.spin_until(lambda: bool(feedback), 60)  # planned: the arm moves
    assert feedback[0].feedback.duration_s > 2.0
    handle.cancel_goal_async()
    done = graph.result(handle)
    assert done.status == GoalStatus.STATUS_CANCELED
    assert "canceled" in done.result.reason
    rid = bytes(handle.goal_id.uuid).hex()
    assert graph.probe.spin_until(lambda: len(graph.statuses(rid)) == 2, 30)
    assert [s.state for s in graph.statuses(rid)] == [MotionState.ACCEPTED,
                                                      MotionState.CANCELED]
    # The arm holds short of the goal: half a sim second later it has not moved on.
    stopped, stamp = graph.q()[0], from_time(graph.joints[-1].header.stamp)
    assert abs(stopped - (start + 1.2)) > 0.3
    assert graph.probe.spin_until(
        lambda: from_time(graph.joints[-1].header.stamp) > stamp + 500_000_000, 60)
    assert abs(graph.q()[0] - stopped) < 0.01
    handle = graph.send(graph.goal(-0.2))  # and the next goal is served
    assert graph.result(handle).status == GoalStatus.STATUS_SUCCEEDED


def test_a_client_that_times_out_cancels_its_goal(graph: Graph) -> None:
    """The task side's MotionClient, given up waiting, leaves no goal running."""
    rclpy.init(domain_id=graph.launcher.domain_id)
    node = LoopNode("impatient_client")
    try:
        client = MotionClient(node, timeout_s=0.5)
        client.wait_served(30.0)
        q = graph.q()
        q[0] += 2.0  # seconds of motion
        with pytest.raises(NodeTimeoutError):
            client.move(task.Move(MotionKind.FREE, pose_of(graph.ee[-1]), tuple(q)),
                        task.Timings())
    finally:
        node.destroy_node()
        rclpy.shutdown()

    def ended() -> list[MotionStatus]:
        goals = (MotionRequest.from_json(m.data) for m in graph.goal_records)
        ids = [g.request_id for g in goals if g.joint_goal == tuple(q)]
        return [s for i in ids for s in graph.statuses(i) if s.state is not MotionState.ACCEPTED]

    assert graph.probe.spin_until(lambda: bool(ended()), 60)
    assert [s.state for s in ended()] == [MotionState.CANCELED], ended()


def test_a_restarted_planner_does_not_replay_an_old_goal(graph: Graph) -> None:
    old = graph.send(graph.goal(0.2))
    assert graph.result(old).status == GoalStatus.STATUS_SUCCEEDED
    pid = graph.launcher.pid("planner")
    assert pid is not None
    status_topic = f"{c.MOVE.name}/_action/status"
    dead = graph.servers(status_topic)
    assert len(dead) == 1
    os.kill(pid, signal.SIGKILL)
    assert graph.probe.spin_until(
        lambda: graph.launcher.poll() is None and graph.log().count(UP_MARK) == 2, 120)
    assert graph.launcher.pid("planner") != pid
    before = len(graph.goal_records)
    # A killed server stays discovered until its lease runs out: a goal sent before the new
    # one is matched would go to the dead one. Wait until only the new one is there.
    assert graph.probe.spin_until(
        lambda: len(graph.servers(status_topic) - dead) == 1
        and not graph.servers(status_topic) & dead and graph.client.server_is_ready(), 90)
    new = graph.send(graph.goal(-0.2))
    assert new.accepted
    assert graph.result(new).status == GoalStatus.STATUS_SUCCEEDED
    served = [MotionRequest.from_json(m.data).request_id for m in graph.goal_records[before:]]
    assert served == [bytes(new.goal_id.uuid).hex()]  # the old goal came back to nobody
