"""Approach poses: g_app of grasp labels at a detected target, and within 10 cm facing it;
reachable and collision-free."""

from __future__ import annotations

import math

import numpy as np
import pytest

from craft_ros.approach import (
    ApproachError,
    ApproachParams,
    facing,
    sample_approach,
    sample_label_approach,
)
from craft_ros.catalog import get_object
from craft_ros.collision import Box, CollisionChecker, PlanningScene
from craft_ros.geometry import Pose
from craft_ros.grasp_planning import (
    STANDOFF_M,
    GraspSelection,
    OffsetRanges,
    object_box,
    plan_grasp,
    resting_pose,
    workspace_scene,
    world_grasps,
)
from craft_ros.grasps import AnnotationParams, Grasp, annotate
from craft_ros.kinematics import fk_pose
from craft_ros.scene import HOME_Q
from tests.craft_ros.test_grasps import cylinder_cloud

TARGET = np.array([0.5, 0.05, 0.025])


def checker() -> CollisionChecker:
    box = Box("target", (0.02, 0.02, 0.025), Pose(tuple(TARGET)))
    return CollisionChecker(PlanningScene((box,)), margin=0.01)


def test_facing_points_the_approach_axis_at_the_target():
    pose = facing(np.array([0.4, 0.0, 0.2]), TARGET, roll=0.3)
    z = pose.matrix()[:3, 2]
    to_target = (TARGET - np.array(pose.position)) / np.linalg.norm(TARGET - pose.position)
    np.testing.assert_allclose(z, to_target, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_samples_are_near_facing_reachable_and_free(seed):
    chk = checker()
    ap = sample_approach(TARGET, HOME_Q, chk, np.random.default_rng(seed))
    p = np.array(ap.pose.position)
    assert 0.05 <= np.linalg.norm(p - TARGET) <= 0.10 + 1e-9
    z = ap.pose.matrix()[:3, 2]
    assert np.dot(z, (TARGET - p) / np.linalg.norm(TARGET - p)) > 0.999
    assert chk.is_valid(np.array(ap.q))
    reached = fk_pose(np.array(ap.q))
    assert np.linalg.norm(np.array(reached.position) - p) < 1e-3


def test_same_seed_same_pose():
    a = sample_approach(TARGET, HOME_Q, checker(), np.random.default_rng(3))
    b = sample_approach(TARGET, HOME_Q, checker(), np.random.default_rng(3))
    assert a == b


def test_unreachable_target_raises_with_reason():
    far = np.array([2.0, 0.0, 0.05])
    with pytest.raises(ApproachError, match="no reachable, collision-free pose"):
        sample_approach(far, HOME_Q, checker(), np.random.default_rng(0),
                        ApproachParams(max_tries=5))


# --- g_app from grasp labels (SRP-only episodes) ---------------------------------------------
@pytest.fixture(scope="module")
def can_labels() -> tuple[Grasp, ...]:
    """Labels of the yellow can's cylinder (radius 2.8 cm, 7 cm tall)."""
    r, h, _ = get_object("yellow_can").size
    return annotate(*cylinder_cloud(r, h), AnnotationParams(), np.random.default_rng(0))


CAN_AT = np.array([0.5, 0.1, 0.035])  # a detected centre


def test_resting_pose_puts_the_bounds_centre_at_the_detection_and_the_bottom_on_the_table():
    for name in ("yellow_can", "purple_bar", "pink_capsule"):
        pose = resting_pose(name, 0.4, -0.1, 0.7)
        box = object_box(name, pose)
        np.testing.assert_allclose(box.pose.position[:2], (0.4, -0.1), atol=1e-12)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        world = (corners * box.half_extents) @ box.pose.matrix()[:3, :3].T + box.pose.position
        assert abs(world[:, 2].min()) < 1e-12
    # the capsule lies down: it is as high as it is wide
    cap = object_box("pink_capsule", resting_pose("pink_capsule", 0.4, 0.0, 0.0))
    height = np.abs(cap.pose.matrix()[:3, :3] @ np.array(cap.half_extents))[2] * 2
    assert height == pytest.approx(2 * get_object("pink_capsule").size[0])


@pytest.mark.parametrize("seed", range(3))
def test_label_approaches_are_g_app_of_a_label_times_the_papers_offset(can_labels, seed):
    scene = workspace_scene({})
    ap = sample_label_approach(can_labels, "yellow_can", CAN_AT, HOME_Q, scene,
                               np.random.default_rng(seed))
    assert ap.grasp is not None
    assert ap.object_yaw is not None
    # g is the label projected at the object resting at the detection, turned by the yaw
    obj = resting_pose("yellow_can", CAN_AT[0], CAN_AT[1], ap.object_yaw)
    g = world_grasps([can_labels[ap.label_index]], obj)[0]
    np.testing.assert_allclose(ap.grasp.matrix(), g, atol=1e-9)
    # g_app = g * dT with dT inside the paper's ranges
    dt = ap.grasp.inverse() * ap.pose
    r = OffsetRanges()
    dy, dz, back = dt.position
    assert r.dx[0] - 1e-9 <= -back <= r.dx[1] + 1e-9
    assert r.dy[0] - 1e-9 <= dy <= r.dy[1] + 1e-9
    assert r.dz[0] - 1e-9 <= dz <= r.dz[1] + 1e-9
    tilt = math.acos(min(1.0, abs(float(dt.matrix()[2, 2]))))  # approach axis vs the label's
    assert tilt <= math.hypot(r.pitch[1], r.yaw[1]) + 1e-6
    # reachable and free with the target in the scene
    reached = fk_pose(np.array(ap.q))
    assert np.linalg.norm(np.array(reached.position) - np.array(ap.pose.position)) < 1e-3
    with_can = scene.with_box(object_box("yellow_can", obj, pad=0.005))
    assert CollisionChecker(with_can, margin=0.01).is_valid(np.array(ap.q))
    # and so is the relaxed approach's stand-off behind it, as the full-stage plan solves it
    stand = ap.pose * Pose((0.0, 0.0, -STANDOFF_M))
    at_stand = fk_pose(np.array(ap.q_standoff))
    assert np.linalg.norm(np.array(at_stand.position) - np.array(stand.position)) < 1e-3
    assert CollisionChecker(with_can, margin=0.01).is_valid(np.array(ap.q_standoff))
    assert ap.distance == pytest.approx(float(np.linalg.norm(np.array(ap.pose.position) - CAN_AT)))


def test_label_approaches_follow_the_full_stage_g_app(can_labels):
    """Same labels, same offsets: SRP's g_app sits around the object like plan_grasp's does
    (distance from the object, height of the approach, approach direction)."""
    def stats(aps: list[tuple[Pose, np.ndarray]]) -> np.ndarray:
        rows = [(np.linalg.norm(np.array(p.position) - c), p.position[2] - c[2], p.matrix()[2, 2])
                for p, c in aps]
        return np.array(rows).mean(axis=0)

    scene = workspace_scene({})
    srp, full = [], []
    for seed in range(12):
        ap = sample_label_approach(can_labels, "yellow_can", CAN_AT, HOME_Q, scene,
                                   np.random.default_rng(seed))
        srp.append((ap.pose, CAN_AT))
        rng = np.random.default_rng(100 + seed)
        body = resting_pose("yellow_can", CAN_AT[0], CAN_AT[1], float(rng.uniform(-3.14, 3.14)))
        plan = plan_grasp(can_labels, "yellow_can", {"yellow_can": body}, HOME_Q, rng)
        full.append((plan.approach, CAN_AT))
    a, b = stats(srp), stats(full)
    assert np.all(np.abs(a - b) <= (0.03, 0.03, 0.15)), (a, b)
    assert a[0] > 0.05  # not the old 10 cm ball: up to 15 cm back from the grasp



def test_top_down_label_approaches_match_top_down_demonstrations(can_labels):
    """With the full-stage demos' selection (top_down), SRP's g_app is drawn like theirs: the
    approach axis as tilted as plan_grasp's top-down g_app, never the side grasps that `any`
    draws."""
    def tilts(poses: list[Pose]) -> np.ndarray:
        return np.degrees(np.arccos(np.clip([-p.matrix()[2, 2] for p in poses], -1.0, 1.0)))

    scene = workspace_scene({})
    srp, full, wide = [], [], []
    for seed in range(12):
        srp.append(sample_label_approach(can_labels, "yellow_can", CAN_AT, HOME_Q, scene,
                                         np.random.default_rng(seed),
                                         selection=GraspSelection.TOP_DOWN).pose)
        wide.append(sample_label_approach(can_labels, "yellow_can", CAN_AT, HOME_Q, scene,
                                          np.random.default_rng(seed)).pose)
        rng = np.random.default_rng(100 + seed)
        body = resting_pose("yellow_can", CAN_AT[0], CAN_AT[1], float(rng.uniform(-3.14, 3.14)))
        full.append(plan_grasp(can_labels, "yellow_can", {"yellow_can": body}, HOME_Q, rng,
                               selection=GraspSelection.TOP_DOWN).approach)
    t_srp, t_full, t_wide = tilts(srp), tilts(full), tilts(wide)
    assert t_srp.max() <= t_full.max() + 10.0, (t_srp, t_full)
    assert abs(t_srp.mean() - t_full.mean()) < 12.0, (t_srp, t_full)
    assert t_wide.max() > t_srp.max() + 10.0  # what `any` draws: far from the demos'


def test_same_seed_same_label_approach(can_labels):
    scene = workspace_scene({})
    a, b = (sample_label_approach(can_labels, "yellow_can", CAN_AT, HOME_Q, scene,
                                  np.random.default_rng(4)) for _ in range(2))
    assert a == b


def test_no_label_approach_raises_with_counts(can_labels):
    with pytest.raises(ApproachError, match=r"no label of yellow_can .* in 2 yaws"):
        sample_label_approach(can_labels, "yellow_can", (1.5, 0.0, 0.035), HOME_Q,
                              workspace_scene({}), np.random.default_rng(0), yaw_tries=2)
    with pytest.raises(ApproachError, match="has no grasp labels"):
        sample_label_approach((), "yellow_can", CAN_AT, HOME_Q, workspace_scene({}),
                              np.random.default_rng(0))


def test_the_targets_own_voxels_give_way_to_its_box(can_labels):
    """From depth the can is voxels, not a box: they must not block its grasps."""
    g = np.arange(-0.035, 0.0351, 0.01)
    xs, ys, zs = np.meshgrid(g, g, np.arange(0.005, 0.075, 0.01), indexing="ij")
    cube = np.stack([xs.ravel(), ys.ravel(), zs.ravel()], axis=1)
    can = cube[np.linalg.norm(cube[:, :2], axis=1) <= 0.028] + [CAN_AT[0], CAN_AT[1], 0.0]
    wall = cube + np.array([CAN_AT[0] + 0.2, CAN_AT[1], 0.0])  # another object, 20 cm away
    scene = PlanningScene(workspace_scene({}).boxes, voxels=np.vstack([can, wall]),
                          voxel_size=0.01)
    ap = sample_label_approach(can_labels, "yellow_can", CAN_AT, HOME_Q, scene,
                               np.random.default_rng(1))
    assert ap.tries <= 20
    kept = CollisionChecker(PlanningScene(voxels=wall, voxel_size=0.01), margin=0.01)
    assert kept.is_valid(np.array(ap.q))
