"""The detector on real PyBullet renders, and instruction grounding."""

from __future__ import annotations

import numpy as np
import pytest

from craft_ros.catalog import CATALOG, get_object
from craft_ros.codec import CodecError
from craft_ros.instructions import TEMPLATES, instruction_for
from craft_ros.perception import (
    ColourGeometryDetector,
    Detection,
    DetectionReport,
    NoDetection,
    back_project,
    target_from_instruction,
)
from craft_ros.types import Split
from sim_bridge.detect_eval import evaluate_detector
from sim_bridge.world import CameraConfig, SimWorld


def test_every_instruction_names_its_target():
    rng = np.random.default_rng(0)
    for obj in CATALOG:
        for _ in range(2 * len(TEMPLATES)):
            assert target_from_instruction(instruction_for(obj.name, rng)) == obj


def test_instruction_without_an_object():
    assert target_from_instruction("tidy up the table") is None


def test_back_project_inverts_the_pinhole():
    from craft_ros.geometry import look_at

    k = CameraConfig().intrinsics()
    cam = look_at((1.0, 0.0, 0.5), (0.4, 0.0, 0.0))
    depth = np.full((128, 128), 0.8, np.float32)
    pts = back_project(depth, k, cam)
    local = cam.inverse().transform_point(pts.reshape(-1, 3)).reshape(128, 128, 3)
    np.testing.assert_allclose(local[..., 2], 0.8, atol=1e-9)
    uv = (k @ local.reshape(-1, 3).T).T
    uv = uv[:, :2] / uv[:, 2:]
    u, v = np.meshgrid(np.arange(128), np.arange(128))
    np.testing.assert_allclose(uv.reshape(128, 128, 2)[..., 0], u, atol=1e-6)
    np.testing.assert_allclose(uv.reshape(128, 128, 2)[..., 1], v, atol=1e-6)


def test_detector_accuracy_on_test_scenes():
    result = evaluate_detector(30, Split.TEST, seed=300, echo=None)
    assert result["detection_rate"] >= 0.9, result["misses"]
    # Measured 2.0 and 4.5 mm (before the intrinsics fix and the top-face centre: 6.8, 13.0).
    assert result["median_error_m"] <= 0.004
    assert result["p90_error_m"] <= 0.008
    # Unbiased on the study's tasks: an SRP approach sits where a demonstration's would.
    for name in ("yellow_can", "green_cylinder", "grey_puck"):
        assert np.linalg.norm(result["bias_m"][name]) <= 0.002, (name, result["bias_m"][name])


def test_absent_target_is_not_detected_with_a_reason():
    world = SimWorld(CameraConfig(), np.random.default_rng(0))
    try:
        from craft_ros.catalog import ObjectSet, objects_in
        from craft_ros.scene import sample_scene

        scene = sample_scene(4, Split.TEST, objects_in(ObjectSet.SEEN))
        world.reset(scene)
        present = {o.name for o in scene.objects}
        colours = {get_object(n).colour for n in present}
        absent = next(o for o in CATALOG if o.name not in present and o.colour not in colours)
        frame = world.render("table")
        result = ColourGeometryDetector().detect(frame.rgb, frame.depth,
                                                 world.camera.intrinsics(), frame.pose, absent)
        assert isinstance(result, NoDetection)
        assert result.reason
        target = get_object(scene.target)
        found = ColourGeometryDetector().detect(frame.rgb, frame.depth,
                                                world.camera.intrinsics(), frame.pose, target)
        assert isinstance(found, Detection)
        u0, v0, u1, v1 = found.box
        assert 0 <= u0 < u1 <= 128
        assert 0 <= v0 < v1 <= 128
    finally:
        world.close()


def test_detection_report_round_trip():
    r = DetectionReport(5, "red_cube", True, (0.1, 0.2, 0.03), 0.9, (1, 2, 3, 4))
    assert DetectionReport.from_json(r.to_json()) == r
    with pytest.raises(CodecError, match="lacks required field 'stamp_ns'"):
        DetectionReport.from_json("{}")
