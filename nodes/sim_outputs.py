"""Everything the sim publishes, on the schedule of craft_ros.sim_schedule: /clock, joint states,
the TCP pose, /tf, both cameras, ground truth and its timing diagnostics."""

from __future__ import annotations

import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from craft_ros.sim_schedule import due_at
from msgs_py import contract as c
from msgs_py import messages as m
from nodes.common import publisher
from nodes.poses import pose_stamped
from nodes.sim_config import SimNodeConfig
from nodes.sim_messages import object_markers, timing_diagnostics
from nodes.sim_tf import SimTf
from sim_bridge.world import SimWorld


class SimOutputs:
    """The sim node's publishers; `timing` sums wall seconds by activity."""

    def __init__(self, node: Node, world: SimWorld, cfg: SimNodeConfig) -> None:
        self.world = world
        self.cfg = cfg
        self._k = cfg.camera.intrinsics()
        self.timing = {"physics": 0.0, "render": 0.0, "publish": 0.0, "pacer_wait": 0.0,
                       "paused": 0.0}
        self.pub_clock = publisher(node, c.CLOCK)
        self.pub_joints = publisher(node, c.JOINT_STATES)
        self.pub_ee = publisher(node, c.EE_POSE)
        self.pub_objects = publisher(node, c.SIM_OBJECTS)
        self.pub_diag = publisher(node, c.DIAGNOSTICS)
        self.pub_camera = {}
        for cam in c.CAMERAS:
            color, depth, info, pose = c.camera_topics(cam)
            self.pub_camera[cam] = tuple(publisher(node, t) for t in (color, depth, info, pose))
        self.tf = SimTf(node, world)

    def publish_scene_statics(self, now: int) -> None:
        """What is fixed for a scene: /tf_static and the table camera's latched pose."""
        self.tf.publish_static(now)
        self.pub_camera["table"][3].publish(
            pose_stamped(self.world.camera_pose("table"), now, c.BASE_FRAME))

    def publish_due(self, steps: int, now: int, pacer_wait_s: float) -> bool:
        """Publish everything due at this step; whether anything other nodes react to was."""
        cfg, world = self.cfg, self.world
        due = due_at(steps, cfg.rates)
        if due.clock:
            self.pub_clock.publish(Clock(clock=m.to_time(now)))
        if due.joints:
            j = world.joints()
            self.pub_joints.publish(m.joint_state(c.JOINT_NAMES, j.position, j.velocity,
                                                  j.effort, now))
            self.pub_ee.publish(pose_stamped(world.ee_pose(), now, c.BASE_FRAME))
        if due.cameras:
            self.tf.publish(now)
            for cam in cfg.cameras if cfg.cameras_enabled else ():
                self.publish_camera(cam, now)
            self.pub_objects.publish(object_markers(world.object_poses(), now))
        if due.diagnostics:
            self.timing["pacer_wait"] = pacer_wait_s
            self.pub_diag.publish(timing_diagnostics(self.timing, world.steps, now))
        return due.published

    def publish_camera(self, cam: str, now: int) -> None:
        """Render one camera and publish its four topics with one stamp."""
        t0 = time.perf_counter()
        frame = self.world.render(cam)
        self.timing["render"] += time.perf_counter() - t0
        pub_color, pub_depth, pub_info, pub_pose = self.pub_camera[cam]
        fid = c.optical_frame(cam)
        pub_color.publish(m.rgb_image(frame.rgb, now, fid))
        pub_depth.publish(m.depth_image(frame.depth, now, fid))
        pub_info.publish(m.camera_info(self._k, self.cfg.image_width, self.cfg.image_height,
                                       now, fid))
        if cam != "table":
            pub_pose.publish(pose_stamped(frame.pose, now, c.BASE_FRAME))
