"""Occupancy from depth: a table camera's point cloud as voxels the planner can avoid.

Visible surfaces are voxelised, the robot's own body is cut out (its sphere model at the
current joints), everything below an observed surface down to the table is filled (the camera
cannot see behind objects), and a region around the target can be kept free for the approach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from craft_ros.geometry import Pose
from craft_ros.perception import back_project

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OccupancyParams:
    """Voxelisation of a depth image."""

    voxel: float = 0.015  # m
    x: tuple[float, float] = (-0.3, 1.0)
    y: tuple[float, float] = (-0.8, 0.8)
    z: tuple[float, float] = (0.012, 0.9)  # above the table plane (the planner has the table)
    robot_pad: float = 0.02  # m around the robot's spheres
    fill_below: bool = True


def depth_voxels(depth: NDArray[np.float32], k: FloatArray, camera: Pose,
                 params: OccupancyParams = OccupancyParams()) -> FloatArray:
    """Unique occupied voxel centres (n, 3) of the visible surfaces, base frame."""
    pts = back_project(depth, k, camera).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    keep = ((pts[:, 0] > params.x[0]) & (pts[:, 0] < params.x[1])
            & (pts[:, 1] > params.y[0]) & (pts[:, 1] < params.y[1])
            & (pts[:, 2] > params.z[0]) & (pts[:, 2] < params.z[1]))
    idx = np.unique(np.floor(pts[keep] / params.voxel).astype(np.int64), axis=0)
    return ((idx + 0.5) * params.voxel).astype(np.float64)


def remove_near(voxels: FloatArray, centres: FloatArray, radii: FloatArray,
                pad: float) -> FloatArray:
    """Voxels farther than radius + pad from every sphere (cuts the robot out)."""
    if len(voxels) == 0 or len(centres) == 0:
        return voxels
    d2 = ((voxels[:, None, :] - centres[None, :, :]) ** 2).sum(axis=-1)
    near = (d2 <= (radii[None, :] + pad) ** 2).any(axis=1)
    return voxels[~near]


def clear_sphere(voxels: FloatArray, centre: FloatArray, radius: float) -> FloatArray:
    """Voxels outside a sphere (keeps the target region free for the approach)."""
    if len(voxels) == 0:
        return voxels
    return voxels[((voxels - centre) ** 2).sum(axis=1) > radius ** 2]


def fill_below(voxels: FloatArray, voxel: float, floor: float) -> FloatArray:
    """Add every voxel under an occupied one, down to floor (unseen backs of objects)."""
    if len(voxels) == 0:
        return voxels
    idx = np.round(voxels / voxel - 0.5).astype(np.int64)
    lowest = int(np.ceil(floor / voxel - 0.5))  # index of the lowest cell centre above floor
    heights = np.maximum(idx[:, 2] - lowest + 1, 1)
    cells = np.repeat(idx, heights, axis=0)
    # Within each column, offsets 0, 1, ... counted down from the occupied cell.
    starts = np.cumsum(heights) - heights
    cells[:, 2] -= np.arange(len(cells)) - np.repeat(starts, heights)
    return ((np.unique(cells, axis=0) + 0.5) * voxel).astype(np.float64)
