"""PyBullet collision and visual shapes of catalog objects, shared by the world and samplers."""

from __future__ import annotations

import os
from typing import NamedTuple

import pybullet as pb
import pybullet_data
from pybullet_utils.bullet_client import BulletClient

from craft_ros.catalog import CatalogObject, Shape
from craft_ros.geometry import Quat


class ObjectShape(NamedTuple):
    """Shape ids of one catalog object and the base orientation it rests in."""

    collision: int  # < 0 if PyBullet could not create it
    visual: int  # -1 if not requested
    rest_orientation: Quat  # body orientation on the table (capsules lie down)


def create_object_shape(client: BulletClient, obj: CatalogObject,
                        visual: bool = True) -> ObjectShape:
    """Create obj's collision (and visual) shape in client, exactly as the simulator does.

    The shape frame is the body frame: boxes, spheres and meshes as given, cylinders and
    capsules with their axis along body z (the capsule's rest orientation lays it down).
    """
    c = client
    sx, sy, sz = obj.size
    base_orn: Quat = (0.0, 0.0, 0.0, 1.0)
    vis = -1
    if obj.shape is Shape.BOX:
        half = (sx / 2, sy / 2, sz / 2)
        col = c.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
        if visual:
            vis = c.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=obj.rgba)
    elif obj.shape is Shape.CYLINDER:
        col = c.createCollisionShape(pb.GEOM_CYLINDER, radius=sx, height=sy)
        if visual:
            vis = c.createVisualShape(pb.GEOM_CYLINDER, radius=sx, length=sy, rgbaColor=obj.rgba)
    elif obj.shape is Shape.SPHERE:
        col = c.createCollisionShape(pb.GEOM_SPHERE, radius=sx)
        if visual:
            vis = c.createVisualShape(pb.GEOM_SPHERE, radius=sx, rgbaColor=obj.rgba)
    elif obj.shape is Shape.CAPSULE:
        col = c.createCollisionShape(pb.GEOM_CAPSULE, radius=sx, height=sy)
        if visual:
            vis = c.createVisualShape(pb.GEOM_CAPSULE, radius=sx, length=sy, rgbaColor=obj.rgba)
        base_orn = obj.rest_orientation  # lying down
    else:
        path = os.path.join(pybullet_data.getDataPath(), obj.mesh)
        col = c.createCollisionShape(pb.GEOM_MESH, fileName=path, meshScale=obj.size)
        if visual:
            vis = c.createVisualShape(pb.GEOM_MESH, fileName=path, meshScale=obj.size,
                                      rgbaColor=obj.rgba)
    return ObjectShape(int(col), int(vis), base_orn)
