"""configs/demo.yaml stays small enough for `make demo` (< 20 min on 2 cores) and still
informative; a bad demo config is one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from craft_ros.errors import ConfigError
from craft_ros.types import Split
from runs.demo_config import BUDGET_MIN, MIN_SEEN_TRIALS, DemoConfig

SHIPPED = Path(__file__).resolve().parents[2] / "configs" / "demo.yaml"


def test_the_shipped_demo_fits_its_budget_and_its_interval_says_something():
    c = DemoConfig.load(SHIPPED)
    assert c.estimate_minutes() < BUDGET_MIN <= 18
    assert len(c.tasks) * c.full_episodes <= 24  # full-stage episodes: the dearest step
    assert len(c.tasks) * c.srp_episodes <= 16
    assert c.train_steps <= 4000  # three policies train
    assert MIN_SEEN_TRIALS <= c.seen_trials <= 50
    assert c.seen_split is Split.TEST
    assert c.srp_trials <= 25
    assert c.workers == 2
    # The SRP comparison draws its full-stage episodes from the demo's own.
    e = c.experiment()
    assert e.n1 == (c.srp_n1,)
    assert c.srp_n1 <= c.full_episodes
    assert e.arms == ("wo_srp", "w_srp")
    assert e.eval_trials == c.srp_trials
    assert (Path(__file__).resolve().parents[2] / c.study / "results.json").is_file()


def test_a_bigger_demo_is_estimated_dearer():
    c = DemoConfig()
    assert DemoConfig(full_episodes=30).estimate_minutes() > c.estimate_minutes() + 5


@pytest.mark.parametrize(("text", "match"), [
    ("seen_trials: 10\n", r"bad.yaml: seen_trials must be >= 30 .*, got 10$"),
    ("srp_n1: 12\n", r"bad.yaml: srp_n1 \(12\) cannot exceed full_episodes \(10\)"),
    ("tasks: [no_such_thing]\n", r"bad.yaml: .*no_such_thing"),
    ("tasks: []\n", r"bad.yaml: tasks must name at least one seen object$"),
    ("train_steps: 0\n", r"bad.yaml: train_steps must be >= 1, got 0$"),
    ("seen_split: sideways\n", r"bad.yaml: seen_split must be one of .*'sideways'$"),
    ("episodes: 5\n", r"bad.yaml: unknown keys \['episodes'\]$"),
    ("- 1\n", r"bad.yaml: top level must be a mapping$"),
    ("tasks: [a\n", r"bad.yaml: invalid YAML$"),
])
def test_a_bad_demo_config_is_one_line(tmp_path, text, match):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match=match) as e:
        DemoConfig.load(bad)
    assert "\n" not in str(e.value)


def test_a_missing_demo_config_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        DemoConfig.load(tmp_path / "none.yaml")
