"""Evaluation: the job of closed-loop trials of a trained policy, one bag each, and its report."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TextIO

from craft_ros.atomic import write_json_atomic
from craft_ros.bags.layout import list_bags
from craft_ros.catalog import ObjectSet, objects_in, resolve_objects
from craft_ros.episode import BagStatus
from craft_ros.errors import ConfigError
from craft_ros.evaluation import summarize_trials
from craft_ros.task import EvaluatorConfig, Init
from craft_ros.types import PolicyKind, Split
from launch_py.description import LaunchDescription
from launch_py.graphs import eval_graph
from runs.pool import Shard, WorkerPool
from runs.progress import Row
from runs.queue import QueuePlan
from runs.results import RESULTS_DIR, done_seeds, end_torn_line, read_results

REQUEST_FILE = "eval_request.json"
PARTIAL_REPORT = "eval_report.partial.json"
# Seed streams of evaluation scenes never overlap collection seeds of the same split.
EVAL_SEED_OFFSET = 100_000


@dataclass(frozen=True)
class EvalConfig:
    """What `craft eval` was asked for."""

    run: Path
    split: Split
    init: Init
    trials: int
    out: Path
    seed: int = 0
    objects: tuple[str, ...] = ()
    max_trial_s: float = 20.0
    checkpoint_name: str = "best.pt"
    bags: bool = True  # one bag per trial (a recorder in every worker graph)
    resume: bool = False  # continue an interrupted evaluation in out (the same request)

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ConfigError(f"--trials must be >= 1, got {self.trials}")
        if self.max_trial_s <= 0:
            raise ConfigError(f"--max-trial-s must be > 0, got {self.max_trial_s}")
        if not self.checkpoint.is_file():
            raise ConfigError(f"{self.checkpoint}: no checkpoint (train first: craft train)")
        resolve_objects(self.objects)

    @property
    def checkpoint(self) -> Path:
        """The checkpoint evaluated (a run directory's best.pt, or a .pt file)."""
        return self.run if self.run.suffix == ".pt" else self.run / self.checkpoint_name

    def trial_seeds(self) -> range:
        """The scene seed of every trial."""
        first = EVAL_SEED_OFFSET + self.seed
        return range(first, first + self.trials)


@dataclass(frozen=True)
class EvalJob:
    """The trials of an evaluation without a result yet: a shard's graph runs its share of the
    trial seeds, a queue-fed one whatever seeds the queue hands it."""

    config: EvalConfig
    kind: PolicyKind
    rate: float
    prefix: str = ""  # bag names of a resumed evaluation's new round

    @property
    def out(self) -> Path:
        return self.config.out

    @property
    def results(self) -> Path:
        return self.out / RESULTS_DIR

    def title(self) -> str:
        c = self.config
        before = len(done_seeds(self.results))
        return (f"evaluating {c.checkpoint} ({self.kind.value} policy, {self.rate:g} Hz) on "
                f"{c.trials} {c.split.value} trials (init {c.init.value})"
                f"{'' if c.bags else ', no bags'}"
                f"{f', {before} done already' if before else ''}")

    def total(self) -> int:
        return self.config.trials

    def rows(self) -> list[Row]:
        return [{**r, "status": BagStatus.COMPLETE.value} for r in read_results(self.results)]

    def shards(self, workers: int) -> list[Shard]:
        n = min(workers, self.config.trials)
        first = self.config.trial_seeds().start
        return [Shard(w, first + w, n, len(range(w, self.config.trials, n))) for w in range(n)]

    def _seeds(self, shard: Shard) -> range:
        return range(shard.first_seed, shard.first_seed + shard.stride * shard.target,
                     shard.stride)

    def remaining(self, shard: Shard) -> int:
        done = done_seeds(self.results)
        return sum(1 for s in self._seeds(shard) if s not in done)

    def graph(self, shard: Shard) -> LaunchDescription:
        results = self.results / f"worker{shard.index}.jsonl"
        end_torn_line(results)
        done = done_seeds(self.results)
        return self._graph(results, shard.target, shard.first_seed, shard.stride,
                           tuple(s for s in self._seeds(shard) if s in done))

    def queue_plan(self) -> QueuePlan:
        done = done_seeds(self.results)
        seeds = tuple(s for s in self.config.trial_seeds() if s not in done)
        return QueuePlan(self.out, self.config.split, len(seeds), seeds=seeds,
                         prefix=self.prefix or EvaluatorConfig.episode_prefix,
                         results=self.results)

    def queued_graph(self, worker: str) -> LaunchDescription:
        results = self.results / f"worker-{worker}.jsonl"
        end_torn_line(results)
        return self._graph(results, queue=True)

    def _graph(self, results: Path, trials: int = 0, first_seed: int = 0, stride: int = 1,
               done: tuple[int, ...] = (), queue: bool = False) -> LaunchDescription:
        """A worker's graph: `trials` trials from seeds first_seed, + stride, ... (less done)
        into the results file; with queue, every trial seed from /craft/seed_queue."""
        c = self.config
        evaluator: dict[str, Any] = {
            "trials": trials, "first_seed": first_seed, "seed_stride": stride,
            "done_seeds": list(done), "split": c.split.value, "init": c.init.value,
            "max_trial_s": c.max_trial_s, "policy": str(c.checkpoint), "record": c.bags,
            "results": str(results.resolve()), "seed_queue": queue,
            "taken_ids": sorted(p.name for p in c.out.iterdir() if p.is_dir())}
        if self.prefix:
            evaluator["episode_prefix"] = self.prefix
        desc = eval_graph(str(c.out.resolve()), str(c.checkpoint.resolve()),
                          policy_kind=self.kind, rate_hz=self.rate, **evaluator)
        if c.objects:
            pool = {o.name for o in objects_in(ObjectSet.SEEN)} | set(c.objects)
            desc = desc.with_overrides("sim", targets=list(c.objects), objects=sorted(pool))
        if queue and c.bags:
            desc = desc.with_overrides("recorder", index=False)
        return desc


def evaluate(config: EvalConfig, pool: WorkerPool, echo: TextIO | None = None
             ) -> dict[str, Any]:
    """Run the trials on pool and write out/eval_report.json (a partial report when it was
    stopped); the report. A resumed evaluation runs only the seeds without a result."""
    echo = sys.stderr if echo is None else echo  # the stderr of now, not of import time
    from policies.runtime import checkpoint_kind, load_state_policy

    config = replace(config, out=config.out.resolve(), run=config.run.resolve())
    out = config.out
    request = {"checkpoint": str(config.checkpoint), "split": config.split.value,
               "init": config.init.value, "trials": config.trials, "seed": config.seed,
               "objects": sorted(config.objects), "max_trial_s": config.max_trial_s}
    rounds = _check_resume(config, request)
    kind = checkpoint_kind(config.checkpoint)
    rate = 30.0
    if kind is PolicyKind.STATE:
        rate = 30.0 / load_state_policy(config.checkpoint).stride
    (out / RESULTS_DIR).mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / REQUEST_FILE, {**request, "rounds": rounds + 1})
    # bags of an interrupted round keep their names; new ones get new names
    job = EvalJob(config, kind, rate, prefix=f"eval_r{rounds}" if rounds else "")
    before = len(read_results(job.results))
    run = pool.run(job, echo)
    rows = read_results(job.results)
    report: dict[str, Any] = {
        "checkpoint": str(config.checkpoint), "policy_kind": kind.value,
        "split": config.split.value, "init": config.init.value,
        "trials_requested": config.trials, "bags": config.bags,
        "wall_s": round(run.wall_s, 1),
        "trials_per_min": (round((len(rows) - before) / run.wall_s * 60, 2)
                           if run.wall_s > 0 else None),
        "worker_exits": {str(w): e.name for w, e in run.exits.items()}, **run.totals,
        "stopped": run.stopped, **summarize_trials(rows), "trials": rows,
        "complete": len(rows) >= config.trials,
    }
    # Only a finished evaluation has a report; an interrupted one leaves its partial table
    # beside its results, and --resume finishes it.
    write_json_atomic(out / ("eval_report.json" if report["complete"] else PARTIAL_REPORT),
                      report)
    return report


def _check_resume(config: EvalConfig, request: dict[str, Any]) -> int:
    """How many rounds ran in config.out before (0 for a new evaluation); ConfigError if out
    holds an evaluation and resume was not asked, or a different one."""
    out = config.out
    started = (out.is_dir() and bool(list_bags(out))) or (out / RESULTS_DIR).exists()
    if not started:
        return 0
    if not config.resume:
        raise ConfigError(f"{out} already holds an evaluation; choose another --out, or "
                          f"--resume to continue it")
    try:
        previous = json.loads((out / REQUEST_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        raise ConfigError(f"{out}: no readable {REQUEST_FILE}; cannot resume it") from None
    changed = [k for k, v in request.items() if previous.get(k) != v]
    if changed:
        raise ConfigError(f"{out} holds a different evaluation ({', '.join(changed)} differ); "
                          f"resume with the same arguments")
    return int(previous.get("rounds", 1))
