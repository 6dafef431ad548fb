"""The one queue of scene seeds a Ray pool's workers draw from (an actor on the head node).

Pure Python: the Ray pool wraps it in an actor; tests drive it directly.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, replace
from enum import Enum
from pathlib import Path

from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import append_index, read_sidecar
from craft_ros.episode import BagStatus, episode_id, next_attempt
from craft_ros.types import Split
from runs.progress import read_index
from runs.results import read_results


@dataclass(frozen=True)
class QueuePlan:
    """What the queue hands out: for a collection, fresh seeds from first_seed on (those in
    skip are done already) until `need` have a complete bag or max_scenes were tried; for an
    evaluation, the trial seeds."""

    out: Path
    split: Split
    need: int
    first_seed: int = 0
    skip: frozenset[int] = frozenset()
    max_scenes: int = 0
    seeds: tuple[int, ...] = ()
    prefix: str = "ep"
    results: Path | None = None  # an evaluation: a trial is done once its row is there


class Answer(Enum):
    """What a lease tells a worker."""

    RUN = "run"  # run this seed's scene
    WAIT = "wait"  # nothing now: others may fail and hand their scenes back, ask again
    DONE = "done"  # no more scenes


@dataclass(frozen=True)
class Lease:
    """The queue's answer to a worker's ask."""

    answer: Answer
    seed: int = 0
    attempt: int = 0
    complete: bool = False  # the scene the worker finished before asking gave an episode


@dataclass(frozen=True)
class QueueState:
    """Progress of the queue, for the head."""

    done: int
    need: int
    skipped: int  # scenes that gave no episode (no feasible grasp, discarded)
    requeued: int  # scenes handed back by lost workers
    per_node: dict[str, int]
    in_flight: dict[int, int]  # worker -> seed
    finished: bool  # nothing is left to hand out


class SeedQueue:
    """The one queue of a run: leases seeds to workers, takes them back from lost ones."""

    def __init__(self, plan: QueuePlan) -> None:
        self.plan = plan
        self.pending: deque[int] = deque(plan.seeds)
        self.fresh = plan.first_seed
        self.scenes = 0
        self.leases: dict[int, tuple[int, int, str]] = {}  # worker -> (seed, attempt, node)
        self.done: dict[int, str] = {}  # seed -> node that finished it
        self.skipped = 0  # scenes that gave no episode (no feasible grasp, discarded)
        self.requeued = 0
        self.stopped = False
        self.indexed = {str(r.get("bag")) for r in read_index(plan.out)}

    # called by workers
    def ask(self, worker: int, node: str) -> Lease:
        """The worker finished its scene (if it had one): its next lease."""
        complete = self._finish(worker)
        return replace(self._lease(worker, node), complete=complete)

    def release(self, worker: int) -> None:
        """The worker's graph (or the worker) died: its scene goes back in the queue unless it
        was finished after all."""
        lease = self.leases.pop(worker, None)
        if lease is None:
            return
        seed, attempt, node = lease
        if self._is_done(seed, attempt):
            self.done[seed] = node
        else:
            self.pending.appendleft(seed)
            self.requeued += 1

    def stop(self) -> None:
        """No more leases: every worker's next ask says done."""
        self.stopped = True

    def is_stopped(self) -> bool:
        """Whether stop() was called."""
        return self.stopped

    def state(self) -> QueueState:
        """Progress: done, per node, in flight, and whether nothing is left to hand out."""
        return QueueState(len(self.done), self.plan.need, self.skipped, self.requeued,
                          dict(Counter(self.done.values())),
                          {w: s for w, (s, _, _) in self.leases.items()},
                          self.stopped or self._exhausted())

    # inside
    def _exhausted(self) -> bool:
        if len(self.done) >= self.plan.need:
            return True
        return not self.pending and not self.leases and self.scenes >= self.plan.max_scenes

    def _finish(self, worker: int) -> bool:
        lease = self.leases.pop(worker, None)
        if lease is None:
            return False
        seed, attempt, node = lease
        if self._is_done(seed, attempt):
            self.done[seed] = node
            return True
        self.skipped += 1
        return False

    def _lease(self, worker: int, node: str) -> Lease:
        plan = self.plan
        if self.stopped or len(self.done) >= plan.need:
            return Lease(Answer.DONE)
        if self.pending:
            seed = self.pending.popleft()
        elif (self.scenes < plan.max_scenes
              and len(self.done) + len(self.leases) < plan.need):
            while self.fresh in plan.skip:
                self.fresh += 1
            seed, self.fresh, self.scenes = self.fresh, self.fresh + 1, self.scenes + 1
        elif not self.leases:
            return Lease(Answer.DONE)  # nothing left to try
        else:
            return Lease(Answer.WAIT)
        taken = [p.name for p in plan.out.iterdir() if p.is_dir()]
        attempt = next_attempt(plan.prefix, plan.split, seed, taken)
        self.leases[worker] = (seed, attempt, node)
        return Lease(Answer.RUN, seed, attempt)

    def _is_done(self, seed: int, attempt: int) -> bool:
        """A complete bag of this attempt (or a trial row): index its closed bags once."""
        plan = self.plan
        if plan.results is not None:
            return any(r.get("seed") == seed for r in read_results(plan.results))
        stem = episode_id(plan.prefix, plan.split, seed, attempt)
        complete = False
        for bag in sorted(p for p in plan.out.iterdir()
                          if p.is_dir() and (p.name == stem or p.name.startswith(stem + "_r"))):
            try:
                s = read_sidecar(bag)
            except BagError:
                continue
            closed = s.status in (BagStatus.COMPLETE, BagStatus.DISCARDED)
            if closed and bag.name not in self.indexed:
                append_index(plan.out, bag, s)  # the head writes the index, once per bag
                self.indexed.add(bag.name)
            complete = complete or s.status is BagStatus.COMPLETE
        return complete
