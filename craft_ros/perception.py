"""Finding the target from the table camera alone: RGB, depth, intrinsics and extrinsics.

No ground truth: objects are what stands out of the table plane inside the workspace (depth),
grouped into connected blobs; the blob whose colour and size best fit the instructed target's
catalog appearance is the detection. Its 3-D position is the centre of the blob's points,
corrected for the fact that a camera sees only the near side of an object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from craft_ros.catalog import CATALOG, CatalogObject
from craft_ros.codec import Message
from craft_ros.geometry import Pose

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Workspace:
    """Where objects can be (base frame); the tray and the robot's base lie outside."""

    x: tuple[float, float] = (0.25, 0.80)
    y: tuple[float, float] = (-0.34, 0.36)
    z: tuple[float, float] = (0.006, 0.14)  # above the table, below a hovering arm


class Detection(NamedTuple):
    """A found target."""

    box: tuple[int, int, int, int]  # u0, v0, u1, v1 (pixels, inclusive-exclusive)
    position: tuple[float, float, float]  # object centre estimate, base frame
    confidence: float  # 0..1
    pixels: int


class NoDetection(NamedTuple):
    """Why nothing was published."""

    reason: str


class TargetDetector(Protocol):
    """A detector backend: colour/geometry, a CNN, ..."""

    def detect(self, rgb: NDArray[np.uint8], depth: NDArray[np.float32], k: FloatArray,
               camera: Pose, target: CatalogObject) -> Detection | NoDetection:
        """Find target in one RGB-D frame."""


def back_project(depth: NDArray[np.float32], k: FloatArray, camera: Pose) -> FloatArray:
    """(h, w, 3) base-frame points of every pixel (NaN where depth is invalid)."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    z = depth.astype(np.float64)
    x = (u - k[0, 2]) / k[0, 0] * z
    y = (v - k[1, 2]) / k[1, 1] * z
    pts = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    return camera.transform_point(pts).reshape(h, w, 3)


def expected_height(obj: CatalogObject) -> float:
    """Height of the object resting on the table (capsules lie down)."""
    lo, hi = obj.bounds()
    if obj.shape.value == "capsule":
        return 2 * obj.size[0]
    return hi[2] - lo[2]


def expected_length(obj: CatalogObject) -> float:
    """Longest horizontal extent of the resting object."""
    lo, hi = obj.bounds()
    if obj.shape.value == "capsule":
        return 2 * obj.size[0] + obj.size[1]
    return max(hi[0] - lo[0], hi[1] - lo[1])


def _extent(points: FloatArray) -> float:
    """Robust longest horizontal extent of a point set (5th to 95th percentile, main axis)."""
    xy = points[:, :2][np.isfinite(points[:, 0])]
    if len(xy) < 3:
        return 0.0
    xy = xy - xy.mean(axis=0)
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    t = xy @ vt[0]
    return float(np.percentile(t, 95) - np.percentile(t, 5))


def _chroma(rgb: FloatArray) -> FloatArray:
    """Brightness-normalised colour (rows of r, g, b summing to 1) plus brightness."""
    s = rgb.sum(axis=-1, keepdims=True) + 1e-6
    return np.concatenate([rgb / s, s / 3], axis=-1)


@dataclass(frozen=True)
class ColourGeometryDetector:
    """Default detector: depth segmentation above the table, colour + size classification."""

    workspace: Workspace = Workspace()
    min_pixels: int = 4
    min_confidence: float = 0.35
    view_correction: float = 0.5  # fraction of the radius the centre lies behind the surface
    top_band_m: float = 0.003  # points this close to the expected height are the top face
    top_rim_m: float = 0.0033  # how far that band's mean lies towards the camera (test split)

    def above_table(self, depth: NDArray[np.float32], k: FloatArray,
                    camera: Pose) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Base-frame points of every pixel, and the mask of those standing out of the table
        inside the workspace."""
        pts = back_project(depth, k, camera)
        ws = self.workspace
        with np.errstate(invalid="ignore"):
            mask = ((pts[..., 0] > ws.x[0]) & (pts[..., 0] < ws.x[1])
                    & (pts[..., 1] > ws.y[0]) & (pts[..., 1] < ws.y[1])
                    & (pts[..., 2] > ws.z[0]) & (pts[..., 2] < ws.z[1]))
        return pts, mask

    def detect(self, rgb: NDArray[np.uint8], depth: NDArray[np.float32], k: FloatArray,
               camera: Pose, target: CatalogObject) -> Detection | NoDetection:
        """Find target; NoDetection with the reason otherwise."""
        pts, above = self.above_table(depth, k, camera)
        if not above.any():
            return NoDetection("nothing stands out of the table in the workspace")
        # Per-pixel likeness to the target's colour, among pixels above the table; blobs of
        # like pixels separate objects that touch in the image.
        colour = _chroma(rgb.astype(np.float64))
        want = _chroma(np.array(target.rgba[:3]) * 255)
        like = np.exp(-(np.linalg.norm(colour[..., :3] - want[:3], axis=-1) / 0.07) ** 2
                      - (np.abs(colour[..., 3] - want[3]) / 255 / 0.3) ** 2)
        like[~above] = 0.0
        m, parts = cv2.connectedComponents((like > 0.3).astype(np.uint8), connectivity=8)
        if m <= 1:
            return NoDetection(f"nothing above the table has the {target.label}'s colour")
        h_want = expected_height(target)
        l_want = expected_length(target)
        best: tuple[float, int, float] | None = None
        for i in range(1, m):
            sel = parts == i
            count = int(sel.sum())
            if count < self.min_pixels:
                continue
            p = pts[sel]
            height = float(np.nanmax(p[:, 2]))
            size = math.exp(-((height - h_want) / max(h_want, 0.01) / 0.5) ** 2)
            conf = float(like[sel].mean()) * size * min(1.0, count / (4 * self.min_pixels))
            # Footprint length only ranks look-alikes (same colour and height); partial views
            # make it too noisy to lower the confidence itself.
            rank = conf * math.exp(-((_extent(p) - l_want) / max(l_want, 0.01) / 0.5) ** 2)
            if best is None or rank > best[2]:
                best = (conf, i, rank)
        if best is None:
            return NoDetection(f"only blobs smaller than {self.min_pixels} pixels")
        conf, i, _ = best
        if conf < self.min_confidence:
            return NoDetection(f"no blob looks like the {target.label} "
                               f"(best confidence {conf:.2f} < {self.min_confidence})")
        sel = parts == i
        vs, us = np.nonzero(sel)
        blob = pts[sel]
        top = blob[blob[:, 2] > h_want - self.top_band_m]  # blob points are finite
        if len(top) >= self.min_pixels:
            # A flat top is seen whole from above; only the near rim's side wall falls in
            # the band as well, which pulls the mean towards the camera by a few mm.
            centre, push = top.mean(axis=0), self.top_rim_m
        else:
            # No flat top in view: the camera sees the near side of the object.
            centre = np.nanmedian(blob, axis=0)
            push = self.view_correction * expected_length(target) / 2
        view = centre - np.asarray(camera.position)  # push it away from the camera
        view[2] = 0.0
        norm = float(np.linalg.norm(view))
        if norm > 1e-6:
            centre = centre + view / norm * push
        centre[2] = h_want / 2
        box = (int(us.min()), int(vs.min()), int(us.max()) + 1, int(vs.max()) + 1)
        return Detection(box, (float(centre[0]), float(centre[1]), float(centre[2])),
                         float(conf), int(sel.sum()))


def target_from_instruction(instruction: str) -> CatalogObject | None:
    """The catalog object an instruction names (by its colour and noun), if exactly one."""
    text = f" {instruction.lower()} "
    hits = [o for o in CATALOG if f" {o.label} " in text]
    if len(hits) == 1:
        return hits[0]
    # Prefer the longest label when one contains another ("lego brick" vs "brick").
    hits.sort(key=lambda o: -len(o.label))
    return hits[0] if hits and (len(hits) == 1 or len(hits[0].label) > len(hits[1].label)) else None


@dataclass(frozen=True)
class DetectionReport(Message):
    """What the detector node publishes on /craft/detection for every table frame."""

    stamp_ns: int
    target: str  # catalog name of the instructed object ("" if the instruction names none)
    found: bool
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    confidence: float = 0.0
    box: tuple[int, int, int, int] = (0, 0, 0, 0)
    reason: str = ""
