"""The sim's /robot_description, /tf and /tf_static, as robot_state_publisher and a camera
driver send them (on a real robot, its own robot_state_publisher does; craft publishes none).

Each link of the loaded URDF goes out relative to its parent link: on /tf_static when the
joint between is fixed, on /tf otherwise. The camera optical frames go on /tf_static (the
table camera under the base, the wrist camera under the hand). PyBullet's grasp-target link
is the contract's TCP frame, in the description as on /tf.
"""

from __future__ import annotations

from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from rclpy.node import Node
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from craft_ros.geometry import Pose
from msgs_py import contract as c
from msgs_py.messages import header
from nodes.common import publisher
from sim_bridge.description import FRAME_NAMES, robot_description
from sim_bridge.world import HAND_LINK, WRIST_CAMERA_IN_HAND, SimWorld


def transform_stamped(parent: str, child: str, pose: Pose, stamp_ns: int) -> TransformStamped:
    """child's pose in parent as a TransformStamped."""
    (x, y, z), (qx, qy, qz, qw) = pose.position, pose.orientation
    return TransformStamped(header=header(stamp_ns, parent), child_frame_id=child,
                            transform=Transform(translation=Vector3(x=x, y=y, z=z),
                                                rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)))


class SimTf:
    """Publishes the sim's description once (latched), its static transforms once per scene
    and its moving ones on demand."""

    def __init__(self, node: Node, world: SimWorld) -> None:
        self.world = world
        self.pub_tf = publisher(node, c.TF)
        self.pub_static = publisher(node, c.TF_STATIC)
        self.moving = [link for link in world.links if not link.fixed]
        self.fixed = [link for link in world.links if link.fixed]
        self.pub_description = publisher(node, c.ROBOT_DESCRIPTION)
        self.pub_description.publish(String(data=robot_description()))

    def publish_static(self, stamp_ns: int) -> None:
        """The fixed joints of the URDF and both camera optical frames (latched)."""
        transforms = [transform_stamped(FRAME_NAMES.get(link.parent, link.parent),
                                        FRAME_NAMES.get(link.name, link.name), pose, stamp_ns)
                      for link, pose in zip(self.fixed, self.world.link_transforms(self.fixed),
                                            strict=True)]
        transforms.append(transform_stamped(c.BASE_FRAME, c.optical_frame("table"),
                                            self.world.camera_pose("table"), stamp_ns))
        transforms.append(transform_stamped(HAND_LINK, c.optical_frame("wrist"),
                                            WRIST_CAMERA_IN_HAND, stamp_ns))
        self.pub_static.publish(TFMessage(transforms=transforms))

    def publish(self, stamp_ns: int) -> None:
        """The moving links, each in its parent link."""
        self.pub_tf.publish(TFMessage(transforms=[
            transform_stamped(FRAME_NAMES.get(link.parent, link.parent),
                              FRAME_NAMES.get(link.name, link.name), pose, stamp_ns)
            for link, pose in zip(self.moving, self.world.link_transforms(self.moving),
                                  strict=True)]))
