"""`craft bench eval`: closed-loop trials per wall-minute through the ROS graph, and where the
time goes (graph start-up, per-trial wall and sim time), optionally with and without bags."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from craft_ros.task import Init
from craft_ros.types import Split
from runs.evaluation import EvalConfig, evaluate
from runs.pool import LocalPool


def bench_eval(run: Path, trials: int, workers: int, objects: tuple[str, ...],
               bags: bool, split: Split = Split.TEST, seed: int = 0,
               max_trial_s: float = 15.0) -> dict[str, Any]:
    """One evaluation run in a temporary directory; its rate and breakdown."""
    with tempfile.TemporaryDirectory(prefix="craft-bench-eval-") as tmp:
        t0 = time.monotonic()
        report = evaluate(EvalConfig(run=run, split=split, init=Init.RANDOM, trials=trials,
                                     out=Path(tmp) / "eval", seed=seed, objects=objects,
                                     max_trial_s=max_trial_s, bags=bags), LocalPool(workers))
        wall = time.monotonic() - t0
    rows = report["trials"]
    trial_wall = [float(r["trial_wall_s"]) for r in rows if "trial_wall_s" in r]
    trial_sim = [float(r["trial_sim_s"]) for r in rows if "trial_sim_s" in r]
    busy = sum(trial_wall) / max(1, min(workers, trials))
    return {
        "bags": bags, "trials": len(rows), "workers": workers, "wall_s": round(wall, 1),
        "trials_per_min": round(len(rows) / wall * 60, 2),
        "trials_per_min_in_trials": round(len(rows) / busy * 60, 2) if busy > 0 else None,
        "startup_and_reset_s": round(wall - busy, 1),
        "mean_trial_wall_s": round(statistics.fmean(trial_wall), 2) if trial_wall else None,
        "mean_trial_sim_s": round(statistics.fmean(trial_sim), 2) if trial_sim else None,
        "sim_real_time_factor": round(sum(trial_sim) / sum(trial_wall), 2)
        if trial_wall and sum(trial_wall) > 0 else None,
        "success_rate": report["overall"]["success_rate"],
    }
