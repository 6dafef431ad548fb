"""Collection runs: W graphs in parallel (each on its own ROS domain), progress, summary.json."""

from __future__ import annotations

import functools
import json
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from craft_ros.bags.layout import INDEX, SIDECAR, list_bags, read_sidecar
from craft_ros.catalog import ObjectSet, objects_in, resolve_objects
from craft_ros.episode import BagStatus
from craft_ros.errors import ConfigError
from craft_ros.grasp_planning import Approach
from craft_ros.grasps import AnnotationParams, CacheStatus, GraspCache
from craft_ros.types import EpisodeKind, Split
from launch_py.description import LaunchDescription
from launch_py.graphs import collect_full_graph, collect_srp_graph
from launch_py.launcher import ExitReason, Launcher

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
    grasp_cache: Path = Path("bags/grasp_cache")
    resume: bool = False
    cameras: bool = True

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

    cache, params = GraspCache(config.grasp_cache), AnnotationParams()
    for obj in resolve_objects(config.objects) or objects_in(ObjectSet.SEEN):
        out = cache.get_or_annotate(obj, params, functools.partial(annotate_object, obj, params))
        if out.status is not CacheStatus.HIT:
            print(f"annotated {obj.name}: {len(out.result.grasps)} labels", file=echo)


def worker_graph(config: CollectConfig, w: int, done_ids: tuple[str, ...]) -> LaunchDescription:
    """The graph of worker w: seeds seed + w, seed + w + W, ..."""
    n = len(range(w, config.episodes, config.workers))
    task: dict[str, Any] = {
        "episodes": n, "first_seed": config.seed + w, "seed_stride": config.workers,
        "split": config.split.value, "kind": config.mode.value,
        "approach": config.approach.value, "grasp_cache": str(config.grasp_cache.resolve()),
        "done_ids": list(done_ids),
    }
    make = collect_full_graph if config.mode is EpisodeKind.FULL else collect_srp_graph
    desc = make(str(config.out.resolve()), **task)
    sim: dict[str, Any] = {"cameras_enabled": config.cameras}
    if config.objects:
        pool = {o.name for o in objects_in(ObjectSet.SEEN)} | set(config.objects)
        sim |= {"targets": list(config.objects), "objects": sorted(pool)}
    return desc.with_overrides("sim", **sim)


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


def _progress(rows: list[dict[str, Any]], total: int, t0: float, echo: TextIO,
              last: list[str]) -> None:
    done = [r for r in rows if r.get("status") == BagStatus.COMPLETE.value]
    ok = sum(1 for r in done if r.get("success"))
    width = 30
    filled = int(width * min(len(done), total) / total)
    rate = len(done) / max(1e-9, (time.monotonic() - t0) / 60)
    eta = (total - len(done)) / rate if rate > 0 else float("inf")
    pct = f"{100 * ok / len(done):.0f}%" if done else "-"
    line = (f"[{'#' * filled}{'.' * (width - filled)}] {len(done)}/{total} episodes, "
            f"{ok} succeeded ({pct})")
    if echo.isatty():
        echo.write(f"\r{line}, {rate:.1f}/min, ETA {eta:.1f} min   ")
    elif line != (last[0] if last else ""):
        echo.write(f"{line}, {rate:.1f}/min\n")  # logs get one line per finished episode
    last[:] = [line]
    echo.flush()


def summarize(out: Path, config: CollectConfig, wall_s: float,
              exits: dict[int, ExitReason]) -> dict[str, Any]:
    """summary.json: one row per episode bag, and totals."""
    rows = []
    for bag in list_bags(out):
        s = read_sidecar(bag)
        rows.append({"bag": bag.name, "object": s.target, "status": s.status.value,
                     "success": s.success, "score": s.score, "seed": s.seed,
                     "split": s.split.value, "instruction": s.instruction,
                     "sim_s": round((s.end_ns - s.start_ns) / 1e9, 3),
                     "timings": {k: s.info[k] for k in ("planning_s", "wall_s") if k in s.info},
                     **({"discarded": s.info["discarded"]} if "discarded" in s.info else {})})
    done = [r for r in rows if r["status"] == BagStatus.COMPLETE.value]
    scores = [r["score"] for r in done if r["score"] is not None]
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
    }
    args = {"mode": config.mode.value, "episodes": config.episodes, "seed": config.seed,
            "split": config.split.value, "objects": list(config.objects),
            "workers": config.workers, "approach": config.approach.value}
    return {"arguments": args, "totals": totals, "episodes": rows}


def run_workers(launchers: list[Launcher], out: Path, total: int,
                echo: TextIO) -> dict[int, ExitReason]:
    """Run worker graphs until each ends (or Ctrl-C), showing progress from out's index."""
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.monotonic()
    exits: dict[int, ExitReason] = {}
    last: list[str] = []
    try:
        for launcher in launchers:
            launcher.start()
        while len(exits) < len(launchers) and not stop.is_set():
            for w, launcher in enumerate(launchers):
                if w not in exits:
                    reason = launcher.poll()
                    if reason is not None:
                        exits[w] = reason
                        launcher.shutdown()
            _progress(_episodes(out), total, t0, echo, last)
            time.sleep(0.5)
    finally:
        for w, launcher in enumerate(launchers):
            if w not in exits:
                launcher.shutdown()
                exits[w] = ExitReason.INTERRUPTED
        for s, h in previous.items():
            signal.signal(s, h)
        echo.write("\n")
    for w, launcher in enumerate(launchers):
        if exits[w] in (ExitReason.NODE_FAILED, ExitReason.CONFIG):
            print("\n".join(launcher.events[-3:]), file=echo)
    return exits


def collect(config: CollectConfig, echo: TextIO = sys.stderr) -> dict[str, Any]:
    """Run the collection; Ctrl-C stops it and keeps every finished episode."""
    out = config.out
    existing = list_bags(out) if out.is_dir() else []
    if existing and not config.resume:
        raise ConfigError(f"{out} already holds {len(existing)} episode bags; "
                          "use --resume to add to them or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    done_ids = tuple(b.name for b in existing
                     if (b / SIDECAR).exists() and read_sidecar(b).status is BagStatus.COMPLETE)
    if config.mode is EpisodeKind.FULL:
        ensure_labels(config, echo)
    launchers = [Launcher(worker_graph(config, w, done_ids), log_dir=out / "logs" / f"worker{w}")
                 for w in range(min(config.workers, config.episodes))]
    print(f"collecting {config.episodes} {config.mode.value} episodes with "
          f"{len(launchers)} worker(s) into {out}", file=echo)
    t0 = time.monotonic()
    exits = run_workers(launchers, out, config.episodes, echo)
    summary = summarize(out, config, time.monotonic() - t0, exits)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
