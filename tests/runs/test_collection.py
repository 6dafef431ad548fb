"""`craft collect` before any graph starts: the modes it accepts and the grasp-label step."""

from __future__ import annotations

import io

import pytest

from craft_ros.errors import ConfigError
from craft_ros.grasp_cache import SHIPPED_LABELS
from craft_ros.types import EpisodeKind
from runs.collection import CollectConfig, ensure_labels
from tests.conftest import craft_inprocess


def test_eval_mode_is_refused_not_collected_as_srp(tmp_path, capsys):
    code, _, err = craft_inprocess(capsys, "collect", "--mode", "eval", "--episodes", "1",
                                   "--out", tmp_path / "run")
    assert code == 2
    assert "invalid choice: 'eval'" in err
    assert not (tmp_path / "run").exists()
    with pytest.raises(ConfigError, match="--mode eval cannot be collected"):
        CollectConfig(EpisodeKind.EVAL, episodes=1, out=tmp_path / "run")


def test_labels_are_reported_when_annotated_and_silent_on_a_cache_hit(tmp_path):
    config = CollectConfig(EpisodeKind.FULL, episodes=1, out=tmp_path / "run",
                           objects=("black_cube",), grasp_cache=tmp_path / "cache")
    first, second = io.StringIO(), io.StringIO()
    ensure_labels(config, first)  # a novel object: no shipped labels
    ensure_labels(config, second)
    assert first.getvalue().startswith("annotated black_cube: ")
    assert second.getvalue() == ""


def test_seen_objects_get_the_shipped_labels_without_annotating(tmp_path):
    config = CollectConfig(EpisodeKind.FULL, episodes=1, out=tmp_path / "run",
                           grasp_cache=tmp_path / "cache")
    echo = io.StringIO()
    ensure_labels(config, echo)
    assert echo.getvalue() == ""
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == sorted(
        p.name for p in SHIPPED_LABELS.iterdir())
