"""One canonical grasp per catalog object: the grasp its demonstrations should agree on.

`--grasps canonical` picks, per scene, the feasible label nearest the target's canonical grasp
(craft_ros.grasp_planning), so that demonstrations of one object grasp it the same way (a
deterministic policy needs unimodal demonstrations). It generalises `top_down` (approach
straight down, closing axis along the base y axis), which fits objects symmetric about the
vertical but not every seen object: a lying capsule's top-down labels all put the fingertips
into the table, and a box's closing axis must follow the box, not the base.

A canonical grasp is given in one of two frames:

* BASE: the closing axis' heading is fixed in the robot base frame (along base y). For
  objects symmetric about the vertical (upright cylinders, spheres) every heading looks the
  same, so the base frame is the one that makes the demonstrations agree.
* OBJECT: the closing axis' heading follows a body axis of the object as it lies (its
  horizontal projection); the grasp then turns with the object's yaw.

The approach is straight down, or tilted by `tilt` about the canonical closing axis (so the
closing axis stays horizontal); of the two directions of a tilt the one whose horizontal part
points towards the robot base is canonical (measured: a lying capsule has it feasible in 14 of
20 train scenes, the outward one in 12). `period` is the symmetry of the closing heading: pi
for a parallel gripper (a half turn swaps the fingers), pi/2 for a square footprint (a cube
looks the same turned by a quarter).

Labels farther than `max_deviation` from the canonical approach, or whose closing heading is
farther than `max_heading` from the canonical one, are not used: falling back to a different
grasp would make the demonstrations multimodal again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from craft_ros.catalog import CatalogObject, Shape, get_object
from craft_ros.errors import ConfigError
from craft_ros.geometry import Pose, Vec3

FloatArray = NDArray[np.float64]

MAX_OPENING = 0.08  # m, the Panda's; a box is closed across a horizontal side narrower than it
SQUARE_TOLERANCE = 0.1  # sides within 10 % of each other: a square footprint (period pi/2)


class CanonicalFrame(StrEnum):
    """Where a canonical grasp's closing heading is fixed."""

    BASE = "base"  # along the base y axis (objects symmetric about the vertical)
    OBJECT = "object"  # along a body axis of the object as it lies


@dataclass(frozen=True)
class CanonicalGrasp:
    """The grasp an object's demonstrations agree on (see the module docstring)."""

    description: str
    frame: CanonicalFrame = CanonicalFrame.BASE
    closing_axis: Vec3 = (0.0, 1.0, 0.0)  # body axis the closing heading follows (OBJECT)
    tilt: float = 0.0  # rad, approach from straight down, about the closing axis, inwards
    period: float = math.pi  # rad, symmetry of the closing heading
    max_deviation: float = math.radians(25.0)  # rad, of a usable label's approach
    max_heading: float = math.pi / 2  # rad, of a usable label's closing heading (pi/2: any)

    def __post_init__(self) -> None:
        if not 0.0 <= self.tilt <= math.pi / 2:
            raise ConfigError(f"canonical tilt must be in [0, pi/2], got {self.tilt}")
        if not 0.0 < self.period <= math.pi:
            raise ConfigError(f"canonical period must be in (0, pi], got {self.period}")
        if float(np.linalg.norm(self.closing_axis)) < 1e-6:
            raise ConfigError("canonical closing_axis must be non-zero")

    def heading(self, object_pose: Pose) -> float:
        """Canonical closing heading (rad, base frame) for the object at object_pose; the base
        y axis if the frame is BASE or the body axis stands (nearly) vertical."""
        if self.frame is CanonicalFrame.OBJECT:
            axis = object_pose.matrix()[:3, :3] @ np.asarray(self.closing_axis, np.float64)
            if math.hypot(axis[0], axis[1]) > 0.3 * float(np.linalg.norm(axis)):
                return math.atan2(axis[1], axis[0])
        return math.pi / 2

    def approach(self, object_pose: Pose) -> FloatArray:
        """Canonical approach (unit, base frame): straight down, tilted by tilt about the
        canonical closing axis, its horizontal part towards the robot base."""
        psi = self.heading(object_pose)
        side = np.array([-math.sin(psi), math.cos(psi)])  # horizontal part of (u x down)
        outward = np.asarray(object_pose.position[:2], np.float64)
        sign = 1.0 if float(side @ outward) < 0 else -1.0
        s, c = math.sin(self.tilt), math.cos(self.tilt)
        return np.array([sign * s * side[0], sign * s * side[1], -c])

    def deviations(self, poses: FloatArray, object_pose: Pose) -> tuple[FloatArray, FloatArray]:
        """(approach, heading) angles (rad) of (n, 4, 4) TCP poses (base frame) from this
        canonical grasp of the object at object_pose; the heading modulo period."""
        a = self.approach(object_pose)
        approach = np.arccos(np.clip(poses[:, :3, 2] @ a, -1.0, 1.0))
        p = self.period
        heading = np.arctan2(poses[:, 1, 1], poses[:, 0, 1]) - self.heading(object_pose)
        heading = np.abs((heading + p / 2) % p - p / 2)
        return np.asarray(approach, np.float64), np.asarray(heading, np.float64)

    def cost(self, poses: FloatArray, object_pose: Pose) -> FloatArray:
        """Angle (rad) of each TCP pose from the canonical grasp: approach plus heading."""
        approach, heading = self.deviations(poses, object_pose)
        return approach + heading

    def usable(self, poses: FloatArray, object_pose: Pose) -> NDArray[np.bool_]:
        """Which TCP poses are near enough the canonical grasp to be used."""
        approach, heading = self.deviations(poses, object_pose)
        return np.asarray((approach <= self.max_deviation) & (heading <= self.max_heading))


# The top_down selection's canonical grasp, for every object.
TOP_DOWN_GRASP = CanonicalGrasp("top-down, closing along base y")

_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
_OBJECT_HEADING_LIMIT = math.radians(30.0)

# Meshes have no shape class to reason from: their canonical grasps were chosen from their
# labels at their settled rest poses (the body axis the top-down labels close along that is
# feasible in most train scenes; bags/results/canonical_grasps.md has the measurements).
MESH_GRASPS: dict[str, CanonicalGrasp] = {
    "yellow_duck": CanonicalGrasp("top-down across the head, closing along the duck's body z "
                                  "(it rests with body y up)", CanonicalFrame.OBJECT, _Z,
                                  max_heading=_OBJECT_HEADING_LIMIT),
    "white_lego": CanonicalGrasp("top-down, closing across a side of the square brick (body x "
                                 "or z; it rests with body y up)", CanonicalFrame.OBJECT, _X,
                                 period=math.pi / 2),
    "green_rock": CanonicalGrasp("top-down, closing along the rock's body x",
                                 CanonicalFrame.OBJECT, _X, max_heading=_OBJECT_HEADING_LIMIT),
    "blue_gem": CanonicalGrasp("top-down, closing along the gem's body x",
                               CanonicalFrame.OBJECT, _X, max_heading=_OBJECT_HEADING_LIMIT),
}

CAPSULE_TILT = math.radians(35.0)


def canonical_grasp(obj: CatalogObject | str) -> CanonicalGrasp:
    """The canonical grasp of a catalog object: by name for meshes, else by shape class.

    * cylinder, sphere (symmetric about the vertical as they rest): top-down, closing along
      base y (= top_down);
    * box: top-down, closing across its narrower horizontal side (body x or y) with the
      heading following the box' yaw; a square footprint either side (period pi/2);
    * capsule (lying, axis horizontal): closing across the diameter (body x, horizontal),
      the approach tilted by CAPSULE_TILT along the capsule's axis, towards the base: straight
      down the fingertips would meet the table;
    * mesh: MESH_GRASPS, top-down as top_down for a mesh not listed.
    """
    obj = get_object(obj) if isinstance(obj, str) else obj
    if obj.shape in (Shape.CYLINDER, Shape.SPHERE):
        return TOP_DOWN_GRASP
    if obj.shape is Shape.BOX:
        sx, sy, _ = obj.size
        if abs(sx - sy) <= SQUARE_TOLERANCE * max(sx, sy) and max(sx, sy) < MAX_OPENING:
            return CanonicalGrasp("top-down, closing across either side (square footprint)",
                                  CanonicalFrame.OBJECT, _X, period=math.pi / 2)
        axis, name = (_X, "x") if sx <= sy else (_Y, "y")
        return CanonicalGrasp(f"top-down, closing across the narrow side (body {name}, "
                              f"{min(sx, sy) * 100:.1f} cm)", CanonicalFrame.OBJECT, axis,
                              max_heading=_OBJECT_HEADING_LIMIT)
    if obj.shape is Shape.CAPSULE:
        return CanonicalGrasp(f"closing across the diameter, approach tilted "
                              f"{math.degrees(CAPSULE_TILT):.0f} deg from straight down along "
                              f"the capsule's axis, towards the base", CanonicalFrame.OBJECT, _X,
                              tilt=CAPSULE_TILT, max_heading=_OBJECT_HEADING_LIMIT)
    return MESH_GRASPS.get(obj.name, TOP_DOWN_GRASP)
