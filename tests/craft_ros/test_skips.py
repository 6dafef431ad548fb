"""Skipped scenes: one file per writer, the latest word per seed, counts by cause."""

from __future__ import annotations

import os
from pathlib import Path

from craft_ros.skips import (
    SkipLog,
    SkippedScene,
    cause_of,
    commonest,
    read_skipped,
    skip_totals,
)
from craft_ros.types import EpisodeKind


def scene(seed: int, cause: str, target: str = "pink_capsule") -> SkippedScene:
    return SkippedScene(seed, target, EpisodeKind.FULL, cause, f"{cause}: details of {seed}")


def test_cause_is_the_part_before_the_details():
    assert cause_of("target not located: no pixel of the colour") == "target not located"
    assert cause_of("no reachable pose (3 tried)") == "no reachable pose"
    assert cause_of("") == "unknown"


def test_a_log_round_trips_through_its_own_file(tmp_path: Path):
    log = SkipLog(tmp_path / "skipped")
    assert log.path is not None
    assert log.add(scene(3, "no feasible grasp"))
    assert log.add(scene(5, "no feasible grasp"))
    assert log.path.parent == tmp_path / "skipped"
    assert read_skipped(tmp_path / "skipped") == [scene(3, "no feasible grasp"),
                                                   scene(5, "no feasible grasp")]
    assert SkipLog(None).path is None
    assert not SkipLog("").add(scene(1, "x"))  # no directory: nothing written, no error
    (tmp_path / "file").write_text("in the way")
    assert not SkipLog(tmp_path / "file" / "skipped").add(scene(1, "x"))  # unwritable: False


def test_torn_lines_are_left_out_and_the_latest_word_on_a_seed_wins(tmp_path: Path):
    d = tmp_path / "skipped"
    d.mkdir()
    (d / "a.jsonl").write_text(scene(3, "old cause").to_json() + "\n{\"seed\": 4, \"targ")
    (d / "b.jsonl").write_text(scene(3, "new cause").to_json() + "\nnot json\n")
    os.utime(d / "a.jsonl", (1, 1))  # a is the older file
    assert read_skipped(d) == [scene(3, "new cause")]
    assert read_skipped(tmp_path / "absent") == []


def test_totals_count_causes_commonest_first_and_leave_out_scenes_done_since():
    scenes = [scene(1, "no feasible grasp"), scene(2, "no feasible grasp"),
              scene(3, "every try discarded", "yellow_duck"), scene(4, "no feasible grasp")]
    totals = skip_totals(scenes, done_seeds={4})
    assert totals["scenes"] == 3
    assert totals["by_cause"] == {"no feasible grasp": 2, "every try discarded": 1}
    assert list(totals["by_cause"]) == ["no feasible grasp", "every try discarded"]
    assert totals["by_target"] == {"pink_capsule": 2, "yellow_duck": 1}
    assert totals["seeds"] == [1, 2, 3]
    assert commonest(totals) == "no feasible grasp (2 of 3 scenes)"
    assert commonest(skip_totals([])) == ""
