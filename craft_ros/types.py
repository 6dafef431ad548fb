"""Enums shared by every layer: stages, episode kinds, scene splits."""

from __future__ import annotations

from enum import StrEnum


class Stage(StrEnum):
    """Stage tag of a moment in an episode (published on /craft/stage)."""

    IDLE = "IDLE"  # between episodes, or resetting
    SRP = "SRP"  # spatial reasoning phase: moving through the workspace
    PIP = "PIP"  # physical interaction phase: close-range grasp and lift


class EpisodeKind(StrEnum):
    """What an episode contains."""

    FULL = "full"  # SRP, PIP, SRP
    SRP = "srp"  # SRP only, ends at the approach pose
    EVAL = "eval"  # a policy evaluation trial (stages untagged)


class Split(StrEnum):
    """Scene split; each draws from its own seed stream."""

    TRAIN = "train"
    TEST = "test"
    ZEROSHOT = "zeroshot"

    @property
    def stream(self) -> int:
        """Index of this split's independent seed stream."""
        return {Split.TRAIN: 0, Split.TEST: 1, Split.ZEROSHOT: 2}[self]


class PolicyKind(StrEnum):
    """Which policy a checkpoint holds."""

    STATE = "state"  # proprioception and the target's position (the CPU default)
    VISION = "vision"  # camera images and proprioception
