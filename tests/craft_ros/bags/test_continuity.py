"""Holes in periodic streams, from the stamps alone."""

from __future__ import annotations

import numpy as np
import pytest

from craft_ros.bags.continuity import (
    ContinuityTracker,
    Hole,
    find_holes,
    holes_reason,
    stream_period_ns,
)

HZ120 = 1_000_000_000 // 120


def grid(n: int, period: int = HZ120, t0: int = 5_000_000_000) -> list[int]:
    return [t0 + i * period for i in range(n)]


def test_a_regular_stream_has_its_period_and_no_hole():
    stamps = grid(240)
    assert stream_period_ns(stamps) == HZ120
    assert find_holes("/joint_states", stamps) == []


def test_the_sims_30_hz_grid_rounds_to_one_period():
    stamps = [k * 8 * 1_000_000_000 // 240 for k in range(100)]  # 33333333 or 33333334 ns
    assert stream_period_ns(stamps) == pytest.approx(1e9 / 30, abs=1)
    assert find_holes("/camera", stamps) == []


def test_a_cut_span_is_one_hole_naming_its_span_and_count():
    stamps = grid(240)
    cut = stamps[:100] + stamps[150:]  # 50 messages gone
    (hole,) = find_holes("/joint_states", cut)
    assert (hole.start_ns, hole.end_ns) == (stamps[99], stamps[150])
    assert hole.missing == 50
    text = hole.describe(origin_ns=stamps[0])
    assert text.startswith("/joint_states: hole of 425 ms from 0.825 s to 1.250 s")
    assert "50 messages missing at 120 Hz" in text


def test_one_missing_message_is_no_hole_two_are():
    stamps = grid(100)
    assert find_holes("/t", stamps[:50] + stamps[51:]) == []  # a gap of 2 periods
    (hole,) = find_holes("/t", stamps[:50] + stamps[52:])  # 3 periods: over 2.5
    assert hole.missing == 2


def test_jittery_stamps_of_a_real_driver_still_have_a_rate():
    rng = np.random.default_rng(0)
    period = 33_333_333
    stamps = (np.arange(300) * period + rng.normal(0, 2e6, 300)).astype(np.int64)
    assert stream_period_ns(stamps) == pytest.approx(period, rel=0.03)
    assert find_holes("/camera", stamps) == []
    cut = np.concatenate([stamps[:100], stamps[110:]])
    assert len(find_holes("/camera", cut)) == 1


def test_irregular_or_short_streams_are_not_judged():
    rng = np.random.default_rng(1)
    events = np.cumsum(rng.exponential(1e8, 200)).astype(np.int64)
    assert stream_period_ns(events) is None
    assert find_holes("/events", events) == []
    assert stream_period_ns(grid(5)) is None
    assert find_holes("/few", grid(5)) == []


def test_the_start_edge_counts_the_end_edge_only_when_asked():
    stamps = grid(100)
    (lead,) = find_holes("/t", stamps, start_ns=stamps[0] - 10 * HZ120)
    assert lead.start_ns == stamps[0] - 10 * HZ120
    assert find_holes("/t", stamps, start_ns=stamps[0] - HZ120) == []
    (tail,) = find_holes("/t", stamps, end_ns=stamps[-1] + 5 * HZ120)
    assert tail.end_ns == stamps[-1] + 5 * HZ120


def test_tracker_collects_only_its_topics_and_forgets_on_reset():
    tracker = ContinuityTracker(["/a", "/b"])
    stamps = grid(60)
    for t in stamps[:20] + stamps[40:]:
        tracker.add("/a", t)
        tracker.add("/ignored", t)
    for t in stamps:
        tracker.add("/b", t)
    holes = tracker.holes(stamps[0])
    assert [h.topic for h in holes] == ["/a"]
    assert holes_reason(holes, stamps[0]).startswith("data missing: /a: hole of ")
    tracker.reset()
    assert tracker.holes(stamps[0]) == []


def test_reason_names_the_first_hole_and_counts_the_rest():
    holes = [Hole("/a", 0, 10 * HZ120, HZ120), Hole("/b", 0, 10 * HZ120, HZ120)]
    assert holes_reason(holes).endswith("(and 1 more)")
    assert holes_reason([]) == ""
    assert holes[0].to_dict()["missing"] == 9
