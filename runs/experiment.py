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
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, TextIO

import yaml

from craft_ros.atomic import write_json_atomic, write_text_atomic
from craft_ros.catalog import CATALOG, resolve_objects
from craft_ros.errors import ConfigError
from craft_ros.evaluation import (
    fit_log_mixture,
    mcnemar_exact,
    paired_outcomes,
    summarize_trials,
)
from craft_ros.experiment import (
    Arm,
    ArmKind,
    StudyDesign,
    evaluation_source,
    training_source,
)
from craft_ros.grasp_planning import GraspSelection
from craft_ros.task import Init
from craft_ros.types import EpisodeKind, PolicyKind, Split
from runs.collection import CollectConfig, collect
from runs.errors import RunError
from runs.evaluation import EvalConfig, evaluate
from runs.pool import WorkerPool


class ExperimentError(RunError):
    """The experiment stopped (interrupted, or a step could not finish); rerun resumes it."""


SRP_SEED_BASE = 500_000  # SRP-only scenes: far from full-stage (0..) and evaluation (100_000..)
OBJECT_SEED_STRIDE = 10_000  # each object's scenes from its own seed range


@dataclass(frozen=True)
class ExperimentConfig:
    """An experiment; loaded from YAML (every field optional but tasks and n1)."""

    tasks: tuple[str, ...]
    n1: tuple[int, ...]  # the N1 sweep (full-stage episodes per task); one value is fine
    name: str = "experiment"
    arms: tuple[str, ...] = ("wo_srp", "w_srp", "upper")  # at every N1
    srp_ratio: int = 2  # N2 = srp_ratio * N1 (the paper's best: 2, p_srp = 66%)
    upper_ratio: int = 3
    mixture_total: int = 0  # N1 + N2 per task of the mixture curve; 0: no curve
    mixture_p: tuple[float, ...] = (0.0, 0.33, 0.5, 0.67, 0.8, 0.9)
    novel: str = ""  # an object with SRP-only data; "": no novel-target arms
    novel_n2: int = 0  # its SRP episodes; 0: srp_ratio * min(n1)
    upper_n1: tuple[int, ...] = ()  # sweep points with the upper bound (if in arms); (): all
    train_seeds: tuple[int, ...] = (0,)
    policy: PolicyKind = PolicyKind.STATE
    train_steps: int = 6000  # state policy: optimiser steps, the same for every arm
    srp_tail_min: int = 0  # state policy: StepConfig.srp_tail_min, the same for every arm
    shift_m: float = 0.12  # state policy: StateTrainConfig.shift_m (0: no translation aug.)
    yaw_deg: float = 180.0  # state policy: StateTrainConfig.yaw_deg (rotation about the target)
    # State policy: episodes held out for a validation loss. 0 by default: the checkpoint is
    # the final step's, so validation decides nothing, and holding out would take different
    # full-stage demonstrations from different arms (a fifth of a task's PIP data at N1 = 5).
    val_fraction: float = 0.0
    epochs: int = 10  # vision policy
    batch_size: int = 64  # vision policy (the state policy uses its own default, 256)
    lr: float = 1e-3
    grasps: GraspSelection = GraspSelection.TOP_DOWN  # full-stage demos: one grasp per object
    srp_split: Split = Split.ZEROSHOT  # where the SRP-only scenes come from
    bags: bool = False  # one bag per evaluation trial
    eval_split: Split = Split.ZEROSHOT
    eval_init: Init = Init.RANDOM
    eval_trials: int = 200  # per training seed, for the headline pair (smallest N1)
    point_trials: int = 0  # per training seed, for every other arm; 0: eval_trials
    reference_split: Split | None = None  # also evaluated on this split (e.g. test)
    reference_trials: int = 0
    max_trial_s: float = 20.0
    workers: int = 2
    seed: int = 0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        resolve_objects(self.tasks)
        if self.novel:
            resolve_objects((self.novel,))
        self.design()  # validates the arms
        if self.epochs < 1 or self.eval_trials < 1 or self.workers < 1 or self.train_steps < 1:
            raise ConfigError("need epochs, train_steps, eval_trials and workers >= 1")
        if self.point_trials < 0:
            raise ConfigError(f"point_trials must be >= 0, got {self.point_trials}")
        if not 0.0 <= self.val_fraction < 0.5:
            raise ConfigError(f"val_fraction must be in [0, 0.5), got {self.val_fraction}")
        if self.srp_tail_min < 0:
            raise ConfigError(f"srp_tail_min must be >= 0, got {self.srp_tail_min}")
        if self.shift_m < 0:
            raise ConfigError(f"shift_m must be >= 0, got {self.shift_m}")
        if not 0.0 <= self.yaw_deg <= 180.0:
            raise ConfigError(f"yaw_deg must be in [0, 180], got {self.yaw_deg}")
        if not self.train_seeds or len(set(self.train_seeds)) != len(self.train_seeds):
            raise ConfigError(f"train_seeds must be distinct, got {list(self.train_seeds)}")
        if (self.reference_split is None) != (self.reference_trials == 0):
            raise ConfigError("reference_split and reference_trials > 0 go together")

    def design(self) -> StudyDesign:
        """The study's arms."""
        try:
            kinds = tuple(ArmKind(a) for a in self.arms)
        except ValueError:
            raise ConfigError(f"arms must be among wo_srp, w_srp, upper, got "
                              f"{list(self.arms)}") from None
        return StudyDesign(self.tasks, self.n1, kinds, self.srp_ratio, self.upper_ratio,
                           self.mixture_total, self.mixture_p, self.novel, self.novel_n2,
                           self.upper_n1)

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
            for key in ("tasks", "arms", "mixture_p", "train_seeds", "n1", "upper_n1"):
                if key in data:
                    v = data[key]
                    data[key] = tuple(v) if isinstance(v, list) else (v,)
            for key, enum in ENUM_KEYS.items():
                if data.get(key) is not None:
                    data[key] = _member(enum, key, data[key])
            return ExperimentConfig(**data)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{path}: {e}") from None


ENUM_KEYS: dict[str, type[StrEnum]] = {
    "eval_split": Split, "srp_split": Split, "reference_split": Split,
    "policy": PolicyKind, "grasps": GraspSelection, "eval_init": Init}


def _member(enum: type[StrEnum], key: str, value: object) -> StrEnum:
    try:
        return enum(str(value))
    except ValueError:
        raise ConfigError(f"{key} must be one of {', '.join(m.value for m in enum)}, "
                          f"got {value!r}") from None


def _log(echo: TextIO, text: str) -> None:
    print(f"[experiment] {text}", file=echo, flush=True)


def _collected(out: Path, n: int) -> bool:
    path = out / "summary.json"
    return path.exists() and json.loads(path.read_text())["totals"]["episodes"] >= n


def object_seed(config: ExperimentConfig, name: str, kind: EpisodeKind) -> int:
    """First scene seed of an object's collection: a range per object (its catalog position)
    and per kind, so adding a task or a sweep point never changes another's scenes."""
    index = [o.name for o in CATALOG].index(name)
    return (config.seed + (SRP_SEED_BASE if kind is EpisodeKind.SRP else 0)
            + OBJECT_SEED_STRIDE * index)


def run_experiment(config: ExperimentConfig, out: Path, pool: WorkerPool,
                   echo: TextIO | None = None) -> dict[str, Any]:
    """Run (or resume) every step, collections and evaluations on pool; returns and writes
    the results."""
    echo = sys.stderr if echo is None else echo  # the stderr of now, not of import time
    from craft_ros.mixing.cache import build_cache
    from craft_ros.mixing.mix import plan_mix, write_mix
    from craft_ros.mixing.states import StepConfig
    from policies.state_train import StateTrainConfig, train_state
    from policies.train import train

    t_start = time.monotonic()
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
            d = out / "data" / kind.value / task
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
    store = out / "episode_steps"  # one detector pass per bag, shared by every arm
    trained: set[str] = set()
    for arm in arms:
        train_key = training_source(arm, arms).key
        mix_dir = out / "mix" / train_key
        # 2. Mix (the same full-stage draw in every arm of a sweep point: one stream per pool).
        if train_key not in trained and not (mix_dir / "manifest.json").exists():
            _log(echo, f"{arm.key}: mixing N1={arm.n1} N2={arm.n2} per task")
            plan = plan_mix([out / "data" / "full" / t for t in arm.full_tasks],
                            [out / "data" / "srp" / t for t in arm.srp_tasks],
                            arm.n1, arm.n2, seed=config.seed, per_task=True,
                            report=lambda line: _log(echo, line),
                            srp_tasks=arm.srp_tasks)
            write_mix(plan, mix_dir)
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
            for split, trials in _splits(config, design, arm):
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


def _splits(config: ExperimentConfig, design: StudyDesign | None = None,
            arm: Arm | None = None) -> list[tuple[Split, int]]:
    """(split, trials per training seed) an arm is evaluated on: the headline pair gets
    eval_trials, every other arm point_trials (if set)."""
    trials = config.eval_trials
    if arm is not None and design is not None and config.point_trials \
            and arm not in design.headline():
        trials = config.point_trials
    out = [(config.eval_split, trials)]
    if config.reference_split is not None and config.reference_split != config.eval_split:
        out.append((config.reference_split, config.reference_trials))
    return out


def _rows(out: Path, arm: Arm, seed: int, split: Split) -> list[dict[str, Any]]:
    report = json.loads((out / "eval" / arm.key / f"seed{seed}" / split.value /
                         "eval_report.json").read_text())
    rows: list[dict[str, Any]] = report["trials"]
    return rows


def _placed(rows: list[dict[str, Any]], seed: int) -> dict[object, bool]:
    return {(seed, r["seed"]): float(r["score"]) >= 1.0 for r in rows}


def summarize_study(config: ExperimentConfig, arms: tuple[Arm, ...], out: Path
                    ) -> dict[str, Any]:
    """Every arm pooled over training seeds, the paired comparisons, the mixture fit."""
    results: dict[str, Any] = {"config": json.loads(json.dumps(asdict(config), default=str)),
                               "arms": {}, "comparisons": [], "mixture_fit": None}
    placed: dict[str, dict[object, bool]] = {}
    for arm in arms:
        entry: dict[str, Any] = {"key": arm.key, "kind": arm.kind.value, "label": arm.label,
                                 "n1": arm.n1, "n2": arm.n2, "p_srp": round(arm.p_srp, 4),
                                 "trajectories_per_task": arm.n1 + arm.n2,
                                 "eval_objects": list(arm.eval_objects), "splits": {},
                                 "sweep_n1": int(arm.key[3:5]) if arm.key.startswith("n1_")
                                 else None,
                                 "trained_as": training_source(arm, arms).key,
                                 "evaluated_as": evaluation_source(arm, arms).key}
        for split, _trials in _splits(config):
            rows, per_seed, pairs = [], {}, {}
            for seed in config.train_seeds:
                r = _rows(out, evaluation_source(arm, arms), seed, split)
                rows += r
                s = summarize_trials(r)["overall"]
                per_seed[str(seed)] = s["placed_rate"]  # type: ignore[index]
                pairs.update(_placed(r, seed))
            summary = summarize_trials(rows)
            entry["splits"][split.value] = {**summary, "placed_per_seed": per_seed}
            if split is config.eval_split:
                placed[arm.key] = pairs
        results["arms"][arm.key] = entry
    by_key = {a.key: a for a in arms}
    name = config.eval_split.value
    for n1, wo, w in config.design().sweep_pairs():
        results["comparisons"].append(_compare(f"N1={n1}", results, placed, wo, w, name))
    if "novel/none" in by_key and "novel/srp" in by_key:
        results["comparisons"].append(_compare("novel target", results, placed,
                                               by_key["novel/none"], by_key["novel/srp"], name))
    mixture = [a for a in arms if a.kind is ArmKind.MIXTURE]
    if len(mixture) >= 2:
        ps = [a.p_srp for a in mixture]
        rates = [results["arms"][a.key]["splits"][name]["overall"]["placed_rate"]
                 for a in mixture]
        k, b = fit_log_mixture(ps, rates)
        results["mixture_fit"] = {"k": round(k, 4), "b": round(b, 4), "p_srp": ps,
                                  "placed_rate": rates,
                                  "law": "SR = k ln(1 - p_srp) + b"}
    return results


def _compare(name: str, results: dict[str, Any], placed: dict[str, dict[object, bool]],
             first: Arm, second: Arm, split: str) -> dict[str, Any]:
    """The paired test and the issue's goal between two arms (success = placed, score 1)."""
    a = results["arms"][first.key]["splits"][split]["overall"]
    b = results["arms"][second.key]["splits"][split]["overall"]
    pairs = paired_outcomes(placed[first.key], placed[second.key])
    diff = (b["placed_rate"] or 0.0) - (a["placed_rate"] or 0.0)
    separate = b["placed_ci95"][0] > a["placed_ci95"][1]
    return {"name": name, "first": first.key, "second": second.key, **pairs,
            "mcnemar_p": round(mcnemar_exact(pairs["only_first"], pairs["only_second"]), 5),
            "difference": round(diff, 4), "intervals_separate": separate,
            "goal_regime": (a["placed_rate"] or 0.0) < 0.5,
            "goal_met": diff >= 0.15 and separate}


def _fmt_rate(block: dict[str, Any], key: str, ci: str) -> str:
    rate = block[key]
    if rate is None:
        return "-"
    lo, hi = block[ci]
    return f"{rate:.2f} [{lo:.2f}, {hi:.2f}]"


def results_table(results: dict[str, Any]) -> str:
    """Markdown tables: the arms, then the paired comparisons."""
    split = results["config"]["eval_split"]
    seeds = len(results["config"]["train_seeds"])
    lines = [f"| arm | N1 | N2 | p_srp | evaluated on | {split} placed (score 1) [95% CI] | "
             f"lifted [95% CI] | mean score | trials ({seeds} training seed(s)) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for arm in results["arms"].values():
        o = arm["splits"][split]["overall"]
        score = "-" if o["mean_score"] is None else f"{o['mean_score']:.2f}"
        objects = ", ".join(arm["eval_objects"])
        label = arm["label"]
        if arm.get("evaluated_as", arm["key"]) != arm["key"]:
            label += f" (the {arm['evaluated_as']} run)"
        lines.append(f"| {label} | {arm['n1']} | {arm['n2']} | {arm['p_srp']:.2f} | "
                     f"{objects} | {_fmt_rate(o, 'placed_rate', 'placed_ci95')} | "
                     f"{_fmt_rate(o, 'success_rate', 'ci95')} | {score} | {o['trials']} |")
    if results["comparisons"]:
        lines += ["", "| comparison | pairs | only w/o | only w/ | McNemar p | difference | "
                      "intervals separate | goal (+15 points, separate) |",
                  "|---|---|---|---|---|---|---|---|"]
        for c in results["comparisons"]:
            goal = "met" if c["goal_met"] else "missed"
            lines.append(f"| {c['name']} | {c['pairs']} | {c['only_first']} | "
                         f"{c['only_second']} | {c['mcnemar_p']:.3f} | {c['difference']:+.2f} | "
                         f"{'yes' if c['intervals_separate'] else 'no'} | {goal} |")
    fit = results.get("mixture_fit")
    if fit:
        lines += ["", f"mixture law fit: SR = {fit['k']:.3f} ln(1 - p_srp) + {fit['b']:.3f}"]
    return "\n".join(lines)


def plot_study(results: dict[str, Any], out: Path) -> None:
    """sweep.png (placed against N1), mixture.png (against p_srp, with the log fit) and
    novel.png, each with 95% Wilson intervals."""
    import math

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    split = results["config"]["eval_split"]
    arms = list(results["arms"].values())

    def point(arm: dict[str, Any]) -> tuple[float, float, float]:
        o = arm["splits"][split]["overall"]
        r = o["placed_rate"] or 0.0
        return r, r - o["placed_ci95"][0], o["placed_ci95"][1] - r

    def finish(fig: Any, ax: Any, title: str, name: str, legend: bool = True) -> None:
        ax.set_ylabel(f"{split} placed (score 1)")
        ax.set_ylim(0, 1)
        if legend:
            ax.legend()
        ax.set_title(title)
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)

    sweep = [a for a in arms if a["kind"] in ("wo_srp", "w_srp", "upper")]
    if sweep:
        fig, ax = plt.subplots(figsize=(6, 4))
        for kind, colour in (("wo_srp", "#888"), ("w_srp", "#2a7"), ("upper", "#27a")):
            sel = [a for a in sweep if a["kind"] == kind]
            if not sel:
                continue
            pts = [point(a) for a in sel]
            ax.errorbar([a["sweep_n1"] for a in sel],
                        [p[0] for p in pts], yerr=[[p[1] for p in pts], [p[2] for p in pts]],
                        fmt="o-", capsize=5, color=colour, label=sel[0]["label"].split(" (")[0])
        ax.set_xlabel("N1 (full-stage episodes per task)")
        finish(fig, ax, "N1 sweep, 95% Wilson intervals", "sweep.png")
    mixture = [a for a in arms if a["kind"] == "mixture"]
    if mixture:
        fig, ax = plt.subplots(figsize=(6, 4))
        pts = [point(a) for a in mixture]
        ps = [a["p_srp"] for a in mixture]
        ax.errorbar(ps, [p[0] for p in pts], yerr=[[p[1] for p in pts], [p[2] for p in pts]],
                    fmt="o", capsize=5, color="#2a7", label="measured")
        fit = results.get("mixture_fit")
        if fit:
            xs = [i / 100 for i in range(0, 96)]
            ax.plot(xs, [fit["k"] * math.log(1 - x) + fit["b"] for x in xs], "--", color="#555",
                    label=f"{fit['k']:.2f} ln(1 - p) + {fit['b']:.2f}")
        ax.set_xlabel(f"p_srp at N1 + N2 = {mixture[0]['trajectories_per_task']} per task")
        finish(fig, ax, "mixture curve", "mixture.png")
    novel = [a for a in arms if a["kind"] in ("novel_none", "novel_srp")]
    if novel:
        fig, ax = plt.subplots(figsize=(5, 4))
        pts = [point(a) for a in novel]
        ax.bar([a["label"].split(" (")[0] for a in novel], [p[0] for p in pts],
               yerr=[[p[1] for p in pts], [p[2] for p in pts]], capsize=6,
               color=["#888", "#2a7"][: len(novel)])
        finish(fig, ax, f"novel target {', '.join(novel[0]['eval_objects'])}", "novel.png",
               legend=False)
