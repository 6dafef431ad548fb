"""policy node: a trained checkpoint driving the arm in closed loop on sim (or robot) time.

Inputs are what a real robot offers, never ground truth. Two kinds of checkpoint:
- state (the default policy): the TCP pose, the last gripper command this node gave, the
  target position the detector publishes on /craft/target and the instruction, assembled by
  craft_ros.observation exactly as for training. Every tick (rate_hz, the training data's step
  rate) it predicts a chunk of future TCP poses; chunks are temporally ensembled
  (craft_ros.ensemble) and the next `horizon` ensembled poses are commanded as one joint
  trajectory (IK from the current joints). A gripper change holds the arm until the fingers
  settle, as the training data does. The control math is craft_ros.chunk_control.
- vision: both cameras' RGB, joints and TCP pose; commands the pose at the end of the chunk.
It acts only while an episode runs (/craft/episode begin .. end) and tells the sim after each
tick that it may go on (closed-loop lockstep).
"""


from __future__ import annotations

import functools
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from craft_ros.chunk_control import chunk_pose, state_command
from craft_ros.codec import CodecError
from craft_ros.ensemble import GripperWait, TemporalEnsembler
from craft_ros.episode import EpisodeEvent, EpisodeMessage
from craft_ros.errors import ConfigError, CraftError
from craft_ros.geometry import Pose
from craft_ros.kinematics import Q_MAX, Q_MIN, IKError, IKOptions, solve_ik
from craft_ros.observation import TargetTracker, state_observation
from craft_ros.trajectory import JointTrajectory
from msgs_py import contract as c
from msgs_py.contract import GRIPPER_CLOSED_WIDTH, GRIPPER_OPEN_WIDTH
from msgs_py.messages import image_array, to_time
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

        try:
            self.kind = checkpoint_kind(Path(self.config.checkpoint))
            if self.kind == "state":
                self.state_policy = load_state_policy(Path(self.config.checkpoint))
            else:
                self.policy = load_policy(Path(self.config.checkpoint))
        except CraftError as e:
            raise ConfigError(str(e)) from None
        self.images: dict[str, Any] = {}
        self.joints: JointState | None = None
        self.ee: Pose | None = None
        self.instruction = ""
        self.active = False
        if self.kind == "vision":
            for cam in c.CAMERAS:
                subscription(self, c.camera_topics(cam)[0],
                             functools.partial(self.on_image, cam))
        subscription(self, c.JOINT_STATES, self.on_joints)
        subscription(self, c.EE_POSE, self.on_ee)
        subscription(self, c.INSTRUCTION, self.on_instruction)
        subscription(self, c.EPISODE, self.on_episode)
        subscription(self, c.TARGET, self.on_target)
        self.pub_traj = publisher(self, c.ARM_TRAJECTORY)
        self.pub_grip = publisher(self, c.GRIPPER_COMMAND)
        self.pub_progress = publisher(self, c.POLICY_PROGRESS)
        self.rng = np.random.default_rng(0)
        self.ik = IKOptions(n_seeds=0, max_iterations=40)
        self._gripper_open: bool | None = None
        self.tracker = TargetTracker()
        self.ensembler = TemporalEnsembler(self.config.ensemble_m, self.config.ensemble_window)
        self.wait = GripperWait()
        self._detection: tuple[float, float, float] | None = None
        self._k = 0
        self.create_timer(1.0 / self.config.rate_hz, self.step)
        self.steps = 0

    def on_image(self, camera: str, msg: Any) -> None:
        self.images[camera] = msg

    def on_joints(self, msg: JointState) -> None:
        self.joints = msg

    def on_ee(self, msg: Any) -> None:
        self.ee = pose_of(msg)

    def on_instruction(self, msg: String) -> None:
        self.instruction = msg.data

    def on_target(self, msg: PointStamped) -> None:
        self._detection = (msg.point.x, msg.point.y, msg.point.z)

    def on_episode(self, msg: String) -> None:
        try:
            event = EpisodeMessage.from_json(msg.data).event
        except CodecError as e:
            self.get_logger().error(f"dropped malformed message on {c.EPISODE.name}: {e}")
            return
        self.active = event is EpisodeEvent.BEGIN
        self._gripper_open = None
        self.tracker.reset()
        self.ensembler.clear()
        self.wait.reset()
        self._detection = None
        self._k = 0

    def joint_vector(self) -> np.ndarray | None:
        """Arm and finger joints in the contract's order."""
        if self.joints is None:
            return None
        idx = {n: i for i, n in enumerate(self.joints.name)}
        try:
            return np.array([self.joints.position[idx[j]] for j in c.JOINT_NAMES], np.float64)
        except KeyError:
            return None

    def proprio(self) -> np.ndarray | None:
        """Joints (9), gripper opening, TCP position and quaternion: as in the training cache."""
        q = self.joint_vector()
        if q is None or self.ee is None:
            return None
        return np.array([*q, q[7] + q[8], *self.ee.position, *self.ee.orientation], np.float32)

    def step(self) -> None:
        """One control tick; then tell the sim it may go on (closed-loop lockstep)."""
        try:
            if self.kind == "state":
                self.control_state()
            else:
                self.control()
        finally:
            if self.context.ok():
                self.pub_progress.publish(Clock(clock=to_time(self.now_ns())))

    def command_gripper(self, open_: bool) -> None:
        """Publish a gripper command if it changes the state."""
        if open_ != self._gripper_open:
            self.pub_grip.publish(Float64(data=GRIPPER_OPEN_WIDTH if open_
                                          else GRIPPER_CLOSED_WIDTH))
            self._gripper_open = open_

    def control_state(self) -> None:
        """State policy: observe, predict, ensemble, command (see the module docstring)."""
        q = self.joint_vector()
        if not self.active or not self.instruction or q is None or self.ee is None:
            return
        now = self.now_ns()
        if self._gripper_open is None:
            self.command_gripper(True)  # episodes start open, as every demonstration does
        is_open = bool(self._gripper_open)
        width = float(q[7] + q[8])
        if self.wait.update(now, width):
            return
        target = self.tracker.update(self._detection, is_open)
        if target is None:
            return  # no detection yet: the arm holds
        if self._k == 0:
            self.get_logger().info(f"first action at sim time {now / 1e9:.2f} s")
        obs = state_observation(self.ee.position, self.ee.orientation, float(is_open), target)
        chunk = self.state_policy.act(obs, self.instruction)
        k = self._k
        self._k += 1
        cmd = state_command(self.ensembler, k, self.ee, chunk, is_open, q[:7],
                            self.config.horizon, self.rng, self.ik)
        if cmd.gripper_open is not None:
            self.command_gripper(cmd.gripper_open)
            self.hold(q[:7])
            self.wait.start(now, width)
            self.steps += 1
            return
        if cmd.waypoints:
            dt = 1.0 / self.config.rate_hz
            times = np.arange(len(cmd.waypoints) + 1, dtype=np.float64) * dt
            traj = JointTrajectory(c.ARM_JOINTS, times, np.vstack([q[:7], *cmd.waypoints]))
            self.pub_traj.publish(trajectory_msg(traj, now))
        self.steps += 1

    def hold(self, q: np.ndarray) -> None:
        """Command the arm to stay where it is."""
        traj = JointTrajectory(c.ARM_JOINTS, np.array([0.0, 0.05]), np.vstack([q, q]))
        self.pub_traj.publish(trajectory_msg(traj, self.now_ns()))

    def control(self) -> None:
        """Vision policy: observe, predict a chunk, command the arm and gripper."""
        if not self.active or len(self.images) < 2 or not self.instruction:
            return
        proprio = self.proprio()
        if proprio is None or self.ee is None:
            return
        chunk = self.policy.act(image_array(self.images["table"]),
                                image_array(self.images["wrist"]), proprio, self.instruction)
        n = len(chunk) if self.config.horizon == 0 else min(self.config.horizon, len(chunk))
        target = chunk_pose(self.ee, chunk, n, self.config.max_step_m)
        q0 = np.clip(np.asarray(proprio[:7], np.float64), Q_MIN, Q_MAX)
        try:
            q = solve_ik(target, q0, self.rng, self.ik)
        except IKError:
            q = None
        if q is not None:
            dt = n / self.config.rate_hz
            traj = JointTrajectory(c.ARM_JOINTS, np.array([0.0, dt]), np.vstack([q0, q]))
            self.pub_traj.publish(trajectory_msg(traj, self.now_ns()))
        self.command_gripper(bool(chunk[0, 6] > 0.5))
        self.steps += 1


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(PolicyNode, "policy", args))


if __name__ == "__main__":
    main()
