"""The progress line: counts include earlier runs (--resume), the rate is this run's own."""

from __future__ import annotations

import io
import time

from runs.progress import ProgressLine


def test_a_resumed_run_counts_what_was_done_but_rates_only_its_own_work():
    rows = [{"status": "complete", "success": True}] * 3 + [{"status": "incomplete"}]
    echo = io.StringIO()
    ProgressLine(echo, 4, before=2, t0=time.monotonic() - 60.0).show(rows)
    line = echo.getvalue()
    assert "3/4 episodes, 3 succeeded (100%)" in line
    assert ", 1.0/min" in line  # one episode in this run's minute, not three


def test_one_line_per_change_when_not_a_terminal():
    rows = [{"status": "complete", "success": False}]
    echo = io.StringIO()
    progress = ProgressLine(echo, 2)
    progress.show(rows)
    progress.show(rows)
    progress.show([*rows, {"status": "complete", "success": True}])
    assert echo.getvalue().count("\n") == 2
    assert "1/2 episodes, 0 succeeded (0%)" in echo.getvalue()
    assert "2/2 episodes, 1 succeeded (50%)" in echo.getvalue()
