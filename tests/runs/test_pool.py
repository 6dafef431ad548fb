"""The local pool's supervision with stand-in graphs (no processes): restarts, limits, shards.

Every fault is also tested with real node processes (tests/craft_cli/test_faults.py); these
pin the pool's own rules in milliseconds.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from craft_ros.errors import ConfigError
from launch_py.description import LaunchDescription
from launch_py.launcher import ExitReason, NodeFailure
from runs.pool import Graph, LocalPool, Shard
from runs.progress import Row
from runs.queue import QueuePlan


@dataclass
class Items:
    """A job of `total` items; what stand-in graphs finished, per shard."""

    out: Path
    total_items: int
    done: dict[int, int] = field(default_factory=dict)
    # per shard, what each successive graph does: finish N items then die, or None (finish)
    scripts: dict[int, list[int | None]] = field(default_factory=dict)
    launches: list[FakeGraph] = field(default_factory=list)

    def title(self) -> str:
        return f"doing {self.total_items} items"

    def total(self) -> int:
        return self.total_items

    def rows(self) -> list[Row]:
        return [{"status": "complete", "success": True}] * sum(self.done.values())

    def shards(self, workers: int) -> list[Shard]:
        return [Shard(w, w, workers, len(range(w, self.total_items, workers)))
                for w in range(min(workers, self.total_items))]

    def remaining(self, shard: Shard) -> int:
        return shard.target - self.done.get(shard.index, 0)

    def graph(self, shard: Shard) -> LaunchDescription:
        return LaunchDescription(f"shard{shard.index}:{shard.target}", ())

    def queue_plan(self) -> QueuePlan:
        raise AssertionError("a local pool has no queue")

    def queued_graph(self, worker: str) -> LaunchDescription:
        raise AssertionError("a local pool has no queue")

    def start(self, description: LaunchDescription, log_dir: Path) -> Graph:
        index, target = (int(v) for v in description.name.removeprefix("shard").split(":"))
        script = self.scripts.get(index, [])
        die_after = script.pop(0) if script else None
        graph = FakeGraph(self, index, target, die_after)
        self.launches.append(graph)
        return graph


@dataclass
class FakeGraph:
    """Finishes one item per poll; dies (a node exits 1) after die_after items if given."""

    job: Items
    index: int
    target: int
    die_after: int | None
    failure: NodeFailure | None = None
    events: list[str] = field(default_factory=list)
    started: bool = False
    stopped: bool = False
    made: int = 0

    def start(self) -> FakeGraph:
        self.started = True
        return self

    def poll(self) -> ExitReason | None:
        if self.die_after is not None and self.made >= self.die_after:
            self.failure = NodeFailure("planner", 1, "boom")
            return ExitReason.NODE_FAILED
        if self.job.done.get(self.index, 0) >= self.target:
            return ExitReason.CLEAN
        self.job.done[self.index] = self.job.done.get(self.index, 0) + 1
        self.made += 1
        return None

    def shutdown(self, grace: float = 5.0) -> dict[str, int]:
        self.stopped = True
        return {}

    def pid(self, node: str) -> int | None:
        return None


def run(job: Items, workers: int, max_restarts: int = 3):
    return LocalPool(workers, max_restarts, graphs=job.start).run(job, io.StringIO())


def test_a_graph_whose_node_dies_is_restarted_and_finishes_its_share(tmp_path):
    job = Items(tmp_path, 4, scripts={0: [1, None]})
    result = run(job, workers=2)
    assert job.done == {0: 2, 1: 2}
    assert result.exits == {0: ExitReason.CLEAN, 1: ExitReason.CLEAN}
    assert [(r.worker, r.node, r.code) for r in result.restarts] == [(0, "planner", 1)]
    assert [g.index for g in job.launches] == [0, 1, 0]
    assert result.stopped == ""
    assert all(g.stopped for g in job.launches)


def test_a_graph_that_keeps_dying_stops_the_run_and_every_graph(tmp_path):
    job = Items(tmp_path, 4, scripts={0: [0, 0, 0, 0]})
    result = run(job, workers=2, max_restarts=2)
    assert "node planner of worker 0 died 3 time(s) in a row" in result.stopped
    assert len(result.restarts) == 3
    assert all(g.stopped for g in job.launches if g.started)


def test_a_graph_that_dies_after_its_share_is_not_restarted(tmp_path):
    job = Items(tmp_path, 2, scripts={0: [1]})
    result = run(job, workers=2)
    assert job.done == {0: 1, 1: 1}
    assert result.exits[0] is ExitReason.NODE_FAILED
    assert len(job.launches) == 2
    assert len(result.restarts) == 1


def test_shards_with_nothing_left_start_no_graph(tmp_path):
    job = Items(tmp_path, 4, done={1: 2})
    result = run(job, workers=2)
    assert [g.index for g in job.launches] == [0]
    assert job.done == {0: 2, 1: 2}
    assert result.totals == {"workers": 2}


def test_bad_pool_sizes_are_refused():
    with pytest.raises(ConfigError, match=r"--workers must be in 1\.\.16, got 0"):
        LocalPool(0)
    with pytest.raises(ConfigError, match="--max-restarts must be >= 0, got -2"):
        LocalPool(1, -2)
