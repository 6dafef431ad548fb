"""Record small real episode bags with the sim + recorder graph and a scripted task side."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from std_msgs.msg import Float64, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from craft_ros.episode import EpisodeSummary, begin_event, end_event
from craft_ros.types import EpisodeKind, Split, Stage
from launch_py.description import LaunchDescription
from launch_py.launcher import Launcher
from msgs_py import contract as c
from msgs_py.messages import from_time, json_string, to_time
from nodes.common import qos_profile
from tests.conftest import Probe


class ScriptedTask:
    """The probe as task manager: stages, instruction, episodes, a small arm motion, gripper."""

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

    def wait_state(self, state: str, episode_id: str) -> None:
        def ok() -> bool:
            s = json.loads(self.status[-1].data)
            return s["state"] == state and s.get("episode_id") == episode_id
        assert self.probe.spin_until(ok, timeout=60), self.status[-1].data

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

    def begin(self, episode_id: str, kind: EpisodeKind, target: str) -> None:
        label = target.replace("_", " ")
        summary = EpisodeSummary(episode_id, kind, seed=0, split=Split.TRAIN, target=target,
                                 instruction=f"pick up the {label}")
        self.pub[c.INSTRUCTION.name].publish(String(data=summary.instruction))
        self.pub[c.STAGE.name].publish(String(data=Stage.SRP.value))
        self.pub[c.EPISODE.name].publish(json_string(begin_event(summary)))
        self.wait_state("recording", episode_id)

    def end(self, episode_id: str) -> None:
        self.pub[c.EPISODE.name].publish(json_string(end_event(episode_id, True, 1.0)))
        self.wait_state("idle", episode_id)
        self.pub[c.STAGE.name].publish(String(data=Stage.IDLE.value))

    def full_episode(self, episode_id: str, target: str, srp: float, pip: float,
                     after: float, delta: float) -> None:
        """SRP (arm moving), PIP (gripper closes), SRP again (gripper opens)."""
        self.begin(episode_id, EpisodeKind.FULL, target)
        self.move_arm(delta, srp + pip)
        self.spin_sim(srp)
        self.pub[c.STAGE.name].publish(String(data=Stage.PIP.value))
        self.gripper.publish(Float64(data=c.GRIPPER_CLOSED_WIDTH))
        self.spin_sim(pip)
        self.pub[c.STAGE.name].publish(String(data=Stage.SRP.value))
        self.gripper.publish(Float64(data=c.GRIPPER_OPEN_WIDTH))
        self.spin_sim(after)
        self.end(episode_id)

    def srp_episode(self, episode_id: str, target: str, seconds: float, delta: float) -> None:
        """SRP only: the arm moves, the gripper stays open."""
        self.begin(episode_id, EpisodeKind.SRP, target)
        self.move_arm(delta, seconds)
        self.spin_sim(seconds)
        self.end(episode_id)


@contextmanager
def running(desc: LaunchDescription, log_dir: Path) -> Iterator[ScriptedTask]:
    """A graph with a scripted task side; shut down afterwards."""
    launcher = Launcher(desc, log_dir=log_dir).start()
    probe = None
    try:
        probe = Probe(launcher.domain_id, name="mixprobe")
        yield ScriptedTask(probe)
    finally:
        if probe is not None:
            probe.close()
        launcher.shutdown(grace=3.0)


def move_bags(src: Path, dst: Path, names: list[str]) -> list[Path]:
    """Move recorded bag directories into dst (bags are self-contained)."""
    dst.mkdir(parents=True, exist_ok=True)
    out = []
    for name in names:
        shutil.move(str(src / name), str(dst / name))
        out.append(dst / name)
    return out
