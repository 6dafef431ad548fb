"""task manager node: sequences the stages of every episode and tells the recorder about them.

reset -> approach [SRP] -> grasp [PIP] -> transfer and place [SRP] -> done (kind full,
nodes/full_flow.py), or reset -> approach from perception [SRP] (kind srp, nodes/srp_flow.py),
for `episodes` scenes with seeds first_seed, first_seed + seed_stride, ... It publishes the
instruction and /craft/stage, announces each episode on /craft/episode (BEGIN only once the
object-centric plan exists; the recorder must confirm before anything moves) and ends it with
the outcome: success (target lifted >= 5 cm and held) and the paper's score (1 placed in the
box, 0.5 dropped during transfer, 0 otherwise). Episodes whose motions fail to plan are ended
as discarded and retried with another grasp (ep_train_000082_r1, ...).

Resume: seeds that already have a complete bag (done_seeds) are skipped; a seed whose earlier
attempt was interrupted is collected again, with the same scene, as a new attempt whose id no
existing bag has (taken_ids): ep_train_000082.a1, .a2, ...

The node only composes: the clients (nodes/sim_client.py, recorder_client.py,
motion_client.py, grasp_client.py, approach_client.py) carry the graph, the flows decide with
craft_ros.task.
"""

from __future__ import annotations

import sys

from craft_ros.skips import SkipLog
from craft_ros.task import Counts, EpisodeIds, TaskManagerConfig, scene_seeds
from craft_ros.types import EpisodeKind, Stage
from msgs_py import contract as c
from nodes.approach_client import ApproachClient
from nodes.common import LoopNode, main_for
from nodes.full_flow import FullFlow
from nodes.goals import Served
from nodes.grasp_client import GraspClient
from nodes.parameters import declare_config
from nodes.poses import LatestPose
from nodes.scene_sources import GroundTruthScene
from nodes.seed_queue import SeedQueueClient
from nodes.srp_flow import SrpFlow
from nodes.task_side import TaskSide


class TaskManagerNode(LoopNode):
    """Runs the episodes of one collection worker."""

    def __init__(self) -> None:
        super().__init__("task_manager")
        self.config = cfg = declare_config(self, TaskManagerConfig)
        # Only full-stage episodes read ground truth (SRP episodes use perception alone).
        truth = GroundTruthScene(self) if cfg.kind is EpisodeKind.FULL else None
        self.side = side = TaskSide.of(self, cfg.recorder_timeout_s, truth)
        ee = LatestPose(self, c.EE_POSE)
        self.counts = Counts()
        skips = SkipLog(cfg.skip_dir)
        self.ids = episodes = EpisodeIds(cfg.episode_prefix, cfg.split, cfg.taken_ids)
        self.flow: FullFlow | SrpFlow
        self.servers: tuple[Served, ...]
        if truth is None:
            approaches = ApproachClient(self)
            self.flow = SrpFlow(side, cfg, approaches, ee, episodes, self.counts, skips)
            self.servers = (side.motion, approaches)
        else:
            grasper = GraspClient(self)
            self.flow = FullFlow(side, cfg, grasper, truth, episodes, self.counts, skips)
            self.servers = (side.motion, grasper)

    def run(self) -> None:
        """Collect every episode, then return (the process exits 0)."""
        cfg = self.config
        self.side.arm.wait_ready(60.0)
        for server in self.servers:  # before the first hold of the sim (see wait_served)
            server.wait_served(60.0)
        self.side.recorder.wait_hearing_sim()
        self.side.recorder.set_stage(Stage.IDLE)
        recorded = 0
        seeds = (SeedQueueClient(self).seeds(self.ids) if cfg.seed_queue  # a Ray worker
                 else scene_seeds(cfg.first_seed, cfg.seed_stride, cfg.episodes,
                                  frozenset(cfg.done_seeds), cfg.max_scenes_factor))
        for seed in seeds:
            if recorded >= cfg.episodes and not cfg.seed_queue:
                break
            if not self.context.ok():
                return
            recorded += int(self.flow.run_scene(seed))
        self.side.arm.resume()
        self.get_logger().info(f"done: {self.counts}")


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(TaskManagerNode, "task_manager", args))


if __name__ == "__main__":
    main()
