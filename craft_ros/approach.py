"""Approach poses near a detected target: reachable, collision-free.

sample_label_approach (SRP-only episodes) draws g_app as the full-stage task does: the target's
grasp labels projected at the detected position, times the paper's offset dT, through the same
grasp_planning.grasp_approaches. The detector gives a centre but no orientation, so the object's
yaw is drawn from the seeded generator, uniform like the scenes' yaws: the g_app distribution
around the object's position is then the full-stage one.

sample_approach is the paper's real-robot recipe (used for near-init evaluation): an
end-effector pose within 10 cm of the target position with the gripper oriented towards it.
IK and the planning scene reject the rest.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.codec import CodecError, Message
from craft_ros.collision import CollisionChecker, PlanningScene
from craft_ros.errors import CraftError
from craft_ros.geometry import Pose, matrix_to_quat
from craft_ros.grasp_planning import (
    NO_STANDOFF,
    GraspSelection,
    OffsetRanges,
    grasp_approaches,
    grasp_contacts,
    object_box,
    resting_pose,
    solve_standoff,
)
from craft_ros.grasps import Grasp
from craft_ros.kinematics import IKError, IKOptions, solve_ik

FloatArray = NDArray[np.float64]


class ApproachError(CraftError):
    """No reachable, collision-free approach pose was found."""


class ApproachSource(StrEnum):
    """How an approach pose is drawn."""

    LABELS = "labels"  # g_app = g * dT of a grasp label, as in full-stage plans
    AROUND = "around"  # within a distance of the target, facing it, random roll


@dataclass(frozen=True)
class ApproachRequest(Message):
    """Sample an approach pose from detections newer than after_ns (recorded as JSON)."""

    request_id: str
    after_ns: int = 0
    seed: int | None = None  # None: the sampler's own seed

    def __post_init__(self) -> None:
        if not self.request_id:
            raise CodecError("request_id is empty")
        if self.seed is not None and self.seed < 0:
            raise CodecError(f"seed must be >= 0, got {self.seed}")


@dataclass(frozen=True)
class ApproachResult(Message):
    """The sampled approach (ok) or why there is none (recorded as JSON)."""

    request_id: str
    ok: bool
    reason: str = ""
    pose: Pose | None = None
    q: tuple[float, ...] = ()
    distance: float = 0.0
    tries: int = 0
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the detected target position
    detection_stamp_ns: int = 0
    source: ApproachSource | None = None  # how the pose was drawn
    label_index: int = -1  # LABELS: the grasp label whose g_app this is
    object_yaw: float | None = None  # LABELS: the target's yaw assumed (drawn from the seed)
    grasp: Pose | None = None  # LABELS: g of that label
    q_standoff: tuple[float, ...] = ()  # LABELS: an IK solution at the relaxed stand-off

    def __post_init__(self) -> None:
        if self.ok and (self.pose is None or len(self.q) != 7):
            raise CodecError("an ok approach result needs a pose and 7 joint values q")
        if self.q_standoff and len(self.q_standoff) != 7:
            raise CodecError(f"q_standoff needs 7 values, got {len(self.q_standoff)}")


@dataclass(frozen=True)
class ApproachParams:
    """The sampling region around the target."""

    distance: tuple[float, float] = (0.05, 0.10)  # m from the target centre
    elevation: tuple[float, float] = (math.radians(35), math.radians(85))  # above the horizon
    max_tries: int = 60


@dataclass(frozen=True)
class ApproachPose:
    """A sampled approach: the TCP pose, an IK solution, and how it was drawn."""

    pose: Pose
    q: tuple[float, ...]
    distance: float  # m from the target position
    tries: int
    label_index: int = -1  # the grasp label g_app was drawn from (-1: around the target)
    object_yaw: float | None = None  # the yaw assumed for the target (labels only)
    grasp: Pose | None = None  # g of that label (labels only)
    # labels only: an IK solution at the relaxed approach's stand-off (STANDOFF_M behind g_app
    # along the approach axis), so the SRP path can start there as the full-stage one does
    q_standoff: tuple[float, ...] = ()


def facing(position: FloatArray, target: FloatArray, roll: float) -> Pose:
    """TCP at position with its z axis (the approach) pointing at target, turned by roll."""
    z = target - position
    z = z / np.linalg.norm(z)
    ref = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.95 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll), math.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    return Pose(tuple(float(v) for v in position),  # type: ignore[arg-type]
                matrix_to_quat(np.column_stack([x, y, z])))


def sample_approach(target: ArrayLike, q_seed: ArrayLike, checker: CollisionChecker,
                    rng: np.random.Generator,
                    params: ApproachParams = ApproachParams()) -> ApproachPose:
    """Draw poses around target until one has a collision-free IK solution."""
    t = np.asarray(target, dtype=np.float64)
    # Face the robot's side of the target half the time: most of those are reachable.
    base_azimuth = math.atan2(-t[1], -t[0])
    ik = IKOptions(n_seeds=4, max_iterations=80)
    for k in range(1, params.max_tries + 1):
        d = float(rng.uniform(*params.distance))
        el = float(rng.uniform(*params.elevation))
        az = float(base_azimuth + rng.uniform(-math.pi / 2, math.pi / 2)
                   if rng.random() < 0.5 else rng.uniform(-math.pi, math.pi))
        u = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        pose = facing(t + d * u, t, float(rng.uniform(-math.pi, math.pi)))
        try:
            q = solve_ik(pose, q_seed, rng, ik, accept=checker.is_valid)
        except IKError:
            continue
        return ApproachPose(pose, tuple(float(v) for v in q), d, k)
    raise ApproachError(f"no reachable, collision-free pose within "
                        f"{params.distance[1]:.2f} m of {np.round(t, 3).tolist()} "
                        f"in {params.max_tries} tries")


def _without_target_voxels(scene: PlanningScene, target: str, centre: FloatArray,
                           pad: float) -> PlanningScene:
    """scene without the voxels in the vertical column the resting target fills at any yaw."""
    if scene.voxels is None or len(scene.voxels) == 0:
        return scene
    box = object_box(target, resting_pose(target, float(centre[0]), float(centre[1]), 0.0))
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    world = (corners * np.array(box.half_extents)) @ box.pose.matrix()[:3, :3].T
    radius = float(np.max(np.linalg.norm(world[:, :2], axis=1))) + pad
    top = float(box.pose.position[2] + world[:, 2].max()) + pad
    v = scene.voxels
    keep = (np.linalg.norm(v[:, :2] - centre[:2], axis=1) > radius) | (v[:, 2] > top)
    return PlanningScene(scene.boxes, v[keep], scene.voxel_size, scene.table_height)


def sample_label_approach(
    labels: Sequence[Grasp],
    target: str,
    position: ArrayLike,
    q_seed: ArrayLike,
    scene: PlanningScene,
    rng: np.random.Generator,
    ranges: OffsetRanges | None = None,
    yaw_tries: int = 3,
    margin: float = 0.01,
    clear_pad: float = 0.015,
    selection: GraspSelection = GraspSelection.ANY,
) -> ApproachPose:
    """g_app of a label of `target` detected at `position` (its centre; no orientation).

    The voxels of `scene` (the obstacles as observed) in the column the target can occupy at
    any yaw (plus `clear_pad`) are dropped; then for up to `yaw_tries` yaws drawn from rng: the
    object at rest there (resting_pose), its box added to the scene, and grasp_approaches'
    first candidate: IK at g with the hand and fingers allowed to touch the target, at g_app
    free (`margin`); dT from `ranges` (default: the paper's, as in plan_grasp); labels as
    `selection` picks them (the full-stage demonstrations' selection, so g_app matches).
    ApproachError with the counts of why candidates failed otherwise.
    """
    if not labels:
        raise ApproachError(f"{target} has no grasp labels (run `craft annotate {target}`)")
    t = np.asarray(position, dtype=np.float64).reshape(3)
    # The target's own voxels (any yaw) give way to its box at the assumed yaw.
    scene = _without_target_voxels(scene, target, t, clear_pad)
    counts: dict[str, int] = {}
    tries = 0
    for _ in range(yaw_tries):
        yaw = float(rng.uniform(-math.pi, math.pi))
        pose = resting_pose(target, float(t[0]), float(t[1]), yaw)
        with_target = scene.with_box(object_box(target, pose, pad=0.005))
        grasp_checker = CollisionChecker(with_target, margin=0.005, gripper_width=0.08,
                                         allowed=grasp_contacts(target))
        free_checker = CollisionChecker(with_target, margin=margin)
        for found in grasp_approaches(labels, pose, grasp_checker, free_checker, q_seed, rng,
                                      ranges or OffsetRanges(), counts=counts,
                                      selection=selection, target=target):
            # The full-stage plan solves the stand-off too (plan_grasp): a g_app whose
            # stand-off has no collision-free IK would only be discarded by the planner.
            try:
                _, qs = solve_standoff(found, free_checker, rng)
            except IKError:
                counts[NO_STANDOFF] = counts.get(NO_STANDOFF, 0) + 1
                continue
            tries += sum(v for k, v in counts.items() if k.startswith("no IK"))
            return ApproachPose(found.approach, found.q_approach,
                                float(np.linalg.norm(np.array(found.approach.position) - t)),
                                tries + 1, found.label_index, yaw, found.grasp, qs)
        tries += sum(v for k, v in counts.items() if k.startswith("no IK"))
    why = ", ".join(f"{k}: {v}" for k, v in counts.items() if v)
    raise ApproachError(f"no label of {target} at {np.round(t, 3).tolist()} gives a reachable, "
                        f"collision-free g_app in {yaw_tries} yaws (last: {why or 'none'})")
