"""`craft bench collect`: episodes per wall-minute and where the wall time goes."""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from craft_ros.bags.layout import list_bags, read_sidecar
from craft_ros.bags.reader import decoded
from craft_ros.episode import BagStatus
from craft_ros.types import EpisodeKind
from msgs_py import contract as c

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
                  out: Path | None = None) -> dict[str, Any]:
    """Collect `episodes` with one worker; the wall-time split per episode."""
    from craft_cli.collect import CollectConfig, collect

    scratch = Path(tempfile.mkdtemp(prefix="craft-bench-collect-")) if out is None else out
    try:
        summary = collect(CollectConfig(mode=mode, episodes=episodes, out=scratch / "bags",
                                        seed=seed), echo=sys.stderr)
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
