"""Sim benchmark: physics rate with cameras off and on, and render time per frame."""

from __future__ import annotations

import platform
import time
from typing import Any

import numpy as np

from craft_ros.catalog import ObjectSet, objects_in
from craft_ros.scene import sample_scene
from craft_ros.types import Split
from sim_bridge.world import CameraConfig, SimWorld


def bench_sim(sim_seconds: float = 5.0, width: int = 128, height: int = 128,
              physics_hz: int = 240, camera_hz: int = 30) -> dict[str, Any]:
    """Sim-seconds per wall-second with cameras off and on (2 RGB-D cameras), render ms/frame."""
    world = SimWorld(CameraConfig(width, height), np.random.default_rng(0), physics_hz)
    world.reset(sample_scene(0, Split.TRAIN, objects_in(ObjectSet.SEEN)))
    steps = int(sim_seconds * physics_hz)
    every = physics_hz // camera_hz

    t0 = time.perf_counter()
    for _ in range(steps):
        world.step()
    physics_only = time.perf_counter() - t0

    render_s = 0.0
    frames = 0
    t0 = time.perf_counter()
    for i in range(steps):
        world.step()
        if i % every == 0:
            r0 = time.perf_counter()
            world.render("table")
            world.render("wrist")
            render_s += time.perf_counter() - r0
            frames += 2
    with_cameras = time.perf_counter() - t0
    world.close()
    render_ms = 1000 * render_s / frames
    # The render-bound limit: sim time per wall second if physics cost nothing.
    render_bound = 1.0 / (2 * camera_hz * render_ms / 1000)
    return {
        "benchmark": "sim",
        "machine": {"python": platform.python_version(), "cpu": platform.processor()},
        "physics_hz": physics_hz,
        "camera_hz": camera_hz,
        "image": [width, height],
        "sim_seconds": sim_seconds,
        "physics_steps_per_s": steps / physics_only,
        "realtime_factor_cameras_off": sim_seconds / physics_only,
        "realtime_factor_cameras_on": sim_seconds / with_cameras,
        "render_ms_per_frame": render_ms,
        "realtime_factor_render_bound": render_bound,
        "ratio_cameras_on_to_render_bound": (sim_seconds / with_cameras) / render_bound,
    }
