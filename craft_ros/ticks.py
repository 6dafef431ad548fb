"""Control ticks on robot time (closed-loop lockstep without ROS).

A paced node acts on the first message stamped at or past each point of its grid (multiples of
its period from time zero, so every run meets the same points), and uses only inputs stamped
before the tick: those have surely arrived, whatever the load.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TypeVar

from craft_ros.errors import ConfigError

T = TypeVar("T")


@dataclass
class TickGrid:
    """Which stamps are ticks: the first at or past each multiple of period_ns."""

    period_ns: int
    next_ns: int = 0

    def __post_init__(self) -> None:
        if self.period_ns <= 0:
            raise ConfigError(f"tick period must be > 0 ns, got {self.period_ns}")

    @classmethod
    def at_rate(cls, rate_hz: float) -> TickGrid:
        """The grid of a rate in Hz."""
        return cls(round(1e9 / rate_hz))

    def due(self, stamp_ns: int) -> bool:
        """Whether a message stamped stamp_ns is a tick (and if so, take it)."""
        if stamp_ns < self.next_ns:
            return False
        self.next_ns = (stamp_ns // self.period_ns + 1) * self.period_ns
        return True


def newest_before(stamped: Iterable[tuple[int, T]], stamp_ns: int,
                  since_ns: int = 0) -> T | None:
    """The newest item stamped in [since_ns, stamp_ns), of items in stamp order; None if
    there is none."""
    found = None
    for t, item in stamped:
        if since_ns <= t < stamp_ns:
            found = item
    return found
