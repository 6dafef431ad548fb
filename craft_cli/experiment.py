"""`craft experiment CONFIG`: the paper's comparison in miniature, end to end and resumable.

w/o SRP (N1 full-stage per task, N2 = 0), w/ SRP (same N1 plus N2 = 2 N1 SRP-only episodes,
p_srp = 66%, PIP repeated floor(N2/N1) times) and the upper bound (3 N1 full-stage): collect,
mix, train and evaluate zero-shot; a table, a JSON file and plots. Every step is skipped when
its output already exists, so an interrupted experiment continues where it stopped.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import yaml

from craft_ros.catalog import resolve_objects
from craft_ros.errors import ConfigError
from craft_ros.types import EpisodeKind, Split

ARMS = ("wo_srp", "w_srp", "upper")
LABELS = {"wo_srp": "w/o SRP", "w_srp": "w/ SRP", "upper": "upper bound (3 N1 full)"}


@dataclass(frozen=True)
class ExperimentConfig:
    """An experiment; loaded from YAML (every field optional but tasks and n1)."""

    tasks: tuple[str, ...]
    n1: int
    name: str = "experiment"
    srp_ratio: int = 2  # N2 = srp_ratio * N1 (the paper's best: 2, p_srp = 66%)
    upper_ratio: int = 3
    arms: tuple[str, ...] = ARMS
    policy: str = "state"  # state (the CPU default) or vision
    train_steps: int = 6000  # state policy: optimiser steps, the same for every arm
    epochs: int = 10  # vision policy
    batch_size: int = 64  # vision policy (the state policy uses its own default, 256)
    lr: float = 1e-3
    grasps: str = "top_down"  # full-stage demonstrations: one canonical grasp per object
    bags: bool = False  # one bag per evaluation trial
    eval_split: Split = Split.ZEROSHOT
    eval_init: str = "near"
    eval_trials: int = 20
    max_trial_s: float = 20.0
    workers: int = 2
    seed: int = 0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not self.tasks:
            raise ConfigError("experiment needs at least one task (target object)")
        resolve_objects(self.tasks)
        if self.n1 < 1 or self.srp_ratio < 0 or self.upper_ratio < 1:
            raise ConfigError("need n1 >= 1, srp_ratio >= 0, upper_ratio >= 1")
        unknown = [a for a in self.arms if a not in ARMS]
        if unknown or not self.arms:
            raise ConfigError(f"arms must be among {', '.join(ARMS)}, got {list(self.arms)}")
        if self.epochs < 1 or self.eval_trials < 1 or self.workers < 1 or self.train_steps < 1:
            raise ConfigError("need epochs, train_steps, eval_trials and workers >= 1")
        if self.policy not in ("state", "vision"):
            raise ConfigError(f"policy must be state or vision, got {self.policy!r}")
        if self.grasps not in ("any", "top_down"):
            raise ConfigError(f"grasps must be any or top_down, got {self.grasps!r}")

    @staticmethod
    def load(path: Path) -> ExperimentConfig:
        """Read a YAML config; ConfigError naming the problem."""
        try:
            data = yaml.safe_load(Path(path).read_text())
        except OSError as e:
            raise ConfigError(f"cannot read {path}: {e.strerror}") from None
        except yaml.YAMLError:
            raise ConfigError(f"{path}: invalid YAML") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: top level must be a mapping")
        known = {f for f in ExperimentConfig.__dataclass_fields__ if f != "extra"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"{path}: unknown keys {unknown}")
        try:
            data["tasks"] = tuple(data.get("tasks") or ())
            data["arms"] = tuple(data.get("arms") or ARMS)
            if "eval_split" in data:
                data["eval_split"] = Split(data["eval_split"])
            return ExperimentConfig(**data)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{path}: {e}") from None

    def n2(self, arm: str) -> int:
        """SRP episodes per task of an arm."""
        return self.srp_ratio * self.n1 if arm == "w_srp" else 0

    def full_per_task(self, arm: str) -> int:
        """Full-stage episodes per task of an arm."""
        return self.upper_ratio * self.n1 if arm == "upper" else self.n1


def _log(echo: TextIO, text: str) -> None:
    print(f"[experiment] {text}", file=echo, flush=True)


def _collected(out: Path, n: int) -> bool:
    path = out / "summary.json"
    return path.exists() and json.loads(path.read_text())["totals"]["episodes"] >= n


def run_experiment(config: ExperimentConfig, out: Path,
                   echo: TextIO = sys.stderr) -> dict[str, Any]:
    """Run (or resume) every step; returns and writes the results."""
    from craft_cli.collect import CollectConfig, collect
    from craft_cli.evaluate import EvalConfig, evaluate
    from craft_ros.grasp_planning import GraspSelection
    from craft_ros.mixing.cache import build_cache
    from craft_ros.mixing.mix import plan_mix, write_mix
    from policies.state_train import StateTrainConfig, train_state
    from policies.train import train

    t_start = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(config), indent=2, default=str) + "\n")
    timings: dict[str, float] = {}
    full_n = max(config.full_per_task(a) for a in config.arms)
    srp_n = max(config.n2(a) for a in config.arms)
    # 1. Data, per task, from disjoint seed streams (full and SRP episodes are independent).
    for ti, task in enumerate(config.tasks):
        for kind, n, base in ((EpisodeKind.FULL, full_n, 0), (EpisodeKind.SRP, srp_n, 500_000)):
            if n == 0:
                continue
            d = out / "data" / kind.value / task
            if _collected(d, n):
                continue
            _log(echo, f"collecting {n} {kind.value} episodes of {task}")
            t0 = time.monotonic()
            collect(CollectConfig(mode=kind, episodes=n, out=d,
                                  seed=config.seed + base + 10_000 * ti, objects=(task,),
                                  workers=config.workers, resume=d.exists(),
                                  grasps=GraspSelection(config.grasps)), echo=echo)
            timings[f"collect_{kind.value}_{task}"] = time.monotonic() - t0
    results: dict[str, Any] = {"config": asdict(config), "arms": {}}
    for arm in config.arms:
        n1, n2 = config.full_per_task(arm), config.n2(arm)
        mix_dir, run_dir = out / "mix" / arm, out / "runs" / arm
        eval_dir = out / "eval" / arm
        # 2. Mix.
        if not (mix_dir / "manifest.json").exists():
            _log(echo, f"{arm}: mixing N1={n1} N2={n2} per task")
            plan = plan_mix([out / "data" / "full" / t for t in config.tasks],
                            [out / "data" / "srp" / t for t in config.tasks] if n2 else [],
                            n1, n2, seed=config.seed, per_task=True,
                            report=lambda line: _log(echo, line))
            write_mix(plan, mix_dir)
            if config.policy == "vision":
                build_cache(mix_dir, progress=lambda line: _log(echo, line))
        # 3. Train (the state policy: the same number of optimiser steps in every arm).
        if not (run_dir / "best.pt").exists():
            t0 = time.monotonic()
            if config.policy == "state":
                _log(echo, f"{arm}: training {config.train_steps} steps")
                train_state(mix_dir, run_dir,
                            StateTrainConfig(steps=config.train_steps, seed=config.seed),
                            resume=run_dir.exists(), progress=lambda line: _log(echo, line),
                            show_bar=False)
            else:
                _log(echo, f"{arm}: training {config.epochs} epochs")
                train(mix_dir, run_dir, epochs=config.epochs, resume=run_dir.exists(),
                      seed=config.seed, batch_size=config.batch_size, lr=config.lr)
            timings[f"train_{arm}"] = time.monotonic() - t0
        # 4. Evaluate.
        if not (eval_dir / "eval_report.json").exists():
            _log(echo, f"{arm}: evaluating {config.eval_trials} {config.eval_split.value} trials")
            t0 = time.monotonic()
            evaluate(EvalConfig(run=run_dir, split=config.eval_split, init=config.eval_init,
                                trials=config.eval_trials, out=eval_dir, seed=config.seed,
                                objects=config.tasks, workers=config.workers,
                                max_trial_s=config.max_trial_s, bags=config.bags), echo=echo)
            timings[f"eval_{arm}"] = time.monotonic() - t0
        report = json.loads((eval_dir / "eval_report.json").read_text())
        results["arms"][arm] = {
            "label": LABELS[arm], "n1": n1, "n2": n2,
            "p_srp": n2 / (n1 + n2), "trajectories_per_task": n1 + n2,
            "overall": report["overall"], "per_object": report["per_object"],
            "outcomes": report["outcomes"],
        }
    results["wall_s"] = round(time.monotonic() - t_start, 1)
    results["step_wall_s"] = {k: round(v, 1) for k, v in timings.items()}
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    (out / "results.md").write_text(results_table(results) + "\n")
    plot_results(results, out / "success.png")
    return results


def results_table(results: dict[str, Any]) -> str:
    """Markdown table of the arms."""
    split = results["config"]["eval_split"]
    lines = [f"| arm | N1 | N2 | p_srp | {split} success [95% CI] | mean score | trials |",
             "|---|---|---|---|---|---|---|"]
    for arm in results["arms"].values():
        o = arm["overall"]
        rate = "-" if o["success_rate"] is None else f"{o['success_rate']:.2f}"
        lo, hi = o["ci95"]
        score = "-" if o["mean_score"] is None else f"{o['mean_score']:.2f}"
        lines.append(f"| {arm['label']} | {arm['n1']} | {arm['n2']} | {arm['p_srp']:.2f} | "
                     f"{rate} [{lo:.2f}, {hi:.2f}] | {score} | {o['trials']} |")
    return "\n".join(lines)


def plot_results(results: dict[str, Any], path: Path) -> None:
    """Success per arm (with 95% intervals) and success against trajectories per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    arms = list(results["arms"].values())
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    rates = [x["overall"]["success_rate"] or 0.0 for x in arms]
    los = [r - x["overall"]["ci95"][0] for r, x in zip(rates, arms, strict=True)]
    his = [x["overall"]["ci95"][1] - r for r, x in zip(rates, arms, strict=True)]
    a.bar([x["label"] for x in arms], rates, yerr=[los, his], capsize=6,
          color=["#888", "#2a7", "#27a"][: len(arms)])
    a.set_ylim(0, 1)
    a.set_ylabel(f"{results['config']['eval_split']} success")
    a.set_title("success with 95% Wilson intervals")
    a.tick_params(axis="x", labelrotation=15)
    xs = [x["trajectories_per_task"] for x in arms]
    b.errorbar(xs, rates, yerr=[los, his], fmt="o", capsize=6)
    for x, r, arm in zip(xs, rates, arms, strict=True):
        b.annotate(arm["label"], (x, r), textcoords="offset points", xytext=(6, 6))
    b.set_xlabel("trajectories per task (N1 + N2)")
    b.set_ylabel("success")
    b.set_ylim(0, 1)
    b.set_title("success against N1 + N2")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
