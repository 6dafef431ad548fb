"""The full-stage episode: reset -> approach [SRP] -> grasp [PIP] -> transfer and place [SRP].

Planning starts from the state the reset settled the world in, so the same seed plans the
same grasp however loaded the machine is. Episodes whose motions fail are ended as discarded
and retried with another grasp (ep_train_000082_r1, ...).
"""

from __future__ import annotations

import time

import numpy as np

from craft_ros.episode import EpisodeSummary
from craft_ros.evaluation import placement_score
from craft_ros.grasp_cache import GraspCache
from craft_ros.grasp_planning import GraspPlan, GraspPlanningError, plan_grasp
from craft_ros.instructions import instruction_for
from craft_ros.skips import SkipLog, SkippedScene, cause_of
from craft_ros.task import (
    INSTRUCTION_STREAM,
    PLAN_STREAM,
    Counts,
    EpisodeFailedError,
    EpisodeIds,
    TaskManagerConfig,
    Timings,
    approach_moves,
    full_summary,
    lift_success,
    stream_rng,
    transfer_moves,
)
from craft_ros.types import EpisodeKind, Stage
from msgs_py.contract import GRIPPER_OPEN_WIDTH
from nodes.arm import planning_start
from nodes.grasp_client import GraspClient
from nodes.scene_sources import GroundTruthScene
from nodes.task_side import TaskSide


class FullFlow:
    """Full-stage episodes from ground truth (simulation only)."""

    def __init__(self, side: TaskSide, cfg: TaskManagerConfig, grasper: GraspClient,
                 truth: GroundTruthScene, ids: EpisodeIds, counts: Counts,
                 skips: SkipLog) -> None:
        self.node, self.arm, self.sim = side.node, side.arm, side.sim
        self.recorder, self.motion = side.recorder, side.motion
        self.cfg, self.grasper, self.truth, self.ids, self.counts = cfg, grasper, truth, ids, counts
        self.skips = skips
        self.cache = GraspCache(cfg.grasp_cache)

    def run_scene(self, seed: int) -> bool:
        """One scene: plan, then up to 1 + max_retries tries; True once one is recorded."""
        cfg, log = self.cfg, self.node.get_logger()
        rng = stream_rng(seed, cfg.split, PLAN_STREAM)
        for retry in range(cfg.max_retries + 1):
            reset = self.sim.reset(seed, cfg.split)
            self.sim.wait_settled(reset.settled_ns(cfg.settle_s))
            target, settled = reset.target, reset.settled
            timings = Timings()
            t0 = time.perf_counter()
            try:
                # Held from here until the first motion starts: no idle frames, same timeline.
                self.arm.hand_off()
                plan = plan_grasp(self.cache.labels_of(target), target, settled.objects,
                                  planning_start(np.array(settled.arm)), rng,
                                  selection=cfg.grasp_selection)
            except GraspPlanningError as e:
                self.counts.no_grasp += 1
                log.warning(f"seed {seed}: {e}; scene skipped")
                self.skips.add(SkippedScene(seed, target, EpisodeKind.FULL, e.cause, str(e)))
                return False
            timings.planning_s += time.perf_counter() - t0
            instruction = instruction_for(target, stream_rng(seed, cfg.split,
                                                             INSTRUCTION_STREAM))
            summary = full_summary(self.ids(seed, retry), seed, cfg.split, target, instruction,
                                   cfg.approach, cfg.grasp_selection, plan,
                                   self.ids.attempt_of(seed), retry)
            why = self.run_episode(summary, plan, timings)
            if not why:
                return True
        log.warning(f"seed {seed}: gave up after {cfg.max_retries + 1} tries")
        self.skips.add(SkippedScene(seed, target, EpisodeKind.FULL, f"every try {cause_of(why)}",
                                    f"gave up after {cfg.max_retries + 1} tries, the last: {why}"))
        return False

    def run_episode(self, summary: EpisodeSummary, plan: GraspPlan, timings: Timings) -> str:
        """Record one attempt; "" if it was recorded, else why not ("discarded: a motion
        failed ...", "data missing: ...")."""
        recorder, truth = self.recorder, self.truth
        recorder.begin(summary)
        t_start = time.perf_counter()
        z0 = truth.object_poses()[plan.target].position[2]
        try:
            for move in approach_moves(self.cfg.approach, plan):
                self.motion.move(move, timings)
            timings.phases["approach"] = time.perf_counter() - t_start
            t1 = time.perf_counter()
            recorder.set_stage(Stage.PIP)
            grasp = self.grasper.grasp(plan)
            lifted = truth.object_poses()[plan.target].position[2] - z0
            success = lift_success(grasp.grasped, lifted)
            recorder.set_stage(Stage.SRP)
            timings.phases["grasp"] = time.perf_counter() - t1
            t2 = time.perf_counter()
            score = self.transfer(plan, timings) if success else 0.0
            timings.phases["transfer"] = time.perf_counter() - t2
        except EpisodeFailedError as e:
            self.counts.discarded += 1
            self.node.get_logger().warning(f"{summary.episode_id}: {e}; discarded")
            recorder.end(summary, None, None, discarded=str(e), planning_s=timings.planning_s)
            return f"discarded: {e}"
        closed = recorder.end(summary, success, score, lifted_m=round(lifted, 4),
                              **timings.info())
        if closed.holes:
            self.counts.holed += 1
            return closed.reason
        self.counts.recorded(success)
        self.node.get_logger().info(
            f"{summary.episode_id}: {plan.target} {'lifted' if success else 'not lifted'} "
            f"({lifted * 100:.1f} cm), score {score}")
        return ""

    def transfer(self, plan: GraspPlan, timings: Timings) -> float:
        """SRP again: carry the target over the box, release; the paper's score."""
        try:
            for move in transfer_moves(plan, self.arm.width):
                self.motion.move(move, timings)
        except EpisodeFailedError as e:
            self.node.get_logger().warning(f"transfer: {e}")
            self.arm.resume()
        self.arm.gripper(GRIPPER_OPEN_WIDTH, 0.8)
        return placement_score(self.truth.object_poses()[plan.target].position)
