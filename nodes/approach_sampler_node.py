"""approach-pose sampler node: the SRP-only episode's goal, drawn like the full-stage g_app.

Asked on /craft/approach/sample (craft_msgs/srv/SampleApproach), it takes the latest
confident detection newer than the request's `after` and samples an approach pose with a
collision-free IK solution against the depth planning scene (seeded, so the same seed gives
the same poses): by default (source "labels") g_app = g * dT of one of the target's grasp
labels projected at the detected position, with a yaw drawn from the seed
(craft_ros.approach.sample_label_approach); with source "around", a pose within max_distance of
the target facing it. A malformed request is answered ok false with the reason (logged). Each
request and answer are recorded as JSON on /craft/approach/request_record and
/craft/approach/result_record. It reads no ground truth.
"""

from __future__ import annotations

import sys
from collections import deque
from dataclasses import dataclass

import numpy as np
from craft_msgs.srv import SampleApproach

from craft_ros.approach import (
    ApproachError,
    ApproachParams,
    ApproachPose,
    ApproachRequest,
    ApproachResult,
    ApproachSource,
    sample_approach,
    sample_label_approach,
)
from craft_ros.collision import CollisionChecker
from craft_ros.errors import ConfigError, CraftError
from craft_ros.grasp_cache import GraspCache
from craft_ros.grasp_planning import GraspSelection
from craft_ros.perception import DetectionReport
from msgs_py import contract as c
from nodes.arm import ArmInterface
from nodes.common import LoopNode, main_for, message_subscription, publish_message, publisher
from nodes.depth_scene import DepthScene
from nodes.goal_messages import approach_request, sample_response
from nodes.goals import LoopService, PendingRequest
from nodes.parameters import declare_config, param


@dataclass(frozen=True)
class SamplerConfig:
    """Parameters of the approach-pose sampler node."""

    seed: int = param(0, "sampling seed of requests that bring none", lo=0, live=True)
    source: ApproachSource = param(
        ApproachSource.LABELS, "labels: g_app of a grasp label times the paper's dT (as in "
        "full-stage plans); around: within max_distance of the target, facing it", live=True)
    grasp_cache: str = param("bags/grasp_cache", "directory of the grasp labels "
                             "(`craft annotate` fills it)")
    max_distance: float = param(0.10, "source around: farthest approach pose from the target "
                                "centre (m)", lo=0.0, hi=0.10, live=True)
    min_distance: float = param(0.05, "source around: nearest approach pose from the target "
                                "centre (m)", lo=0.0, hi=0.10, live=True)
    margin: float = param(0.01, "collision margin of the approach pose (m)", lo=0.0, live=True)
    grasp_selection: GraspSelection = param(
        GraspSelection.ANY, "source labels: which labels g_app comes from, as in the full-stage "
        "demonstrations it must match (any; top_down: nearest the top-down grasp; "
        "canonical: nearest the target's canonical grasp)",
        live=True)
    # The sim holds for the detector, so this only guards against a dead one: a loaded 2-core
    # machine's first report after a graph (re)start took over 10 s.
    detection_timeout_s: float = param(30.0, "wall seconds to wait for a detection", lo=0.0,
                                       live=True)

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
        message_subscription(self, c.DETECTION, DetectionReport, self.reports.append)
        self.requests = LoopService(self, SampleApproach, c.SAMPLE_APPROACH.name,
                                    approach_request, c.APPROACH_REQUEST_RECORD)
        self.pub_result = publisher(self, c.APPROACH_RESULT_RECORD)
        self.cache = GraspCache(self.config.grasp_cache)

    def answer(self, pending: PendingRequest[ApproachRequest], result: ApproachResult) -> None:
        """Answer a request and record the answer."""
        publish_message(self.pub_result, result)
        self.requests.respond(pending, sample_response(result))

    def tick(self) -> None:
        if not self.requests.pending:
            return
        pending = self.requests.pending.popleft()
        req = pending.parsed
        if req is None:  # malformed (logged on arrival)
            self.requests.respond(pending, SampleApproach.Response(
                ok=False, reason=f"malformed request: {pending.why}"))
            return
        try:
            result = self.serve(req)
        except CraftError as e:
            result = ApproachResult(req.request_id, False, reason=str(e))
        self.answer(pending, result)

    def serve(self, req: ApproachRequest) -> ApproachResult:
        """Sample one approach pose for a request."""
        after = req.after_ns
        self.spin_until(lambda: any(r.stamp_ns > after for r in self.reports),
                        self.config.detection_timeout_s, "a detection report")
        fresh = [r for r in self.reports if r.stamp_ns > after]
        found = [r for r in fresh if r.found]
        if not found:
            return ApproachResult(req.request_id, False,
                                  reason=f"target not located: {fresh[-1].reason}")
        report = found[-1]
        self.depth.target = report
        self.arm.wait_ready()
        self.spin_until(self.depth.ready, 10.0, "a depth frame")
        rng = np.random.default_rng([self.config.seed if req.seed is None else req.seed, 11])
        try:
            ap = self.sample(report, rng)
        except ApproachError as e:
            return ApproachResult(req.request_id, False, reason=str(e))
        return ApproachResult(req.request_id, True, pose=ap.pose,
                              q=tuple(float(v) for v in ap.q), distance=float(ap.distance),
                              tries=ap.tries, target=report.position,
                              detection_stamp_ns=report.stamp_ns, source=self.config.source,
                              label_index=ap.label_index, object_yaw=ap.object_yaw,
                              grasp=ap.grasp, q_standoff=ap.q_standoff)

    def sample(self, report: DetectionReport, rng: np.random.Generator) -> ApproachPose:
        """An approach pose for a detection, the configured way."""
        scene = self.depth.scene()
        if self.config.source is ApproachSource.LABELS:
            if not report.target:
                raise ApproachError("the detection names no target object")
            return sample_label_approach(self.cache.labels_of(report.target), report.target,
                                         report.position, self.arm.current(), scene, rng,
                                         margin=self.config.margin,
                                         selection=self.config.grasp_selection)
        checker = CollisionChecker(scene, margin=self.config.margin)
        params = ApproachParams(distance=(self.config.min_distance, self.config.max_distance))
        return sample_approach(report.position, self.arm.current(), checker, rng, params)


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(ApproachSamplerNode, "approach_sampler", args))


if __name__ == "__main__":
    main()
