"""Shared test machinery: real graphs on private ROS domains, and a probe node to watch them."""

from __future__ import annotations

import json
import os
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

# Discovery must stay on this machine; set before any rclpy context exists.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from craft_ros.episode import EpisodeSummary, begin_event, end_event
from craft_ros.types import EpisodeKind, Split, Stage
from launch_py.description import LaunchDescription
from launch_py.graphs import record_graph
from launch_py.launcher import Launcher
from msgs_py import contract as c
from msgs_py.contract import Topic
from msgs_py.messages import from_time, json_string, msg_class, to_time
from nodes.common import UP_MARK, qos_profile

GRAPH_FIXTURES = frozenset({"launch", "probe_factory", "recorded_bag"})


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Every test that starts real processes (through these fixtures) is a graph test."""
    for item in items:
        if GRAPH_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.graph)


def wait_for(done: Callable[[], bool], timeout: float, interval: float = 0.05) -> bool:
    """Poll done() until it holds or timeout (wall seconds) passes; its last value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if done():
            return True
        time.sleep(interval)
    return done()


def subscribed_topics_when_up(launcher: Launcher, name: str) -> int | None:
    """How many topics node `name` subscribes to, once its log says it is constructed."""
    log = launcher.processes[name].log_path
    text = log.read_text() if log.exists() else ""
    for line in text.splitlines():
        if UP_MARK in line:
            return int(line.split(UP_MARK)[1].split()[0])
    return None


class Probe:
    """A test-side rclpy node on a graph's domain that records what it receives."""

    def __init__(self, domain_id: int, name: str = "probe") -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[Any]] = defaultdict(list)
        self._subs: list[Any] = []

    def subscribe(self, topic: Topic, raw: bool = False) -> list[Any]:
        """Record every message of a contract topic; returns the list that fills up."""
        store = self.received[topic.name]
        self._subs.append(self.node.create_subscription(
            msg_class(topic.type), topic.name, store.append, qos_profile(topic.qos), raw=raw))
        return store

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until done() is true or timeout (wall seconds) passes."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def spin_for(self, seconds: float) -> None:
        """Spin for a while."""
        self.spin_until(lambda: False, seconds)

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 20.0) -> Any:
        """Call a service and wait for the response."""
        client = self.node.create_client(srv_type, name)
        if not self.spin_until(client.service_is_ready, timeout):
            raise TimeoutError(f"service {name} not available")
        future = client.call_async(request)
        if not self.spin_until(future.done, timeout):
            raise TimeoutError(f"service {name} did not answer")
        return future.result()

    def close(self) -> None:
        """Destroy the node and its context."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def launch(tmp_path: Path) -> Iterator[Callable[..., Launcher]]:
    """Start graphs (real processes) that are shut down after the test."""
    started: list[Launcher] = []

    def start(desc: LaunchDescription, **kwargs: Any) -> Launcher:
        kwargs.setdefault("log_dir", tmp_path / f"logs-{desc.name}-{len(started)}")
        launcher = Launcher(desc, **kwargs).start()
        started.append(launcher)
        return launcher

    yield start
    for launcher in started:
        launcher.shutdown(grace=3.0)


@pytest.fixture
def probe_factory() -> Iterator[Callable[[int], Probe]]:
    """Probe nodes on given domains, closed after the test."""
    probes: list[Probe] = []

    def make(domain_id: int) -> Probe:
        p = Probe(domain_id, name=f"probe{len(probes)}")
        probes.append(p)
        return p

    yield make
    for p in probes:
        p.close()


class TaskSide:
    """The probe as task manager: stages, instruction and episode events, and optionally a
    small arm motion and the gripper. The one scripted task side of the tests."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        node = probe.node
        self.pub = {t.name: node.create_publisher(String, t.name, qos_profile(t.qos))
                    for t in (c.STAGE, c.INSTRUCTION, c.EPISODE)}
        self.arm = node.create_publisher(JointTrajectory, c.ARM_TRAJECTORY.name,
                                         qos_profile(c.ARM_TRAJECTORY.qos))
        self.gripper = node.create_publisher(Float64, c.GRIPPER_COMMAND.name,
                                             qos_profile(c.GRIPPER_COMMAND.qos))
        self.status = probe.subscribe(c.RECORDER_STATUS)
        self.clock = probe.subscribe(c.CLOCK)
        self.joints = probe.subscribe(c.JOINT_STATES)
        self.scene = probe.subscribe(c.SIM_SCENE)
        assert probe.spin_until(lambda: bool(self.status) and bool(self.scene)
                                and len(self.clock) > 10 and bool(self.joints), timeout=60)

    def objects(self) -> list[str]:
        """Names of the objects in the current scene."""
        return [o["name"] for o in json.loads(self.scene[-1].data)["objects"]]

    def now(self) -> int:
        return from_time(self.clock[-1].clock)

    def spin_sim(self, seconds: float) -> None:
        t0 = self.now()
        assert self.probe.spin_until(lambda: self.now() - t0 >= seconds * 1e9, timeout=120)

    def state(self) -> dict:
        return json.loads(self.status[-1].data)

    def wait_state(self, state: str, episode_id: str) -> dict:
        ok = self.probe.spin_until(
            lambda: self.state()["state"] == state and self.state().get("episode_id") == episode_id,
            timeout=60)
        assert ok, self.state()
        return self.state()

    def stage(self, stage: Stage) -> None:
        """Publish a transition and wait until the recorder has taken it."""
        self.pub[c.STAGE.name].publish(String(data=stage.value))
        assert self.probe.spin_until(lambda: self.state().get("stage") == stage.value,
                                     timeout=60), self.state()

    def move_arm(self, delta: float, seconds: float) -> None:
        """Joint trajectory from the current arm position to one with joints 1 and 4 moved."""
        q0 = list(self.joints[-1].position[:7])
        q1 = list(q0)
        q1[0] += delta
        q1[3] += delta / 2
        msg = JointTrajectory(joint_names=list(c.ARM_JOINTS))
        msg.points = [
            JointTrajectoryPoint(positions=q0, time_from_start=to_time(0)),
            JointTrajectoryPoint(positions=q1, time_from_start=to_time(int(seconds * 1e9))),
        ]
        self.arm.publish(msg)

    def begin(self, episode_id: str, kind: EpisodeKind = EpisodeKind.FULL,
              target: str = "red_cube") -> None:
        label = target.replace("_", " ")
        summary = EpisodeSummary(episode_id, kind, seed=0, split=Split.TRAIN, target=target,
                                 instruction=f"pick up the {label}")
        self.pub[c.INSTRUCTION.name].publish(String(data=summary.instruction))
        self.stage(Stage.SRP)
        self.pub[c.EPISODE.name].publish(json_string(begin_event(summary)))
        self.wait_state("recording", episode_id)

    def end(self, episode_id: str) -> dict:
        self.pub[c.EPISODE.name].publish(json_string(end_event(episode_id, True, 1.0)))
        state = self.wait_state("idle", episode_id)
        self.stage(Stage.IDLE)
        return state

    def full_episode(self, episode_id: str, target: str = "red_cube", srp: float = 1.0,
                     pip: float = 1.0, after: float = 1.0, delta: float | None = None) -> None:
        """SRP, PIP, SRP for these sim seconds each. With delta, the arm moves through SRP and
        PIP (joints 1 and 4), the gripper closes in PIP and opens after it."""
        self.begin(episode_id, EpisodeKind.FULL, target)
        if delta is not None:
            self.move_arm(delta, srp + pip)
        self.spin_sim(srp)
        self.stage(Stage.PIP)
        if delta is not None:
            self.gripper.publish(Float64(data=c.GRIPPER_CLOSED_WIDTH))
        self.spin_sim(pip)
        self.stage(Stage.SRP)
        if delta is not None:
            self.gripper.publish(Float64(data=c.GRIPPER_OPEN_WIDTH))
        self.spin_sim(after)
        self.end(episode_id)

    def srp_episode(self, episode_id: str, target: str, seconds: float, delta: float) -> None:
        """SRP only: the arm moves, the gripper stays open."""
        self.begin(episode_id, EpisodeKind.SRP, target)
        self.move_arm(delta, seconds)
        self.spin_sim(seconds)
        self.end(episode_id)


@pytest.fixture(scope="session")
def recorded_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One full-stage episode recorded through the real sim + recorder graph (read-only)."""
    out = tmp_path_factory.mktemp("recorded") / "bags"
    launcher = Launcher(record_graph(str(out)), log_dir=out.parent / "logs").start()
    probe = Probe(launcher.domain_id, name="fixture_probe")
    try:
        TaskSide(probe).full_episode("ep_fixture", srp=0.5, pip=0.5, after=0.5)
    finally:
        probe.close()
        launcher.shutdown(grace=3.0)
    return out / "ep_fixture"


def craft_inprocess(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    """Run `craft ...` in this process; (exit code, stdout, stderr)."""
    from craft_cli.main import main as craft_main

    code: object = 0
    try:
        craft_main([str(a) for a in argv])
    except SystemExit as e:
        code = e.code
    out = capsys.readouterr()
    return int(code or 0), out.out, out.err
