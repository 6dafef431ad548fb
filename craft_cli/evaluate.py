"""Closed-loop evaluation runs: trials in parallel graphs, one bag each, a scored report."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from craft_cli.collect import run_workers
from craft_ros.bags.layout import list_bags, read_sidecar
from craft_ros.catalog import ObjectSet, objects_in, resolve_objects
from craft_ros.episode import BagStatus
from craft_ros.errors import ConfigError
from craft_ros.evaluation import summarize_trials
from craft_ros.types import Split
from launch_py.graphs import eval_graph
from launch_py.launcher import Launcher


@dataclass(frozen=True)
class EvalConfig:
    """What `craft eval` was asked for."""

    run: Path
    split: Split
    init: str
    trials: int
    out: Path
    seed: int = 0
    objects: tuple[str, ...] = ()
    workers: int = 1
    max_trial_s: float = 20.0
    checkpoint_name: str = "best.pt"

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ConfigError(f"--trials must be >= 1, got {self.trials}")
        if self.init not in ("random", "near"):
            raise ConfigError(f"--init must be random or near, got {self.init!r}")
        if not 1 <= self.workers <= 16:
            raise ConfigError(f"--workers must be in 1..16, got {self.workers}")
        if not self.checkpoint.is_file():
            raise ConfigError(f"{self.checkpoint}: no checkpoint (train first: craft train)")
        resolve_objects(self.objects)

    @property
    def checkpoint(self) -> Path:
        """The checkpoint evaluated (a run directory's best.pt, or a .pt file)."""
        return self.run if self.run.suffix == ".pt" else self.run / self.checkpoint_name


# Seed streams of evaluation scenes never overlap collection seeds of the same split.
EVAL_SEED_OFFSET = 100_000


def evaluate(config: EvalConfig, echo: TextIO = sys.stderr) -> dict[str, Any]:
    """Run the trials and write out/eval_report.json; the report."""
    out = config.out
    if out.is_dir() and list_bags(out):
        raise ConfigError(f"{out} already holds evaluation bags; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    n_workers = min(config.workers, config.trials)
    launchers = []
    for w in range(n_workers):
        evaluator: dict[str, Any] = {
            "trials": len(range(w, config.trials, n_workers)),
            "first_seed": EVAL_SEED_OFFSET + config.seed + w, "seed_stride": n_workers,
            "split": config.split.value, "init": config.init,
            "max_trial_s": config.max_trial_s, "policy": str(config.checkpoint)}
        desc = eval_graph(str(out.resolve()), str(config.checkpoint.resolve()), **evaluator)
        if config.objects:
            pool = {o.name for o in objects_in(ObjectSet.SEEN)} | set(config.objects)
            desc = desc.with_overrides("sim", targets=list(config.objects), objects=sorted(pool))
        launchers.append(Launcher(desc, log_dir=out / "logs" / f"worker{w}"))
    print(f"evaluating {config.checkpoint} on {config.trials} {config.split.value} trials "
          f"(init {config.init}) with {n_workers} worker(s)", file=echo)
    t0 = time.monotonic()
    exits = run_workers(launchers, out, config.trials, echo)
    rows: list[dict[str, Any]] = []
    for bag in list_bags(out):
        s = read_sidecar(bag)
        if s.status is not BagStatus.COMPLETE:
            continue
        rows.append({"bag": bag.name, "object": s.target, "success": bool(s.success),
                     "score": float(s.score or 0.0), "outcome": s.info.get("outcome", "?"),
                     "init": s.info.get("init"), "seed": s.seed,
                     **{k: s.info[k] for k in ("lift_m", "closest_m", "path_m") if k in s.info}})
    report: dict[str, Any] = {
        "checkpoint": str(config.checkpoint), "split": config.split.value,
        "init": config.init, "trials_requested": config.trials,
        "wall_s": round(time.monotonic() - t0, 1),
        "worker_exits": {str(w): e.name for w, e in exits.items()},
        **summarize_trials(rows), "trials": rows,
    }
    (out / "eval_report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def format_report(report: dict[str, Any]) -> str:
    """The success table."""
    lines = [f"{'object':<16} {'trials':>6} {'success':>8} {'95% CI':>15} {'score':>6}"]
    for name, b in {**report["per_object"], "ALL": report["overall"]}.items():
        rate = "-" if b["success_rate"] is None else f"{b['success_rate']:.2f}"
        score = "-" if b["mean_score"] is None else f"{b['mean_score']:.2f}"
        lo, hi = b["ci95"]
        lines.append(f"{name:<16} {b['trials']:>6} {rate:>8} {f'[{lo:.2f}, {hi:.2f}]':>15} "
                     f"{score:>6}")
    lines.append("outcomes: " + ", ".join(f"{k} {v}" for k, v in report["outcomes"].items()))
    return "\n".join(lines)
