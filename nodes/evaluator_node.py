"""evaluator node: the referee of closed-loop policy trials (simulation only).

For each trial it resets the sim to (seed, split), optionally brings the end effector within
0.15 m of the target ("near" init, via the planner, before the trial starts), publishes the
instruction and announces the trial; the policy node then acts until success or the time
limit. Ground truth is read here, by the referee, never by the policy. The END event carries
the paper's score (1 placed in the box, 0.5 dropped, 0 otherwise) and the failure class.

The node composes the task side's clients (sim, recorder, motion) and runs
nodes/eval_flow.py; its parameters are craft_ros.task.EvaluatorConfig.
"""

from __future__ import annotations

import sys

from craft_ros.task import EpisodeIds, EvaluatorConfig
from craft_ros.types import Stage
from msgs_py import contract as c
from nodes.common import LoopNode, main_for
from nodes.eval_flow import EvalFlow
from nodes.parameters import declare_config
from nodes.poses import LatestPose
from nodes.scene_sources import GroundTruthScene
from nodes.seed_queue import SeedQueueClient
from nodes.task_side import TaskSide


class EvaluatorNode(LoopNode):
    """Runs trials with the task side's clients."""

    def __init__(self) -> None:
        super().__init__("evaluator")
        self.config = cfg = declare_config(self, EvaluatorConfig)
        truth = GroundTruthScene(self)
        self.side = TaskSide.of(self, cfg.recorder_timeout_s, truth, record=cfg.record)
        self.ids = EpisodeIds(cfg.episode_prefix, cfg.split, cfg.taken_ids)
        self.flow = EvalFlow(self.side, cfg, truth, LatestPose(self, c.EE_POSE), self.ids)

    def run(self) -> None:
        """Every trial, then return (the process exits 0)."""
        cfg = self.config

        def connected() -> bool:
            episode, instruction = self.side.recorder.listeners()
            return (episode >= cfg.episode_subscribers
                    and instruction >= cfg.instruction_subscribers)

        self.side.arm.wait_ready(60.0)
        self.spin_until(connected, 60.0, "the policy graph to connect")
        self.side.recorder.wait_hearing_sim()
        self.side.recorder.set_stage(Stage.IDLE)
        seeds = SeedQueueClient(self).seeds(self.ids) if cfg.seed_queue else cfg.seeds()  # Ray
        for seed in seeds:
            if not self.context.ok():
                return
            self.flow.trial(seed)


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(EvaluatorNode, "evaluator", args))


if __name__ == "__main__":
    main()
