"""The evaluation trial: reset, optionally bring the end effector near the target, announce,
let the policy act until it placed the target or the time limit, score from ground truth."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from craft_ros.approach import ApproachError, ApproachParams, sample_approach
from craft_ros.atomic import append_line
from craft_ros.collision import CollisionChecker
from craft_ros.episode import EpisodeSummary
from craft_ros.evaluation import ReleaseWatch, TraceRecorder, score_trial
from craft_ros.geometry import Pose
from craft_ros.grasp_planning import workspace_scene
from craft_ros.instructions import instruction_for
from craft_ros.motion import MotionKind
from craft_ros.task import (
    EVAL_STREAM,
    EpisodeFailedError,
    EpisodeIds,
    EvaluatorConfig,
    Init,
    Move,
    Timings,
    stream_rng,
)
from craft_ros.types import EpisodeKind
from nodes.poses import LatestPose
from nodes.scene_sources import GroundTruthScene
from nodes.task_side import TaskSide

NEAR_PARAMS = ApproachParams(distance=(0.08, 0.15),
                             elevation=(math.radians(40), math.radians(85)))


class EvalFlow:
    """Closed-loop trials refereed from ground truth (simulation only)."""

    def __init__(self, side: TaskSide, cfg: EvaluatorConfig, truth: GroundTruthScene,
                 ee: LatestPose, ids: EpisodeIds) -> None:
        self.node, self.arm, self.sim = side.node, side.arm, side.sim
        self.recorder, self.motion = side.recorder, side.motion
        self.cfg, self.truth, self.ee, self.ids = cfg, truth, ee, ids

    def trial(self, seed: int) -> None:
        """One closed-loop trial, scored from ground truth."""
        cfg, arm, truth = self.cfg, self.arm, self.truth
        rng = stream_rng(seed, cfg.split, EVAL_STREAM)
        reset = self.sim.reset(seed, cfg.split)
        near = cfg.init is Init.NEAR
        # Random init: the sim stops right after the settled sample, at the same step in
        # every run (near init moves the arm first, through the planner).
        self.sim.wait_settled(reset.settled_ns(cfg.settle_s), hold=not near)
        settled_ns = truth.stamp_ns
        target = reset.target
        init = self.bring_near(target, rng) if near else cfg.init.value
        summary = EpisodeSummary(self.ids(seed),
                                 EpisodeKind.EVAL, seed, cfg.split, target,
                                 instruction_for(target, rng),
                                 info={"init": init, "policy": cfg.policy})
        arm.hand_off(None if near else settled_ns)
        start_ns = arm.stamp_ns  # random init: the hold point, the same step in every run
        wall0 = time.perf_counter()
        self.recorder.begin(summary)
        arm.resume()  # the policy takes over from here
        trace = TraceRecorder.of(target, list(truth.object_poses()))
        watch = ReleaseWatch()
        end = start_ns + int(cfg.max_trial_s * 1e9)
        # Unpaced: the referee reads each ground-truth sample with the hand pose and opening
        # of the same stamp, so its verdict does not depend on how far the sim ran meanwhile.
        last = truth.stamp_ns - 1  # the settled sample is the first
        while True:
            last, poses = self.next_sample(last)
            ee, width = self.ee.at(last), arm.width_at(last)
            if ee is not None and width is not None:  # None: older than the history holds
                trace.add(ee.position, width, poses)
                if watch.released(last, poses[target].position, width):
                    break  # placed and released: the trial is over
            if last >= end:
                break  # out of time
        wall_s = time.perf_counter() - wall0
        score, outcome, facts = score_trial(trace.trace())
        info = {"outcome": outcome.value, **{k: round(v, 4) for k, v in facts.items()},
                "trial_wall_s": round(wall_s, 3), "trial_sim_s": round((last - start_ns) / 1e9, 3)}
        closed = self.recorder.end(summary, outcome.value == "success", score, **info)
        if closed.holes:  # the bag lacks data the policy saw: the score stands, marked
            info["bag_holes"] = closed.reason
        if cfg.results:
            row = {**summary.to_dict(), "success": outcome.value == "success", "score": score,
                   "info": {**summary.info, **info}}
            append_line(Path(cfg.results), json.dumps(row, sort_keys=True))
        self.node.get_logger().info(f"{summary.episode_id}: {target} -> {outcome.value}, "
                                    f"score {score}")

    def next_sample(self, after_ns: int) -> tuple[int, dict[str, Pose]]:
        """The next ground-truth sample after after_ns (its stamp and poses), once the joint
        state and hand pose of that stamp have arrived too."""
        truth, arm, ee = self.truth, self.arm, self.ee
        self.node.spin_until(lambda: truth.stamp_ns > after_ns, 60.0, "ground truth")
        stamp, poses = truth.stamp_ns, truth.object_poses()
        self.node.spin_until(lambda: min(arm.stamp_ns, ee.stamp_ns) >= stamp, 60.0,
                             "the joint state of a ground-truth sample")
        return stamp, poses

    def bring_near(self, target: str, rng: np.random.Generator) -> str:
        """Move the end effector within 0.15 m of the target before the trial; the init it
        got."""
        poses = self.truth.object_poses()
        checker = CollisionChecker(workspace_scene(poses), margin=0.01)
        try:
            ap = sample_approach(poses[target].position, self.arm.current(), checker, rng,
                                 NEAR_PARAMS)
            self.motion.move(Move(MotionKind.FREE, ap.pose, ap.q), Timings())
        except (ApproachError, EpisodeFailedError) as e:
            self.node.get_logger().warning(
                f"near init failed ({e}); starting from the random pose")
            return "random (near failed)"
        return "near"
