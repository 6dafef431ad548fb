"""Progress of a run: the episode index it reads and the one line it prints."""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path
from typing import Any, TextIO

from craft_ros.bags.layout import INDEX
from craft_ros.episode import BagStatus

Row = dict[str, Any]  # a finished item: "status" (a BagStatus value) and "success" at least


def read_index(out: Path) -> list[Row]:
    """The rows of out's episode index (episodes.jsonl); a line being written is skipped."""
    path = out / INDEX
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line being written right now
    return rows


def complete(rows: list[Row]) -> list[Row]:
    """The rows of complete items."""
    return [r for r in rows if r.get("status") == BagStatus.COMPLETE.value]


class ProgressLine:
    """One progress line: done of total (both counting what was done `before` this run
    started, e.g. on --resume), successes, and this run's own rate. On a terminal the line is
    redrawn in place; in a log there is one line per change."""

    def __init__(self, echo: TextIO, total: int, before: int = 0,
                 t0: float | None = None) -> None:
        self.echo = echo
        self.total = total
        self.before = before
        self.t0 = time.monotonic() if t0 is None else t0
        self.last = ""

    def show(self, rows: list[Row], suffix: str = "") -> None:
        """Print the line for these finished rows (suffix: e.g. per-node rates)."""
        done = complete(rows)
        ok = sum(1 for r in done if r.get("success"))
        width = 30
        filled = int(width * min(len(done), self.total) / max(1, self.total))
        rate = (len(done) - self.before) / max(1e-9, (time.monotonic() - self.t0) / 60)
        eta = (self.total - len(done)) / rate if rate > 0 else float("inf")
        pct = f"{100 * ok / len(done):.0f}%" if done else "-"
        line = (f"[{'#' * filled}{'.' * (width - filled)}] {len(done)}/{self.total} episodes, "
                f"{ok} succeeded ({pct})")
        if self.echo.isatty():
            self.echo.write(f"\r{line}, {rate:.1f}/min, ETA {eta:.1f} min{suffix}   ")
        elif line != self.last:
            self.echo.write(f"{line}, {rate:.1f}/min{suffix}\n")  # logs: one line per change
        self.last = line
        self.echo.flush()


def say(echo: TextIO, text: str) -> None:
    """Print, unless the terminal is gone (SIGHUP)."""
    with contextlib.suppress(OSError, ValueError):
        print(text, file=echo, flush=True)
