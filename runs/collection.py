"""Collection: the job of recording N episodes (one bag each), resumable, and its summary."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import functools
import json
import os
import shutil
import sys
from collections import Counter
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, TextIO

from craft_ros.atomic import stale_temporaries, write_json_atomic
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import WRITER_DIED, list_bags, mark_interrupted, read_sidecar
from craft_ros.bags.writer import Compression
from craft_ros.catalog import ObjectSet, objects_in, resolve_objects
from craft_ros.episode import BagStatus
from craft_ros.errors import ConfigError
from craft_ros.grasp_cache import SHIPPED_LABELS, CacheStatus, GraspCache, annotation_params
from craft_ros.grasp_planning import Approach, GraspSelection
from craft_ros.skips import SKIPPED_DIR, read_skipped, skip_totals
from craft_ros.task import TaskManagerConfig, scene_budget
from craft_ros.types import EpisodeKind, Split
from launch_py.description import LaunchDescription, OnExit
from launch_py.graphs import collect_full_graph, collect_srp_graph, with_viewer
from launch_py.launcher import ExitReason
from runs.errors import RunError
from runs.pool import PoolRun, Shard, WorkerPool
from runs.progress import Row, read_index, say
from runs.queue import QueuePlan
from runs.restarts import Restart
from sim_bridge.annotation import annotate_object

LOCK = ".craft-collect.lock"
LOW_SPACE_BYTES = 64 * 2**20

COLLECT_MODES = (EpisodeKind.FULL, EpisodeKind.SRP)


@dataclass(frozen=True)
class CollectConfig:
    """What `craft collect` was asked for."""

    mode: EpisodeKind
    episodes: int
    out: Path
    seed: int = 0
    split: Split = Split.TRAIN
    objects: tuple[str, ...] = ()
    approach: Approach = Approach.RELAXED_LINEAR
    grasps: GraspSelection = GraspSelection.ANY
    grasp_cache: Path = Path("bags/grasp_cache")
    resume: bool = False
    cameras: bool = True
    compression: Compression = Compression.ZSTD  # the recorder's chunk compression
    view_port: int | None = None  # live view: worker k's graph on port view_port + k

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed}")
        if self.mode not in COLLECT_MODES:
            raise ConfigError(f"--mode {self.mode.value} cannot be collected "
                              f"(one of: {', '.join(m.value for m in COLLECT_MODES)}; "
                              "evaluation trials come from `craft eval`)")
        resolve_objects(self.objects)


def ensure_labels(config: CollectConfig, echo: TextIO) -> None:
    """Give every possible target labels once (cached; the shipped ones copied, the others
    annotated: PyBullet only samples their surfaces)."""
    cache = GraspCache(config.grasp_cache, shipped=SHIPPED_LABELS)
    for obj in resolve_objects(config.objects) or objects_in(ObjectSet.SEEN):
        params = annotation_params(obj)
        out = cache.get_or_annotate(obj, params, functools.partial(annotate_object, obj, params))
        if out.status is CacheStatus.MISS or out.status is CacheStatus.CORRUPT:
            print(f"annotated {obj.name}: {len(out.result.grasps)} labels", file=echo)


def worker_graph(config: CollectConfig, shard: Shard | None, episodes: int,
                 bags: BagState) -> LaunchDescription:
    """The graph recording `episodes` new episodes from the shard's seeds (it skips those
    done); without a shard (a queue-fed worker), the task manager asks /craft/seed_queue for
    every scene instead, and the recorder leaves episodes.jsonl to the queue.
    """
    queue = shard is None
    task: dict[str, Any] = {
        # (the planner and the sampler seed their own streams from first_seed too: a queue-fed
        # worker seeds them as the local pool's first worker does)
        "episodes": episodes, "first_seed": shard.first_seed if shard else config.seed,
        "seed_stride": shard.stride if shard else 1,
        "split": config.split.value, "kind": config.mode.value,
        "approach": config.approach.value, "grasp_selection": config.grasps.value,
        "grasp_cache": str(config.grasp_cache.resolve()),
        "done_seeds": sorted(bags.done_seeds), "taken_ids": sorted(bags.taken),
        "seed_queue": queue, "skip_dir": str((config.out / SKIPPED_DIR).resolve()),
    }
    make = collect_full_graph if config.mode is EpisodeKind.FULL else collect_srp_graph
    desc = make(str(config.out.resolve()), **task)
    sim: dict[str, Any] = {"cameras_enabled": config.cameras}
    if config.objects:
        pool = {o.name for o in objects_in(ObjectSet.SEEN)} | set(config.objects)
        sim |= {"targets": list(config.objects), "objects": sorted(pool)}
    desc = desc.with_overrides("sim", **sim).with_overrides(
        "recorder", compression=config.compression.value, index=not queue)
    if config.mode is EpisodeKind.SRP:  # SRP approaches drawn as the full-stage g_app is
        desc = desc.with_overrides("approach_sampler", grasp_selection=config.grasps.value)
    if config.view_port is not None and shard is not None:
        desc = with_viewer(desc, config.view_port + shard.index, episodes,
                           on_exit=OnExit.IGNORE)
    return desc


@dataclass(frozen=True)
class BagState:
    """What an output directory holds: seeds with a complete bag, and every bag name."""

    done_seeds: frozenset[int]
    taken: frozenset[str]


def scan_bags(config: CollectConfig, sole_writer: bool = True,
              reason: str = WRITER_DIED) -> BagState:
    """The complete episodes of this collection (its split and kind) and all names in use.

    Bags whose writer died are marked INCOMPLETE (with reason) on the way: never deleted,
    never counted.
    sole_writer: the caller holds the collection's lock and no writer of another host is left
    running (false inside a Ray worker: other nodes may be writing).
    """
    out = config.out
    done: set[int] = set()
    for bag in list_bags(out):
        with contextlib.suppress(OSError):  # a full disk: left RECORDING, still not done
            mark_interrupted(bag, reason, sole_writer)
        try:
            s = read_sidecar(bag)
        except BagError:
            continue
        if s.status is BagStatus.COMPLETE and s.split is config.split and s.kind is config.mode:
            done.add(s.seed)
    taken = frozenset(p.name for p in out.iterdir() if p.is_dir()) if out.is_dir() else frozenset()
    return BagState(frozenset(done), taken)


def remove_stale_temporaries(out: Path) -> list[Path]:
    """Delete temporaries of interrupted atomic writes in out and in its bags."""
    removed = []
    for d in [out, *(p for p in out.iterdir() if p.is_dir())]:
        for tmp in [*stale_temporaries(d), *d.glob("*.json.tmp")]:
            with contextlib.suppress(OSError):
                tmp.unlink()
                removed.append(tmp)
    return removed


@dataclass(frozen=True)
class CollectJob:
    """Recording the episodes a collection still lacks: a shard's graph records its share of
    the seeds; a queue-fed one records whatever seeds the queue hands it."""

    config: CollectConfig
    initial: BagState  # what the output directory held when the run started

    @property
    def out(self) -> Path:
        return self.config.out

    def title(self) -> str:
        return (f"collecting {self.config.episodes} {self.config.mode.value} episodes "
                f"({len(self.initial.done_seeds)} done already)")

    def total(self) -> int:
        return self.config.episodes

    def rows(self) -> list[Row]:
        return read_index(self.out)

    def shards(self, workers: int) -> list[Shard]:
        left = self.config.episodes - len(self.initial.done_seeds)
        return [Shard(w, self.config.seed + w, workers, len(range(w, left, workers)))
                for w in range(max(0, min(workers, left)))]

    def recorded_by(self, shard: Shard, bags: BagState) -> int:
        """Complete episodes the shard has added since the run started."""
        new = bags.done_seeds - self.initial.done_seeds
        return sum(1 for s in new if s >= shard.first_seed
                   and (s - shard.first_seed) % shard.stride == 0)

    def remaining(self, shard: Shard) -> int:
        return max(0, shard.target - self.recorded_by(shard, scan_bags(self.config)))

    def graph(self, shard: Shard) -> LaunchDescription:
        bags = scan_bags(self.config)
        return worker_graph(self.config, shard,
                            max(0, shard.target - self.recorded_by(shard, bags)), bags)

    def queue_plan(self) -> QueuePlan:
        """The local pool's scenes and budget (the queue counts fresh scenes only, so the
        done ones come off the budget)."""
        done = len(self.initial.done_seeds)
        budget = scene_budget(self.config.episodes, done,
                              TaskManagerConfig.max_scenes_factor) - done
        return QueuePlan(self.out, self.config.split, self.config.episodes - done,
                         self.config.seed, self.initial.done_seeds, max_scenes=budget)

    def queued_graph(self, worker: str) -> LaunchDescription:
        return worker_graph(self.config, None, 0, BagState(frozenset(), frozenset()))

def summarize(out: Path, config: CollectConfig, wall_s: float,
              exits: dict[int, ExitReason], restarts: list[Restart] | None = None,
              stopped: str = "") -> dict[str, Any]:
    """summary.json: one row per episode bag, and totals."""
    rows: list[dict[str, Any]] = []
    for bag in list_bags(out):
        try:
            s = read_sidecar(bag)
        except BagError:
            continue
        rows.append({"bag": bag.name, "object": s.target, "status": s.status.value,
                     "success": s.success, "score": s.score, "seed": s.seed,
                     "split": s.split.value, "instruction": s.instruction,
                     "sim_s": round((s.end_ns - s.start_ns) / 1e9, 3),
                     "timings": {k: s.info[k] for k in ("planning_s", "wall_s") if k in s.info},
                     **{k: str(s.info[k]) for k in ("discarded", "interrupted")
                        if k in s.info}})
    done = [r for r in rows if r["status"] == BagStatus.COMPLETE.value]
    scores = [r["score"] for r in done if r["score"] is not None]
    skipped = skip_totals([s for s in read_skipped(out / SKIPPED_DIR) if s.kind is config.mode],
                          {r["seed"] for r in done if r["split"] == config.split.value})
    restarts = restarts or []
    totals = {
        "requested": config.episodes,
        "episodes": len(done),
        "succeeded": sum(1 for r in done if r["success"]),
        "success_rate": (sum(1 for r in done if r["success"]) / len(done)) if done else None,
        "mean_score": sum(scores) / len(scores) if scores else None,
        "discarded": sum(1 for r in rows if r["status"] == BagStatus.DISCARDED.value),
        "incomplete": sum(1 for r in rows if r["status"] in (BagStatus.INCOMPLETE.value,
                                                          BagStatus.RECORDING.value)),
        "wall_s": round(wall_s, 1),
        "episodes_per_wall_minute": round(len(done) / (wall_s / 60), 3) if wall_s else None,
        "worker_exits": {str(w): e.name for w, e in exits.items()},
        "restarts": len(restarts),
        "restarted_nodes": dict(Counter(r.node for r in restarts)),
        "stopped": stopped,
        "skipped_scenes": skipped["scenes"],
        "skip_causes": skipped["by_cause"],
    }
    args = {"mode": config.mode.value, "episodes": config.episodes, "seed": config.seed,
            "split": config.split.value, "objects": list(config.objects),
            "approach": config.approach.value,
            "grasps": config.grasps.value}
    return {"arguments": args, "totals": totals, "episodes": rows,
            "restarts": [asdict(r) for r in restarts], "skipped": skipped}


@contextlib.contextmanager
def exclusive(out: Path) -> Iterator[None]:
    """Hold the output directory's lock: one collection at a time writes into it."""
    with open(out / LOCK, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(f"another craft collect is writing into {out}") from None
        yield


def collect(config: CollectConfig, pool: WorkerPool, echo: TextIO | None = None
            ) -> dict[str, Any]:
    """Run (or resume) the collection on pool until N complete episodes; summary.json.

    Ctrl-C, SIGTERM and SIGHUP stop it and keep every finished episode; a node that dies is
    restarted with its graph (the pool's restart policy); a full disk stops it with RunError
    naming the path and what was kept. `resume` picks up from any of these, on any pool.
    """
    echo = sys.stderr if echo is None else echo  # the stderr of now, not of import time
    config = replace(config, out=config.out.resolve(), grasp_cache=config.grasp_cache.resolve())
    out = config.out
    existing = list_bags(out) if out.is_dir() else []
    if existing and not config.resume:
        raise ConfigError(f"{out} already holds {len(existing)} episode bags; "
                          "use --resume to add to them or choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with exclusive(out):
            return _collect(config, pool, echo)
    except OSError as e:
        raise RunError(_disk_message(e, config)) from None


def _collect(config: CollectConfig, pool: WorkerPool, echo: TextIO) -> dict[str, Any]:
    out = config.out
    if config.resume:
        remove_stale_temporaries(out)
    earlier = _earlier_restarts(out) if config.resume else []
    bags = scan_bags(config)
    run = PoolRun()
    job = CollectJob(config, bags)
    if len(bags.done_seeds) < config.episodes:  # SRP-only approaches come from the labels too
        ensure_labels(config, echo)
        run = pool.run(job, echo)
    else:
        say(echo, f"{job.title()}: nothing left to collect in {out}")
    scan_bags(config)  # bags of nodes that died are marked before they are summarised
    summary = summarize(out, config, run.wall_s, run.exits, earlier + run.restarts, run.stopped)
    summary["totals"] |= run.totals
    stopped = run.stopped
    try:
        write_json_atomic(out / "summary.json", summary)
    except OSError as e:
        if not stopped:
            raise
        stopped += f" (summary.json not written: {e.strerror})"
    if stopped:
        raise RunError(f"{stopped}; {_kept(config, stopped)}")
    return summary


def _earlier_restarts(out: Path) -> list[Restart]:
    """Restarts of the runs this one resumes (from their summary.json)."""
    try:
        rows = json.loads((out / "summary.json").read_text()).get("restarts", [])
        return [Restart(int(r["worker"]), str(r["node"]), int(r["code"]), str(r["last_line"]))
                for r in rows]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return []


def _kept(config: CollectConfig, reason: str) -> str:
    """What is there: `N episodes complete in D; free space and rerun with --resume`."""
    with contextlib.suppress(OSError):
        n = len(scan_bags(config).done_seeds)
        full = (os.strerror(errno.ENOSPC) in reason or os.strerror(errno.EDQUOT) in reason
                or shutil.disk_usage(config.out).free < LOW_SPACE_BYTES)
        hint = "free space and rerun" if full else "rerun"
        return f"{n} episodes complete in {config.out}; {hint} with --resume"
    return f"episodes complete in {config.out} are kept; rerun with --resume"


def _disk_message(e: OSError, config: CollectConfig) -> str:
    reason = f"{e.filename or config.out}: {e.strerror or e}"
    return f"{reason}; {_kept(config, reason)}"
