"""Scoring and statistics of closed-loop trials: the paper's score, intervals, paired tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from craft_ros.evaluation import (
    RELEASE_HOLD_NS,
    Outcome,
    ReleaseWatch,
    TraceRecorder,
    TrialTrace,
    fit_log_mixture,
    mcnemar_exact,
    paired_outcomes,
    placement_score,
    score_trial,
    summarize_trials,
    wilson_interval,
)
from craft_ros.geometry import Pose
from craft_ros.workspace import TRAY

IN_TRAY = (TRAY.centre[0], TRAY.centre[1], 0.02)
OFF_TRAY = (0.5, 0.2, 0.02)


def trace(target_path: list[tuple[float, float, float]], closes: bool = True) -> TrialTrace:
    tgt = np.array(target_path, float)
    ee = tgt + np.array([0.0, 0.0, 0.01])
    grip = np.full(len(tgt), 0.02 if closes else 0.08)
    other = np.tile(np.array([[0.6, 0.3, 0.02]]), (len(tgt), 1))
    return TrialTrace("yellow_can", ee, grip, {"yellow_can": tgt, "red_cube": other})


def test_the_paper_score_is_one_placed_half_dropped_zero_not_lifted():
    tx, ty = TRAY.centre
    placed = trace([(0.5, 0.0, 0.03), (0.5, 0.0, 0.2), (tx, ty, 0.03)])
    dropped = trace([(0.5, 0.0, 0.03), (0.5, 0.0, 0.2), (0.5, 0.2, 0.03)])
    stuck = trace([(0.5, 0.0, 0.03), (0.5, 0.0, 0.03)])
    assert score_trial(placed)[:2] == (1.0, Outcome.SUCCESS)
    assert score_trial(dropped)[:2] == (0.5, Outcome.SUCCESS)
    assert score_trial(stuck)[:2] == (0.0, Outcome.INACCURATE_GRASP)


def test_wilson_interval_matches_the_formula_and_brackets_the_rate():
    lo, hi = wilson_interval(81, 100)
    assert lo == pytest.approx(0.7222, abs=1e-3)
    assert hi == pytest.approx(0.8750, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    assert wilson_interval(0, 10)[0] == 0.0
    assert wilson_interval(10, 10)[1] == 1.0


def test_summary_counts_placed_separately_from_lifted():
    rows = [{"object": "a", "success": True, "score": 1.0, "outcome": "success"},
            {"object": "a", "success": True, "score": 0.5, "outcome": "success"},
            {"object": "b", "success": False, "score": 0.0, "outcome": "stuck"},
            {"object": "b", "success": True, "score": 1.0, "outcome": "success"}]
    s = summarize_trials(rows)
    overall = s["overall"]
    assert overall["successes"] == 3
    assert overall["placed"] == 2
    assert overall["placed_rate"] == 0.5  # type: ignore[index]
    assert overall["placed_ci95"] == list(wilson_interval(2, 4))  # type: ignore[index]
    assert overall["mean_score"] == pytest.approx(0.625)  # type: ignore[index]
    assert s["per_object"]["b"]["placed"] == 1  # type: ignore[index]
    assert s["outcomes"]["stuck"] == 1  # type: ignore[index]


def test_mcnemar_exact_is_the_two_sided_binomial_test_on_discordant_pairs():
    assert mcnemar_exact(10, 2) == pytest.approx(2 * (1 + 12 + 66) / 4096)
    assert mcnemar_exact(0, 6) == pytest.approx(2 / 64)
    assert mcnemar_exact(5, 5) == 1.0
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(3, 9) == mcnemar_exact(9, 3)
    with pytest.raises(ValueError, match="discordant counts"):
        mcnemar_exact(-1, 2)


def test_paired_outcomes_count_only_the_scenes_both_arms_ran():
    first = {1: True, 2: True, 3: False, 4: False, 5: True}
    second = {1: True, 2: False, 3: True, 4: False, 6: True}
    assert paired_outcomes(first, second) == {"pairs": 4, "both": 1, "only_first": 1,
                                              "only_second": 1, "neither": 1}


def test_the_mixture_law_fit_recovers_k_and_b():
    ps = [0.0, 0.33, 0.5, 0.67, 0.8]
    rates = [0.3 - 0.12 * math.log(1 - p) for p in ps]
    k, b = fit_log_mixture(ps, rates)
    assert (k, b) == (pytest.approx(-0.12), pytest.approx(0.3))
    with pytest.raises(ValueError, match="two distinct"):
        fit_log_mixture([0.5, 0.5], [0.1, 0.2])
    with pytest.raises(ValueError, match="two distinct"):
        fit_log_mixture([0.0, 1.0], [0.1, 0.2])


def test_placement_score_is_the_papers() -> None:
    assert placement_score(IN_TRAY) == 1.0
    assert placement_score(OFF_TRAY) == 0.5


def test_release_watch_ends_a_trial_only_after_a_held_release_in_the_box() -> None:
    watch = ReleaseWatch()
    assert not watch.released(1_000, IN_TRAY, 0.08)
    assert not watch.released(1_000 + RELEASE_HOLD_NS, IN_TRAY, 0.08)  # not longer yet
    assert not watch.released(2_000 + RELEASE_HOLD_NS, IN_TRAY, 0.03)  # closed again: reset
    assert not watch.released(3_000 + RELEASE_HOLD_NS, IN_TRAY, 0.08)
    assert watch.released(4_000 + 2 * RELEASE_HOLD_NS, IN_TRAY, 0.08)
    assert not ReleaseWatch().released(10**12, OFF_TRAY, 0.08)


def test_a_recorded_trace_scores_a_lift_into_the_box() -> None:
    rec = TraceRecorder.of("red_cube", ["red_cube", "blue_cube"])
    path = np.linspace((0.5, 0.0, 0.02), (*IN_TRAY[:2], 0.12), 20)
    for i, p in enumerate(path):
        target = (float(p[0]), float(p[1]), float(p[2]) if i < 19 else 0.02)
        rec.add(target, 0.04, {"red_cube": Pose(target), "blue_cube": Pose((0.4, 0.1, 0.02))})
    trace = rec.trace()
    assert trace.ee.shape == (20, 3)
    assert trace.objects["blue_cube"].shape == (20, 3)
    score, outcome, facts = score_trial(trace)
    assert (score, outcome) == (1.0, Outcome.SUCCESS)
    assert facts["lift_m"] >= 0.05
