"""An SRP study's results: the arms' evaluations paired scene by scene, tested, tabled and
plotted."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from craft_ros.evaluation import (
    fit_log_mixture,
    mcnemar_exact,
    paired_outcomes,
    summarize_trials,
)
from craft_ros.experiment import Arm, ArmKind, evaluation_source, training_source
from craft_ros.types import Split
from runs.experiment_config import ExperimentConfig, eval_splits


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
        for split, _trials in eval_splits(config):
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
    if sweep and len({a["sweep_n1"] for a in sweep}) == 1:  # one point: bars, not a sweep
        fig, ax = plt.subplots(figsize=(5, 4))
        pts = [point(a) for a in sweep]
        colours = {"wo_srp": "#888", "w_srp": "#2a7", "upper": "#27a"}
        ax.bar([a["label"].split(" (")[0] for a in sweep], [p[0] for p in pts],
               yerr=[[p[1] for p in pts], [p[2] for p in pts]], capsize=6,
               color=[colours[a["kind"]] for a in sweep])
        finish(fig, ax, f"N1 = {sweep[0]['sweep_n1']}, 95% Wilson intervals", "sweep.png",
               legend=False)
    elif sweep:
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
