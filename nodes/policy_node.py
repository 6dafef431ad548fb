"""policy node: a trained checkpoint driving the arm in closed loop on sim (or robot) time.

Inputs are what a real robot offers, never ground truth. Two kinds of checkpoint:
- state (the default policy): the TCP pose, the last gripper command this node gave, the
  target position the detector publishes on /craft/target and the instruction, assembled by
  craft_ros.observation exactly as for training. Every tick (rate_hz, the training data's step
  rate) it predicts a chunk of future TCP poses; chunks are temporally ensembled
  (craft_ros.ensemble) and the next `horizon` ensembled poses are commanded as one joint
  trajectory (IK from the current joints). A gripper change holds the arm until the fingers
  settle, as the training data does. The controllers are craft_ros.policy_control.
- vision: both cameras' RGB, joints and TCP pose; commands the pose at the end of the chunk.
It acts only while an episode runs (/craft/episode begin .. end).

Ticks are the joint states (with their TCP pose) stamped on the grid of rate_hz in robot time.
After each it reports that stamp on /craft/policy/progress; a sim in lockstep (policy_lead_s =
one period) holds at the next grid stamp until then, so every tick sees the same state and
its command lands at the same physics step in every run. A tick uses only inputs stamped
before it (the detection of an earlier table frame, images of an earlier camera frame) and,
for the target, none from before the episode began: those are the inputs that have surely
arrived, whatever the load.
"""


from __future__ import annotations

import functools
import sys
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from craft_ros.codec import CodecError
from craft_ros.episode import EpisodeEvent, EpisodeMessage
from craft_ros.errors import ConfigError, CraftError
from craft_ros.geometry import Pose
from craft_ros.policy_control import Command, StateController, VisionController
from craft_ros.ticks import TickGrid, newest_before
from craft_ros.trajectory import JointTrajectory
from craft_ros.types import PolicyKind
from msgs_py import contract as c
from msgs_py.contract import GRIPPER_CLOSED_WIDTH, GRIPPER_OPEN_WIDTH
from msgs_py.messages import from_time, image_array, to_time
from nodes.arm import trajectory_msg
from nodes.common import LoopNode, main_for, publisher, subscription
from nodes.parameters import declare_config
from nodes.poses import pose_of


@dataclass(frozen=True)
class PolicyNodeConfig:
    """Parameters of the policy node."""

    checkpoint: str = ""
    rate_hz: float = 10.0  # state policies: the training data's step rate
    max_step_m: float = 0.03  # vision: per commanded chunk, for safety
    horizon: int = 2  # state: ensembled steps per commanded trajectory; vision: 0 = chunk
    ensemble_m: float = 0.01  # temporal ensembling weight decay (0 = uniform)
    ensemble_window: int = 4  # predictions of the last this many steps are ensembled

    def __post_init__(self) -> None:
        if not self.checkpoint:
            raise ConfigError("parameter checkpoint is required")
        if not Path(self.checkpoint).is_file():
            raise ConfigError(f"checkpoint {self.checkpoint} does not exist")
        if not 1 <= self.rate_hz <= 240 or self.max_step_m <= 0 or self.horizon < 0:
            raise ConfigError("need rate_hz in [1, 240], max_step_m > 0 and horizon >= 0")
        if self.ensemble_m < 0 or self.ensemble_window < 1:
            raise ConfigError("need ensemble_m >= 0 and ensemble_window >= 1")


class PolicyNode(LoopNode):
    """Runs a checkpoint in the graph."""

    def __init__(self) -> None:
        super().__init__("policy")
        self.config = declare_config(self, PolicyNodeConfig)
        from policies.runtime import checkpoint_kind, load_policy, load_state_policy

        cfg = self.config
        self.controller: StateController | VisionController
        try:
            self.kind = checkpoint_kind(Path(cfg.checkpoint))
            if self.kind is PolicyKind.STATE:
                self.controller = StateController(
                    load_state_policy(Path(cfg.checkpoint)), cfg.rate_hz, cfg.horizon,
                    cfg.ensemble_m, cfg.ensemble_window)
            else:
                self.controller = VisionController(load_policy(Path(cfg.checkpoint)),
                                                   cfg.rate_hz, cfg.horizon, cfg.max_step_m)
        except CraftError as e:
            raise ConfigError(str(e)) from None
        self.images: dict[str, deque[Any]] = {cam: deque(maxlen=3) for cam in c.CAMERAS}
        self.joints: JointState | None = None
        self.ee: Pose | None = None
        self._ee_stamp = -1
        self.instruction = ""
        self.active = False
        self.ticks = TickGrid.at_rate(self.config.rate_hz)
        self._begin_ns: int | None = None  # the episode's first tick, once it has come
        self._detections: deque[tuple[int, tuple[float, float, float]]] = deque(maxlen=8)
        # Subscription order is callback order among messages ready together: the episode
        # event and every input go before the joint states that trigger a tick.
        subscription(self, c.INSTRUCTION, self.on_instruction)
        subscription(self, c.EPISODE, self.on_episode)
        subscription(self, c.TARGET, self.on_target)
        if self.kind is PolicyKind.VISION:
            for cam in c.CAMERAS:
                subscription(self, c.camera_topics(cam)[0],
                             functools.partial(self.on_image, cam))
        subscription(self, c.JOINT_STATES, self.on_joints)
        subscription(self, c.EE_POSE, self.on_ee)
        self.pub_traj = publisher(self, c.ARM_TRAJECTORY)
        self.pub_grip = publisher(self, c.GRIPPER_COMMAND)
        self.pub_progress = publisher(self, c.POLICY_PROGRESS)

    def on_image(self, camera: str, msg: Any) -> None:
        self.images[camera].append(msg)

    def on_joints(self, msg: JointState) -> None:
        self.joints = msg
        self.maybe_tick()

    def on_ee(self, msg: Any) -> None:
        self.ee = pose_of(msg)
        self._ee_stamp = from_time(msg.header.stamp)
        self.maybe_tick()

    def on_instruction(self, msg: String) -> None:
        self.instruction = msg.data

    def on_target(self, msg: PointStamped) -> None:
        self._detections.append((from_time(msg.header.stamp),
                                 (msg.point.x, msg.point.y, msg.point.z)))

    def maybe_tick(self) -> None:
        """Tick on the first joint state, with its TCP pose, at or past the next grid stamp."""
        if self.joints is None:
            return
        stamp = from_time(self.joints.header.stamp)
        if stamp == self._ee_stamp and self.ticks.due(stamp):
            self.step(stamp)

    def detection(self, stamp_ns: int) -> tuple[float, float, float] | None:
        """The newest detection of a table frame from this episode stamped before stamp_ns."""
        if self._begin_ns is None:
            return None
        return newest_before(self._detections, stamp_ns, self._begin_ns)

    def image_before(self, camera: str, stamp_ns: int) -> Any | None:
        """The newest image of a camera stamped before stamp_ns."""
        return newest_before(((from_time(im.header.stamp), im) for im in self.images[camera]),
                             stamp_ns)

    def on_episode(self, msg: String) -> None:
        try:
            episode = EpisodeMessage.from_json(msg.data)
        except CodecError as e:
            self.get_logger().error(f"dropped malformed message on {c.EPISODE.name}: {e}")
            return
        self.active = episode.event is EpisodeEvent.BEGIN
        self._begin_ns = None
        self.controller.reset(episode.seed)

    def joint_vector(self) -> np.ndarray | None:
        """Arm and finger joints in the contract's order."""
        if self.joints is None:
            return None
        idx = {n: i for i, n in enumerate(self.joints.name)}
        try:
            return np.array([self.joints.position[idx[j]] for j in c.JOINT_NAMES], np.float64)
        except KeyError:
            return None

    def step(self, stamp_ns: int) -> None:
        """One control tick at the joint state stamped stamp_ns; then tell the sim it may go
        on (closed-loop lockstep)."""
        try:
            if self.active and self._begin_ns is None:
                self._begin_ns = stamp_ns
            cmd = self.control(stamp_ns)
            if cmd is not None:
                self.publish(cmd, stamp_ns)
        finally:
            if self.context.ok():
                self.pub_progress.publish(Clock(clock=to_time(stamp_ns)))

    def control(self, now: int) -> Command | None:
        """The controller's command at this tick, once the episode and its inputs are there."""
        q, ee, ctl = self.joint_vector(), self.ee, self.controller
        if not self.active or not self.instruction or q is None or ee is None:
            return None
        if isinstance(ctl, StateController):
            return ctl.tick(now, q, ee, self.instruction, self.detection(now))
        table, wrist = self.image_before("table", now), self.image_before("wrist", now)
        if table is None or wrist is None:
            return None
        return ctl.tick(q, ee, self.instruction, image_array(table), image_array(wrist))

    def publish(self, cmd: Command, now: int) -> None:
        """The gripper command (on a change), then the arm's trajectory from now."""
        if cmd.gripper_open is not None:
            self.pub_grip.publish(Float64(data=GRIPPER_OPEN_WIDTH if cmd.gripper_open
                                          else GRIPPER_CLOSED_WIDTH))
        if cmd.start is not None and cmd.waypoints:
            times = np.arange(len(cmd.waypoints) + 1, dtype=np.float64) * cmd.period_s
            traj = JointTrajectory(c.ARM_JOINTS, times, np.vstack([cmd.start, *cmd.waypoints]))
            self.pub_traj.publish(trajectory_msg(traj, now))


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(PolicyNode, "policy", args))


if __name__ == "__main__":
    main()
