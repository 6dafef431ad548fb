"""Grasp labels of a catalog object: PyBullet samples its surface, craft_ros annotates it."""

from __future__ import annotations

import numpy as np

from craft_ros.catalog import CatalogObject
from craft_ros.grasp_cache import label_seed
from craft_ros.grasps import AnnotationParams, AnnotationResult, Grasp, annotate, timed_annotation
from sim_bridge.surface import SurfaceCloud, sample_surface


def annotate_object(obj: CatalogObject, params: AnnotationParams,
                    clouds: list[SurfaceCloud] | None = None) -> AnnotationResult:
    """Sample obj's surface and annotate it, timed; the RNG is seeded from the cache key.

    The surface cloud is appended to clouds if given (for plotting).
    """
    rng = np.random.default_rng(label_seed(obj, params))

    def work() -> tuple[tuple[Grasp, ...], int]:
        cloud = sample_surface(obj, rng, spacing=params.surface_spacing)
        if clouds is not None:
            clouds.append(cloud)
        return annotate(cloud.points, cloud.normals, params, rng), len(cloud.points)

    return timed_annotation(work, params)
