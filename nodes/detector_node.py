"""target detector node: finds the instructed target in the table camera, from images only.

Reads the table camera (RGB, depth, CameraInfo, extrinsics) and /craft/instruction; never
/sim/... ground truth. For every table frame it publishes a DetectionReport on
/craft/detection (found or the reason not), and the position on /craft/target when found;
then the frame's stamp on /craft/detector/progress (a sim in lockstep waits for it).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from geometry_msgs.msg import PointStamped
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from craft_ros.catalog import CatalogObject
from craft_ros.errors import ConfigError
from craft_ros.perception import (
    ColourGeometryDetector,
    Detection,
    DetectionReport,
    TargetDetector,
    target_from_instruction,
)
from msgs_py import contract as c
from msgs_py.messages import header, to_time
from nodes.camera import CameraView
from nodes.common import LoopNode, main_for, publisher, subscription
from nodes.parameters import declare_config, param


@dataclass(frozen=True)
class DetectorConfig:
    """Parameters of the detector node."""

    backend: str = param("colour_geometry", "detector backend (see craft_ros.perception)")
    min_confidence: float = param(0.35, "reports below this confidence say not found",
                                  lo=0.0, hi=1.0)

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ConfigError(f"unknown detector backend {self.backend!r} "
                              f"(known: {', '.join(BACKENDS)})")
        if not 0 <= self.min_confidence <= 1:
            raise ConfigError(f"min_confidence must be in [0, 1], got {self.min_confidence}")


BACKENDS = ("colour_geometry",)


class DetectorNode(LoopNode):
    """Publishes a detection report per table frame."""

    def __init__(self) -> None:
        super().__init__("detector")
        self.config = declare_config(self, DetectorConfig)
        self.detector: TargetDetector = ColourGeometryDetector(
            min_confidence=self.config.min_confidence)
        self.camera = CameraView(self, "table")
        self.target: CatalogObject | None = None
        self.instruction = ""
        self._last = 0
        subscription(self, c.INSTRUCTION, self.on_instruction)
        self.pub_report = publisher(self, c.DETECTION)
        self.pub_target = publisher(self, c.TARGET)
        self.pub_progress = publisher(self, c.DETECTOR_PROGRESS)

    def on_instruction(self, msg: String) -> None:
        self.instruction = msg.data
        self.target = target_from_instruction(msg.data)
        if self.target is None:
            self.get_logger().warning(f"instruction names no known object: {msg.data!r}")

    def tick(self) -> None:
        cam = self.camera
        if not cam.ready() or cam.stamp_ns == self._last or cam.stamp_ns != cam.depth_stamp_ns:
            return
        self._last = cam.stamp_ns
        self.report()
        self.pub_progress.publish(Clock(clock=to_time(cam.stamp_ns)))

    def report(self) -> None:
        """Detect the target in the current frame; publish the report (and the target)."""
        cam = self.camera
        if self.target is None:
            reason = "no instruction yet" if not self.instruction else \
                f"instruction names no known object: {self.instruction!r}"
            self.pub_report.publish(String(data=DetectionReport(
                cam.stamp_ns, "", False, reason=reason).to_json()))
            return
        assert cam.rgb is not None
        assert cam.depth is not None
        assert cam.k is not None
        assert cam.pose is not None
        result = self.detector.detect(cam.rgb, cam.depth, cam.k, cam.pose, self.target)
        if isinstance(result, Detection):
            report = DetectionReport(cam.stamp_ns, self.target.name, True, result.position,
                                     result.confidence, result.box)
            point = PointStamped(header=header(cam.stamp_ns, c.BASE_FRAME))
            point.point.x, point.point.y, point.point.z = result.position
            self.pub_target.publish(point)
        else:
            report = DetectionReport(cam.stamp_ns, self.target.name, False,
                                     reason=result.reason)
        self.pub_report.publish(String(data=report.to_json()))


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(DetectorNode, "detector", args))


if __name__ == "__main__":
    main()
