"""policy node: a trained checkpoint driving the arm in closed loop at 30 Hz sim time.

Inputs are what a real robot offers: both cameras' RGB, joint states, the end-effector pose and
the instruction. Each tick the policy predicts an action chunk of end-effector deltas; the node
commands the pose at the end of the chunk (receding horizon), solved by IK from the current
joints, and the gripper open or closed. It acts only while an episode is running
(/craft/episode BEGIN .. END) and reads no ground truth.
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from craft_ros.codec import CodecError
from craft_ros.episode import EpisodeEvent, EpisodeMessage
from craft_ros.errors import ConfigError, CraftError
from craft_ros.geometry import Pose, matrix_to_quat, quat_to_matrix
from craft_ros.kinematics import Q_MAX, Q_MIN, IKError, IKOptions, solve_ik
from craft_ros.trajectory import JointTrajectory
from msgs_py import contract as c
from msgs_py.contract import GRIPPER_CLOSED_WIDTH, GRIPPER_OPEN_WIDTH
from msgs_py.messages import image_array, pose_of, to_time
from nodes.arm import trajectory_msg
from nodes.common import LoopNode, declare_config, main_for, publisher, subscription


def rotvec_matrix(r: np.ndarray) -> np.ndarray:
    """Rotation matrix of an axis-angle vector."""
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return np.eye(3)
    k = r / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


@dataclass(frozen=True)
class PolicyNodeConfig:
    """Parameters of the policy node."""

    checkpoint: str = ""
    rate_hz: float = 30.0
    max_step_m: float = 0.03  # per commanded chunk, for safety
    horizon: int = 0  # chunk steps to command ahead; 0 = the whole chunk

    def __post_init__(self) -> None:
        if not self.checkpoint:
            raise ConfigError("parameter checkpoint is required")
        if not Path(self.checkpoint).is_file():
            raise ConfigError(f"checkpoint {self.checkpoint} does not exist")
        if not 1 <= self.rate_hz <= 240 or self.max_step_m <= 0 or self.horizon < 0:
            raise ConfigError("need rate_hz in [1, 240], max_step_m > 0 and horizon >= 0")


class PolicyNode(LoopNode):
    """Runs a checkpoint in the graph."""

    def __init__(self) -> None:
        super().__init__("policy")
        self.config = declare_config(self, PolicyNodeConfig)
        from policies.runtime import load_policy

        try:
            self.policy = load_policy(Path(self.config.checkpoint))
        except CraftError as e:
            raise ConfigError(str(e)) from None
        self.images: dict[str, Any] = {}
        self.joints: JointState | None = None
        self.ee: Pose | None = None
        self.instruction = ""
        self.active = False
        for cam in c.CAMERAS:
            subscription(self, c.camera_topics(cam)[0], functools.partial(self.on_image, cam))
        subscription(self, c.JOINT_STATES, self.on_joints)
        subscription(self, c.EE_POSE, self.on_ee)
        subscription(self, c.INSTRUCTION, self.on_instruction)
        subscription(self, c.EPISODE, self.on_episode)
        self.pub_traj = publisher(self, c.ARM_TRAJECTORY)
        self.pub_grip = publisher(self, c.GRIPPER_COMMAND)
        self.pub_progress = publisher(self, c.POLICY_PROGRESS)
        self.rng = np.random.default_rng(0)
        self.ik = IKOptions(n_seeds=0, max_iterations=40)
        self._gripper_open: bool | None = None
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

    def on_episode(self, msg: String) -> None:
        try:
            event = EpisodeMessage.from_json(msg.data).event
        except CodecError as e:
            self.get_logger().error(f"dropped malformed message on {c.EPISODE.name}: {e}")
            return
        self.active = event is EpisodeEvent.BEGIN
        self._gripper_open = None

    def proprio(self) -> np.ndarray | None:
        """Joints (9), gripper opening, TCP position and quaternion: as in the training cache."""
        if self.joints is None or self.ee is None:
            return None
        idx = {n: i for i, n in enumerate(self.joints.name)}
        q = [self.joints.position[idx[j]] for j in c.JOINT_NAMES]
        width = q[7] + q[8]
        return np.array([*q, width, *self.ee.position, *self.ee.orientation], np.float32)

    def step(self) -> None:
        """One control tick; then tell the sim it may go on (closed-loop lockstep)."""
        try:
            self.control()
        finally:
            self.pub_progress.publish(Clock(clock=to_time(self.now_ns())))

    def control(self) -> None:
        """Observe, predict a chunk, command the arm and gripper."""
        if not self.active or len(self.images) < 2 or not self.instruction:
            return
        proprio = self.proprio()
        if proprio is None or self.ee is None:
            return
        chunk = self.policy.act(image_array(self.images["table"]),
                                image_array(self.images["wrist"]), proprio, self.instruction)
        n = len(chunk) if self.config.horizon == 0 else min(self.config.horizon, len(chunk))
        d = np.sum(chunk[:n, :3], axis=0)
        norm = float(np.linalg.norm(d))
        if norm > self.config.max_step_m:
            d *= self.config.max_step_m / norm
        rot = np.eye(3)
        for r in chunk[:n, 3:6]:
            rot = rotvec_matrix(np.asarray(r, np.float64)) @ rot
        target = Pose(tuple(float(v) for v in np.asarray(self.ee.position) + d),  # type: ignore[arg-type]
                      matrix_to_quat(rot @ quat_to_matrix(self.ee.orientation)))
        q0 = np.clip(np.asarray(proprio[:7], np.float64), Q_MIN, Q_MAX)
        try:
            q = solve_ik(target, q0, self.rng, self.ik)
        except IKError:
            q = None
        if q is not None:
            dt = n / self.config.rate_hz
            traj = JointTrajectory(c.ARM_JOINTS, np.array([0.0, dt]), np.vstack([q0, q]))
            self.pub_traj.publish(trajectory_msg(traj, self.now_ns()))
        open_ = bool(chunk[0, 6] > 0.5)
        if open_ != self._gripper_open:
            self.pub_grip.publish(Float64(data=GRIPPER_OPEN_WIDTH if open_
                                          else GRIPPER_CLOSED_WIDTH))
            self._gripper_open = open_
        self.steps += 1


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(PolicyNode, "policy", args))


if __name__ == "__main__":
    main()
