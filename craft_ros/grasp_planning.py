"""Object-centric planning: grasp labels projected into the scene, a feasible grasp g, the
approach offset dT of the paper (g_app = g * dT) and the key frames of a pick-and-place.

Grasp frames follow craft_ros.grasps: z is the approach (into the object), y the closing axis,
the origin the TCP. The paper's offset ranges are given in its grasp frame, whose x is the
approach: its dx (backwards along the approach) is our -z, its dy, dz our x, y; its roll is
about the approach (our z), its pitch and yaw about our x and y.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Mapping, MutableMapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.canonical_grasps import canonical_grasp
from craft_ros.catalog import get_object
from craft_ros.collision import Box, CollisionChecker, PlanningScene, fingers_may_touch
from craft_ros.errors import CraftError
from craft_ros.geometry import Pose, matrix_to_quat, quat_from_euler
from craft_ros.grasps import Grasp
from craft_ros.kinematics import IKError, IKOptions, solve_ik
from craft_ros.workspace import TRAY

FloatArray = NDArray[np.float64]


class GraspPlanningError(CraftError):
    """No feasible grasp (every label collides or is out of reach); the message counts why,
    `cause` says it in words that repeat from scene to scene (for counting)."""

    def __init__(self, message: str, cause: str = "") -> None:
        super().__init__(message)
        self.cause = cause or message


class Approach(StrEnum):
    """How the SRP approaches g_app (the paper's ablation "Approaching Target")."""

    RELAXED_LINEAR = "relaxed_linear"  # stand-off facing the target, then a near-linear path
    RANDOM_DIRECTION = "random_direction"  # one free-space motion straight to g_app
    STRICT_LINEAR = "strict_linear"  # a straight line from the start pose to g_app


class GraspSelection(StrEnum):
    """Which of an object's feasible grasp labels a demonstration uses."""

    ANY = "any"  # a random feasible label (from above first): the widest coverage
    # The feasible label nearest to a canonical grasp: approach straight down, closing axis
    # along the base y axis. Demonstrations of the same object then agree on the grasp, which
    # a deterministic (unimodal) policy needs; it fits objects symmetric about the vertical.
    TOP_DOWN = "top_down"
    # The feasible label nearest the target's own canonical grasp (craft_ros.canonical_grasps):
    # top_down's for objects symmetric about the vertical, a box closed across its narrow
    # side as it is turned, a lying capsule from above at a tilt along its axis, and so on;
    # every seen object has one that is feasible in most scenes.
    CANONICAL = "canonical"


TOP_DOWN_MAX_TILT = math.radians(25.0)
STANDOFF_M = 0.12  # the relaxed approach's stand-off, behind g_app along the approach axis


def top_down_cost(poses: FloatArray) -> FloatArray:
    """Angle (rad) of (n, 4, 4) TCP poses from the canonical top-down grasp: the approach's
    tilt from straight down plus the closing axis' heading from the base y axis (mod pi: the
    gripper is symmetric)."""
    tilt = np.arccos(np.clip(-poses[:, 2, 2], -1.0, 1.0))
    heading = np.arctan2(poses[:, 1, 1], poses[:, 0, 1]) - math.pi / 2
    heading = np.abs((heading + math.pi / 2) % math.pi - math.pi / 2)
    return np.asarray(tilt + heading, np.float64)


@dataclass(frozen=True)
class OffsetRanges:
    """The paper's ranges of dT (Table "Parameters used in our data collection pipeline")."""

    dx: tuple[float, float] = (0.0, 0.15)  # m, backwards along the approach
    dy: tuple[float, float] = (-0.05, 0.05)
    dz: tuple[float, float] = (-0.05, 0.05)
    roll: tuple[float, float] = (-math.pi / 4, math.pi / 4)
    pitch: tuple[float, float] = (-math.pi / 8, math.pi / 8)
    yaw: tuple[float, float] = (-math.pi / 8, math.pi / 8)


def sample_offset(rng: np.random.Generator, ranges: OffsetRanges = OffsetRanges()) -> Pose:
    """dT in our grasp frame (see the module docstring for the axis mapping)."""
    dx, dy, dz = (float(rng.uniform(*r)) for r in (ranges.dx, ranges.dy, ranges.dz))
    roll, pitch, yaw = (float(rng.uniform(*r)) for r in (ranges.roll, ranges.pitch, ranges.yaw))
    # Paper axes (x approach, y, z) -> ours (z approach, x, y): roll about z, pitch x, yaw y.
    rot = Pose(orientation=quat_from_euler(pitch, yaw, roll))
    return Pose((dy, dz, -dx)) * rot


def object_box(name: str, pose: Pose, pad: float = 0.0) -> Box:
    """Oriented bounding box of a catalog object at a body pose."""
    lo, hi = get_object(name).bounds()
    centre = tuple((a + b) / 2 for a, b in zip(lo, hi, strict=True))
    half = tuple((b - a) / 2 + pad for a, b in zip(lo, hi, strict=True))
    return Box(name, half, pose * Pose(centre))  # type: ignore[arg-type]


def workspace_scene(object_poses: Mapping[str, Pose], pad: float = 0.005) -> PlanningScene:
    """Planning scene of the table, the tray and the objects at their (ground-truth) poses."""
    boxes = [Box(n, h, p) for n, h, p in TRAY.walls()]
    boxes += [object_box(n, p, pad) for n, p in sorted(object_poses.items())]
    return PlanningScene(tuple(boxes), table_height=0.0)


def grasp_contacts(target: str) -> tuple[tuple[str, str], ...]:
    """Allowed (link, box) contacts at and near a grasp of target: fingers and hand."""
    return (*fingers_may_touch(target), ("panda_hand", target))


def world_grasps(labels: Sequence[Grasp], object_pose: Pose) -> FloatArray:
    """Labels as (n, 4, 4) TCP poses in the base frame."""
    t = object_pose.matrix()
    return np.einsum("ij,njk->nik", t, np.array([g.pose.matrix() for g in labels]))


@dataclass(frozen=True)
class GraspPlan:
    """A feasible grasp and the key frames of the pick-and-place around it (base frame)."""

    target: str
    label_index: int
    grasp: Pose  # g
    offset: Pose  # dT
    approach: Pose  # g_app = g * dT
    standoff: Pose  # facing the target from farther back, for the relaxed approach
    lift: Pose  # g raised straight up
    above_tray: Pose
    release: Pose
    q_grasp: tuple[float, ...]
    q_approach: tuple[float, ...]
    q_standoff: tuple[float, ...]
    width: float  # label width (object thickness between the fingers)


def _lifted(p: Pose, dz: float) -> Pose:
    return Pose((p.position[0], p.position[1], p.position[2] + dz), p.orientation)


def _top_down(x: float, y: float, z: float, yaw: float) -> Pose:
    """TCP pointing straight down (z = -world z), turned by yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    m = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    return Pose((x, y, z), matrix_to_quat(m))


def resting_pose(name: str, x: float, y: float, yaw: float) -> Pose:
    """Body pose of a catalog object resting on the table (z = 0) in its rest orientation,
    turned by yaw, with the centre of its bounds at (x, y): how a detection (a centre, no
    orientation) becomes an object pose."""
    obj = get_object(name)
    r = Pose(orientation=quat_from_euler(0.0, 0.0, yaw)) * Pose(orientation=obj.rest_orientation)
    lo, hi = (np.asarray(b, dtype=np.float64) for b in obj.bounds())
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
    m = r.matrix()[:3, :3]
    world = corners @ m.T
    centre = m @ ((lo + hi) / 2)
    return Pose((x - float(centre[0]), y - float(centre[1]), -float(world[:, 2].min())),
                r.orientation)


@dataclass(frozen=True)
class GraspApproach:
    """A label's grasp g with a collision-free IK solution and its approach pose g_app = g dT."""

    label_index: int
    grasp: Pose  # g
    offset: Pose  # dT
    approach: Pose  # g_app
    q_grasp: tuple[float, ...]
    q_approach: tuple[float, ...]
    grasp_matrix: FloatArray = field(repr=False, compare=False)  # g as projected (4, 4)


def grasp_approaches(
    labels: Sequence[Grasp],
    object_pose: Pose,
    grasp_checker: CollisionChecker,
    free_checker: CollisionChecker,
    q_start: ArrayLike,
    rng: np.random.Generator,
    ranges: OffsetRanges = OffsetRanges(),
    max_candidates: int = 150,
    max_approach_up: float = 0.2,
    counts: MutableMapping[str, int] | None = None,
    selection: GraspSelection = GraspSelection.ANY,
    target: str | None = None,
) -> Iterator[GraspApproach]:
    """The paper's g_app distribution: labels projected at object_pose, in random order (from
    above first), each with IK at g (grasp_checker: the fingers may touch the target) and at
    g_app = g * dT, dT drawn from `ranges` (free_checker). Yields every candidate that passes;
    `counts` receives why the others failed. The one home of g_app sampling: full-stage plans
    and SRP-only approach poses both draw from it. With selection TOP_DOWN only labels within
    TOP_DOWN_MAX_TILT of straight down are tried, nearest the canonical grasp first (dT is
    still drawn). With selection CANONICAL only labels near the canonical grasp of `target`
    (its catalog name, required then) are tried, nearest first.
    """
    if selection is GraspSelection.CANONICAL and target is None:
        raise GraspPlanningError("the canonical grasp selection needs the target's name")
    counts = counts if counts is not None else {}
    poses = world_grasps(labels, object_pose)
    upward = poses[:, 2, 2] <= max_approach_up
    # The fingertips must stay above the table.
    tips_ok = poses[:, 2, 3] > 0.008
    candidates = np.flatnonzero(upward & tips_ok)
    counts.update({"pointing up": int((~upward).sum()),
                   "below table": int((upward & ~tips_ok).sum()),
                   "no IK or collision at g": 0, "no IK or collision at g_app": 0})
    ik = IKOptions(n_seeds=6, max_iterations=80)
    # Try grasps from above first (within 60 deg of straight down), in random order: on a
    # table most side grasps of small objects put the hand into the table.
    if selection is GraspSelection.TOP_DOWN:
        cost = top_down_cost(poses[candidates])
        tilted = np.arccos(np.clip(-poses[candidates, 2, 2], -1.0, 1.0)) > TOP_DOWN_MAX_TILT
        counts["not top-down"] = int(tilted.sum())
        order = candidates[~tilted][np.argsort(cost[~tilted], kind="stable")][:max_candidates]
    elif selection is GraspSelection.CANONICAL:
        canonical = canonical_grasp(str(target))
        cost = canonical.cost(poses[candidates], object_pose)
        near = canonical.usable(poses[candidates], object_pose)
        counts["not canonical"] = int((~near).sum())
        order = candidates[near][np.argsort(cost[near], kind="stable")][:max_candidates]
    else:
        down = poses[candidates, 2, 2] <= -0.5
        order = np.concatenate([rng.permutation(candidates[down]),
                                rng.permutation(candidates[~down])])[:max_candidates]
    q0 = np.asarray(q_start, dtype=np.float64)
    # Random IK restarts draw as many numbers as convergence takes, which depends on the
    # measured start joints; dT gets its own stream so that the same seed gives the same
    # offsets (and the same plan) even when IK converges a few iterations apart.
    offset_rng = np.random.default_rng(int(rng.integers(0, 2**63 - 1)))
    for idx in order:
        g = Pose.from_matrix(poses[idx])
        try:
            qg = solve_ik(g, q0, rng, ik, accept=grasp_checker.is_valid)
        except IKError:
            counts["no IK or collision at g"] += 1
            continue
        dt = sample_offset(offset_rng, ranges)
        g_app = g * dt
        try:
            qa = solve_ik(g_app, qg, rng, ik, accept=free_checker.is_valid)
        except IKError:
            counts["no IK or collision at g_app"] += 1
            continue
        yield GraspApproach(int(idx), g, dt, g_app, tuple(float(v) for v in qg),
                            tuple(float(v) for v in qa), poses[idx])


NO_STANDOFF = "no IK or collision at stand-off"


def solve_standoff(ga: GraspApproach, checker: CollisionChecker, rng: np.random.Generator,
                   standoff: float = STANDOFF_M) -> tuple[Pose, tuple[float, ...]]:
    """The relaxed approach's stand-off (standoff m behind g_app along the approach axis) and
    a collision-free IK solution there, from g_app's; IKError if there is none."""
    stand = ga.approach * Pose((0.0, 0.0, -standoff))
    qs = solve_ik(stand, np.array(ga.q_approach), rng, IKOptions(n_seeds=6, max_iterations=80),
                  accept=checker.is_valid)
    return stand, tuple(float(v) for v in qs)


def plan_grasp(
    labels: Sequence[Grasp],
    target: str,
    object_poses: Mapping[str, Pose],
    q_start: ArrayLike,
    rng: np.random.Generator,
    ranges: OffsetRanges = OffsetRanges(),
    max_candidates: int = 150,
    max_approach_up: float = 0.2,
    standoff: float = STANDOFF_M,
    lift: float = 0.15,
    selection: GraspSelection = GraspSelection.ANY,
) -> GraspPlan:
    """Sample a collision-free, reachable grasp of `target` and its approach pose.

    grasp_approaches (labels pointing up, from under the table, dropped; IK at g with the
    fingers allowed to touch the target, IK at g_app with nothing allowed), then IK at the
    stand-off with nothing allowed, each checked with the sphere model of the whole arm;
    `selection` as in grasp_approaches. Raises GraspPlanningError with the counts of each
    failure.
    """
    if target not in object_poses:
        raise GraspPlanningError(f"target {target!r} is not in the scene")
    if not labels:
        raise GraspPlanningError(f"{target} has no grasp labels (run `craft annotate {target}`)")
    scene = workspace_scene(object_poses)
    # The labels already guarantee that the real gripper clears the real target; the box and
    # sphere models are coarser, so the hand and fingers may touch the target's box at g.
    grasp_checker = CollisionChecker(scene, margin=0.005, gripper_width=0.08,
                                     allowed=grasp_contacts(target))
    free_checker = CollisionChecker(scene, margin=0.01)
    counts: dict[str, int] = {}
    for ga in grasp_approaches(labels, object_poses[target], grasp_checker, free_checker,
                               q_start, rng, ranges, max_candidates, max_approach_up, counts,
                               selection, target):
        try:
            stand, qs = solve_standoff(ga, free_checker, rng, standoff)
        except IKError:
            counts[NO_STANDOFF] = counts.get(NO_STANDOFF, 0) + 1
            continue
        gm = ga.grasp_matrix
        yaw = math.atan2(gm[1, 1], gm[0, 1])  # keep the closing axis' heading over the tray
        tx, ty = TRAY.centre
        above = _top_down(tx, ty, TRAY.wall_height + 0.20, yaw)
        return GraspPlan(
            target=target, label_index=ga.label_index, grasp=ga.grasp, offset=ga.offset,
            approach=ga.approach, standoff=stand, lift=_lifted(ga.grasp, lift),
            above_tray=above, release=_lifted(above, -0.08), q_grasp=ga.q_grasp,
            q_approach=ga.q_approach, q_standoff=qs,
            width=labels[ga.label_index].width)
    tried = ", ".join(f"{k}: {v}" for k, v in counts.items() if v)
    top = max(counts, key=lambda k: counts[k]) if any(counts.values()) else "none tried"
    raise GraspPlanningError(
        f"no feasible grasp of {target} among {len(labels)} labels ({tried or 'none tried'})",
        cause=f"no feasible grasp of {target}, most labels {top}")
