"""The seed queue of a Ray pool without a cluster: it hands out the scenes the local pool would
try, within the same budget, on a first run and on a resume."""

from __future__ import annotations

from pathlib import Path

import pytest

from craft_ros.task import TaskManagerConfig, scene_seeds
from craft_ros.types import EpisodeKind
from runs.collection import BagState, CollectConfig, CollectJob
from runs.queue import Answer, SeedQueue


def leased_until_given_up(queue: SeedQueue) -> list[int]:
    """Seeds one worker gets when no scene gives an episode (no bag is ever written)."""
    seeds = []
    while (lease := queue.ask(0, "head")).answer is Answer.RUN:
        seeds.append(lease.seed)
    assert lease.answer is Answer.DONE, lease
    return seeds


@pytest.mark.parametrize("done", [frozenset(), frozenset({2, 4, 6})], ids=["first", "resume"])
def test_the_queue_tries_the_local_pools_scenes(tmp_path: Path, done: frozenset[int]) -> None:
    out = tmp_path / "shared"
    out.mkdir()
    config = CollectConfig(EpisodeKind.SRP, episodes=4, out=out, seed=2)
    plan = CollectJob(config, BagState(done, frozenset())).queue_plan()
    assert plan.need == 4 - len(done)
    local = list(scene_seeds(2, 1, 4, done, TaskManagerConfig.max_scenes_factor))
    assert leased_until_given_up(SeedQueue(plan)) == local
    # A resume reaches fresh scenes past those it retries (need * 4 stopped it at 3, 5, 7, 8).
    assert len(local) == (4 + len(done)) * 4 - len(done)
