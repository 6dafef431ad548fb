"""The log-time rule of the bag writer (pure)."""

from __future__ import annotations

from craft_ros.bags.writer import (
    MAX_STAMP_LAG_NS,
    MAX_STAMP_LEAD_NS,
    arrival_ns,
    log_time_ns,
)

S = 1_000_000_000


def test_a_sensor_message_is_logged_at_its_stamp_however_late_it_was_taken():
    assert log_time_ns(10 * S, 10 * S) == 10 * S
    assert log_time_ns(11 * S + 500, 10 * S) == 10 * S  # an executor stall of 1 s
    assert log_time_ns(10 * S, 10 * S + 4_000_000) == 10 * S + 4_000_000  # taken before its tick


def test_stamps_far_from_the_clock_are_not_believed():
    now = 100 * S
    assert log_time_ns(now, now + MAX_STAMP_LEAD_NS + 1) == now
    assert log_time_ns(now, now - MAX_STAMP_LAG_NS - 1) == now
    assert log_time_ns(now, 0) == now
    assert log_time_ns(now, -5) == now


def test_a_clock_message_is_its_own_time_a_sensor_stamp_is_believed_within_bounds():
    assert arrival_ns(3_000_000_000, 4_000_000_000, is_clock=True) == 4_000_000_000
    assert arrival_ns(3_000_000_000, 4_000_000_000, is_clock=False) == 3_000_000_000
    assert arrival_ns(3_000_000_000, 3_100_000_000, is_clock=False) == 3_100_000_000
