"""Detector accuracy against simulator ground truth, over many scenes (benchmark, not a node)."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

import numpy as np

from craft_ros.catalog import ObjectSet, get_object, objects_in
from craft_ros.geometry import Pose
from craft_ros.perception import ColourGeometryDetector, NoDetection, TargetDetector
from craft_ros.scene import sample_scene
from craft_ros.types import Split
from sim_bridge.world import CameraConfig, SimWorld


def object_centre(world: SimWorld, name: str) -> np.ndarray:
    """Ground-truth centre of an object's bounding box in the base frame."""
    lo, hi = get_object(name).bounds()
    centre = tuple((a + b) / 2 for a, b in zip(lo, hi, strict=True))
    return np.array((world.object_poses()[name] * Pose(centre)).position)  # type: ignore[arg-type]


def evaluate_detector(scenes: int = 200, split: Split = Split.TEST, seed: int = 0,
                      detector: TargetDetector | None = None, width: int = 128,
                      height: int = 128, echo: TextIO | None = sys.stderr) -> dict[str, Any]:
    """3-D position error of the detector on `scenes` scenes of a split."""
    det = detector or ColourGeometryDetector()
    world = SimWorld(CameraConfig(width, height), np.random.default_rng(seed))
    k = world.camera.intrinsics()
    errors: list[float] = []
    signed: dict[str, list[np.ndarray]] = {}
    misses: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    detect_s = 0.0
    try:
        for i in range(scenes):
            scene = sample_scene(seed + i, split, objects_in(ObjectSet.SEEN))
            world.reset(scene)
            frame = world.render("table")
            obj = get_object(scene.target)
            t1 = time.perf_counter()
            result = det.detect(frame.rgb, frame.depth, k, frame.pose, obj)
            detect_s += time.perf_counter() - t1
            if isinstance(result, NoDetection):
                misses.append({"seed": seed + i, "target": obj.name, "reason": result.reason})
            else:
                d = np.array(result.position) - object_centre(world, obj.name)
                errors.append(float(np.linalg.norm(d)))
                signed.setdefault(obj.name, []).append(d)
            if echo is not None and (i + 1) % 20 == 0:
                print(f"detector: {i + 1}/{scenes} scenes", file=echo, flush=True)
    finally:
        world.close()
    e = np.array(errors) if errors else np.array([np.nan])
    return {
        "split": split.value,
        "scenes": scenes,
        "detected": len(errors),
        "detection_rate": len(errors) / scenes,
        "median_error_m": float(np.median(e)),
        "p90_error_m": float(np.percentile(e, 90)),
        "max_error_m": float(np.max(e)),
        # Mean signed error per target: a detector's bias moves every SRP approach it places.
        "bias_m": {name: [round(float(v), 5) for v in np.mean(d, axis=0)]
                   for name, d in sorted(signed.items())},
        "detect_ms_per_frame": 1000 * detect_s / scenes,
        "wall_s": time.perf_counter() - t0,
        "misses": misses,
    }
