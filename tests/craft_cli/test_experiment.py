"""The whole method in miniature with real processes: collect, mix, train, evaluate, report."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from craft_ros.errors import ConfigError
from craft_ros.evaluation import Outcome
from runs.experiment_config import ExperimentConfig

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "experiment_ci.yaml"
CRAFT = [sys.executable, "-c", "from craft_cli.main import main; main()"]


@pytest.mark.graph
def test_miniature_experiment_end_to_end(tmp_path):
    out = tmp_path / "exp"
    result = subprocess.run([*CRAFT, "experiment", str(CONFIG), "--out", str(out)],
                            capture_output=True, text=True, timeout=1500)
    assert result.returncode == 0, result.stderr[-4000:]
    results = json.loads((out / "results.json").read_text())
    assert set(results["arms"]) == {"n1_01/wo_srp", "n1_01/w_srp"}
    wo, w = results["arms"]["n1_01/wo_srp"], results["arms"]["n1_01/w_srp"]
    assert (wo["n1"], wo["n2"]) == (1, 0)
    assert (w["n1"], w["n2"]) == (1, 2)
    assert w["p_srp"] == pytest.approx(2 / 3, abs=1e-4)
    for key in ("n1_01/wo_srp", "n1_01/w_srp"):
        overall = results["arms"][key]["splits"]["zeroshot"]["overall"]
        assert overall["trials"] == 2
        lo, hi = overall["placed_ci95"]
        assert 0.0 <= lo <= overall["placed_rate"] <= hi <= 1.0
        assert json.loads((out / "mix" / key / "manifest.json").read_text())
        assert (out / "runs" / key / "seed0" / "best.pt").is_file()
        assert (out / "runs" / key / "seed0" / "loss.png").is_file()
        report = json.loads((out / "eval" / key / "seed0" / "zeroshot" /
                             "eval_report.json").read_text())
        assert len(report["trials"]) == 2
        assert report["policy_kind"] == "state"
        assert report["bags"] is False  # experiments record no trial bags unless asked
        for trial in report["trials"]:
            assert trial["episode_id"].startswith("eval_zeroshot_")
            assert trial["outcome"] in {o.value for o in Outcome}
            assert trial["trial_sim_s"] > 0
    # Both arms ran the same scenes: every trial is paired.
    (comparison,) = results["comparisons"]
    assert comparison["pairs"] == 2
    assert comparison["both"] + comparison["only_first"] + comparison["only_second"] \
        + comparison["neither"] == 2
    assert 0.0 <= comparison["mcnemar_p"] <= 1.0
    # The w/ SRP arm trained on the w/o arm's full-stage episodes plus SRP ones.
    bags = {k: {e["bag"] for e in json.loads((out / "mix" / k / "manifest.json").read_text())
                ["episodes"]} for k in ("n1_01/wo_srp", "n1_01/w_srp")}
    assert bags["n1_01/wo_srp"] < bags["n1_01/w_srp"]
    assert (out / "sweep.png").is_file()
    assert "| w/ SRP (N1=1) | 1 | 2 | 0.67 |" in (out / "results.md").read_text()
    assert "w/ SRP" in result.stdout
    # Rerun: every step's output exists, so nothing runs again and the results are the same.
    again = subprocess.run([*CRAFT, "experiment", str(CONFIG), "--out", str(out)],
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "collecting" not in again.stderr
    assert "training" not in again.stderr
    assert json.loads((out / "results.json").read_text())["arms"] == results["arms"]


def test_configs_in_the_repository_load(tmp_path):
    for path in sorted(CONFIG.parent.glob("experiment*.yaml")):
        config = ExperimentConfig.load(path)
        assert config.design().arms()
    bad = tmp_path / "bad.yaml"
    bad.write_text("tasks: [yellow_can]\nn1: [5]\narms: [mixture]\n")
    with pytest.raises(ConfigError, match="arms must be among"):
        ExperimentConfig.load(bad)
    bad.write_text("tasks: [yellow_can]\nn1: 5\nnovel: yellow_can\n")
    with pytest.raises(ConfigError, match="must not be a task"):
        ExperimentConfig.load(bad)
    bad.write_text("tasks: [yellow_can]\nn1: 5\nreference_trials: 10\n")
    with pytest.raises(ConfigError, match="reference_split and reference_trials"):
        ExperimentConfig.load(bad)
    bad.write_text("tasks: [yellow_can]\nn1: 5\nshift_m: -0.1\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: shift_m must be >= 0, got -0.1$"):
        ExperimentConfig.load(bad)


def test_the_study_summary_pairs_scenes_tests_and_fits(tmp_path):
    """summarize_study on evaluation reports written as `craft eval` writes them."""
    from runs.study import plot_study, results_table, summarize_study

    config = ExperimentConfig(tasks=("yellow_can",), n1=(5,), arms=("wo_srp", "w_srp"),
                              mixture_total=10, mixture_p=(0.0, 0.5), eval_trials=20)
    arms = config.design().arms()
    placed = {"n1_05/wo_srp": 4, "n1_05/w_srp": 14, "mixture/p_00": 6, "mixture/p_50": 9}
    for arm in arms:
        trials = [{"seed": 100_000 + i, "object": "yellow_can", "score": 1.0 if i < placed[arm.key]
                   else 0.0, "success": i < placed[arm.key], "outcome": "success"
                   if i < placed[arm.key] else "stuck"} for i in range(20)]
        d = tmp_path / "eval" / arm.key / "seed0" / "zeroshot"
        d.mkdir(parents=True)
        (d / "eval_report.json").write_text(json.dumps({"trials": trials}))
    results = summarize_study(config, arms, tmp_path)
    (comparison,) = results["comparisons"]
    assert (comparison["pairs"], comparison["only_first"], comparison["only_second"]) == (20, 0, 10)
    assert comparison["difference"] == pytest.approx(0.5)
    assert comparison["goal_met"] is True
    assert comparison["mcnemar_p"] == pytest.approx(2 / 1024, abs=1e-5)
    fit = results["mixture_fit"]
    assert fit["p_srp"] == [0.0, 0.5]
    assert fit["placed_rate"] == [0.3, 0.45]
    table = results_table(results)
    assert "| w/ SRP (N1=5) | 5 | 10 | 0.67 | yellow_can | 0.70 [" in table
    assert "| N1=5 | 20 | 0 | 10 | 0.002 | +0.50 | yes | met |" in table
    plot_study(results, tmp_path)
    assert (tmp_path / "sweep.png").is_file()
    assert (tmp_path / "mixture.png").is_file()


def test_a_shared_arm_reports_its_source_run_and_point_trials_apply_off_the_headline(tmp_path):
    from craft_ros.experiment import evaluation_source
    from runs.experiment_config import eval_splits
    from runs.study import results_table, summarize_study

    config = ExperimentConfig(tasks=("yellow_can",), n1=(5,), mixture_total=15,
                              mixture_p=(0.0, 0.67), eval_trials=20, point_trials=10)
    design = config.design()
    arms = design.arms()
    # Trials per arm as run: a shared arm runs its source's evaluation.
    trials = {a.key: eval_splits(config, design, evaluation_source(a, arms))[0][1] for a in arms}
    assert trials == {"n1_05/wo_srp": 20, "n1_05/w_srp": 20, "n1_05/upper": 10,
                      "mixture/p_00": 10, "mixture/p_67": 20}
    placed = {"n1_05/wo_srp": 4, "n1_05/w_srp": 14, "n1_05/upper": 7}
    for arm in arms:  # only the arms that run an evaluation have a report
        if evaluation_source(arm, arms) is not arm:
            continue
        n = trials[arm.key]
        rows = [{"seed": 100_000 + i, "object": "yellow_can",
                 "score": float(i < placed[arm.key]), "success": i < placed[arm.key],
                 "outcome": "success" if i < placed[arm.key] else "stuck"} for i in range(n)]
        d = tmp_path / "eval" / arm.key / "seed0" / "zeroshot"
        d.mkdir(parents=True)
        (d / "eval_report.json").write_text(json.dumps({"trials": rows}))
    results = summarize_study(config, arms, tmp_path)
    p00 = results["arms"]["mixture/p_00"]
    assert p00["evaluated_as"] == p00["trained_as"] == "n1_05/upper"
    assert p00["splits"]["zeroshot"]["overall"]["placed_rate"] == pytest.approx(0.7)
    assert results["arms"]["mixture/p_67"]["splits"]["zeroshot"]["overall"]["trials"] == 20
    assert results["mixture_fit"]["placed_rate"] == [0.7, 0.7]
    assert "| p_srp=0.00 (the n1_05/upper run) | 15 | 0 |" in results_table(results)


def test_val_fraction_is_validated_and_off_by_default(tmp_path):
    assert ExperimentConfig(tasks=("yellow_can",), n1=(5,)).val_fraction == 0.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("tasks: [yellow_can]\nn1: 5\nval_fraction: 0.5\n")
    with pytest.raises(ConfigError, match=r"val_fraction must be in \[0, 0.5\), got 0.5$"):
        ExperimentConfig.load(bad)
