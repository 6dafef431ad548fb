"""Canonical grasps per object (`--grasps canonical`): top_down generalised so that every seen
object has a grasp its demonstrations agree on."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from craft_ros.canonical_grasps import (
    CAPSULE_TILT,
    MESH_GRASPS,
    TOP_DOWN_GRASP,
    CanonicalFrame,
    CanonicalGrasp,
    canonical_grasp,
)
from craft_ros.catalog import CATALOG, ObjectSet, Shape, get_object, objects_in
from craft_ros.errors import ConfigError
from craft_ros.geometry import Pose, matrix_to_quat, quat_from_euler
from craft_ros.grasp_planning import (
    GraspPlanningError,
    GraspSelection,
    grasp_approaches,
    plan_grasp,
    resting_pose,
    top_down_cost,
    world_grasps,
)
from craft_ros.grasps import AnnotationParams, Grasp, annotate, fibonacci_approaches
from craft_ros.scene import HOME_Q
from tests.craft_ros.test_grasps import box_cloud

Cloud = tuple[NDArray[np.float64], NDArray[np.float64]]


def random_poses(n: int, seed: int = 0) -> NDArray[np.float64]:
    rng = np.random.default_rng(seed)
    out = np.tile(np.eye(4), (n, 1, 1))
    for k in range(n):
        q = quat_from_euler(*(float(v) for v in rng.uniform(-math.pi, math.pi, 3)))
        out[k] = Pose((0.5, 0.0, 0.05), q).matrix()
    return out


def grasp_pose(approach: NDArray[np.float64], closing: NDArray[np.float64]) -> Pose:
    """TCP pose (base frame) with the given approach (z) and closing (y) axes."""
    z = approach / np.linalg.norm(approach)
    y = closing - np.dot(closing, z) * z
    y /= np.linalg.norm(y)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = np.cross(y, z), y, z
    m[:3, 3] = (0.5, 0.1, 0.03)
    return Pose.from_matrix(m)


# --- the table of canonical grasps ------------------------------------------------------------
def test_every_seen_object_has_a_canonical_grasp_of_its_own_class() -> None:
    for obj in objects_in(ObjectSet.SEEN):
        spec = canonical_grasp(obj)
        assert spec.description
        if obj.shape in (Shape.CYLINDER, Shape.SPHERE):
            assert spec is TOP_DOWN_GRASP
        else:
            assert spec.frame is CanonicalFrame.OBJECT, obj.name
        if obj.shape is Shape.MESH:
            assert spec is MESH_GRASPS[obj.name]
    assert canonical_grasp("red_cube").period == pytest.approx(math.pi / 2)  # square
    assert canonical_grasp("blue_block").closing_axis == (1.0, 0.0, 0.0)  # 3.5 of 3.5 x 7 cm
    assert canonical_grasp("brown_brick").closing_axis == (0.0, 1.0, 0.0)  # 3.5 of 6 x 3.5 cm
    assert canonical_grasp("pink_capsule").tilt == pytest.approx(CAPSULE_TILT)
    for obj in CATALOG:  # novel objects get their class' grasp too
        assert canonical_grasp(obj.name) == canonical_grasp(obj)


@pytest.mark.parametrize("kwargs", [{"tilt": -0.1}, {"period": 0.0},
                                    {"closing_axis": (0.0, 0.0, 0.0)}])
def test_bad_canonical_grasps_are_rejected(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        CanonicalGrasp("bad", **kwargs)  # type: ignore[arg-type]


def test_top_down_grasp_costs_what_top_down_cost_does() -> None:
    poses = random_poses(200)
    anywhere = Pose((0.4, -0.2, 0.02), quat_from_euler(0.0, 0.0, 1.1))
    np.testing.assert_allclose(TOP_DOWN_GRASP.cost(poses, anywhere), top_down_cost(poses),
                               atol=1e-9)


# --- object frame: a box is closed across its narrow side as it is turned ---------------------
@pytest.mark.parametrize("yaw", [-2.5, -0.4, 0.0, 0.9, 1.6])
def test_box_heading_follows_the_box(yaw: float) -> None:
    block = resting_pose("blue_block", 0.5, 0.1, yaw)
    body = block.matrix()[:3, :3]
    down = np.array([0.0, 0.0, -1.0])
    across = grasp_pose(down, body[:, 0]).matrix()[None]  # closing along body x (3.5 cm)
    along = grasp_pose(down, body[:, 1]).matrix()[None]  # along body y (7 cm): not canonical
    spec = canonical_grasp("blue_block")
    assert spec.cost(across, block)[0] == pytest.approx(0.0, abs=1e-9)
    assert spec.usable(across, block)[0]
    assert not spec.usable(along, block)[0]
    # top_down only looks at the base: wherever body y is nearer base y it prefers `along`
    if abs(math.cos(yaw)) > math.cos(math.pi / 4):
        assert top_down_cost(along)[0] < top_down_cost(across)[0]


def test_square_box_is_closed_across_either_side() -> None:
    cube = resting_pose("red_cube", 0.5, 0.1, 0.7)
    body = cube.matrix()[:3, :3]
    down = np.array([0.0, 0.0, -1.0])
    spec = canonical_grasp("red_cube")
    for axis in (body[:, 0], body[:, 1], -body[:, 0]):
        assert spec.cost(grasp_pose(down, axis).matrix()[None], cube)[0] == pytest.approx(
            0.0, abs=1e-9)


# --- the lying capsule: tilted along its axis, towards the base ------------------------------
@pytest.mark.parametrize(("x", "y", "yaw"), [(0.5, 0.1, 0.3), (0.45, -0.15, 2.0),
                                             (0.6, 0.2, -1.2)])
def test_capsule_canonical_approach_is_tilted_along_its_axis_inwards(x: float, y: float,
                                                                     yaw: float) -> None:
    capsule = resting_pose("pink_capsule", x, y, yaw)
    spec = canonical_grasp("pink_capsule")
    a = spec.approach(capsule)
    axis = capsule.matrix()[:3, 2]  # the capsule's axis, horizontal as it lies
    assert abs(axis[2]) < 1e-9
    tilt = math.acos(-a[2])
    assert tilt == pytest.approx(CAPSULE_TILT)
    horizontal = a[:2] / math.sin(tilt)
    assert abs(float(horizontal @ axis[:2])) == pytest.approx(1.0)  # along the axis
    assert float(horizontal @ np.array([x, y])) < 0  # towards the base
    closing = capsule.matrix()[:3, 0]  # body x: horizontal, across the diameter
    pose = grasp_pose(a, closing).matrix()[None]
    assert spec.cost(pose, capsule)[0] == pytest.approx(0.0, abs=1e-9)


# --- real labels --------------------------------------------------------------------------------
def capsule_cloud(r: float, length: float, h: float = 0.0025) -> Cloud:
    """Points on a capsule (axis z, cylinder part `length` long) with outward normals."""
    nt, nz = int(2 * math.pi * r / h), max(2, int(length / h))
    tt, zz = np.meshgrid((np.arange(nt) + 0.5) / nt * 2 * math.pi,
                         (np.arange(nz) + 0.5) / nz * length - length / 2, indexing="ij")
    t, z = tt.ravel(), zz.ravel()
    side_n = np.stack([np.cos(t), np.sin(t), 0 * t], 1)
    u = fibonacci_approaches(int(4 * math.pi * r * r / h / h))
    caps = u * r + np.where(u[:, 2:] > 0, 1.0, -1.0) * np.array([0.0, 0.0, length / 2])
    return (np.concatenate([side_n * r + np.stack([0 * t, 0 * t, z], 1), caps]),
            np.concatenate([side_n, u]))


@pytest.fixture(scope="module")
def capsule_labels() -> tuple[Grasp, ...]:
    r, length, _ = get_object("pink_capsule").size
    return annotate(*capsule_cloud(r, length), AnnotationParams(), np.random.default_rng(0))


def test_lying_capsule_has_a_canonical_plan_where_top_down_has_none(
        capsule_labels: tuple[Grasp, ...]) -> None:
    """The issue's case: pink_capsule's near-top-down labels all put the fingers into the
    table, so top_down plans nothing; canonical plans its tilted grasp."""
    capsule = resting_pose("pink_capsule", 0.5, 0.1, 0.4)
    poses = {"pink_capsule": capsule}
    with pytest.raises(GraspPlanningError, match="not top-down"):
        plan_grasp(capsule_labels, "pink_capsule", poses, HOME_Q, np.random.default_rng(0),
                   max_candidates=25, selection=GraspSelection.TOP_DOWN)
    plan = plan_grasp(capsule_labels, "pink_capsule", poses, HOME_Q, np.random.default_rng(0),
                      selection=GraspSelection.CANONICAL)
    m = plan.grasp.matrix()
    body = capsule.matrix()[:3, :3]
    assert abs(m[2, 1]) < math.sin(math.radians(25))  # closing axis about horizontal ...
    assert abs(float(m[:3, 1] @ body[:, 2])) < math.sin(math.radians(25))  # ... across it
    tilt = math.degrees(math.acos(-m[2, 2]))
    assert 10.0 < tilt < 60.0
    assert float(m[:2, 2] @ np.array(capsule.position[:2])) < 0  # tilted towards the base


def test_box_plan_closes_across_the_narrow_side() -> None:
    labels = annotate(*box_cloud((0.035, 0.07, 0.04)), AnnotationParams(),
                      np.random.default_rng(0))
    for yaw in (0.2, 1.4, -2.2):
        block = resting_pose("blue_block", 0.5, -0.05, yaw)
        plan = plan_grasp(labels, "blue_block", {"blue_block": block}, HOME_Q,
                          np.random.default_rng(1), selection=GraspSelection.CANONICAL)
        m, body = plan.grasp.matrix(), block.matrix()[:3, :3]
        assert abs(float(m[:3, 1] @ body[:, 0])) > math.cos(math.radians(30)), yaw
        assert math.degrees(math.acos(-m[2, 2])) < 25.0 + 1e-6
        order = canonical_grasp("blue_block").cost(world_grasps(labels, block), block)
        assert order[plan.label_index] < math.radians(25.0 + 30.0)


def test_canonical_selection_needs_the_target() -> None:
    with pytest.raises(GraspPlanningError, match="target"):
        next(grasp_approaches((), Pose(), None, None, HOME_Q,  # type: ignore[arg-type]
                              np.random.default_rng(0), selection=GraspSelection.CANONICAL))


def test_grasp_pose_helper_is_proper() -> None:
    p = grasp_pose(np.array([0.3, 0.0, -1.0]), np.array([0.0, 1.0, 0.2])).matrix()
    np.testing.assert_allclose(np.linalg.det(p[:3, :3]), 1.0)
    assert matrix_to_quat(p[:3, :3]) is not None
