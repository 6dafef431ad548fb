"""Seeded scene sampling: object layout, arm start, appearance and lighting.

Splits draw from disjoint seed streams (numpy SeedSequence keyed by split and seed); zero-shot
scenes come from a wider distribution (larger placement area, free yaw range, any table colour,
harder lighting) than train and test scenes, which share one distribution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from craft_ros.catalog import CatalogObject, Rgba, get_object
from craft_ros.errors import SceneError
from craft_ros.geometry import Pose
from craft_ros.types import Split

# The Panda's "ready" pose, the centre of the random arm start.
HOME_Q: tuple[float, ...] = (0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.785)


@dataclass(frozen=True)
class Region:
    """Axis-aligned placement area on the table, robot base frame (metres)."""

    x: tuple[float, float]
    y: tuple[float, float]


@dataclass(frozen=True)
class SceneDistribution:
    """What a split's scenes are drawn from."""

    region: Region
    n_objects: tuple[int, int] = (4, 6)
    arm_jitter: float = 0.25  # rad, uniform around HOME_Q
    table_hue_palette: bool = True  # pick from a small palette, or any colour
    light_elevation: tuple[float, float] = (0.6, 1.2)  # rad
    ambient: tuple[float, float] = (0.5, 0.7)
    min_gap: float = 0.02  # clearance between footprints


TRAIN_DISTRIBUTION = SceneDistribution(region=Region((0.38, 0.66), (-0.22, 0.26)))
ZEROSHOT_DISTRIBUTION = SceneDistribution(
    region=Region((0.32, 0.72), (-0.30, 0.32)),
    arm_jitter=0.4,
    table_hue_palette=False,
    light_elevation=(0.3, 1.4),
    ambient=(0.35, 0.85),
)

TABLE_PALETTE: tuple[Rgba, ...] = (
    (0.62, 0.50, 0.38, 1.0),
    (0.75, 0.72, 0.66, 1.0),
    (0.45, 0.47, 0.50, 1.0),
    (0.55, 0.40, 0.30, 1.0),
)


def distribution_for(split: Split) -> SceneDistribution:
    """Scene distribution of a split (train and test share one)."""
    return ZEROSHOT_DISTRIBUTION if split is Split.ZEROSHOT else TRAIN_DISTRIBUTION


@dataclass(frozen=True)
class PlacedObject:
    """An object on the table: planar position and yaw, robot base frame."""

    name: str
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Appearance:
    """Randomised colours and lighting."""

    table_rgba: Rgba
    background_rgba: Rgba
    light_direction: tuple[float, float, float]
    ambient: float
    diffuse: float


@dataclass(frozen=True)
class Scene:
    """Everything that defines one episode's initial state."""

    seed: int
    split: Split
    objects: tuple[PlacedObject, ...]
    target: str
    arm_start: tuple[float, ...]
    appearance: Appearance
    meta: dict[str, str] = field(default_factory=dict, compare=False)

    def placed(self, name: str) -> PlacedObject:
        """Placed object by name."""
        for o in self.objects:
            if o.name == name:
                return o
        raise SceneError(
            f"object {name!r} is not in scene seed={self.seed} split={self.split.value}")

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (used on /sim/scene and in episode summaries)."""
        a = self.appearance
        return {
            "seed": self.seed,
            "split": self.split.value,
            "target": self.target,
            "objects": [
                {"name": o.name, "x": o.x, "y": o.y, "yaw": o.yaw} for o in self.objects
            ],
            "arm_start": list(self.arm_start),
            "appearance": {
                "table_rgba": list(a.table_rgba),
                "background_rgba": list(a.background_rgba),
                "light_direction": list(a.light_direction),
                "ambient": a.ambient,
                "diffuse": a.diffuse,
            },
        }


@dataclass(frozen=True)
class SettledState:
    """The world right after a reset settled it: what full-stage planning starts from.

    Taken by the sim at one physics step (the reset's own settling), never from a topic at
    whatever time it is read, so the same seed plans the same grasp on any machine load.
    """

    objects: dict[str, Pose]
    arm: tuple[float, ...]

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (in the reset's response, beside the scene)."""
        return {"objects": {n: [*p.position, *p.orientation] for n, p in self.objects.items()},
                "arm": list(self.arm)}

    @staticmethod
    def from_dict(d: dict[str, object]) -> SettledState:
        """Inverse of to_dict; SceneError naming what is wrong."""
        try:
            objects = {str(n): Pose(tuple(float(v) for v in p[:3]),  # type: ignore[arg-type]
                                    tuple(float(v) for v in p[3:7]))  # type: ignore[arg-type]
                       for n, p in dict(d["objects"]).items()}  # type: ignore[call-overload]
            arm = tuple(float(v) for v in d["arm"])  # type: ignore[attr-defined]
        except (KeyError, TypeError, ValueError) as e:
            raise SceneError(f"malformed settled state: {e!r}") from None
        if any(len(p.position) != 3 or len(p.orientation) != 4 for p in objects.values()):
            raise SceneError("malformed settled state: a pose is not 7 numbers")
        return SettledState(objects, arm)

def scene_rng(seed: int, split: Split) -> np.random.Generator:
    """The scene RNG of (seed, split); splits never share a stream."""
    if seed < 0:
        raise SceneError(f"seed must be >= 0, got {seed}")
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(split.stream,)))


def footprint_radius(obj: CatalogObject) -> float:
    """Radius of a circle that covers the object's footprint on the table."""
    sx, sy, _sz = obj.size
    if obj.shape.value == "box":
        return 0.5 * math.hypot(sx, sy)
    if obj.shape.value in ("cylinder", "sphere"):
        return sx
    if obj.shape.value == "capsule":
        return sx + 0.5 * sy
    return 0.05  # meshes: the catalog scales them to about 5 cm


def _place(objects: list[CatalogObject], dist: SceneDistribution, rng: np.random.Generator,
           max_tries: int, layouts: int = 50) -> list[PlacedObject] | None:
    """Rejection-sample non-overlapping footprints; start the layout over when one is stuck."""
    for _ in range(layouts):
        placed: list[PlacedObject] = []
        radii: list[float] = []
        for obj in objects:
            r = footprint_radius(obj)
            for _ in range(max_tries):
                x = float(rng.uniform(dist.region.x[0] + r, dist.region.x[1] - r))
                y = float(rng.uniform(dist.region.y[0] + r, dist.region.y[1] - r))
                if all(math.hypot(x - p.x, y - p.y) >= r + rp + dist.min_gap
                       for p, rp in zip(placed, radii, strict=True)):
                    break
            else:
                break  # stuck: this layout cannot take the object
            placed.append(PlacedObject(obj.name, x, y, float(rng.uniform(-math.pi, math.pi))))
            radii.append(r)
        if len(placed) == len(objects):
            return placed
    return None


def sample_scene(
    seed: int,
    split: Split,
    candidates: tuple[CatalogObject, ...],
    targets: tuple[CatalogObject, ...] | None = None,
    max_tries: int = 200,
) -> Scene:
    """Sample a collision-free scene of 4-6 distinct candidates; the target is one of targets."""
    dist = distribution_for(split)
    rng = scene_rng(seed, split)
    pool = list(dict.fromkeys(candidates))
    targets = tuple(targets) if targets else tuple(pool)
    if not targets:
        raise SceneError("no target candidates")
    target = targets[int(rng.integers(len(targets)))]
    others = [o for o in pool if o.name != target.name]
    lo, hi = dist.n_objects
    n = min(int(rng.integers(lo, hi + 1)), len(others) + 1)
    chosen = [target] + [others[i] for i in rng.permutation(len(others))[: n - 1]]

    placed = _place(chosen, dist, rng, max_tries)
    if placed is None:
        raise SceneError(f"could not place {len(chosen)} objects collision-free (seed={seed})")

    arm = tuple(
        float(q + rng.uniform(-dist.arm_jitter, dist.arm_jitter)) for q in HOME_Q
    )
    if dist.table_hue_palette:
        table = TABLE_PALETTE[int(rng.integers(len(TABLE_PALETTE)))]
        background = (0.85, 0.87, 0.9, 1.0)
    else:
        r, g, b = (float(v) for v in rng.uniform(0.2, 0.9, 3))
        table = (r, g, b, 1.0)
        r, g, b = (float(v) for v in rng.uniform(0.3, 1.0, 3))
        background = (r, g, b, 1.0)
    elev = float(rng.uniform(*dist.light_elevation))
    azim = float(rng.uniform(-math.pi, math.pi))
    light = (math.cos(elev) * math.cos(azim), math.cos(elev) * math.sin(azim), math.sin(elev))
    appearance = Appearance(
        table_rgba=table,
        background_rgba=background,
        light_direction=light,
        ambient=float(rng.uniform(*dist.ambient)),
        diffuse=float(rng.uniform(0.4, 0.7)),
    )
    # Shuffle so the target is not always the first body.
    order = rng.permutation(len(placed))
    return Scene(
        seed=seed,
        split=split,
        objects=tuple(placed[i] for i in order),
        target=target.name,
        arm_start=arm,
        appearance=appearance,
    )


def scene_objects(scene: Scene) -> tuple[CatalogObject, ...]:
    """Catalog entries of a scene's objects, in scene order."""
    return tuple(get_object(o.name) for o in scene.objects)
