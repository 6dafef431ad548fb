"""The table camera as perception nodes see it: latest RGB, depth, intrinsics and extrinsics."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from craft_ros.geometry import Pose
from msgs_py import contract as c
from msgs_py.messages import from_time, image_array
from nodes.common import LoopNode, subscription
from nodes.poses import pose_of


class CameraView:
    """Keeps the latest frame of one RGB-D camera with its CameraInfo and pose."""

    def __init__(self, node: LoopNode, camera: str = "table", color: bool = True) -> None:
        color_t, depth_t, info_t, pose_t = c.camera_topics(camera)
        self.rgb: NDArray[np.uint8] | None = None
        self.depth: NDArray[np.float32] | None = None
        self.k: NDArray[np.float64] | None = None
        self.pose: Pose | None = None
        self.stamp_ns = 0
        self.depth_stamp_ns = 0
        if color:
            subscription(node, color_t, self._on_color)
        subscription(node, depth_t, self._on_depth)
        subscription(node, info_t, self._on_info)
        subscription(node, pose_t, self._on_pose)

    def _on_color(self, msg: Any) -> None:
        self.rgb = image_array(msg)
        self.stamp_ns = from_time(msg.header.stamp)

    def _on_depth(self, msg: Any) -> None:
        self.depth = image_array(msg)
        self.depth_stamp_ns = from_time(msg.header.stamp)

    def _on_info(self, msg: Any) -> None:
        self.k = np.array(msg.k, dtype=np.float64).reshape(3, 3)

    def _on_pose(self, msg: Any) -> None:
        self.pose = pose_of(msg)

    def ready(self, color: bool = True) -> bool:
        """Whether a full frame (and its calibration) has arrived."""
        have_color = self.rgb is not None or not color
        return bool(have_color and self.depth is not None and self.k is not None
                    and self.pose is not None)
