"""The progress line: counts include earlier runs (--resume), the rate is this run's own."""

from __future__ import annotations

import io
import time

from craft_cli.collect import _progress


def test_a_resumed_run_counts_what_was_done_but_rates_only_its_own_work():
    rows = [{"status": "complete", "success": True}] * 3 + [{"status": "incomplete"}]
    echo = io.StringIO()
    _progress(rows, 4, time.monotonic() - 60.0, echo, [], before=2)
    line = echo.getvalue()
    assert "3/4 episodes, 3 succeeded (100%)" in line
    assert ", 1.0/min" in line  # one episode in this run's minute, not three


def test_one_line_per_change_when_not_a_terminal():
    rows = [{"status": "complete", "success": False}]
    echo, last = io.StringIO(), []
    t0 = time.monotonic()
    _progress(rows, 2, t0, echo, last)
    _progress(rows, 2, t0, echo, last)
    assert echo.getvalue().count("\n") == 1
    assert "1/2 episodes, 0 succeeded (0%)" in echo.getvalue()
