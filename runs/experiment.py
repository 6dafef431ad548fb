"""`craft experiment CONFIG`: the paper's SRP study end to end, resumable.

The arms (craft_ros.experiment.StudyDesign): an N1 sweep of w/o SRP, w/ SRP (N2 = srp_ratio N1,
p_srp = 66% at 2, PIP repeated floor(N2/N1) times) and the upper bound (upper_ratio N1
full-stage); the mixture curve at a fixed N1 + N2; the novel target. Every arm trains the same
number of optimiser steps with each training seed and is evaluated on the same scene seeds
(paired), whole task from a random arm pose. Full-stage data come from the train split; SRP-only
data (cheap: detector + sampler + planner) from `srp_split` scenes, by default the wider zero-shot
distribution, with seeds that never meet the evaluation's. Every step is skipped when its output
exists and resumed when it was interrupted, so a stopped experiment continues where it stopped.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any, TextIO

from craft_ros.atomic import write_json_atomic, write_text_atomic
from craft_ros.experiment import Arm, evaluation_source, training_source
from craft_ros.types import EpisodeKind, PolicyKind, Split
from runs.collection import CollectConfig, collect
from runs.errors import RunError
from runs.evaluation import EvalConfig, evaluate
from runs.experiment_config import ExperimentConfig, eval_splits, object_seed
from runs.pool import WorkerPool
from runs.study import plot_study, results_table, summarize_study


class ExperimentError(RunError):
    """The experiment stopped (interrupted, or a step could not finish); rerun resumes it."""


def _log(echo: TextIO, text: str) -> None:
    print(f"[experiment] {text}", file=echo, flush=True)


def _collected(out: Path, n: int) -> bool:
    path = out / "summary.json"
    return path.exists() and json.loads(path.read_text())["totals"]["episodes"] >= n


def mix_arm(config: ExperimentConfig, arm: Arm, data: Path, mix_dir: Path,
            report: Callable[[str], None]) -> dict[str, Any]:
    """Write an arm's mixture from the collections under data (the same full-stage draw in
    every arm of a sweep point: one stream per pool); its manifest."""
    from craft_ros.mixing.mix import plan_mix, write_mix

    plan = plan_mix([data / "full" / t for t in arm.full_tasks],
                    [data / "srp" / t for t in arm.srp_tasks],
                    arm.n1, arm.n2, seed=config.seed, per_task=True, report=report,
                    srp_tasks=arm.srp_tasks)
    write_mix(plan, mix_dir)
    return plan.manifest


def run_experiment(config: ExperimentConfig, out: Path, pool: WorkerPool,
                   echo: TextIO | None = None, data: Path | None = None,
                   episode_store: Path | None = None) -> dict[str, Any]:
    """Run (or resume) every step, collections and evaluations on pool; returns and writes
    the results. data: where the collections are, episode_store: the detector's pass over each
    bag (defaults out/data, out/episode_steps; `craft demo` shares its own)."""
    echo = sys.stderr if echo is None else echo  # the stderr of now, not of import time
    from craft_ros.mixing.cache import build_cache
    from craft_ros.mixing.states import StepConfig
    from policies.state_train import StateTrainConfig, train_state
    from policies.train import train

    t_start = time.monotonic()
    data = out / "data" if data is None else data
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "config.json", json.loads(json.dumps(asdict(config), default=str)))
    design = config.design()
    arms = design.arms()
    timings: dict[str, float] = {}
    full_needed, srp_needed = design.data_needed()
    # 1. Data, per object, from disjoint seed ranges.
    for kind, needed, split in ((EpisodeKind.FULL, full_needed, Split.TRAIN),
                                (EpisodeKind.SRP, srp_needed, config.srp_split)):
        for task, n in needed.items():
            d = data / kind.value / task
            if n == 0 or _collected(d, n):
                continue
            _log(echo, f"collecting {n} {kind.value} episodes of {task} ({split.value} scenes)")
            t0 = time.monotonic()
            collect(CollectConfig(mode=kind, episodes=n, out=d, split=split,
                                  seed=object_seed(config, task, kind), objects=(task,),
                                  resume=d.exists(), grasps=config.grasps),
                    pool, echo=echo)
            if not _collected(d, n):
                raise ExperimentError(f"collection into {d} stopped before {n} episodes; "
                                      f"rerun the experiment to resume it")
            timings[f"collect_{kind.value}_{task}"] = time.monotonic() - t0
    # one detector pass per bag, shared by every arm
    store = out / "episode_steps" if episode_store is None else episode_store
    trained: set[str] = set()
    for arm in arms:
        train_key = training_source(arm, arms).key
        mix_dir = out / "mix" / train_key
        # 2. Mix (the same full-stage draw in every arm of a sweep point: one stream per pool).
        if train_key not in trained and not (mix_dir / "manifest.json").exists():
            _log(echo, f"{arm.key}: mixing N1={arm.n1} N2={arm.n2} per task")
            mix_arm(config, arm, data, mix_dir, lambda line: _log(echo, line))
            if config.policy is PolicyKind.VISION:
                build_cache(mix_dir, progress=lambda line: _log(echo, line))
        for seed in config.train_seeds:
            run_dir = out / "runs" / train_key / f"seed{seed}"
            # 3. Train: the same number of optimiser steps in every arm.
            if not (run_dir / "best.pt").exists():
                t0 = time.monotonic()
                _log(echo, f"{train_key} seed {seed}: training")
                if config.policy is PolicyKind.STATE:
                    train_state(mix_dir, run_dir,
                                StateTrainConfig(steps=config.train_steps, seed=seed,
                                                 shift_m=config.shift_m,
                                                 yaw_deg=config.yaw_deg,
                                                 val_fraction=config.val_fraction),
                                StepConfig(srp_tail_min=config.srp_tail_min),
                                resume=run_dir.exists(), progress=lambda line: _log(echo, line),
                                episode_store=store)
                else:
                    train(mix_dir, run_dir, epochs=config.epochs, resume=run_dir.exists(),
                          seed=seed, batch_size=config.batch_size, lr=config.lr)
                timings[f"train_{train_key}_seed{seed}"] = time.monotonic() - t0
            # 4. Evaluate on the same scene seeds in every arm (paired); an arm that is
            # another's mixture on the same objects reports that arm's evaluation.
            if evaluation_source(arm, arms) is not arm:
                continue
            for split, trials in eval_splits(config, design, arm):
                eval_dir = out / "eval" / arm.key / f"seed{seed}" / split.value
                if (eval_dir / "eval_report.json").exists():
                    continue
                _log(echo, f"{arm.key} seed {seed}: evaluating {trials} {split.value} trials")
                t0 = time.monotonic()
                # Each training seed meets scenes of its own (the same ones in every arm),
                # so pooled trials are distinct scenes rather than one set seen 3 times.
                first = config.seed + config.train_seeds.index(seed) * trials
                report = evaluate(EvalConfig(
                    run=run_dir, split=split, init=config.eval_init, trials=trials,
                    out=eval_dir, seed=first, objects=arm.eval_objects,
                    max_trial_s=config.max_trial_s, bags=config.bags,
                    resume=eval_dir.exists()), pool, echo=echo)
                if not report["complete"]:
                    raise ExperimentError(f"evaluation in {eval_dir} stopped after "
                                          f"{len(report['trials'])}/{trials} trials; rerun "
                                          f"the experiment to resume it")
                timings[f"eval_{arm.key}_seed{seed}_{split.value}"] = time.monotonic() - t0
        trained.add(train_key)
    results = summarize_study(config, arms, out)
    results["wall_s"] = round(time.monotonic() - t_start, 1)
    results["step_wall_s"] = {k: round(v, 1) for k, v in timings.items()}
    write_json_atomic(out / "results.json", results)
    write_text_atomic(out / "results.md", results_table(results) + "\n")
    plot_study(results, out)
    return results


