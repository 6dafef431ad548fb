"""`craft collect --mode full` end to end with real processes: bags, stages, summary, seeds."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from craft_ros.bags.layout import list_bags, read_sidecar
from craft_ros.bags.reader import verify_bag
from craft_ros.mixing.stillness import StillStats, bag_still_stats
from craft_ros.types import Stage

pytestmark = [pytest.mark.graph, pytest.mark.timeout(900)]  # 2-3 episodes per test

CRAFT = [sys.executable, "-c", "from craft_cli.main import main; main()"]


def collect(out: Path, *extra: str, timeout: float = 400) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CRAFT, "collect", "--mode", "full", "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def two_episodes(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("collect") / "run"
    result = collect(out, "--episodes", "2", "--seed", "0")
    assert result.returncode == 0, result.stderr[-3000:]
    return out


def test_every_episode_verifies_with_srp_pip_srp_stages(two_episodes):
    summary = json.loads((two_episodes / "summary.json").read_text())
    totals = summary["totals"]
    assert totals["episodes"] == 2
    assert totals["worker_exits"] == {"0": "CLEAN"}
    assert len(summary["episodes"]) >= 2
    for row in summary["episodes"]:
        bag = two_episodes / row["bag"]
        if row["status"] != "complete":
            continue
        report = verify_bag(bag)
        assert report.ok, (row["bag"], report.problems)
        s = read_sidecar(bag)
        assert [seg.stage for seg in s.segments] == [Stage.SRP, Stage.PIP, Stage.SRP]
        assert s.score in (0.0, 0.5, 1.0)
        assert s.success == (s.score > 0)  # scored 0.5/1 only after a successful lift
        assert s.instruction
        assert "planning_s" in s.info
        assert "wall_s" in s.info
    assert totals["succeeded"] >= 1


@pytest.mark.timeout(900)  # the first test to use two_episodes pays for its collection
def test_srp_segments_stop_only_between_motions(two_episodes):
    """Each planned path is one profile: inside SRP segments (the episode's still ends, the
    settling before the first motion and the wait after the release, trimmed) the arm stands
    still only at the few rests between requests."""
    total = StillStats(0, 0)
    for row in json.loads((two_episodes / "summary.json").read_text())["episodes"]:
        if row["status"] == "complete":
            total += bag_still_stats(two_episodes / row["bag"], trim_ends=True)
    assert total.frames > 60
    assert total.fraction < 0.05, total


def test_same_seed_gives_same_scene_plan_and_stages(two_episodes, tmp_path):
    result = collect(tmp_path / "again", "--episodes", "1", "--seed", "0")
    assert result.returncode == 0, result.stderr[-3000:]
    first = json.loads((two_episodes / "summary.json").read_text())["episodes"][0]
    again = json.loads((tmp_path / "again" / "summary.json").read_text())["episodes"][0]
    assert first["bag"] == again["bag"]
    a = read_sidecar(two_episodes / first["bag"])
    b = read_sidecar(tmp_path / "again" / again["bag"])
    assert (a.target, a.instruction, a.seed) == (b.target, b.instruction, b.seed)
    assert a.info["grasp_label"] == b.info["grasp_label"]
    assert [s.stage for s in a.segments] == [s.stage for s in b.segments]
    # The sim holds while anything plans or hands over and is paced by whoever waits on it, so
    # the approach (before any contact) repeats to a few physics steps; contact makes the
    # grasp's timing chaotic, so later segments only repeat roughly.
    first_srp_a, first_srp_b = a.segments[0], b.segments[0]
    assert abs((first_srp_a.end_ns - first_srp_a.start_ns)
               - (first_srp_b.end_ns - first_srp_b.start_ns)) < 0.1e9
    total_a, total_b = a.end_ns - a.start_ns, b.end_ns - b.start_ns
    assert abs(total_a - total_b) < 0.15 * total_a


def test_refuses_to_collect_into_a_directory_with_bags(two_episodes):
    result = collect(two_episodes, "--episodes", "1")
    assert result.returncode == 2
    assert "use --resume" in result.stderr
    assert result.stderr.strip().count("\n") == 0


def test_bad_arguments_are_one_line_errors(tmp_path):
    result = collect(tmp_path / "x", "--episodes", "1", "--objects", "unicorn")
    assert result.returncode == 2
    assert "unknown object 'unicorn'" in result.stderr
    assert not (tmp_path / "x").exists()


# Ctrl-C, SIGKILL, SIGHUP, dying nodes and full disks: tests/craft_cli/test_faults.py.


def test_a_collection_that_runs_out_of_scenes_says_why_with_counts(tmp_path):
    # No capsule label lies within 25 deg of straight down: every scene is skipped.
    out = tmp_path / "capsule"
    result = collect(out, "--episodes", "1", "--objects", "pink_capsule", "--grasps",
                     "top_down", "--max-restarts", "0")
    assert result.returncode == 1, result.stderr[-3000:]
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("craft collect: error: the scene budget ran out: 0 of 1 episodes, "
                           "4 scenes skipped, most often: no feasible grasp of pink_capsule, "
                           "most labels not top-down (4 of 4 scenes)"), last
    summary = json.loads((out / "summary.json").read_text())
    assert summary["totals"]["skipped_scenes"] == 4
    assert summary["totals"]["skip_causes"] == {
        "no feasible grasp of pink_capsule, most labels not top-down": 4}
    assert summary["skipped"]["seeds"] == [0, 1, 2, 3]
    assert summary["skipped"]["by_target"] == {"pink_capsule": 4}


def test_srp_scenes_without_a_feasible_approach_leave_no_recorded_attempt(tmp_path):
    # The sampler finds no top-down capsule label: each scene is skipped before it begins.
    out = tmp_path / "srp_capsule"
    result = subprocess.run(
        [*CRAFT, "collect", "--mode", "srp", "--out", str(out), "--episodes", "1",
         "--objects", "pink_capsule", "--grasps", "top_down", "--max-restarts", "0"],
        capture_output=True, text=True, timeout=400)
    assert result.returncode == 1, result.stderr[-3000:]
    assert "the scene budget ran out: 0 of 1 episodes, 4 scenes skipped" in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["totals"]["skipped_scenes"] == 4
    assert summary["skipped"]["by_target"] == {"pink_capsule": 4}
    assert list_bags(out) == []  # no bag, not even a discarded one
