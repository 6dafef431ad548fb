"""Surface point clouds with outward normals of catalog objects, from real PyBullet ray casts.

The object's collision shape is built exactly as the simulator builds it
(sim_bridge.shapes.create_object_shape), alone in a private DIRECT BulletClient, with its body
frame at the origin. Parallel ray grids are cast at it from many directions (rayTestBatch);
the first hits are merged and thinned to about one point per voxel of the requested spacing.
Points and normals are in the body frame, the frame SimWorld.object_poses() reports.
Concave regions no ray from outside can see are not sampled.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from pybullet_utils.bullet_client import BulletClient

from craft_ros.catalog import CatalogObject
from craft_ros.grasps import GraspError, fibonacci_approaches
from sim_bridge import quiet_stdout
from sim_bridge.shapes import create_object_shape

_BATCH = 8192  # rays per rayTestBatch call (PyBullet allows up to 16384)
_REFINE = 0.004  # m, half length of the refining rays along the normal


class SurfaceError(GraspError):
    """The surface of an object could not be sampled."""


class SurfaceCloud(NamedTuple):
    """Surface points and unit outward normals, (n, 3) each, in the object's body frame."""

    points: NDArray[np.float64]
    normals: NDArray[np.float64]


def _random_rotation(rng: np.random.Generator) -> NDArray[np.float64]:
    """A uniformly random rotation matrix (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def _thin(points: NDArray[np.float64], normals: NDArray[np.float64],
          spacing: float) -> SurfaceCloud:
    """Keep, per voxel of edge spacing, the point nearest the voxel centre."""
    cell = np.floor(points / spacing)
    dist = np.linalg.norm(points - (cell + 0.5) * spacing, axis=1)
    order = np.lexsort((dist, cell[:, 2], cell[:, 1], cell[:, 0]))
    c = cell[order]
    first = np.r_[True, np.any(c[1:] != c[:-1], axis=1)]
    keep = np.sort(order[first])
    return SurfaceCloud(points[keep], normals[keep])


def _cast(client: BulletClient, body: int, ray_from: NDArray[np.float64],
          ray_to: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """First hits on body: points and unit normals in ray order, NaN where a ray missed."""
    pts = np.full(ray_from.shape, np.nan)
    nrms = np.full(ray_from.shape, np.nan)
    for s in range(0, ray_from.shape[0], _BATCH):
        hits = client.rayTestBatch(ray_from[s:s + _BATCH].tolist(),
                                   ray_to[s:s + _BATCH].tolist(), numThreads=1)
        for k, h in enumerate(hits):
            if h[0] == body:
                pts[s + k], nrms[s + k] = h[3], h[4]
    length = np.linalg.norm(nrms, axis=1)
    ok = np.isfinite(length) & (length > 0.5)
    nrms[ok] /= length[ok, None]
    pts[~ok] = np.nan
    return pts, nrms


def _refine(client: BulletClient, body: int, points: NDArray[np.float64],
            normals: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Re-cast each hit along its normal.

    Bullet's ray test against convex shapes stops up to ~1 mm before the surface for oblique
    rays; a ray along the surface normal converges to the surface (errors < 0.3 mm, the
    rounding of edges by the collision margin). Hits that move more than 2 mm are kept as is.
    """
    p, n = _cast(client, body, points + _REFINE * normals, points - _REFINE * normals)
    ok = np.isfinite(p).all(axis=1) & (np.linalg.norm(p - points, axis=1) <= 0.002)
    return np.where(ok[:, None], p, points), np.where(ok[:, None], n, normals)


def sample_surface(obj: CatalogObject, rng: np.random.Generator, spacing: float = 0.0025,
                   views: int = 32, oversample: float = 1.6) -> SurfaceCloud:
    """Surface points and outward normals of obj's collision shape, about spacing apart.

    views: ray-grid directions (a randomly rotated Fibonacci sphere); each grid has pitch
    spacing / oversample and a random offset. Deterministic given rng.
    """
    if not (2e-4 <= spacing <= 0.02):
        raise SurfaceError(f"spacing {spacing} out of range [0.0002, 0.02] m")
    if views < 6 or oversample < 1.0:
        raise SurfaceError(f"need views >= 6 and oversample >= 1, got {views}, {oversample}")
    with quiet_stdout():
        client = BulletClient(connection_mode=pb.DIRECT)
    try:
        try:
            shape = create_object_shape(client, obj, visual=False)
        except pb.error as e:
            raise SurfaceError(f"cannot create the shape of {obj.name}: {e}") from None
        if shape.collision < 0:
            raise SurfaceError(f"cannot create the shape of {obj.name}")
        body = int(client.createMultiBody(obj.mass, shape.collision, -1,
                                          basePosition=(0, 0, 0)))
        lo, hi = (np.asarray(v, dtype=np.float64) for v in client.getAABB(body))
        centre = (lo + hi) / 2
        radius = float(np.linalg.norm(hi - lo)) / 2 + 1e-3
        dirs = fibonacci_approaches(views) @ _random_rotation(rng).T
        pitch = spacing / oversample
        n = math.ceil(radius / pitch)
        grid = (np.arange(-n, n + 1) * pitch)
        gu, gv = np.meshgrid(grid, grid, indexing="ij")
        disc = gu**2 + gv**2 <= radius**2
        starts, ends = [], []
        for v in dirs:
            u1 = np.cross(v, [1.0, 0.0, 0.0] if abs(v[0]) < 0.9 else [0.0, 1.0, 0.0])
            u1 /= np.linalg.norm(u1)
            u2 = np.cross(v, u1)
            du, dv = rng.uniform(-pitch / 2, pitch / 2, size=2)
            off = np.outer(gu[disc] + du, u1) + np.outer(gv[disc] + dv, u2)
            starts.append(centre + (radius + 0.01) * v + off)
            ends.append(centre - (radius + 0.01) * v + off)
        points, normals = _cast(client, body, np.concatenate(starts), np.concatenate(ends))
        hit = np.isfinite(points).all(axis=1)
        points, normals = points[hit], normals[hit]
        if points.shape[0] >= 10:
            points, normals = _refine(client, body, points, normals)
    finally:
        client.disconnect()
    if points.shape[0] < 10:
        raise SurfaceError(f"ray casts hit {obj.name} only {points.shape[0]} times")
    return _thin(points, normals, spacing)
