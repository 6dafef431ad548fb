"""The whole method in miniature with real processes: collect, mix, train, evaluate, report."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from craft_cli.experiment import ExperimentConfig
from craft_ros.errors import ConfigError
from craft_ros.evaluation import Outcome

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "experiment_ci.yaml"
CRAFT = [sys.executable, "-c", "from craft_cli.main import main; main()"]


@pytest.mark.graph
def test_miniature_experiment_end_to_end(tmp_path):
    out = tmp_path / "exp"
    result = subprocess.run([*CRAFT, "experiment", str(CONFIG), "--out", str(out)],
                            capture_output=True, text=True, timeout=1500)
    assert result.returncode == 0, result.stderr[-4000:]
    results = json.loads((out / "results.json").read_text())
    assert set(results["arms"]) == {"n1_02/wo_srp", "n1_02/w_srp"}
    wo, w = results["arms"]["n1_02/wo_srp"], results["arms"]["n1_02/w_srp"]
    assert (wo["n1"], wo["n2"]) == (2, 0)
    assert (w["n1"], w["n2"]) == (2, 4)
    assert w["p_srp"] == pytest.approx(4 / 6, abs=1e-4)
    for key in ("n1_02/wo_srp", "n1_02/w_srp"):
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
                ["episodes"]} for k in ("n1_02/wo_srp", "n1_02/w_srp")}
    assert bags["n1_02/wo_srp"] < bags["n1_02/w_srp"]
    assert (out / "sweep.png").is_file()
    assert "| w/ SRP (N1=2) | 2 | 4 | 0.67 |" in (out / "results.md").read_text()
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
    from craft_cli.experiment import plot_study, results_table, summarize_study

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
