"""Closed-loop evaluation runs: trials in parallel graphs, one bag each, a scored report."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from craft_cli.collect import run_workers
from craft_ros.atomic import write_json_atomic
from craft_ros.bags.layout import list_bags
from craft_ros.catalog import ObjectSet, objects_in, resolve_objects
from craft_ros.errors import ConfigError
from craft_ros.evaluation import summarize_trials
from craft_ros.types import Split
from launch_py.description import LaunchDescription
from launch_py.graphs import eval_graph
from launch_py.launcher import Launcher

if TYPE_CHECKING:
    from craft_cli.ray_cluster import RayTarget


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
    bags: bool = True  # one bag per trial (a recorder in every worker graph)
    resume: bool = False  # continue an interrupted evaluation in out (the same request)
    ray: RayTarget | None = None  # a Ray cluster instead of the local process pool

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ConfigError(f"--trials must be >= 1, got {self.trials}")
        if self.max_trial_s <= 0:
            raise ConfigError(f"--max-trial-s must be > 0, got {self.max_trial_s}")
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


def evaluate(config: EvalConfig, echo: TextIO | None = None) -> dict[str, Any]:
    """Run the trials and write out/eval_report.json; the report."""
    echo = sys.stderr if echo is None else echo  # the stderr of now, not of import time
    from policies.runtime import checkpoint_kind, load_state_policy

    out = config.out
    results_dir = out / RESULTS_DIR
    n_workers = min(config.workers, config.trials)
    request = {"checkpoint": str(config.checkpoint.resolve()), "split": config.split.value,
               "init": config.init, "trials": config.trials, "seed": config.seed,
               "objects": sorted(config.objects), "workers": n_workers,
               "max_trial_s": config.max_trial_s}
    rounds = _check_resume(config, request)
    kind = checkpoint_kind(config.checkpoint)
    rate = 30.0
    if kind == "state":
        rate = 30.0 / load_state_policy(config.checkpoint).stride
    results_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / REQUEST_FILE, {**request, "rounds": rounds + 1})
    # bags of an interrupted round keep their names; new ones get new names
    prefix = f"eval_r{rounds}" if rounds else ""
    before = len(read_results(results_dir))
    t0 = time.monotonic()
    extra: dict[str, Any] = {}
    if config.ray is not None:
        from craft_cli.ray_cluster import evaluate_on_ray

        exits, t0, extra = evaluate_on_ray(config, kind, rate, echo, prefix)
    else:
        launchers = []
        # One resume rule for every backend: a seed with a result in any worker's file (a
        # local worker's, or a Ray worker's) is done, and is not run again.
        done = {r["seed"] for r in read_results(results_dir)}
        for w in range(n_workers):
            results = results_dir / f"worker{w}.jsonl"
            if results.exists() and not results.read_bytes().endswith(b"\n"):
                with open(results, "a") as f:  # a torn last line stays a line of its own
                    f.write("\n")
            first = EVAL_SEED_OFFSET + config.seed + w
            stream = range(first, first + config.trials * n_workers, n_workers)
            mine = len(range(w, config.trials, n_workers))
            finished = tuple(s for s in stream[:mine] if s in done)
            if len(finished) >= mine:
                continue
            desc = eval_worker_graph(config, kind, rate, results, mine, first, n_workers,
                                     prefix, done_seeds=finished)
            launchers.append(Launcher(desc, log_dir=out / "logs" / f"worker{w}"))
        print(f"evaluating {config.checkpoint} ({kind} policy, {rate:g} Hz) on {config.trials} "
              f"{config.split.value} trials (init {config.init}) with {n_workers} worker(s)"
              f"{'' if config.bags else ', no bags'}"
              f"{f', {before} done already' if config.resume else ''}", file=echo)
        t0 = time.monotonic()
        exits = run_workers(launchers, out, config.trials, echo,
                            rows=lambda: [{**r, "status": "complete"}
                                          for r in read_results(results_dir)])
    rows = read_results(results_dir)
    wall = time.monotonic() - t0
    report: dict[str, Any] = {
        "checkpoint": str(config.checkpoint), "policy_kind": kind, "split": config.split.value,
        "init": config.init, "trials_requested": config.trials, "bags": config.bags,
        "wall_s": round(wall, 1),
        "trials_per_min": round((len(rows) - before) / wall * 60, 2) if wall > 0 else None,
        "worker_exits": {str(w): e.name for w, e in exits.items()}, **extra,
        **summarize_trials(rows), "trials": rows,
        "complete": len(rows) >= config.trials,
    }
    # Only a finished evaluation has a report; an interrupted one leaves its partial table
    # beside its results, and --resume finishes it.
    write_json_atomic(out / ("eval_report.json" if report["complete"] else PARTIAL_REPORT),
                      report)
    return report


RESULTS_DIR = "results"
REQUEST_FILE = "eval_request.json"
PARTIAL_REPORT = "eval_report.partial.json"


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


def eval_worker_graph(config: EvalConfig, kind: str, rate: float, results: Path,
                      trials: int = 0, first_seed: int = 0, stride: int = 1, prefix: str = "",
                      queue: bool = False, done_seeds: tuple[int, ...] = ()) -> LaunchDescription:
    """A worker's graph: `trials` trials from seeds first_seed, + stride, ... (less done_seeds)
    into the results file; with queue (a Ray worker), every trial seed from /craft/seed_queue
    instead."""
    evaluator: dict[str, Any] = {
        "trials": trials, "first_seed": first_seed, "seed_stride": stride,
        "done_seeds": list(done_seeds),
        "split": config.split.value, "init": config.init,
        "max_trial_s": config.max_trial_s, "policy": str(config.checkpoint),
        "record": config.bags, "results": str(results.resolve()), "seed_queue": queue}
    if prefix:
        evaluator["episode_prefix"] = prefix
    desc = eval_graph(str(config.out.resolve()), str(config.checkpoint.resolve()),
                      policy_kind=kind, rate_hz=rate, **evaluator)
    if config.objects:
        pool = {o.name for o in objects_in(ObjectSet.SEEN)} | set(config.objects)
        desc = desc.with_overrides("sim", targets=list(config.objects), objects=sorted(pool))
    if queue and config.bags:
        desc = desc.with_overrides("recorder", index=False)
    return desc


def read_results(results_dir: Path) -> list[dict[str, Any]]:
    """Trial rows from the evaluators' JSON-lines files (a torn last line is skipped)."""
    rows: list[dict[str, Any]] = []
    for f in sorted(Path(results_dir).glob("worker*.jsonl")):
        rows += read_results_file(f)
    return rows


def read_results_file(f: Path) -> list[dict[str, Any]]:
    """Trial rows of one evaluator's JSON-lines file ([] if it does not exist)."""
    rows: list[dict[str, Any]] = []
    if f.exists():
        for line in f.read_text().splitlines():
            try:
                d = json.loads(line)
            except json.JSONDecodeError:
                continue
            info = d.get("info", {})
            rows.append({"episode_id": d.get("episode_id"), "object": d.get("target"),
                         "success": bool(d.get("success")), "score": float(d.get("score") or 0),
                         "outcome": info.get("outcome", "?"), "init": info.get("init"),
                         "seed": d.get("seed"),
                         **{k: info[k] for k in ("lift_m", "closest_m", "path_m", "trial_wall_s",
                                                 "trial_sim_s") if k in info}})
    return rows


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
