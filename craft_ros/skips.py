"""Scenes a collection skipped without a complete episode, and why.

Each task manager appends one line per skipped scene to a file of its own (host and pid in the
name: no two writers share a file, on one machine or on a cluster's shared directory);
`craft collect` counts them by cause in summary.json and names the commonest when the scene
budget runs out.
"""

from __future__ import annotations

import os
import socket
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from craft_ros.atomic import append_line
from craft_ros.codec import CodecError, Message
from craft_ros.types import EpisodeKind

SKIPPED_DIR = "skipped"  # in a collection's output directory


@dataclass(frozen=True)
class SkippedScene(Message):
    """One scene given up on: its seed and target, the whole reason and its cause (the part
    that repeats from scene to scene, for counting)."""

    seed: int
    target: str
    kind: EpisodeKind
    cause: str
    reason: str


def cause_of(reason: str) -> str:
    """The countable part of a reason: up to its first ':' or '(' ("target not located: no
    pixel ..." -> "target not located")."""
    for mark in (":", "("):
        reason = reason.split(mark, 1)[0]
    return reason.strip() or "unknown"


class SkipLog:
    """Appends this process's skipped scenes to DIR/HOST-PID.jsonl (nothing without DIR)."""

    def __init__(self, directory: str | Path | None) -> None:
        self.path = (Path(directory) / f"{socket.gethostname()}-{os.getpid()}.jsonl"
                     if directory else None)

    def add(self, scene: SkippedScene) -> bool:
        """Record one skipped scene (durably: the line survives a crash of the graph); False
        if it could not be written (a full disk: the collection goes on, the count is short)."""
        if self.path is None:
            return False
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            append_line(self.path, scene.to_json())
        except OSError:
            return False
        return True


def read_skipped(directory: Path) -> list[SkippedScene]:
    """Every scene skipped into directory, the latest word on each seed (a resume may try a
    skipped scene again); torn or foreign lines are left out."""
    latest: dict[tuple[str, int], SkippedScene] = {}
    files = sorted(directory.glob("*.jsonl"), key=lambda p: p.stat().st_mtime) \
        if directory.is_dir() else []
    for f in files:
        for line in f.read_text(errors="replace").splitlines():
            try:
                s = SkippedScene.from_json(line)
            except CodecError:
                continue
            latest[(s.kind.value, s.seed)] = s
    return sorted(latest.values(), key=lambda s: (s.kind.value, s.seed))


def skip_totals(scenes: Iterable[SkippedScene], done_seeds: Iterable[int] = ()) -> dict[str, Any]:
    """summary.json's account of skipped scenes (those that later got a complete episode left
    out): how many, and how many per cause and per target, commonest first."""
    done = set(done_seeds)
    left = [s for s in scenes if s.seed not in done]
    by_cause = Counter(s.cause for s in left)
    by_target = Counter(s.target for s in left)
    return {"scenes": len(left),
            "by_cause": dict(by_cause.most_common()),
            "by_target": dict(by_target.most_common()),
            "seeds": [s.seed for s in left]}


def commonest(totals: dict[str, Any]) -> str:
    """"CAUSE (N of M scenes)" for the commonest cause, or "" when nothing was skipped."""
    causes = totals.get("by_cause") or {}
    if not causes:
        return ""
    cause, n = next(iter(causes.items()))
    return f"{cause} ({n} of {totals['scenes']} scenes)"

