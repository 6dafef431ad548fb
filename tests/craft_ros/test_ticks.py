"""Control ticks on robot time: the grid and the inputs a tick may use."""

from __future__ import annotations

import pytest

from craft_ros.errors import ConfigError
from craft_ros.ticks import TickGrid, newest_before


def test_ticks_fall_on_the_grid_from_time_zero_whatever_the_first_stamp():
    joint_stamps = [k * 1_000_000_000 // 30 for k in range(1, 31)]  # 30 Hz, exact sim time
    grid = TickGrid.at_rate(10)
    ticks = [t for t in joint_stamps if grid.due(t)]
    # The first stamp seen is a tick (the node is heard from at once), then the grid.
    assert ticks == [33_333_333, *(k * 100_000_000 for k in range(1, 11))]
    late = TickGrid.at_rate(10)
    assert [t for t in joint_stamps[4:] if late.due(t)] == [166_666_666, *ticks[2:]]


def test_off_the_grid_a_tick_is_the_first_stamp_past_each_point():
    period = 142_857_143  # 7 Hz
    grid = TickGrid.at_rate(7)
    stamps = [k * 1_000_000_000 // 30 for k in range(0, 31)]
    ticks = [t for t in stamps if grid.due(t)]
    points = [k * period for k in range(1, 7)]
    assert ticks == [0, *(min(t for t in stamps if t >= p) for p in points)]
    assert not grid.due(ticks[-1])  # a stamp is a tick once


def test_a_tick_uses_the_newest_input_stamped_before_it_and_not_before_since():
    detections = [(0, "a"), (500, "b"), (1000, "c")]
    assert newest_before(detections, 1000) == "b"  # the frame of the tick itself: not yet
    assert newest_before(detections, 1001) == "c"
    assert newest_before(detections, 400, since_ns=100) is None
    assert newest_before([], 10) is None


def test_a_period_must_be_positive():
    with pytest.raises(ConfigError, match=r"^tick period must be > 0 ns, got 0$"):
        TickGrid(0)
