"""evaluator node: the referee of closed-loop policy trials (simulation only).

For each trial it resets the sim to (seed, split), optionally brings the end effector within
0.15 m of the target ("near" init, via the planner, before the trial starts), publishes the
instruction and announces the trial; the policy node then acts until success or the time
limit. Ground truth is read here, by the referee, never by the policy. The END event carries
the paper's score (1 placed in the box, 0.5 dropped, 0 otherwise) and the failure class.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
from std_msgs.msg import String

from craft_ros.approach import ApproachError, ApproachParams, sample_approach
from craft_ros.collision import CollisionChecker
from craft_ros.episode import EpisodeSummary, begin_event, end_event
from craft_ros.errors import ConfigError
from craft_ros.evaluation import TrialTrace, score_trial
from craft_ros.grasp_planning import workspace_scene
from craft_ros.instructions import instruction_for
from craft_ros.motion import MotionKind
from craft_ros.types import EpisodeKind, Split, Stage
from craft_ros.workspace import TRAY
from msgs_py.messages import json_string
from nodes.common import main_for
from nodes.task_manager_node import EpisodeFailedError, TaskManagerNode, Timings


class Init(StrEnum):
    """Where the arm starts a trial."""

    RANDOM = "random"  # the scene's random arm pose
    NEAR = "near"  # end effector within 0.15 m of the target


@dataclass(frozen=True)
class EvaluatorConfig:
    """Parameters of the evaluator node."""

    trials: int = 1
    first_seed: int = 0
    seed_stride: int = 1
    split: Split = Split.TEST
    init: Init = Init.RANDOM
    episode_prefix: str = "eval"
    max_trial_s: float = 20.0  # sim seconds
    policy: str = ""  # recorded in each summary
    settle_s: float = 0.3
    recorder_timeout_s: float = 30.0
    record: bool = True  # False: no recorder in the graph, nothing waits for one
    # Subscribers (policy, detector, recorder) that must have matched before the first trial,
    # so that no trial starts before the graph can hear it.
    episode_subscribers: int = 1
    instruction_subscribers: int = 1
    results: str = ""  # JSON-lines file: one line per trial, appended and fsynced

    def __post_init__(self) -> None:
        if self.trials < 0 or self.first_seed < 0 or self.seed_stride < 1:
            raise ConfigError("need trials >= 0, first_seed >= 0, seed_stride >= 1")
        if self.max_trial_s <= 0:
            raise ConfigError(f"max_trial_s must be > 0, got {self.max_trial_s}")


class EvaluatorNode(TaskManagerNode):
    """Runs trials; shares the reset/announce/motion plumbing of the task manager."""

    config: Any

    def __init__(self) -> None:
        # The task manager's plumbing with the evaluator's own parameters.
        super().__init__(node_name="evaluator", config_type=EvaluatorConfig)

    def run(self) -> None:
        """Every trial, then return (the process exits 0)."""
        cfg = self.config
        self.arm.wait_ready(60.0)
        self.spin_until(lambda: self.pub_episode.get_subscription_count()
                        >= cfg.episode_subscribers
                        and self.pub_instruction.get_subscription_count()
                        >= cfg.instruction_subscribers, 60.0, "the policy graph to connect")
        self.set_stage(Stage.IDLE)
        for i in range(cfg.trials):
            if not self.context.ok():
                return
            self.trial(cfg.first_seed + i * cfg.seed_stride)

    def trial(self, seed: int) -> None:
        """One closed-loop trial, scored from ground truth."""
        cfg = self.config
        assert self.truth is not None
        truth = self.truth
        rng = np.random.default_rng([seed, cfg.split.stream, 13])
        scene = self.call_reset(seed)
        self.wait_settled(int(scene["stamp_ns"]) + int(cfg.settle_s * 1e9))
        target = str(scene["target"])
        init = cfg.init.value
        if cfg.init is Init.NEAR:
            init = self.bring_near(target, rng)
        summary = EpisodeSummary(f"{cfg.episode_prefix}_{cfg.split.value}_{seed:06d}",
                                 EpisodeKind.EVAL, seed, cfg.split, target,
                                 instruction_for(target, rng),
                                 info={"init": init, "policy": cfg.policy})
        self.arm.hand_off()
        wall0 = time.perf_counter()
        self.begin(summary)
        self.arm.resume()  # the policy takes over from here
        ee: list[tuple[float, float, float]] = []
        grip: list[float] = []
        objs: dict[str, list[tuple[float, float, float]]] = {n: [] for n in truth.object_poses()}
        start_ns = self.now_ns()
        end = start_ns + int(cfg.max_trial_s * 1e9)
        last = 0
        placed_since: int | None = None
        while self.now_ns() < end:
            self.wait_settled(last)  # the next ground-truth sample
            last = truth.stamp_ns
            poses = truth.object_poses()
            if self.arm.q is None or self.ee is None:
                continue
            ee.append(self.ee.position)
            grip.append(self.arm.width)
            for n in objs:
                objs[n].append(poses[n].position)
            x, y, z = poses[target].position
            if TRAY.contains(x, y, z) and self.arm.width > 0.06:
                placed_since = placed_since or last
                if last - placed_since > 0.5e9:
                    break  # placed and released: the trial is over
            else:
                placed_since = None
        trace = TrialTrace(target, np.array(ee), np.array(grip),
                           {n: np.array(p) for n, p in objs.items()})
        score, outcome, facts = score_trial(trace)
        info = {"outcome": outcome.value, **{k: round(v, 4) for k, v in facts.items()},
                "trial_wall_s": round(time.perf_counter() - wall0, 3),
                "trial_sim_s": round((self.now_ns() - start_ns) / 1e9, 3)}
        self.end(summary, outcome.value == "success", score, **info)
        if cfg.results:
            row = {**summary.to_dict(), "success": outcome.value == "success", "score": score,
                   "info": {**summary.info, **info}}
            append_line(Path(cfg.results), json.dumps(row, sort_keys=True))
        self.get_logger().info(f"{summary.episode_id}: {target} -> {outcome.value}, "
                               f"score {score}")

    def begin(self, summary: EpisodeSummary) -> None:
        """Announce the trial (and, with a recorder, wait until it records)."""
        if self.config.record:
            super().begin(summary)
            return
        self.pub_instruction.publish(String(data=summary.instruction))
        self.set_stage(Stage.SRP)
        self.pub_episode.publish(json_string(begin_event(summary)))

    def end(self, summary: EpisodeSummary, success: bool | None, score: float | None,
            **info: Any) -> None:
        """Close the trial (and, with a recorder, wait until it has written the bag)."""
        if self.config.record:
            super().end(summary, success, score, **info)
            return
        self.pub_episode.publish(json_string(end_event(summary.episode_id, success, score,
                                                        **info)))
        self.set_stage(Stage.IDLE)

    def bring_near(self, target: str, rng: np.random.Generator) -> str:
        """Move the end effector within 0.15 m of the target before the trial."""
        assert self.truth is not None
        poses = self.truth.object_poses()
        checker = CollisionChecker(workspace_scene(poses), margin=0.01)
        try:
            ap = sample_approach(poses[target].position, self.arm.current(), checker, rng,
                                 ApproachParams(distance=(0.08, 0.15),
                                                elevation=(math.radians(40), math.radians(85))))
            self.move(MotionKind.FREE, ap.pose, Timings(), joint_goal=ap.q)
        except (ApproachError, EpisodeFailedError) as e:
            self.get_logger().warning(f"near init failed ({e}); starting from the random pose")
            return "random (near failed)"
        return "near"


def append_line(path: Path, line: str) -> None:
    """Append one line durably (a trial's result survives a crash of the graph)."""
    with open(path, "a") as f:
        f.write(line + "\n")
        f.flush()
        os.fsync(f.fileno())


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(EvaluatorNode, "evaluator", args))


if __name__ == "__main__":
    main()
