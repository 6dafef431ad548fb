"""Depth -> voxels: surfaces, robot cut-out, hidden backs filled, target region freed."""

from __future__ import annotations

import numpy as np

from craft_ros.collision import CollisionChecker, PlanningScene
from craft_ros.geometry import look_at
from craft_ros.occupancy import (
    OccupancyParams,
    clear_sphere,
    depth_voxels,
    fill_below,
    remove_near,
)
from craft_ros.scene import HOME_Q
from sim_bridge.world import CameraConfig


def plane_depth(cam, k, z_plane, shape=(64, 64)):
    """Depth of a horizontal plane at z_plane seen by cam (an analytic image)."""
    h, w = shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u, float)], -1)
    r = cam.matrix()[:3, :3]
    world_dirs = rays @ r.T
    origin_z = cam.position[2]
    t = (z_plane - origin_z) / world_dirs[..., 2]
    return t.astype(np.float32)  # depth along the optical axis = t (rays have z = 1)


def test_table_plane_gives_no_voxels_and_a_raised_plane_does():
    cfg = CameraConfig(64, 64)
    k = cfg.intrinsics()
    cam = look_at((1.0, 0.0, 0.6), (0.45, 0.0, 0.0))
    assert len(depth_voxels(plane_depth(cam, k, 0.0, (64, 64)), k, cam)) == 0
    raised = depth_voxels(plane_depth(cam, k, 0.05, (64, 64)), k, cam)
    assert len(raised) > 50
    np.testing.assert_allclose(raised[:, 2], 0.0525, atol=0.0076)


def test_fill_below_adds_columns_down_to_the_floor():
    v = np.array([[0.0075, 0.0075, 0.0675]])
    filled = fill_below(v, 0.015, 0.012)
    assert sorted(filled[:, 2].round(4).tolist()) == [0.0225, 0.0375, 0.0525, 0.0675]


def test_robot_spheres_are_cut_out_and_target_region_cleared():
    checker = CollisionChecker(PlanningScene(), self_collision=False)
    centres = checker.spheres(np.array(HOME_Q))[0]
    near = centres[::10] + 0.005
    far = np.array([[2.0, 2.0, 2.0]])
    kept = remove_near(np.vstack([near, far]), centres, checker.radius, 0.02)
    np.testing.assert_array_equal(kept, far)
    cleared = clear_sphere(np.array([[0.5, 0.0, 0.02], [0.6, 0.0, 0.02]]),
                           np.array([0.5, 0.0, 0.02]), 0.05)
    np.testing.assert_array_equal(cleared, [[0.6, 0.0, 0.02]])


def test_params_bound_the_workspace():
    p = OccupancyParams()
    assert p.z[0] > 0.0  # the table itself is never an obstacle voxel
