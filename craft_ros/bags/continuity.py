"""Holes in a recorded stream: spans where a periodic topic delivered nothing.

A sensor topic (joint states, camera images) arrives on a rate grid; a frozen recorder, an
overflowing queue or a stalled publisher leaves a gap of several periods in the stamps. The
period comes from the stream itself (the median interval, when most intervals agree with it),
so any bag can be checked, ours or not. The recorder checks each episode before it closes the
bag (a bag with a hole is never complete) and `craft bag verify` checks every bag.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

HOLE_PERIODS = 2.5  # a gap longer than this many periods is a hole
MIN_INTERVALS = 8  # fewer intervals than this say nothing about a rate
REGULAR_SHARE = 0.75  # at least this share of intervals within JITTER of the median
JITTER = 0.25
DATA_MISSING = "data missing"  # how a bag's reason starts when it has a hole


@dataclass(frozen=True)
class Hole:
    """A span of one topic without messages: from the last message before it (or the
    episode's start) to the first one after it (or the episode's end)."""

    topic: str
    start_ns: int
    end_ns: int
    period_ns: int

    @property
    def gap_ns(self) -> int:
        """Length of the span."""
        return self.end_ns - self.start_ns

    @property
    def missing(self) -> int:
        """Messages the rate grid expected in the span."""
        return max(1, round(self.gap_ns / self.period_ns) - 1)

    def describe(self, origin_ns: int = 0) -> str:
        """One line: topic, span (seconds from origin_ns), length and what is missing."""
        a, b = (self.start_ns - origin_ns) / 1e9, (self.end_ns - origin_ns) / 1e9
        return (f"{self.topic}: hole of {self.gap_ns / 1e6:.0f} ms from {a:.3f} s to "
                f"{b:.3f} s ({self.missing} messages missing at {1e9 / self.period_ns:.0f} Hz)")

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (for a bag's summary)."""
        return {"topic": self.topic, "start_ns": self.start_ns, "end_ns": self.end_ns,
                "period_ns": self.period_ns, "missing": self.missing}


def stream_period_ns(stamps: Sequence[int] | np.ndarray) -> int | None:
    """The period of a regular stream (median interval between distinct stamps), or None
    when there are too few messages or the intervals do not agree on a rate."""
    t = np.unique(np.asarray(stamps, dtype=np.int64))
    if len(t) < MIN_INTERVALS + 1:
        return None
    d = np.diff(t)
    median = float(np.median(d))
    if median <= 0:
        return None
    if np.mean(np.abs(d - median) <= JITTER * median) < REGULAR_SHARE:
        return None
    return round(median)


def find_holes(topic: str, stamps: Sequence[int] | np.ndarray, period_ns: int | None = None,
               start_ns: int | None = None, end_ns: int | None = None,
               periods: float = HOLE_PERIODS) -> list[Hole]:
    """Every gap of over `periods` periods in a topic's stamps, the edges to start_ns and
    end_ns (an episode's span) included; none for a stream without a rate (period_ns None
    and none found)."""
    t = np.unique(np.asarray(stamps, dtype=np.int64))
    period = period_ns if period_ns is not None else stream_period_ns(t)
    if period is None or period <= 0 or len(t) == 0:
        return []
    edges = np.concatenate([
        [start_ns] if start_ns is not None and start_ns < t[0] else [],
        t,
        [end_ns] if end_ns is not None and end_ns > t[-1] else [],
    ]).astype(np.int64)
    d = np.diff(edges)
    limit = periods * period
    return [Hole(topic, int(edges[i]), int(edges[i + 1]), period)
            for i in np.flatnonzero(d > limit)]


class ContinuityTracker:
    """The stamps of each tracked topic since the episode began; its holes at the end."""

    def __init__(self, topics: Iterable[str]) -> None:
        self.topics = frozenset(topics)
        self._stamps: dict[str, list[int]] = {}

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        self._stamps = {}

    def add(self, topic: str, stamp_ns: int) -> None:
        """One message of a tracked topic (others are ignored)."""
        if topic in self.topics:
            self._stamps.setdefault(topic, []).append(stamp_ns)

    def holes(self, start_ns: int) -> list[Hole]:
        """Holes of every tracked topic that delivered a rate's worth since start_ns (the
        gap from start_ns to its first message included; see bags.reader.stream_holes for
        why the end is not checked)."""
        out: list[Hole] = []
        for topic in sorted(self._stamps):
            out += find_holes(topic, self._stamps[topic], start_ns=start_ns)
        return out


def holes_reason(holes: Sequence[Hole], origin_ns: int = 0) -> str:
    """One line for a bag's `interrupted` reason: the first hole and how many more."""
    if not holes:
        return ""
    more = f" (and {len(holes) - 1} more)" if len(holes) > 1 else ""
    return f"{DATA_MISSING}: {holes[0].describe(origin_ns)}{more}"
