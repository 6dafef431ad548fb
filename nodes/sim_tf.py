"""The sim's /tf and /tf_static, as robot_state_publisher and a camera driver send them.

Each link of the loaded URDF goes out relative to its parent link: on /tf_static when the
joint between is fixed, on /tf otherwise. The camera optical frames go on /tf_static (the
table camera under the base, the wrist camera under the hand). PyBullet's grasp-target link
is the contract's TCP frame.
"""

from __future__ import annotations

from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from rclpy.node import Node
from tf2_msgs.msg import TFMessage

from craft_ros.geometry import Pose
from msgs_py import contract as c
from msgs_py.messages import header
from nodes.common import publisher
from sim_bridge.world import HAND_LINK, TCP_LINK, WRIST_CAMERA_IN_HAND, SimWorld

FRAME_NAMES = {TCP_LINK: c.EE_FRAME}  # PyBullet link name -> TF frame name


def transform_stamped(parent: str, child: str, pose: Pose, stamp_ns: int) -> TransformStamped:
    """child's pose in parent as a TransformStamped."""
    (x, y, z), (qx, qy, qz, qw) = pose.position, pose.orientation
    return TransformStamped(header=header(stamp_ns, parent), child_frame_id=child,
                            transform=Transform(translation=Vector3(x=x, y=y, z=z),
                                                rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)))


class SimTf:
    """Publishes the sim's transforms: static ones once per scene, moving ones on demand."""

    def __init__(self, node: Node, world: SimWorld) -> None:
        self.world = world
        self.pub_tf = publisher(node, c.TF)
        self.pub_static = publisher(node, c.TF_STATIC)
        links = world.links
        self.moving = [link for link in links if not link.fixed]
        self.fixed = [link for link in links if link.fixed]
        self._names = sorted({link.name for link in links} | {link.parent for link in links}
                             - {links[0].parent})

    def _poses(self) -> dict[str, Pose]:
        poses = dict(zip(self._names, self.world.link_poses(self._names), strict=True))
        poses[self.world.links[0].parent] = Pose()
        return poses

    def publish_static(self, stamp_ns: int) -> None:
        """The fixed joints of the URDF and both camera optical frames (latched)."""
        poses = self._poses()
        transforms = [transform_stamped(FRAME_NAMES.get(link.parent, link.parent),
                                        FRAME_NAMES.get(link.name, link.name),
                                        poses[link.parent].inverse() * poses[link.name],
                                        stamp_ns) for link in self.fixed]
        transforms.append(transform_stamped(c.BASE_FRAME, c.optical_frame("table"),
                                            self.world.camera_pose("table"), stamp_ns))
        transforms.append(transform_stamped(HAND_LINK, c.optical_frame("wrist"),
                                            WRIST_CAMERA_IN_HAND, stamp_ns))
        self.pub_static.publish(TFMessage(transforms=transforms))

    def publish(self, stamp_ns: int) -> None:
        """The moving links, each in its parent link."""
        poses = self._poses()
        self.pub_tf.publish(TFMessage(transforms=[
            transform_stamped(link.parent, link.name,
                              poses[link.parent].inverse() * poses[link.name], stamp_ns)
            for link in self.moving]))
