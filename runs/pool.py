"""Worker pools: what runs a job's graphs, here (LocalPool) or on a Ray cluster (ray_pool).

A job says what each worker graph runs and how its results are read; a pool decides where the
graphs run, shows progress, and supervises them with the one restart policy. Resuming is the
job's: an item (an episode, a trial) with a result on disk is done, whichever pool made it.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO

from craft_ros.bags.layout import explain_interruption, list_bags, mark_interrupted
from craft_ros.errors import ConfigError
from launch_py.description import LaunchDescription
from launch_py.launcher import ExitReason, Launcher, NodeFailure
from runs.errors import RunError
from runs.progress import ProgressLine, Row, complete, say
from runs.queue import QueuePlan
from runs.restarts import MAX_RESTARTS, Cause, Restart, RestartPolicy

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@dataclass(frozen=True)
class Shard:
    """What one worker of a local pool runs: `target` items from the seeds first_seed,
    first_seed + stride, ... (skipping those done)."""

    index: int
    first_seed: int
    stride: int
    target: int


class Job(Protocol):
    """What a pool runs: graphs that finish items, and where the items are read back."""

    @property
    def out(self) -> Path:
        """The output directory (bags, results, logs)."""

    def title(self) -> str:
        """What the job does, for the first line (`collecting 10 srp episodes`)."""

    def total(self) -> int:
        """Items the job is to have finished (those finished before included)."""

    def rows(self) -> list[Row]:
        """Every item finished so far (for progress)."""

    def shards(self, workers: int) -> list[Shard]:
        """The work of `workers` local graphs (some may have nothing left)."""

    def remaining(self, shard: Shard) -> int:
        """Items the shard still has to finish (read from disk now)."""

    def graph(self, shard: Shard) -> LaunchDescription:
        """The graph that finishes what the shard has left."""

    def queue_plan(self) -> QueuePlan:
        """The seeds a shared queue hands out (a Ray pool)."""

    def queued_graph(self, worker: str) -> LaunchDescription:
        """The graph of a queue-fed worker named `worker`."""


@dataclass
class PoolRun:
    """How a pool's run ended."""

    exits: dict[int, ExitReason] = field(default_factory=dict)
    restarts: list[Restart] = field(default_factory=list)
    stopped: str = ""  # why the run stopped before the job was done ("" if it did not)
    wall_s: float = 0.0
    totals: dict[str, Any] = field(default_factory=dict)  # the pool's figures for the summary


class WorkerPool(Protocol):
    """Runs a job's worker graphs until the job is done, Ctrl-C or a fatal error."""

    def run(self, job: Job, echo: TextIO) -> PoolRun:
        """Run the job; every graph is shut down before this returns."""


class Graph(Protocol):
    """A running worker graph, as a pool sees it (launch_py's Launcher)."""

    failure: NodeFailure | None  # the node whose exit ended the graph
    events: list[str]  # what happened, newest last

    def start(self) -> Graph:
        """Start every node."""

    def poll(self) -> ExitReason | None:
        """Why the graph ended, or None while it runs."""

    def shutdown(self, grace: float = 5.0) -> dict[str, int]:
        """Stop every node; their exit codes."""

    def pid(self, node: str) -> int | None:
        """A node's process id."""


def launch(description: LaunchDescription, log_dir: Path) -> Graph:
    """A graph of real node processes, not started yet."""
    return Launcher(description, log_dir=log_dir)


GraphFactory = Callable[[LaunchDescription, Path], Graph]


class Supervisor(Protocol):
    """Decides what happens when a worker graph ends."""

    def on_exit(self, w: int, graph: Graph, reason: ExitReason) -> Graph | None:
        """A started replacement for worker w, or None when w is finished (raise to stop)."""


def mark_unfinished(out: Path, graph: Graph, why: str, sole_writer: bool) -> None:
    """Give `why` to the bags a failed graph left unfinished (its recorder's, and any left
    recording by a dead writer); sole_writer: no writer of another host may be running."""
    recorder = graph.pid("recorder")
    for bag in list_bags(out):
        with contextlib.suppress(OSError):  # a full disk: left as it is, still not done
            if recorder is not None:
                explain_interruption(bag, recorder, why)
            mark_interrupted(bag, why, sole_writer)


def run_graphs(launchers: list[Graph], echo: TextIO, total: int = 0,
               rows: Callable[[], list[Row]] | None = None,
               supervisor: Supervisor | None = None,
               stop: threading.Event | None = None) -> dict[int, ExitReason]:
    """Run graphs until each ends (or Ctrl-C / SIGTERM / SIGHUP, or `stop` is set), showing
    progress from rows (finished items; none when total is 0).

    Whatever ends the run (a signal, an exception from the supervisor), every graph is shut
    down before this returns or raises.
    """
    stop = stop or threading.Event()
    main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in STOP_SIGNALS} if main else {}
    count = rows or list
    progress = ProgressLine(echo, total, before=len(complete(count()))) if total else None
    exits: dict[int, ExitReason] = {}
    live = list(launchers)
    try:
        for launcher in live:
            launcher.start()
        while len(exits) < len(live) and not stop.is_set():
            for w, launcher in enumerate(live):
                if w not in exits:
                    reason = launcher.poll()
                    if reason is None:
                        continue
                    launcher.shutdown()
                    replacement = supervisor.on_exit(w, launcher, reason) if supervisor else None
                    if replacement is None:
                        exits[w] = reason
                    else:
                        live[w] = replacement
            if progress is not None:
                with contextlib.suppress(OSError, ValueError):  # the terminal may be gone
                    progress.show(count())
            stop.wait(0.5)
    finally:
        for w, launcher in enumerate(live):
            if w not in exits:
                launcher.shutdown()
                exits[w] = ExitReason.INTERRUPTED
        for s, h in previous.items():
            signal.signal(s, h)
        if progress is not None:
            say(echo, "")
    for w, launcher in enumerate(live):
        if exits[w] in (ExitReason.NODE_FAILED, ExitReason.CONFIG):
            say(echo, "\n".join(launcher.events[-3:]))
    return exits


class _ShardRestarts:
    """The restart policy over a local pool's shards."""

    def __init__(self, job: Job, shards: list[Shard], policy: RestartPolicy,
                 graphs: GraphFactory) -> None:
        self.job = job
        self.shards = shards
        self.policy = policy
        self.graphs = graphs

    def launcher(self, w: int) -> Graph:
        shard = self.shards[w]
        return self.graphs(self.job.graph(shard), self.job.out / "logs" / f"worker{shard.index}")

    def on_exit(self, w: int, launcher: Graph, reason: ExitReason) -> Graph | None:
        failure = launcher.failure
        if reason is not ExitReason.NODE_FAILED or failure is None:
            return None
        shard = self.shards[w]
        cause = Cause.of(failure)
        mark_unfinished(self.job.out, launcher, cause.why, sole_writer=True)
        left = self.job.remaining(shard)
        n = self.policy.failed(shard.index, f"worker {shard.index}", failure, shard.target - left)
        if left <= 0:
            return None
        say(sys.stderr, f"\nnode {cause.node} of worker {shard.index} {cause.what}; its "
                        f"episode is kept as incomplete, restarting the graph "
                        f"({n}/{self.policy.max_in_a_row})")
        return self.launcher(w).start()


@dataclass(frozen=True)
class LocalPool:
    """`workers` graphs on this machine, each on its own ROS domain, each with its share of the
    seeds."""

    workers: int = 1
    max_restarts: int = MAX_RESTARTS
    graphs: GraphFactory = launch  # how a graph is started (real processes)

    def __post_init__(self) -> None:
        if not 1 <= self.workers <= 16:
            raise ConfigError(f"--workers must be in 1..16, got {self.workers}")
        RestartPolicy(self.max_restarts)  # validates

    def run(self, job: Job, echo: TextIO) -> PoolRun:
        shards = [s for s in job.shards(self.workers) if job.remaining(s) > 0]
        supervisor = _ShardRestarts(job, shards, RestartPolicy(self.max_restarts), self.graphs)
        say(echo, f"{job.title()} with {len(shards)} worker(s) into {job.out}")
        run = PoolRun(totals={"workers": self.workers})
        t0 = time.monotonic()
        try:
            run.exits = run_graphs([supervisor.launcher(w) for w in range(len(shards))], echo,
                                   job.total(), job.rows, supervisor)
        except RunError as e:
            run.stopped = str(e)
        run.wall_s = time.monotonic() - t0
        run.restarts = supervisor.policy.restarts
        return run
