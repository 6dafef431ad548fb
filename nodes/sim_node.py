"""sim node: steps PyBullet at a fixed rate and publishes what a real Panda and its cameras would.

Publishes /clock (every physics step), joint states and the end-effector pose, /tf and
/tf_static, both cameras (RGB, depth, CameraInfo, extrinsics) and the /sim/... ground truth;
serves FollowJointTrajectory for the arm as ros2_control would (nodes.arm_controller) and
takes fire-and-forget trajectories and gripper commands; /sim/reset rebuilds the scene of its
`seed` and `split` parameters.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from craft_ros.catalog import resolve_objects
from craft_ros.errors import CraftError
from craft_ros.scene import SettledState, sample_scene
from craft_ros.sim_schedule import sim_time_ns
from craft_ros.trajectory import JointTrajectory, TrajectoryError
from craft_ros.types import Split
from msgs_py import contract as c
from msgs_py import messages as m
from nodes.arm_controller import ArmController
from nodes.common import main_for, make_executor, publisher, subscription
from nodes.gripper_controller import GripperController
from nodes.parameters import declare_config
from nodes.sim_config import SimNodeConfig
from nodes.sim_messages import scene_payload, to_trajectory
from nodes.sim_outputs import SimOutputs
from nodes.sim_pacing import PacerGate
from sim_bridge.world import SimWorld


class SimNode(Node):
    """The PyBullet simulation as a ROS 2 node."""

    def __init__(self) -> None:
        super().__init__("sim")
        self.config = declare_config(self, SimNodeConfig)
        cfg = self.config
        self.world = SimWorld(cfg.camera, np.random.default_rng(cfg.seed), cfg.physics_hz,
                              cfg.shadows)
        self.step_ns = 1_000_000_000 // cfg.physics_hz
        self.steps = 0  # physics steps since start; sim time is sim_time_ns(steps)
        self.now_ns = 0
        self._clock_jumped = False  # by a reset: real-time pacing restarts
        self._trajectory: JointTrajectory | None = None  # from the fire-and-forget topic
        self._trajectory_start_ns = 0
        self.out = SimOutputs(self, self.world, cfg)
        self.timing = self.out.timing
        self.pub_scene = publisher(self, c.SIM_SCENE)
        self.arm = ArmController(self, lambda: self.now_ns, self.measured_arm,
                                 cfg.reject_invalid_goals)
        self.gripper = GripperController(self, lambda: self.now_ns, self.world.command_gripper,
                                         self.finger)
        subscription(self, c.ARM_TRAJECTORY, self.on_trajectory)
        subscription(self, c.GRIPPER_COMMAND, self.on_gripper)
        self.pacers = PacerGate(self, cfg)  # back-pressure
        self.create_service(Trigger, c.SIM_RESET.name, self.on_reset)
        self.create_service(SetBool, c.SIM_PAUSE.name, self.on_pause)
        self.paused = False
        self.reset_world(cfg.seed, cfg.split)
        cams = (f"{cfg.image_width}x{cfg.image_height} @ {cfg.camera_hz} Hz"
                if cfg.cameras_enabled else "off")
        self.get_logger().info(
            f"sim ready: {cfg.physics_hz} Hz physics, cameras {cams}, "
            f"real_time_factor={cfg.real_time_factor or 'max'}")

    # --- callbacks ----------------------------------------------------------------------
    def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:  # seed and split are live parameters: the latest ones set
            scene = self.reset_world(self.config.seed, self.config.split)
        except CraftError as e:
            response.success, response.message = False, str(e)
            return response
        response.success = True
        response.message = json.dumps(scene)
        return response

    def on_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.paused = bool(request.data)
        response.success = True
        response.message = f"{'paused' if self.paused else 'running'} at {self.now_ns} ns"
        return response

    def on_trajectory(self, msg: JointTrajectoryMsg) -> None:
        try:
            self._trajectory = to_trajectory(msg)
        except TrajectoryError as e:
            self.get_logger().error(f"rejected trajectory: {e}")
            return
        self.arm.preempt()
        start = m.from_time(msg.header.stamp)
        self._trajectory_start_ns = start if start > self.now_ns else self.now_ns

    def on_gripper(self, msg: Float64) -> None:
        self.gripper.preempt()
        self.world.command_gripper(float(msg.data))

    def finger(self) -> tuple[float, float]:
        """Position and velocity of the first finger joint (half the opening)."""
        j, i = self.world.joints(), len(c.ARM_JOINTS)
        return float(j.position[i]), float(j.velocity[i])

    def measured_arm(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured arm joint positions and velocities."""
        j, n = self.world.joints(), len(c.ARM_JOINTS)
        return np.array(j.position[:n]), np.array(j.velocity[:n])

    # --- simulation ---------------------------------------------------------------------
    def reset_world(self, seed: int, split: Split) -> dict[str, object]:
        """Build the scene of (seed, split) and publish it on /sim/scene.

        A new scene starts on the next whole sim second (the clock jumps forward), with
        everything due there published: every periodic message and paced node then meets
        each scene at the same phase, so a trial runs the same whatever ran before it.
        """
        cfg = self.config
        pool = resolve_objects(cfg.objects)
        targets = resolve_objects(cfg.targets) if cfg.targets else pool
        scene = sample_scene(seed, split, pool, targets)
        self.world.reset(scene)
        self._trajectory = None
        self.arm.preempt()
        self.gripper.preempt()
        jumped = self.steps > 0
        if jumped:
            self.steps = (self.steps // cfg.physics_hz + 1) * cfg.physics_hz
            self.now_ns = sim_time_ns(self.steps, cfg.physics_hz)
            self._clock_jumped = True
        payload = scene_payload(scene, self.now_ns, SettledState(
            self.world.object_poses(), tuple(self.world.joints().position[:len(c.ARM_JOINTS)])))
        self.pub_scene.publish(String(data=json.dumps(payload, sort_keys=True)))
        self.out.publish_scene_statics(self.now_ns)
        if jumped:
            self.publish_due()
        self.get_logger().info(
            f"scene seed={seed} split={split.value}: target {scene.target}, "
            f"{len(scene.objects)} objects")
        return payload

    def step_once(self) -> bool:
        """One physics step and everything due at this step; whether it published any."""
        t_all, busy0 = time.perf_counter(), self.timing["physics"] + self.timing["render"]
        world = self.world
        targets = self.arm.targets(self.now_ns)
        if targets is None and self._trajectory is not None:
            t = (self.now_ns - self._trajectory_start_ns) / 1e9
            targets = self._trajectory.sample(t) if t >= 0 else None
        if targets is not None:
            world.hold_arm(list(targets[0]), list(targets[1]))
        t0 = time.perf_counter()
        world.step()
        self.timing["physics"] += time.perf_counter() - t0
        self.steps += 1
        self.now_ns = sim_time_ns(self.steps, self.config.physics_hz)
        outcome = self.arm.update(self.now_ns)
        if outcome is not None and not outcome.succeeded:
            world.hold_arm(list(self.measured_arm()[0]))  # as the controller holds
        ended = self.gripper.update(self.now_ns) or outcome is not None
        if ended and self.config.hold_after_goal:
            self.paused = True
        published = self.publish_due()
        busy = self.timing["physics"] + self.timing["render"] - busy0
        self.timing["publish"] += time.perf_counter() - t_all - busy
        return published or ended

    def publish_due(self) -> bool:
        """Publish everything due at the current step; whether anything was."""
        return self.out.publish_due(self.steps, self.now_ns, self.pacers.wait_s)

    def run(self) -> None:
        """Step as fast as allowed, serving callbacks after each step that published.

        Nothing in the graph can answer a step it has not been told of, so the steps between
        publications skip the executor (its wait-set rebuild costs as much as the physics).
        """
        executor = make_executor()
        executor.add_node(self)
        rtf = self.config.real_time_factor
        wall0, sim0 = time.monotonic(), self.now_ns
        published = True
        while rclpy.ok():
            try:
                if self.paused:
                    t0 = time.perf_counter()
                    executor.spin_once(timeout_sec=0.01)
                    self.timing["paused"] += time.perf_counter() - t0
                    wall0, sim0 = time.monotonic(), self.now_ns  # pacing restarts on resume
                    continue
                if published:
                    executor.spin_once(timeout_sec=0.0)
                self.pacers.hold(executor, sim_time_ns(self.steps + 1, self.config.physics_hz),
                                 self.step_ns, lambda: self.paused)
                if self.paused:
                    continue  # paused while held: not one step more
                published = self.step_once()
            except Exception:
                if not self.context.ok():
                    break  # SIGINT/SIGTERM shut the context down mid-step
                raise
            if self._clock_jumped:
                wall0, sim0, self._clock_jumped = time.monotonic(), self.now_ns, False
            if rtf > 0:
                ahead = (self.now_ns - sim0) / 1e9 / rtf - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)

    def destroy_node(self) -> None:
        self.arm.destroy()
        self.gripper.destroy()
        self.world.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(SimNode, "sim", args))


if __name__ == "__main__":
    main()
