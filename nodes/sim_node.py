"""sim node: steps PyBullet at a fixed rate and publishes what a real Panda and its cameras would.

Publishes /clock (every physics step), joint states and the end-effector pose, both cameras
(RGB, depth, CameraInfo, extrinsics) and the /sim/... ground truth; executes arm trajectories
and gripper commands; /sim/reset rebuilds the scene of its `seed` and `split` parameters.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from craft_ros.catalog import resolve_objects
from craft_ros.errors import CraftError
from craft_ros.scene import SettledState, sample_scene
from craft_ros.trajectory import JointTrajectory, TrajectoryError
from craft_ros.types import Split
from msgs_py import contract as c
from msgs_py import messages as m
from nodes.common import main_for, publisher, subscription
from nodes.parameters import declare_config
from nodes.poses import pose_stamped
from nodes.sim_config import SimNodeConfig, due_at, sim_time_ns
from nodes.sim_messages import object_markers, scene_payload, timing_diagnostics, to_trajectory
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
        self._k = cfg.camera.intrinsics()
        self._trajectory: JointTrajectory | None = None
        self._trajectory_start_ns = 0

        self.pub_clock = publisher(self, c.CLOCK)
        self.pub_joints = publisher(self, c.JOINT_STATES)
        self.pub_ee = publisher(self, c.EE_POSE)
        self.pub_scene = publisher(self, c.SIM_SCENE)
        self.pub_objects = publisher(self, c.SIM_OBJECTS)
        self.pub_diag = publisher(self, c.DIAGNOSTICS)
        self.timing = {"physics": 0.0, "render": 0.0, "publish": 0.0, "pacer_wait": 0.0,
                       "paused": 0.0}
        self.pub_camera = {}
        for cam in c.CAMERAS:
            color, depth, info, pose = c.camera_topics(cam)
            self.pub_camera[cam] = tuple(publisher(self, t) for t in (color, depth, info, pose))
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
        start = m.from_time(msg.header.stamp)
        self._trajectory_start_ns = start if start > self.now_ns else self.now_ns

    def on_gripper(self, msg: Float64) -> None:
        self.world.command_gripper(float(msg.data))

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
        jumped = self.steps > 0
        if jumped:
            self.steps = (self.steps // cfg.physics_hz + 1) * cfg.physics_hz
            self.now_ns = sim_time_ns(self.steps, cfg.physics_hz)
            self._clock_jumped = True
        payload = scene_payload(scene, self.now_ns, SettledState(
            self.world.object_poses(), tuple(self.world.joints().position[:len(c.ARM_JOINTS)])))
        self.pub_scene.publish(String(data=json.dumps(payload, sort_keys=True)))
        self.pub_camera["table"][3].publish(
            pose_stamped(self.world.camera_pose("table"), self.now_ns, c.BASE_FRAME))
        if jumped:
            self.publish_due()
        self.get_logger().info(
            f"scene seed={seed} split={split.value}: target {scene.target}, "
            f"{len(scene.objects)} objects")
        return payload

    def step_once(self) -> bool:
        """One physics step and everything due at this step; whether it published any."""
        t_all, busy0 = time.perf_counter(), self.timing["physics"] + self.timing["render"]
        cfg, world = self.config, self.world
        if self._trajectory is not None:
            t = (self.now_ns - self._trajectory_start_ns) / 1e9
            if t >= 0:
                q, dq = self._trajectory.sample(t)
                world.hold_arm(list(q), list(dq))
        t0 = time.perf_counter()
        world.step()
        self.timing["physics"] += time.perf_counter() - t0
        self.steps += 1
        self.now_ns = sim_time_ns(self.steps, cfg.physics_hz)
        published = self.publish_due()
        busy = self.timing["physics"] + self.timing["render"] - busy0
        self.timing["publish"] += time.perf_counter() - t_all - busy
        return published

    def publish_due(self) -> bool:
        """Publish everything due at the current step; whether anything was."""
        cfg, world, now = self.config, self.world, self.now_ns
        due = due_at(self.steps, cfg)
        if due.clock:
            self.pub_clock.publish(Clock(clock=m.to_time(now)))
        if due.joints:
            j = world.joints()
            self.pub_joints.publish(m.joint_state(c.JOINT_NAMES, j.position, j.velocity,
                                                  j.effort, now))
            self.pub_ee.publish(pose_stamped(world.ee_pose(), now, c.BASE_FRAME))
        if due.cameras:
            for cam in cfg.cameras if cfg.cameras_enabled else ():
                self.publish_camera(cam, now)
            self.publish_objects(now)
        if due.diagnostics:
            self.publish_diagnostics(now)
        return due.published

    def publish_diagnostics(self, now: int) -> None:
        """Cumulative wall time by activity (the collection benchmark reads it from bags)."""
        self.timing["pacer_wait"] = self.pacers.wait_s
        self.pub_diag.publish(timing_diagnostics(self.timing, self.world.steps, now))

    def publish_camera(self, cam: str, now: int) -> None:
        """Render one camera and publish its four topics with one stamp."""
        t0 = time.perf_counter()
        frame = self.world.render(cam)
        self.timing["render"] += time.perf_counter() - t0
        pub_color, pub_depth, pub_info, pub_pose = self.pub_camera[cam]
        fid = c.optical_frame(cam)
        pub_color.publish(m.rgb_image(frame.rgb, now, fid))
        pub_depth.publish(m.depth_image(frame.depth, now, fid))
        pub_info.publish(m.camera_info(self._k, self.config.image_width,
                                       self.config.image_height, now, fid))
        if cam != "table":
            pub_pose.publish(pose_stamped(frame.pose, now, c.BASE_FRAME))

    def publish_objects(self, now: int) -> None:
        """Ground-truth object poses as markers (text = object name)."""
        self.pub_objects.publish(object_markers(self.world.object_poses(), now))

    def run(self) -> None:
        """Step as fast as allowed, serving callbacks after each step that published.

        Nothing in the graph can answer a step it has not been told of, so the steps between
        publications skip the executor (its wait-set rebuild costs as much as the physics).
        """
        executor = SingleThreadedExecutor()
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
        self.world.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(SimNode, "sim", args))


if __name__ == "__main__":
    main()
