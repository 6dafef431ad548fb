"""The demo's steps: each runs once, a rerun skips those with a record and continues at the
first without; its figures and its `craft experiment` config (no graphs)."""

from __future__ import annotations

import io
import json

import pytest

from craft_ros.report import Artefact, StepReport
from launch_py.graphs import replay_graph
from runs.demo import DemoError, Step, experiment_yaml, run_steps
from runs.demo_config import DemoConfig
from runs.demo_plots import KindCost, MixBar, Rate, cost_plot, mix_plot, srp_plot, summary_plot
from runs.errors import RunError
from runs.experiment_config import ExperimentConfig


def _steps(calls: list[str], fail: str = "") -> list[Step]:
    def make(key: str) -> Step:
        def run() -> StepReport:
            calls.append(key)
            if key == fail:
                raise RunError("interrupted by the user")
            return StepReport(key, key.title(), f"{key}: done", artefacts=(Artefact("x", "x"),))
        return Step(key, f"the {key} step", run)
    return [make(k) for k in ("collect", "train", "export")]


def test_a_rerun_skips_recorded_steps_and_continues_at_the_first_without(tmp_path):
    calls: list[str] = []
    echo = io.StringIO()
    with pytest.raises(DemoError, match=r"step 2/3 \(the train step\) stopped: interrupted by "
                                        r"the user; rerun the demo to continue$"):
        run_steps(_steps(calls, fail="train"), tmp_path, echo)
    assert calls == ["collect", "train"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["collect.json"]
    assert echo.getvalue() == "[demo] 1/3 collect: done\n"
    echo = io.StringIO()
    reports = run_steps(_steps(calls), tmp_path, echo)
    assert calls == ["collect", "train", "train", "export"]  # collect is not run again
    assert [r.key for r in reports] == ["collect", "train", "export"]
    assert echo.getvalue().splitlines() == ["[demo] 1/3 collect: done (done before)",
                                            "[demo] 2/3 train: done", "[demo] 3/3 export: done"]
    recorded = json.loads((tmp_path / "train.json").read_text())
    assert StepReport.from_dict(recorded) == reports[1]
    assert reports[1].wall_s >= 0
    echo = io.StringIO()
    run_steps(_steps(calls), tmp_path, echo)  # everything recorded: nothing runs
    assert calls == ["collect", "train", "train", "export"]
    assert all(line.endswith("(done before)") for line in echo.getvalue().splitlines())


def test_the_comparison_is_a_config_craft_experiment_loads(tmp_path):
    config = DemoConfig().experiment()
    path = tmp_path / "experiment.yaml"
    path.write_text(experiment_yaml(config))
    assert ExperimentConfig.load(path) == config


def test_the_replay_graph_replays_into_a_recorder():
    g = replay_graph("/bags/ep", "/out", 0.0)
    assert [n.name for n in g.nodes] == ["recorder", "replay"]
    assert g.node("replay").parameters == {"bag": "/bags/ep", "rate": 0.0}
    assert g.node("recorder").parameters == {"out_dir": "/out"}
    assert g.node("replay").use_sim_time is False  # it publishes /clock


def test_the_figures_are_written(tmp_path):
    costs = [KindCost("full-stage", 20, 14.0, 6.7, 21.0), KindCost("SRP-only", 12, 6.0, 2.5, 8.0)]
    rate = Rate("all", 33, 40, 0.68, 0.91)
    assert rate.text() == "33/40 = 0.82 [0.68, 0.91]"
    groups = [("demo", Rate("w/o", 5, 20, 0.1, 0.5), Rate("w/", 6, 20, 0.1, 0.5))]
    for path in (cost_plot(tmp_path / "cost.png", costs),
                 mix_plot(tmp_path / "mix.png", [MixBar("seen", 20, 0, 0.0),
                                                 MixBar("w/ SRP", 6, 12, 0.67)]),
                 srp_plot(tmp_path / "srp.png", groups),
                 summary_plot(tmp_path / "summary.png", costs, [rate], "seen", 0.7, groups)):
        assert path.read_bytes().startswith(b"\x89PNG")
