"""Planning scene from the table camera's depth (no ground truth): for SRP and real robots."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from craft_ros.collision import Box, CollisionChecker, PlanningScene
from craft_ros.geometry import Pose
from craft_ros.occupancy import (
    OccupancyParams,
    clear_sphere,
    depth_voxels,
    fill_below,
    remove_near,
)
from craft_ros.perception import DetectionReport
from craft_ros.workspace import TRAY
from msgs_py import contract as c
from nodes.camera import CameraView
from nodes.common import LoopNode, message_subscription

TARGET_FREE_RADIUS = 0.045  # m kept free around the detected target centre


class DepthScene:
    """Voxels of the table camera's latest depth image, robot cut out, target kept free."""

    def __init__(self, node: LoopNode, joints: Callable[[], NDArray[np.float64] | None],
                 params: OccupancyParams | None = None) -> None:
        self.camera = CameraView(node, "table", color=False)
        self.joints = joints
        self.params = params or OccupancyParams()
        self.target: DetectionReport | None = None
        self._robot = CollisionChecker(PlanningScene(), self_collision=False)
        message_subscription(node, c.DETECTION, DetectionReport, self._on_detection)

    def _on_detection(self, report: DetectionReport) -> None:
        if report.found:
            self.target = report

    def ready(self) -> bool:
        """Whether a depth frame and the joints are available."""
        return self.camera.ready(color=False) and self.joints() is not None

    def object_poses(self) -> dict[str, Pose]:
        """Depth carries no object identity."""
        return {}

    def voxels(self) -> NDArray[np.float64]:
        """Occupied voxel centres of the current view."""
        cam = self.camera
        assert cam.depth is not None
        assert cam.k is not None
        assert cam.pose is not None
        vox = depth_voxels(cam.depth, cam.k, cam.pose, self.params)
        q = self.joints()
        if q is not None:
            centres = self._robot.spheres(q)[0]
            vox = remove_near(vox, centres, self._robot.radius, self.params.robot_pad)
        if self.target is not None:
            vox = clear_sphere(vox, np.array(self.target.position), TARGET_FREE_RADIUS)
        if self.params.fill_below:
            vox = fill_below(vox, self.params.voxel, self.params.z[0])
        return vox

    def scene(self) -> PlanningScene:
        """Tray walls (known workspace) plus the observed voxels."""
        boxes = tuple(Box(n, h, p) for n, h, p in TRAY.walls())
        return PlanningScene(boxes, voxels=self.voxels(), voxel_size=self.params.voxel,
                             table_height=0.0)
