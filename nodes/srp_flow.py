"""The SRP-only episode from perception: detect, sample an approach pose, reach it.

Only the target's name comes from the reset (an operator would say it); its position comes
from the detector, the obstacles from depth. No ground truth is read.
"""

from __future__ import annotations

import math
import time

from craft_ros.bags.continuity import DATA_MISSING
from craft_ros.episode import EpisodeSummary
from craft_ros.instructions import instruction_for
from craft_ros.skips import SkipLog, SkippedScene, cause_of
from craft_ros.task import (
    INSTRUCTION_STREAM,
    Counts,
    EpisodeFailedError,
    EpisodeIds,
    TaskManagerConfig,
    Timings,
    reach_error,
    reached,
    srp_approach_moves,
    stream_rng,
)
from craft_ros.types import EpisodeKind
from msgs_py import contract as c
from nodes.approach_client import ApproachClient
from nodes.common import subscription
from nodes.poses import LatestPose
from nodes.task_side import TaskSide


class SrpFlow:
    """SRP-only episodes: success is reaching the sampled approach pose within tolerance."""

    def __init__(self, side: TaskSide, cfg: TaskManagerConfig, approaches: ApproachClient,
                 ee: LatestPose, ids: EpisodeIds, counts: Counts, skips: SkipLog) -> None:
        self.side, self.cfg = side, cfg
        self.approaches, self.ee, self.ids, self.counts = approaches, ee, ids, counts
        self.skips = skips
        self.detector_up = False  # a report seen: its camera subscriptions have matched
        subscription(side.node, c.DETECTION, self._on_detection)

    def _on_detection(self, _: object) -> None:
        self.detector_up = True

    def run_scene(self, seed: int) -> bool:
        """One episode; True once it is recorded. An attempt recorded with data missing
        (kept as incomplete) is made again, up to max_retries times."""
        why = ""
        for retry in range(self.cfg.max_retries + 1):
            why, target = self.attempt(seed, retry)
            if not why.startswith(DATA_MISSING):
                break
        if why:
            self.skips.add(SkippedScene(seed, target, EpisodeKind.SRP, cause_of(why), why))
        return not why

    def attempt(self, seed: int, retry: int) -> tuple[str, str]:
        """One try at a scene: "" if it was recorded, else why not ("data missing: ..." when
        it should be tried again); and its target.

        The approach pose is sampled before the episode begins, with the sim held from the
        first table frames of the settled scene: a scene without a feasible approach leaves
        no recorded attempt, and sampling adds no idle frames to the bag."""
        cfg, side, recorder = self.cfg, self.side, self.side.recorder
        reset = side.sim.reset(seed, cfg.split)
        settled = reset.settled_ns(cfg.settle_s)
        target = reset.target
        summary = EpisodeSummary(self.ids(seed, retry), EpisodeKind.SRP, seed, cfg.split, target,
                                 instruction_for(target, stream_rng(seed, cfg.split,
                                                                    INSTRUCTION_STREAM)),
                                 info={"approach": "sampled"})
        recorder.announce(summary.instruction)
        if not self.detector_up:  # the sim is about to hold: the detector must see its frames
            side.node.spin_until(lambda: self.detector_up, 60.0, "the detector's first report")
        hold_ns = settled + round(cfg.detection_wait_s * 1e9)
        side.sim.wait_settled(hold_ns, hold=True)
        side.arm.hand_off(hold_ns)  # the same step in every run
        timings = Timings()
        t0 = time.perf_counter()
        result = self.approaches.sample(settled, seed)
        timings.planning_s += time.perf_counter() - t0
        if not result.ok or result.pose is None:
            self.counts.no_grasp += 1
            side.arm.resume()
            why = result.reason or "no approach pose"
            side.node.get_logger().warning(f"seed {seed}: {why}; scene skipped")
            return why, target
        recorder.begin(summary)
        pose = result.pose
        try:
            for move in srp_approach_moves(cfg.approach, pose, result.q, result.q_standoff):
                side.motion.move(move, timings)
        except EpisodeFailedError as e:
            self.counts.discarded += 1
            recorder.end(summary, None, None, discarded=str(e), planning_s=timings.planning_s)
            return f"motion failed: {e}", target
        side.arm.resume()
        side.arm.wait_sim(0.1)
        pos_err, ang_err = reach_error(pose, self.ee.pose)
        success = reached(pos_err, ang_err, cfg.reach_tolerance_m, cfg.reach_tolerance_deg)
        timings.phases["approach"] = time.perf_counter() - t0
        closed = recorder.end(summary, success, None, reach_error_m=round(pos_err, 5),
                              reach_error_deg=round(math.degrees(ang_err), 3),
                              target_estimate=list(result.target),
                              approach_distance=result.distance, **timings.info())
        if closed.holes:
            self.counts.holed += 1
            return closed.reason, target
        self.counts.recorded(success)
        side.node.get_logger().info(
            f"{summary.episode_id}: reached the approach pose within "
            f"{pos_err * 100:.2f} cm / {math.degrees(ang_err):.2f} deg")
        return "", target
