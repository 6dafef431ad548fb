"""approach-pose sampler node: an end-effector pose within 10 cm of the detected target.

On /craft/approach/request it takes the latest confident detection newer than the request's
after_ns, samples a pose facing the target that has a collision-free IK solution against the
depth planning scene (seeded, so the same seed gives the same poses), and answers on
/craft/approach/result. It reads no ground truth.
"""

from __future__ import annotations

import json
import sys
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from std_msgs.msg import String

from craft_ros.approach import ApproachError, ApproachParams, sample_approach
from craft_ros.collision import CollisionChecker
from craft_ros.errors import ConfigError, CraftError
from craft_ros.motion import pose_dict
from craft_ros.perception import DetectionReport
from msgs_py import contract as c
from nodes.arm import ArmInterface
from nodes.common import LoopNode, declare_config, main_for, publisher, subscription
from nodes.depth_scene import DepthScene


@dataclass(frozen=True)
class SamplerConfig:
    """Parameters of the approach-pose sampler node."""

    seed: int = 0
    max_distance: float = 0.10  # m from the target centre
    min_distance: float = 0.05
    margin: float = 0.01
    detection_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        if not 0 < self.min_distance < self.max_distance <= 0.10 + 1e-9:
            raise ConfigError("need 0 < min_distance < max_distance <= 0.10 m")


class ApproachSamplerNode(LoopNode):
    """Answers approach requests with a sampled, checked pose."""

    def __init__(self) -> None:
        super().__init__("approach_sampler")
        self.config = declare_config(self, SamplerConfig)
        self.arm = ArmInterface(self)
        self.depth = DepthScene(self, lambda: self.arm.q)
        self.reports: deque[DetectionReport] = deque(maxlen=30)
        self.requests: deque[dict[str, Any]] = deque()
        subscription(self, c.DETECTION, self.on_detection)
        subscription(self, c.APPROACH_REQUEST, self.on_request)
        self.pub_result = publisher(self, c.APPROACH_RESULT)

    def on_detection(self, msg: String) -> None:
        try:
            self.reports.append(DetectionReport.from_json(msg.data))
        except (ValueError, KeyError) as e:
            self.get_logger().error(f"bad detection report: {e}")

    def on_request(self, msg: String) -> None:
        try:
            req = json.loads(msg.data)
            self.requests.append({"request_id": str(req["request_id"]),
                                  "after_ns": int(req.get("after_ns", 0)),
                                  "seed": int(req.get("seed", self.config.seed))})
        except (ValueError, KeyError, TypeError) as e:
            self.get_logger().error(f"bad approach request: {e}")

    def answer(self, request_id: str, ok: bool, **fields: Any) -> None:
        """Publish a result."""
        self.pub_result.publish(String(data=json.dumps(
            {"request_id": request_id, "ok": ok, **fields}, sort_keys=True)))

    def tick(self) -> None:
        if self.requests:
            req = self.requests.popleft()
            try:
                self.serve(req)
            except CraftError as e:
                self.answer(req["request_id"], False, reason=str(e))

    def serve(self, req: dict[str, Any]) -> None:
        """Sample one approach pose for a request."""
        after = req["after_ns"]
        self.spin_until(lambda: any(r.stamp_ns > after for r in self.reports),
                        self.config.detection_timeout_s, "a detection report")
        fresh = [r for r in self.reports if r.stamp_ns > after]
        found = [r for r in fresh if r.found]
        if not found:
            self.answer(req["request_id"], False, reason=f"target not located: {fresh[-1].reason}")
            return
        report = found[-1]
        self.depth.target = report
        self.arm.wait_ready()
        self.spin_until(self.depth.ready, 10.0, "a depth frame")
        checker = CollisionChecker(self.depth.scene(), margin=self.config.margin)
        rng = np.random.default_rng([req["seed"], 11])
        params = ApproachParams(distance=(self.config.min_distance, self.config.max_distance))
        try:
            ap = sample_approach(report.position, self.arm.current(), checker, rng, params)
        except ApproachError as e:
            self.answer(req["request_id"], False, reason=str(e))
            return
        self.answer(req["request_id"], True, pose=pose_dict(ap.pose), q=list(ap.q),
                    distance=ap.distance, tries=ap.tries, target=list(report.position),
                    detection_stamp_ns=report.stamp_ns)


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(ApproachSamplerNode, "approach_sampler", args))


if __name__ == "__main__":
    main()
