"""sim node: steps PyBullet at a fixed rate and publishes what a real Panda and its cameras would.

Publishes /clock (every physics step), joint states and the end-effector pose, both cameras
(RGB, depth, CameraInfo, extrinsics) and the /sim/... ground truth; executes arm trajectories
and gripper commands; /sim/reset rebuilds the scene of its `seed` and `split` parameters.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from visualization_msgs.msg import Marker, MarkerArray

from craft_ros.catalog import Shape, get_object, resolve_objects
from craft_ros.errors import ConfigError, CraftError
from craft_ros.scene import SettledState, sample_scene
from craft_ros.trajectory import JointTrajectory, TrajectoryError
from craft_ros.types import Split
from msgs_py import contract as c
from msgs_py import messages as m
from nodes.common import declare_config, main_for, param, publisher, qos_profile, subscription
from nodes.poses import pose_stamped
from sim_bridge.world import CameraConfig, SimWorld


@dataclass(frozen=True)
class SimNodeConfig:
    """Parameters of the sim node."""

    seed: int = param(0, "scene seed of the next /sim/reset", lo=0, live=True)
    split: Split = param(Split.TRAIN, "object split of the next /sim/reset", live=True)
    objects: tuple[str, ...] = param(
        (), "scene pool of catalog object names; empty = every seen object")
    targets: tuple[str, ...] = param((), "target candidates; empty = the pool")
    physics_hz: int = param(240, "physics steps per sim second", lo=1, hi=10_000)
    joint_state_hz: int = param(120, "/joint_states rate (Hz); must divide physics_hz",
                                lo=1, hi=10_000)
    clock_hz: int = param(0, "/clock rate (Hz); 0 = every physics step; must divide physics_hz",
                          lo=0, hi=10_000)
    camera_hz: int = param(30, "camera frame rate (Hz); must divide physics_hz", lo=1, hi=1000)
    cameras_enabled: bool = param(True, "render and publish the cameras")
    cameras: tuple[str, ...] = param(("table", "wrist"),
                                     "which cameras render when enabled (table, wrist)")
    image_width: int = param(128, "camera image width (px)", lo=1, hi=4096)
    image_height: int = param(128, "camera image height (px)", lo=1, hi=4096)
    fov_deg: float = param(60.0, "vertical field of view of both cameras (deg)", lo=1.0, hi=179.0)
    shadows: bool = param(False, "render shadows")
    real_time_factor: float = param(0.0, "sim seconds per wall second; 0 = as fast as possible",
                                    lo=0.0)
    recorder_lead_s: float = param(
        0.25, "never run more sim seconds ahead of a live recorder; 0 = don't wait", lo=0.0)
    policy_lead_s: float = param(
        0.05, "nor ahead of a live policy (closed-loop lockstep); 0 = don't wait", lo=0.0)
    motion_lead_s: float = param(
        0.02, "nor ahead of a motion node watching its trajectory; 0 = don't wait", lo=0.0)
    recorder_timeout_s: float = param(
        2.0, "wall seconds of pacer silence before running free", lo=0.0)

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ConfigError(f"seed must be >= 0, got {self.seed}")
        for name in ("physics_hz", "joint_state_hz", "camera_hz"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("joint_state_hz", "camera_hz", "clock_hz"):
            if getattr(self, name) and self.physics_hz % getattr(self, name):
                raise ConfigError(
                    f"{name}={getattr(self, name)} must divide physics_hz={self.physics_hz}")
        leads = (self.recorder_lead_s, self.policy_lead_s, self.motion_lead_s)
        if min(leads) < 0 or self.recorder_timeout_s <= 0:
            raise ConfigError("need recorder_lead_s, policy_lead_s >= 0, recorder_timeout_s > 0")
        # Each pacer reports the stamp of the last message it saw; a lead shorter than that
        # message's period holds the sim before it publishes the next one: a deadlock.
        clock_hz = self.clock_hz or self.physics_hz
        for name, topic, hz in (("recorder_lead_s", "/clock", clock_hz),
                                ("policy_lead_s", "/clock", clock_hz),
                                ("motion_lead_s", "/joint_states", self.joint_state_hz)):
            lead = getattr(self, name)
            if 0 < lead < 1.0 / hz:
                raise ConfigError(f"{name}={lead:g} is shorter than one {topic} period "
                                  f"(1/{hz} s): the sim would wait for a message it holds back")
        if self.real_time_factor < 0:
            raise ConfigError(f"real_time_factor must be >= 0, got {self.real_time_factor}")
        resolve_objects(self.objects)  # unknown names raise ConfigError
        resolve_objects(self.targets)
        CameraConfig(self.image_width, self.image_height, self.fov_deg)
        unknown = [cam for cam in self.cameras if cam not in c.CAMERAS]
        if unknown:
            raise ConfigError(f"unknown camera(s) {', '.join(unknown)} "
                              f"(known: {', '.join(c.CAMERAS)})")

    @property
    def camera(self) -> CameraConfig:
        """Camera configuration of both cameras."""
        return CameraConfig(self.image_width, self.image_height, self.fov_deg)


_MARKER_TYPES = {Shape.BOX: Marker.CUBE, Shape.CYLINDER: Marker.CYLINDER,
                 Shape.SPHERE: Marker.SPHERE, Shape.CAPSULE: Marker.CYLINDER,
                 Shape.MESH: Marker.SPHERE}


@dataclass
class Pacer:
    """A node the sim must not outrun: the sim time it has reached, and when it said so."""

    topic: str
    lead_ns: int
    progress_ns: int = -1  # -1: not heard from (or gone silent)
    wall: float = 0.0

    def on_progress(self, msg: Clock) -> None:
        t = m.from_time(msg.clock)
        self.progress_ns = -1 if t == 0 else max(self.progress_ns, t)  # 0: released
        self.wall = time.monotonic()

    def behind(self, now_ns: int) -> bool:
        """Whether the sim at now_ns is more than the lead ahead of this live pacer."""
        return self.progress_ns >= 0 and now_ns - self.progress_ns > self.lead_ns


class SimNode(Node):
    """The PyBullet simulation as a ROS 2 node."""

    def __init__(self) -> None:
        super().__init__("sim")
        self.config = declare_config(self, SimNodeConfig)
        cfg = self.config
        self.world = SimWorld(cfg.camera, np.random.default_rng(cfg.seed), cfg.physics_hz,
                              cfg.shadows)
        self.step_ns = 1_000_000_000 // cfg.physics_hz
        self.now_ns = 0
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
        # Back-pressure: nodes that must see every step report the sim time they reached.
        self.pacers = [Pacer(t.name, int(lead * 1e9)) for t, lead in (
            (c.RECORDER_PROGRESS, cfg.recorder_lead_s), (c.POLICY_PROGRESS, cfg.policy_lead_s),
            (c.MOTION_PROGRESS, cfg.motion_lead_s)) if lead > 0]
        for pacer in self.pacers:
            self.create_subscription(Clock, pacer.topic, pacer.on_progress,
                                     qos_profile(c.RECORDER_PROGRESS.qos))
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

    def wait_for_pacers(self, executor: SingleThreadedExecutor) -> None:
        """Hold physics while a live pacer (recorder, policy) is more than its lead behind."""
        timeout = self.config.recorder_timeout_s
        for pacer in self.pacers:
            while pacer.behind(self.now_ns) and self.context.ok():
                if time.monotonic() - pacer.wall > timeout:
                    self.get_logger().warning(
                        f"{pacer.topic} silent for {timeout:.1f} s; running free of it")
                    pacer.progress_ns = -1
                    break
                t0 = time.perf_counter()
                executor.spin_once(timeout_sec=0.05)  # returns at the pacer's next message
                self.timing["pacer_wait"] += time.perf_counter() - t0

    def on_gripper(self, msg: Float64) -> None:
        self.world.command_gripper(float(msg.data))

    # --- simulation ---------------------------------------------------------------------
    def reset_world(self, seed: int, split: Split) -> dict[str, object]:
        """Build the scene of (seed, split) and publish it on /sim/scene."""
        cfg = self.config
        pool = resolve_objects(cfg.objects)
        targets = resolve_objects(cfg.targets) if cfg.targets else pool
        scene = sample_scene(seed, split, pool, targets)
        self.world.reset(scene)
        self._trajectory = None
        payload = scene.to_dict()
        payload["stamp_ns"] = self.now_ns
        payload["settled"] = SettledState(
            self.world.object_poses(),
            tuple(self.world.joints().position[:len(c.ARM_JOINTS)])).to_dict()
        self.pub_scene.publish(String(data=json.dumps(payload, sort_keys=True)))
        _color, _depth, _info, _pose = c.camera_topics("table")
        self.pub_camera["table"][3].publish(
            pose_stamped(self.world.camera_pose("table"), self.now_ns, c.BASE_FRAME))
        self.get_logger().info(
            f"scene seed={seed} split={split.value}: target {scene.target}, "
            f"{len(scene.objects)} objects")
        return payload

    def step_once(self) -> None:
        """One physics step and everything due at this step."""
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
        self.now_ns += self.step_ns
        now = self.now_ns
        step = world.steps
        if not cfg.clock_hz or step % (cfg.physics_hz // cfg.clock_hz) == 0:
            self.pub_clock.publish(Clock(clock=m.to_time(now)))
        if step % (cfg.physics_hz // cfg.joint_state_hz) == 0:
            j = world.joints()
            self.pub_joints.publish(m.joint_state(c.JOINT_NAMES, j.position, j.velocity,
                                                  j.effort, now))
            self.pub_ee.publish(pose_stamped(world.ee_pose(), now, c.BASE_FRAME))
        if step % (cfg.physics_hz // cfg.camera_hz) == 0:
            if cfg.cameras_enabled:
                for cam in cfg.cameras:
                    self.publish_camera(cam, now)
            self.publish_objects(now)
        if step % cfg.physics_hz == 0:
            self.publish_diagnostics(now)
        busy = self.timing["physics"] + self.timing["render"] - busy0
        self.timing["publish"] += time.perf_counter() - t_all - busy

    def publish_diagnostics(self, now: int) -> None:
        """Cumulative wall time by activity (the collection benchmark reads it from bags)."""
        values = [KeyValue(key=f"{k}_s", value=f"{v:.6f}") for k, v in self.timing.items()]
        values.append(KeyValue(key="steps", value=str(self.world.steps)))
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name="sim: timing",
                                  message="cumulative wall seconds", hardware_id="pybullet",
                                  values=values)
        self.pub_diag.publish(DiagnosticArray(header=m.header(now, ""), status=[status]))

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
        markers = MarkerArray()
        for i, (name, pose) in enumerate(sorted(self.world.object_poses().items())):
            obj = get_object(name)
            mk = Marker(header=m.header(now, c.BASE_FRAME), ns="objects", id=i, text=name,
                        type=_MARKER_TYPES[obj.shape], action=Marker.ADD)
            mk.pose = pose_stamped(pose, now, c.BASE_FRAME).pose
            sx, sy, sz = obj.size
            if obj.shape is Shape.BOX:
                mk.scale.x, mk.scale.y, mk.scale.z = sx, sy, sz
            elif obj.shape in (Shape.CYLINDER, Shape.CAPSULE):
                mk.scale.x = mk.scale.y = 2 * sx
                mk.scale.z = sy
            else:
                mk.scale.x = mk.scale.y = mk.scale.z = 2 * sx if obj.shape is Shape.SPHERE else 0.05
            mk.color.r, mk.color.g, mk.color.b, mk.color.a = obj.rgba
            markers.markers.append(mk)
        self.pub_objects.publish(markers)

    def run(self) -> None:
        """Step as fast as allowed, serving callbacks between steps."""
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        rtf = self.config.real_time_factor
        wall0, sim0 = time.monotonic(), self.now_ns
        while rclpy.ok():
            try:
                if self.paused:
                    t0 = time.perf_counter()
                    executor.spin_once(timeout_sec=0.01)
                    self.timing["paused"] += time.perf_counter() - t0
                    wall0, sim0 = time.monotonic(), self.now_ns  # pacing restarts on resume
                    continue
                executor.spin_once(timeout_sec=0.0)
                self.wait_for_pacers(executor)
                self.step_once()
            except Exception:
                if not self.context.ok():
                    break  # SIGINT/SIGTERM shut the context down mid-step
                raise
            if rtf > 0:
                ahead = (self.now_ns - sim0) / 1e9 / rtf - (time.monotonic() - wall0)
                if ahead > 0:
                    time.sleep(ahead)

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()


def to_trajectory(msg: JointTrajectoryMsg) -> JointTrajectory:
    """craft_ros trajectory of the seven arm joints from a JointTrajectory message."""
    names = list(msg.joint_names)
    missing = [j for j in c.ARM_JOINTS if j not in names]
    if missing:
        raise TrajectoryError(f"trajectory lacks joints {missing}")
    if not msg.points:
        raise TrajectoryError("trajectory has no points")
    idx = [names.index(j) for j in c.ARM_JOINTS]
    times = np.array([m.from_time(p.time_from_start) / 1e9 for p in msg.points])
    pos = np.array([[p.positions[i] for i in idx] for p in msg.points], float)
    vel = None
    if all(len(p.velocities) == len(names) for p in msg.points):
        vel = np.array([[p.velocities[i] for i in idx] for p in msg.points], float)
    return JointTrajectory(c.ARM_JOINTS, times, pos, vel)


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(SimNode, "sim", args))


if __name__ == "__main__":
    main()
