"""The published intrinsics match what TinyRenderer draws: projections land where the pixels
are, and depth along each pixel's ray is the true distance (real PyBullet renders)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as pb
import pytest

from craft_ros.catalog import ObjectSet, objects_in
from craft_ros.scene import sample_scene
from craft_ros.types import Split
from sim_bridge.world import CameraConfig, SimWorld


@pytest.fixture(params=[(128, 128), (160, 120)], ids=["128x128", "160x120"])
def empty_table(request: pytest.FixtureRequest) -> Iterator[SimWorld]:
    """A world whose objects are moved out of sight: only the table and the arm remain."""
    width, height = request.param
    world = SimWorld(CameraConfig(width, height), np.random.default_rng(0))
    scene = sample_scene(0, Split.TEST, objects_in(ObjectSet.SEEN))
    world.reset(scene)
    for placed in scene.objects:
        world.client.resetBasePositionAndOrientation(world.bodies[placed.name], (5.0, 5.0, -5.0),
                                                     (0, 0, 0, 1))
    try:
        yield world
    finally:
        world.close()


def test_a_marker_is_drawn_where_the_intrinsics_project_it(empty_table: SimWorld) -> None:
    world = empty_table
    k = world.camera.intrinsics()
    shape = world.client.createVisualShape(pb.GEOM_BOX, halfExtents=(0.02, 0.02, 0.0005),
                                           rgbaColor=(1, 0, 0, 1))
    marker = world.client.createMultiBody(0, -1, shape, (0.5, 0.0, 0.03))
    offsets = []
    for x in np.linspace(0.35, 0.7, 5):
        for y in np.linspace(-0.25, 0.25, 5):
            p = np.array([x, y, 0.03])  # above the table: no depth fight with its top
            world.client.resetBasePositionAndOrientation(marker, p, (0, 0, 0, 1))
            frame = world.render("table", segmentation=True)
            assert frame.segmentation is not None
            vs, us = np.nonzero(frame.segmentation == marker)
            assert len(us) >= 4
            pc = frame.pose.inverse().transform_point(p[None])[0]
            u, v = (k @ pc)[:2] / pc[2]
            offsets.append((us.mean() - u, vs.mean() - v))
    mean = np.mean(offsets, axis=0)
    # The old K ((W-1)/2, (H-1)/2) was off by (+0.5, -0.5) px here.
    assert np.all(np.abs(mean) < 0.12), mean


def test_depth_is_the_distance_along_each_pixels_ray(empty_table: SimWorld) -> None:
    world = empty_table
    frame = world.render("table")
    k = world.camera.intrinsics()
    h, w = frame.depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1)
    down = rays @ frame.pose.matrix()[:3, :3].T
    origin = np.asarray(frame.pose.position)
    depth_to_table = (0.0 - origin[2]) / down[..., 2]  # the table top is z = 0; rays have z = 1
    hit = origin + down * depth_to_table[..., None]
    on_table = (np.isfinite(frame.depth) & (hit[..., 0] > 0.3) & (hit[..., 0] < 0.75)
                & (np.abs(hit[..., 1]) < 0.35))
    assert on_table.sum() > 0.1 * h * w, on_table.sum()
    err = frame.depth[on_table] - depth_to_table[on_table]
    assert abs(err.mean()) < 0.0005, err.mean()
    assert np.percentile(np.abs(err), 95) < 0.005
