"""Where a motion node gets its planning scene: a small Protocol with interchangeable backends."""

from __future__ import annotations

from typing import Protocol

from visualization_msgs.msg import MarkerArray

from craft_ros.collision import PlanningScene
from craft_ros.geometry import Pose
from craft_ros.grasp_planning import workspace_scene
from msgs_py import contract as c
from nodes.common import LoopNode, subscription
from nodes.poses import pose_of


class SceneSource(Protocol):
    """Supplies the current planning scene and the objects' poses it was built from."""

    def ready(self) -> bool:
        """Whether a scene is available."""

    def object_poses(self) -> dict[str, Pose]:
        """Latest object poses by name (may be empty for sources without object identity)."""

    def scene(self) -> PlanningScene:
        """The planning scene (table, tray and obstacles)."""


class GroundTruthScene:
    """Objects from the simulator's /sim/objects: for full-stage collection in simulation only."""

    def __init__(self, node: LoopNode) -> None:
        self._poses: dict[str, Pose] = {}
        self.stamp_ns = 0
        subscription(node, c.SIM_OBJECTS, self._on_objects)

    def _on_objects(self, msg: MarkerArray) -> None:
        self._poses = {mk.text: pose_of(mk) for mk in msg.markers}
        if msg.markers:
            h = msg.markers[0].header.stamp
            self.stamp_ns = int(h.sec) * 1_000_000_000 + int(h.nanosec)

    def ready(self) -> bool:
        """Whether /sim/objects has arrived."""
        return bool(self._poses)

    def object_poses(self) -> dict[str, Pose]:
        """Ground-truth poses."""
        return dict(self._poses)

    def scene(self) -> PlanningScene:
        """Table, tray and every object as its bounding box."""
        return workspace_scene(self._poses)
