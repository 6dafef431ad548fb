"""Collection runs: W graphs in parallel (each on its own ROS domain), progress, summary.json."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import functools
import json
import os
import shutil
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TextIO

from craft_ros.atomic import stale_temporaries, write_json_atomic
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import (
    INDEX,
    WRITER_DIED,
    explain_interruption,
    list_bags,
    mark_interrupted,
    read_sidecar,
)
from craft_ros.bags.writer import Compression
from craft_ros.catalog import ObjectSet, objects_in, resolve_objects
from craft_ros.episode import BagStatus
from craft_ros.errors import ConfigError, CraftError
from craft_ros.grasp_cache import CacheStatus, GraspCache, annotation_params
from craft_ros.grasp_planning import Approach, GraspSelection
from craft_ros.skips import SKIPPED_DIR, read_skipped, skip_totals
from craft_ros.types import EpisodeKind, Split
from launch_py.description import LaunchDescription
from launch_py.graphs import collect_full_graph, collect_srp_graph
from launch_py.launcher import ExitReason, Launcher
from nodes.common import EXIT_FATAL, EXIT_STALLED, stalled_node

if TYPE_CHECKING:
    from craft_cli.ray_cluster import RayTarget

MAX_RESTARTS = 3  # graph restarts in a row (no episode finished between them) before stopping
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
    workers: int = 1
    approach: Approach = Approach.RELAXED_LINEAR
    grasps: GraspSelection = GraspSelection.ANY
    grasp_cache: Path = Path("bags/grasp_cache")
    resume: bool = False
    cameras: bool = True
    compression: Compression = Compression.ZSTD  # the recorder's chunk compression
    ray: RayTarget | None = None  # a Ray cluster instead of the local process pool

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes must be >= 1, got {self.episodes}")
        if not 1 <= self.workers <= 16:
            raise ConfigError(f"--workers must be in 1..16, got {self.workers}")
        if self.seed < 0:
            raise ConfigError(f"--seed must be >= 0, got {self.seed}")
        if self.mode not in COLLECT_MODES:
            raise ConfigError(f"--mode {self.mode.value} cannot be collected "
                              f"(one of: {', '.join(m.value for m in COLLECT_MODES)}; "
                              "evaluation trials come from `craft eval`)")
        resolve_objects(self.objects)


def ensure_labels(config: CollectConfig, echo: TextIO) -> None:
    """Annotate every possible target once (cached); PyBullet only samples their surfaces."""
    from craft_cli.commands.annotate import annotate_object

    cache = GraspCache(config.grasp_cache)
    for obj in resolve_objects(config.objects) or objects_in(ObjectSet.SEEN):
        params = annotation_params(obj)
        out = cache.get_or_annotate(obj, params, functools.partial(annotate_object, obj, params))
        if out.status is not CacheStatus.HIT:
            print(f"annotated {obj.name}: {len(out.result.grasps)} labels", file=echo)


def worker_graph(config: CollectConfig, w: int, episodes: int, bags: BagState,
                 queue: bool = False) -> LaunchDescription:
    """The graph of worker w: `episodes` new episodes from seeds seed + w, seed + w + W, ...

    With queue (a Ray worker), the task manager asks /craft/seed_queue for every scene
    instead, and the recorder leaves episodes.jsonl to the head.
    """
    task: dict[str, Any] = {
        "episodes": episodes, "first_seed": config.seed + w, "seed_stride": config.workers,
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


def _episodes(out: Path) -> list[dict[str, Any]]:
    path = out / INDEX
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line being written right now
    return rows


def _complete(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("status") == BagStatus.COMPLETE.value]


def _progress(rows: list[dict[str, Any]], total: int, t0: float, echo: TextIO,
              last: list[str], suffix: str = "", before: int = 0) -> None:
    """One progress line: done of total (both counting what was done `before` this run
    started, e.g. on --resume), successes, and this run's own rate."""
    done = _complete(rows)
    ok = sum(1 for r in done if r.get("success"))
    width = 30
    filled = int(width * min(len(done), total) / total)
    rate = (len(done) - before) / max(1e-9, (time.monotonic() - t0) / 60)
    eta = (total - len(done)) / rate if rate > 0 else float("inf")
    pct = f"{100 * ok / len(done):.0f}%" if done else "-"
    line = (f"[{'#' * filled}{'.' * (width - filled)}] {len(done)}/{total} episodes, "
            f"{ok} succeeded ({pct})")
    if echo.isatty():
        echo.write(f"\r{line}, {rate:.1f}/min, ETA {eta:.1f} min{suffix}   ")
    elif line != (last[0] if last else ""):
        echo.write(f"{line}, {rate:.1f}/min{suffix}\n")  # logs: one line per finished episode
    last[:] = [line]
    echo.flush()


class Supervisor(Protocol):
    """Decides what happens when a worker graph ends."""

    def on_exit(self, w: int, launcher: Launcher, reason: ExitReason) -> Launcher | None:
        """A started replacement for worker w, or None when w is finished (raise to stop)."""


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def run_workers(launchers: list[Launcher], out: Path, total: int, echo: TextIO,
                supervisor: Supervisor | None = None,
                rows: Callable[[], list[dict[str, Any]]] | None = None,
                stop: threading.Event | None = None) -> dict[int, ExitReason]:
    """Run worker graphs until each ends (or Ctrl-C / SIGTERM / SIGHUP, or `stop` is set),
    showing progress from out's index (or from `rows`: finished items with "status" and
    "success"; none when total is 0).

    The local pool runs all its graphs here; a Ray worker runs its one graph here too.
    Whatever ends the run (a signal, an exception from the supervisor), every graph is shut
    down before this returns or raises.
    """
    count = rows or (lambda: _episodes(out))
    stop = stop or threading.Event()
    main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in STOP_SIGNALS} if main else {}
    t0 = time.monotonic()
    before = len(_complete(count())) if total else 0
    exits: dict[int, ExitReason] = {}
    last: list[str] = []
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
            if total > 0:
                with contextlib.suppress(OSError, ValueError):  # the terminal may be gone
                    _progress(count(), total, t0, echo, last, before=before)
            stop.wait(0.5)
    finally:
        for w, launcher in enumerate(live):
            if w not in exits:
                launcher.shutdown()
                exits[w] = ExitReason.INTERRUPTED
        for s, h in previous.items():
            signal.signal(s, h)
        if total > 0:
            say(echo, "")
    for w, launcher in enumerate(live):
        if exits[w] in (ExitReason.NODE_FAILED, ExitReason.CONFIG):
            say(echo, "\n".join(launcher.events[-3:]))
    return exits


def say(echo: TextIO, text: str) -> None:
    """Print, unless the terminal is gone (SIGHUP)."""
    with contextlib.suppress(OSError, ValueError):
        print(text, file=echo, flush=True)


class CollectError(CraftError):
    """The collection had to stop (a full disk, a node that keeps dying)."""


@dataclass
class Restart:
    """One graph restart after a node died."""

    worker: int
    node: str
    code: int
    last_line: str


class Collection:
    """Starts worker graphs and restarts one whose node died, until its episodes are done."""

    def __init__(self, config: CollectConfig, bags: BagState, max_restarts: int) -> None:
        self.config = config
        self.max_restarts = max_restarts
        self.initial = bags
        remaining = config.episodes - len(bags.done_seeds)
        self.n_workers = max(0, min(config.workers, remaining))
        self.targets = [len(range(w, remaining, config.workers)) for w in range(self.n_workers)]
        self.restarts: list[Restart] = []
        self._in_a_row = [0] * self.n_workers
        self._done_before = [0] * self.n_workers

    def seeds_of(self, w: int) -> range:
        """Seeds worker w draws from (it skips those already done)."""
        return range(self.config.seed + w, 2**31, self.config.workers)

    def recorded_by(self, w: int, bags: BagState) -> int:
        """Complete episodes worker w has added since the collection started."""
        new = bags.done_seeds - self.initial.done_seeds
        return sum(1 for s in new if (s - self.config.seed) % self.config.workers == w)

    def launcher(self, w: int, bags: BagState) -> Launcher:
        """A graph for what worker w still has to record."""
        left = self.targets[w] - self.recorded_by(w, bags)
        return Launcher(worker_graph(self.config, w, max(left, 0), bags),
                        log_dir=self.config.out / "logs" / f"worker{w}")

    def worker_name(self, w: int) -> str:
        """How messages name worker w."""
        return f"worker {w}"

    def scan(self, reason: str = WRITER_DIED) -> BagState:
        """What the output directory holds now (bags left recording marked with reason)."""
        return scan_bags(self.config, reason=reason)

    def on_exit(self, w: int, launcher: Launcher, reason: ExitReason) -> Launcher | None:
        failure = launcher.failure
        if reason is not ExitReason.NODE_FAILED or failure is None:
            return None
        if failure.code == EXIT_FATAL:
            raise CollectError(failure.last_line.removeprefix("error: "))
        # A node the sim held for and that stopped answering is restarted like a dead one.
        stalled = stalled_node(failure.last_line) if failure.code == EXIT_STALLED else None
        node = stalled or failure.node
        what = f"stalled ({failure.last_line.split('(', 1)[-1].split(')')[0]})" if stalled \
            else f"died (exit {failure.code})"
        why = f"graph restarted: node {node} {what}"
        recorder = launcher.processes.get("recorder")
        if recorder is not None:
            for bag in list_bags(self.config.out):
                with contextlib.suppress(OSError):
                    explain_interruption(bag, recorder.popen.pid, why)
        bags = self.scan(why)
        done = self.recorded_by(w, bags)
        if done > self._done_before[w]:
            self._in_a_row[w], self._done_before[w] = 0, done
        self._in_a_row[w] += 1
        self.restarts.append(Restart(w, node, failure.code, failure.last_line))
        if self._in_a_row[w] > self.max_restarts:
            last = f": {failure.last_line}" if failure.last_line else ""
            raise CollectError(f"node {node} of {self.worker_name(w)} {what.split(' (')[0]} "
                               f"{self._in_a_row[w]} time(s) in a row without a finished "
                               f"episode (last exit {failure.code}{last})")
        if done >= self.targets[w]:
            return None
        say(sys.stderr, f"\nnode {node} of {self.worker_name(w)} {what}; its "
                        f"episode is kept as incomplete, restarting the graph "
                        f"({self._in_a_row[w]}/{self.max_restarts})")
        return self.launcher(w, bags).start()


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
        "incomplete": sum(1 for r in rows if r["status"] in ("incomplete", "recording")),
        "wall_s": round(wall_s, 1),
        "episodes_per_wall_minute": round(len(done) / (wall_s / 60), 3) if wall_s else None,
        "workers": config.workers,
        "worker_exits": {str(w): e.name for w, e in exits.items()},
        "restarts": len(restarts),
        "restarted_nodes": dict(Counter(r.node for r in restarts)),
        "stopped": stopped,
        "skipped_scenes": skipped["scenes"],
        "skip_causes": skipped["by_cause"],
    }
    args = {"mode": config.mode.value, "episodes": config.episodes, "seed": config.seed,
            "split": config.split.value, "objects": list(config.objects),
            "workers": config.workers, "approach": config.approach.value,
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


def collect(config: CollectConfig, echo: TextIO | None = None,
            max_restarts: int = MAX_RESTARTS) -> dict[str, Any]:
    """Run (or resume) the collection until N complete episodes; summary.json.

    Ctrl-C, SIGTERM and SIGHUP stop it and keep every finished episode; a node that dies is
    restarted with its graph (up to max_restarts times in a row); a full disk stops it with
    CollectError naming the path and what was kept. `resume` picks up from any of these.
    """
    echo = sys.stderr if echo is None else echo  # the stderr of now, not of import time
    out = config.out
    existing = list_bags(out) if out.is_dir() else []
    if existing and not config.resume:
        raise ConfigError(f"{out} already holds {len(existing)} episode bags; "
                          "use --resume to add to them or choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with exclusive(out):
            return _collect(config, echo, max_restarts)
    except OSError as e:
        raise CollectError(_disk_message(e, config)) from None


def _collect(config: CollectConfig, echo: TextIO, max_restarts: int) -> dict[str, Any]:
    out = config.out
    if config.resume:
        remove_stale_temporaries(out)
    earlier = _earlier_restarts(out) if config.resume else []
    bags = scan_bags(config)
    if len(bags.done_seeds) < config.episodes:  # SRP-only approaches come from the labels too
        ensure_labels(config, echo)
    stopped = ""
    exits: dict[int, ExitReason] = {}
    extra: dict[str, Any] = {}
    if config.ray is None:
        collection = Collection(config, bags, max_restarts)
        restarts = collection.restarts
        launchers = [collection.launcher(w, bags) for w in range(collection.n_workers)]
        say(echo, f"collecting {config.episodes} {config.mode.value} episodes "
                  f"({len(bags.done_seeds)} done already) with {len(launchers)} worker(s) "
                  f"into {out}")
        t0 = time.monotonic()
        try:
            exits = run_workers(launchers, out, config.episodes, echo, collection)
        except CollectError as e:
            stopped = str(e)
    else:
        from craft_cli.ray_cluster import collect_on_ray

        run = collect_on_ray(config, bags, max_restarts, echo)
        exits, t0, restarts, stopped, extra = (run.exits, run.t0, run.restarts, run.stopped,
                                               run.totals)
    scan_bags(config)  # bags of nodes that died are marked before they are summarised
    summary = summarize(out, config, time.monotonic() - t0, exits, earlier + restarts, stopped)
    summary["totals"] |= extra
    try:
        write_json_atomic(out / "summary.json", summary)
    except OSError as e:
        if not stopped:
            raise
        stopped += f" (summary.json not written: {e.strerror})"
    if stopped:
        raise CollectError(f"{stopped}; {_kept(config, stopped)}")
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
