"""`craft bench collect`: episodes per wall-minute and where the wall time goes."""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from craft_ros.bags.layout import list_bags, read_sidecar
from craft_ros.bags.reader import decoded
from craft_ros.episode import BagStatus
from craft_ros.types import EpisodeKind
from msgs_py import contract as c
from runs.collection import CollectConfig, collect
from runs.pool import LocalPool, WorkerPool
from runs.ray_pool import RayPool, RayTarget, require_ray

PARTS = ("physics", "render", "publish", "pacer_wait", "paused")


def _sim_timing(bag: Path) -> dict[str, float]:
    """Wall seconds the sim spent per activity during the bag (first to last /diagnostics)."""
    first: dict[str, float] | None = None
    last: dict[str, float] = {}
    for _, _, msg in decoded(bag, (c.DIAGNOSTICS.name,)):
        values = {kv.key[:-2]: float(kv.value) for kv in msg.status[0].values
                  if kv.key.endswith("_s")}
        first = values if first is None else first
        last = values
    if first is None:
        return {}
    return {k: last.get(k, 0.0) - first.get(k, 0.0) for k in PARTS}


def bench_collect(mode: EpisodeKind, episodes: int = 5, seed: int = 0,
                  out: Path | None = None, pool: WorkerPool | None = None) -> dict[str, Any]:
    """Collect `episodes` on pool (one local graph by default); the wall-time split per
    episode."""
    scratch = Path(tempfile.mkdtemp(prefix="craft-bench-collect-")) if out is None else out
    try:
        t0 = time.monotonic()
        summary = collect(CollectConfig(mode=mode, episodes=episodes, out=scratch / "bags",
                                        seed=seed), pool or LocalPool(), echo=sys.stderr)
        command_wall = time.monotonic() - t0
        rows: list[dict[str, Any]] = []
        for bag in list_bags(scratch / "bags"):
            s = read_sidecar(bag)
            if s.status is not BagStatus.COMPLETE:
                continue
            wall = sum(float(v) for v in (s.info.get("wall_s") or {}).values())
            sim = _sim_timing(bag)
            rows.append({"bag": bag.name, "wall_s": wall, "sim_s": (s.end_ns - s.start_ns) / 1e9,
                         "planning_s": float(s.info.get("planning_s", 0.0)), **sim})
        n = len(rows)
        total_wall = sum(r["wall_s"] for r in rows)

        def share(key: str) -> float:
            return sum(r.get(key, 0.0) for r in rows) / total_wall if total_wall else 0.0

        split = {k: round(share(k), 4) for k in ("planning_s", *PARTS)}
        split["other"] = round(max(0.0, 1 - sum(v for k, v in split.items()
                                                if k not in ("planning_s",))), 4)
        totals = summary["totals"]
        return {
            "benchmark": "collect",
            "mode": mode.value,
            "episodes": n,
            "workers": totals["workers"],
            "ray": totals.get("ray"),
            # the whole command: labels check, cluster start-up or connection included
            "command_wall_s": round(command_wall, 1),
            "success_rate": totals["success_rate"],
            "episodes_per_wall_minute": totals["episodes_per_wall_minute"],
            "run_wall_s": totals["wall_s"],
            # Everything included (graph start, resets, planning before BEGIN): throughput.
            "wall_per_episode_s": totals["wall_s"] / n if n else None,
            "mean_episode_wall_s": total_wall / n if n else None,
            "mean_episode_sim_s": sum(r["sim_s"] for r in rows) / n if n else None,
            "wall_share": split,
            "notes": "planning happens while the sim is paused, so planning_s is part of "
                     "paused; physics+paused (planning) is the paper's 'planning plus contact "
                     "simulation'",
            "planning_plus_physics_share": round(split["paused"] + split["physics"], 4),
            "per_episode": rows,
        }
    finally:
        if out is None:
            shutil.rmtree(scratch, ignore_errors=True)


def bench_collect_ray(mode: EpisodeKind, episodes: int, seed: int, workers: int,
                      address: str | None = None) -> dict[str, Any]:
    """The same episodes with the local process pool (`workers` graphs) and on a Ray cluster
    (a local one unless address; `workers` graphs per node), one after the other."""
    require_ray(local_only=address is None)
    local = bench_collect(mode, episodes, seed, pool=LocalPool(workers))
    on_ray = bench_collect(mode, episodes, seed,
                           pool=RayPool(RayTarget(address, workers_per_node=workers)))
    rate_local, rate_ray = (r["episodes_per_wall_minute"] for r in (local, on_ray))
    per_command = [r["episodes"] / r["command_wall_s"] * 60 for r in (local, on_ray)]
    return {
        "benchmark": "collect_ray", "mode": mode.value, "episodes": episodes,
        "workers": workers, "local_pool": local, "ray": on_ray,
        "episodes_per_minute": {"local_pool": rate_local, "ray": rate_ray},
        # from the first graph's start to the last episode (the overhead Ray adds per episode)
        "ray_to_local_ratio": round(rate_ray / rate_local, 3) if rate_local and rate_ray
        else None,
        # the whole command, the cluster's start-up included
        "ray_to_local_ratio_whole_command": round(per_command[1] / per_command[0], 3)
        if per_command[0] else None,
        "goal_ratio": 0.9,
    }


def bench_collect_modes(modes: tuple[EpisodeKind, ...], episodes: int, seed: int
                        ) -> dict[str, Any]:
    """Each mode's collection beside the render bound measured in the same run: the sim alone
    stepping physics and rendering both cameras at the rates a collection uses."""
    from sim_bridge.bench import bench_sim

    results = {m.value: bench_collect(m, episodes, seed) for m in modes}
    sim = bench_sim(sim_seconds=5.0)
    bound = sim["realtime_factor_cameras_on"]
    for r in results.values():
        rtf = r["mean_episode_sim_s"] / r["mean_episode_wall_s"] if r["episodes"] else 0.0
        r["real_time_factor"] = round(rtf, 4)
        r["render_bound_rtf"] = round(bound, 4)
        r["of_render_bound"] = round(rtf / bound, 4)
    if len(results) == 1:
        return next(iter(results.values()))
    full, srp = results["full"], results["srp"]
    return {
        "benchmark": "collect_both", "full": full, "srp": srp,
        "render_bound": {"real_time_factor": round(bound, 4),
                         "render_ms_per_frame": round(sim["render_ms_per_frame"], 3),
                         "what": "the sim alone: physics and both cameras at 30 Hz"},
        "srp_to_full_wall_per_episode": srp["wall_per_episode_s"] / full["wall_per_episode_s"],
        "full_to_srp_speedup": full["wall_per_episode_s"] / srp["wall_per_episode_s"],
        "srp_to_full_in_episode_wall": srp["mean_episode_wall_s"] / full["mean_episode_wall_s"],
        "paper_speedup": 2.5}
