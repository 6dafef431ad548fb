"""The whole method in miniature with real processes: collect, mix, train, evaluate, report."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from craft_ros.evaluation import Outcome

pytestmark = pytest.mark.graph

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "experiment_ci.yaml"


def test_miniature_experiment_end_to_end(tmp_path):
    out = tmp_path / "exp"
    result = subprocess.run(
        [sys.executable, "-c", "from craft_cli.main import main; main()", "experiment",
         str(CONFIG), "--out", str(out)], capture_output=True, text=True, timeout=1500)
    assert result.returncode == 0, result.stderr[-4000:]
    results = json.loads((out / "results.json").read_text())
    assert set(results["arms"]) == {"wo_srp", "w_srp"}
    wo, w = results["arms"]["wo_srp"], results["arms"]["w_srp"]
    assert (wo["n1"], wo["n2"]) == (2, 0)
    assert (w["n1"], w["n2"]) == (2, 4)
    assert w["p_srp"] == pytest.approx(4 / 6)
    for arm in ("wo_srp", "w_srp"):
        overall = results["arms"][arm]["overall"]
        assert overall["trials"] == 2
        lo, hi = overall["ci95"]
        assert 0.0 <= lo <= (overall["success_rate"] or 0.0) <= hi <= 1.0
        manifest = json.loads((out / "mix" / arm / "manifest.json").read_text())
        assert manifest
        assert (out / "runs" / arm / "best.pt").is_file()
        assert (out / "runs" / arm / "loss.png").is_file()
        report = json.loads((out / "eval" / arm / "eval_report.json").read_text())
        assert len(report["trials"]) == 2
        assert report["policy_kind"] == "state"
        assert report["bags"] is False  # experiments record no trial bags unless asked
        for trial in report["trials"]:
            assert trial["episode_id"].startswith("eval_zeroshot_")
            assert trial["outcome"] in {o.value for o in Outcome}
            assert trial["trial_sim_s"] > 0
    assert (out / "success.png").is_file()
    assert "| w/ SRP | 2 | 4 | 0.67 |" in (out / "results.md").read_text()
    assert "w/ SRP" in result.stdout
