"""The sim's step schedule: sim time on an exact grid of physics steps, what is published at
each step, and the pacers the sim must not outrun (back-pressure). Pure: the sim node runs it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass


@dataclass(frozen=True)
class Rates:
    """The sim's rates (Hz): physics, and each stream a divisor of it (clock 0: every step)."""

    physics_hz: int
    clock_hz: int
    joint_state_hz: int
    camera_hz: int


@dataclass(frozen=True)
class Due:
    """What the sim publishes after one physics step."""

    clock: bool
    joints: bool  # joint states and the end-effector pose
    cameras: bool  # both cameras and the ground-truth object markers
    diagnostics: bool  # once per sim second

    @property
    def published(self) -> bool:
        """Whether anything other nodes react to goes out (diagnostics alone do not count)."""
        return self.clock or self.joints or self.cameras


def due_at(step: int, cfg: Rates) -> Due:
    """The sim's publication schedule: every rate a divisor of physics_hz, so each stream
    is on an exact grid of steps (a clock_hz of 0 = every step)."""
    hz = cfg.physics_hz
    return Due(not cfg.clock_hz or step % (hz // cfg.clock_hz) == 0,
               step % (hz // cfg.joint_state_hz) == 0, step % (hz // cfg.camera_hz) == 0,
               step % hz == 0)


def sim_time_ns(steps: int, physics_hz: int) -> int:
    """Sim time after `steps` physics steps: exact at every whole divisor of the rate (24
    steps at 240 Hz are 0.1 s to the nanosecond), so paced nodes meet the sim on a grid."""
    return steps * 1_000_000_000 // physics_hz


@dataclass
class Pacer:
    """A node the sim must not outrun: the sim time it has reached, and when it got there.

    The sim never steps past progress + lead: with a lead of one period of what the pacer
    reacts to, it holds exactly at that pacer's next message until the pacer has acted on it.
    `wall` is when the progress last moved (or was released): a heartbeat repeating the same
    stamp is no progress, so a pacer stuck while the sim holds for it counts as silent.
    """

    topic: str
    lead_ns: int
    progress_ns: int = -1  # -1: not heard from (or released)
    wall: float = 0.0

    def on_progress(self, t: int) -> None:
        """A progress stamp (ns) from the pacer; 0 releases it (it no longer paces)."""
        progress = -1 if t == 0 else max(self.progress_ns, t)
        if progress != self.progress_ns:
            self.progress_ns, self.wall = progress, time.monotonic()

    def behind(self, next_ns: int, step_ns: int) -> bool:
        """Whether stepping to next_ns would take the sim past this live pacer's progress plus
        its lead (half a step of slack absorbs the nanosecond rounding of sim time)."""
        return self.progress_ns >= 0 and next_ns - self.progress_ns > self.lead_ns + step_ns // 2
