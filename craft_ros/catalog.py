"""The object catalog: graspable targets with names and colours usable in instructions.

Pure data. Dimensions are in metres; every object fits the Panda gripper (opening <= 0.08 m)
along at least one axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from craft_ros.errors import ConfigError


class Shape(StrEnum):
    """Geometry kind of a catalog object."""

    BOX = "box"  # size = full extents (x, y, z)
    CYLINDER = "cylinder"  # size = (radius, height, 0)
    SPHERE = "sphere"  # size = (radius, 0, 0)
    CAPSULE = "capsule"  # size = (radius, cylinder length, 0)
    MESH = "mesh"  # mesh = path relative to pybullet_data, size = (scale, scale, scale)


class ObjectSet(StrEnum):
    """Seen objects appear in training data; novel ones only in novel-target experiments."""

    SEEN = "seen"
    NOVEL = "novel"


Rgba = tuple[float, float, float, float]


@dataclass(frozen=True)
class CatalogObject:
    """One graspable object model."""

    name: str  # identifier, snake_case
    noun: str  # what an instruction calls it ("cube", "duck")
    colour: str  # colour word used in instructions
    rgba: Rgba
    shape: Shape
    size: tuple[float, float, float]
    mass: float = 0.1
    mesh: str = ""
    object_set: ObjectSet = ObjectSet.SEEN

    @property
    def label(self) -> str:
        """Human name as used in instructions, e.g. "red cube"."""
        return f"{self.colour} {self.noun}"

    def bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Axis-aligned bounds (min, max) of the collision shape in the body frame, metres.

        Cylinders and capsules have their axis along body z (capsules then rest lying down).
        Mesh bounds are measured from PyBullet's collision shapes (a test keeps them honest).
        """
        sx, sy, sz = self.size
        if self.shape is Shape.BOX:
            h = (sx / 2, sy / 2, sz / 2)
        elif self.shape is Shape.CYLINDER:
            h = (sx, sx, sy / 2)
        elif self.shape is Shape.SPHERE:
            h = (sx, sx, sx)
        elif self.shape is Shape.CAPSULE:
            h = (sx, sx, sy / 2 + sx)
        else:
            try:
                return MESH_BOUNDS[self.mesh]
            except KeyError:
                raise ConfigError(f"{self.name}: no measured bounds for mesh {self.mesh}") from None
        return (-h[0], -h[1], -h[2]), h

    @property
    def rest_orientation(self) -> tuple[float, float, float, float]:
        """Body orientation (x, y, z, w) of the object resting on the table, before its yaw:
        capsules lie down (a quarter turn about x), everything else stands as modelled."""
        if self.shape is Shape.CAPSULE:
            return (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))
        return (0.0, 0.0, 0.0, 1.0)

    @property
    def model_key(self) -> str:
        """Everything that defines the geometry, for caches keyed by the model."""
        size = ",".join(f"{v:.5f}" for v in self.size)
        return f"{self.shape.value}:{self.mesh}:{size}"


RED = (0.85, 0.10, 0.10, 1.0)
GREEN = (0.10, 0.70, 0.20, 1.0)
BLUE = (0.10, 0.25, 0.90, 1.0)
YELLOW = (0.95, 0.85, 0.10, 1.0)
ORANGE = (0.95, 0.50, 0.05, 1.0)
PURPLE = (0.55, 0.15, 0.75, 1.0)
PINK = (0.95, 0.45, 0.70, 1.0)
BROWN = (0.50, 0.30, 0.12, 1.0)
CYAN = (0.10, 0.80, 0.85, 1.0)
WHITE = (0.92, 0.92, 0.92, 1.0)
BLACK = (0.08, 0.08, 0.08, 1.0)
GREY = (0.50, 0.50, 0.52, 1.0)

# Body-frame bounds of the scaled meshes as PyBullet builds them (see CatalogObject.bounds).
MESH_BOUNDS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "duck_vhacd.obj": ((-0.0310, 0.0008, -0.0183), (0.0226, 0.0512, 0.0205)),
    "lego/lego.obj": ((-0.0020, -0.0020, -0.0401), (0.0400, 0.0296, 0.0020)),
    "random_urdfs/100/100.obj": ((-0.0206, -0.0171, -0.0203), (0.0206, 0.0237, 0.0205)),
    "random_urdfs/040/040.obj": ((-0.0207, -0.0249, -0.0206), (0.0206, 0.0163, 0.0204)),
    "random_urdfs/050/050.obj": ((-0.0201, -0.0154, -0.0210), (0.0202, 0.0254, 0.0192)),
    "teddy2_VHACD_CHs.obj": ((0.0174, 0.0107, -0.0014), (0.0708, 0.0753, 0.0434)),
}

_S, _N = ObjectSet.SEEN, ObjectSet.NOVEL
_B, _C, _SP, _CA, _M = Shape.BOX, Shape.CYLINDER, Shape.SPHERE, Shape.CAPSULE, Shape.MESH

CATALOG: tuple[CatalogObject, ...] = (
    # seen
    CatalogObject("red_cube", "cube", "red", RED, _B, (0.045, 0.045, 0.045)),
    CatalogObject("blue_block", "block", "blue", BLUE, _B, (0.035, 0.07, 0.04)),
    CatalogObject("green_cylinder", "cylinder", "green", GREEN, _C, (0.022, 0.08, 0.0)),
    CatalogObject("yellow_can", "can", "yellow", YELLOW, _C, (0.028, 0.07, 0.0)),
    CatalogObject("orange_ball", "ball", "orange", ORANGE, _SP, (0.028, 0.0, 0.0)),
    CatalogObject("purple_bar", "bar", "purple", PURPLE, _B, (0.025, 0.10, 0.03)),
    CatalogObject("pink_capsule", "capsule", "pink", PINK, _CA, (0.02, 0.05, 0.0)),
    CatalogObject("brown_brick", "brick", "brown", BROWN, _B, (0.06, 0.035, 0.03)),
    CatalogObject("grey_puck", "puck", "grey", GREY, _C, (0.032, 0.03, 0.0)),
    CatalogObject("cyan_box", "box", "cyan", CYAN, _B, (0.05, 0.04, 0.06)),
    CatalogObject("yellow_duck", "duck", "yellow", YELLOW, _M, (0.03, 0.03, 0.03),
                  mesh="duck_vhacd.obj"),
    CatalogObject("white_lego", "lego brick", "white", WHITE, _M, (0.12, 0.12, 0.12),
                  mesh="lego/lego.obj"),
    CatalogObject("green_rock", "rock", "green", GREEN, _M, (0.006, 0.006, 0.006),
                  mesh="random_urdfs/100/100.obj"),
    CatalogObject("blue_gem", "gem", "blue", BLUE, _M, (0.006, 0.006, 0.006),
                  mesh="random_urdfs/040/040.obj"),
    # novel
    CatalogObject("black_cube", "cube", "black", BLACK, _B, (0.04, 0.04, 0.04), object_set=_N),
    CatalogObject("red_cylinder", "cylinder", "red", RED, _C, (0.025, 0.07, 0.0), object_set=_N),
    CatalogObject("pink_ball", "ball", "pink", PINK, _SP, (0.025, 0.0, 0.0), object_set=_N),
    CatalogObject("orange_bar", "bar", "orange", ORANGE, _B, (0.10, 0.025, 0.03), object_set=_N),
    CatalogObject("cyan_capsule", "capsule", "cyan", CYAN, _CA, (0.018, 0.06, 0.0),
                  object_set=_N),
    CatalogObject("purple_shell", "shell", "purple", PURPLE, _M, (0.006, 0.006, 0.006),
                  mesh="random_urdfs/050/050.obj", object_set=_N),
    CatalogObject("brown_teddy", "teddy bear", "brown", BROWN, _M, (0.065, 0.065, 0.065),
                  mesh="teddy2_VHACD_CHs.obj", object_set=_N),
    CatalogObject("white_puck", "puck", "white", WHITE, _C, (0.035, 0.025, 0.0), object_set=_N),
)

_BY_NAME = {o.name: o for o in CATALOG}


def get_object(name: str) -> CatalogObject:
    """Catalog entry by name; ConfigError naming the unknown object otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ConfigError(
            f"unknown object {name!r} (known: {', '.join(sorted(_BY_NAME))})"
        ) from None


def objects_in(object_set: ObjectSet) -> tuple[CatalogObject, ...]:
    """All objects of one set, in catalog order."""
    return tuple(o for o in CATALOG if o.object_set is object_set)


def resolve_objects(names: list[str] | tuple[str, ...]) -> tuple[CatalogObject, ...]:
    """Catalog entries for a list of names; the empty list means every seen object."""
    if not names:
        return objects_in(ObjectSet.SEEN)
    return tuple(get_object(n) for n in names)
