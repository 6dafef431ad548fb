"""Scoring closed-loop trials: the paper's score, failure classes, and confidence intervals."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from craft_ros.geometry import Pose, Vec3
from craft_ros.workspace import TRAY

FloatArray = NDArray[np.float64]
LIFT_M = 0.05
NEAR_M = 0.10
RELEASED_WIDTH_M = 0.06  # fingertips open wider than this: the gripper let go
RELEASE_HOLD_NS = 500_000_000  # placed and released this long (sim time): the trial is over


class Outcome(StrEnum):
    """How a trial ended (the paper's failure analysis classes, plus success)."""

    SUCCESS = "success"  # target lifted >= 5 cm (score 1 placed in the box, 0.5 dropped)
    WRONG_OBJECT = "wrong_object"  # another object was lifted or pushed away
    INACCURATE_GRASP = "inaccurate_grasp_pose"  # reached and closed on the target, no lift
    STUCK = "stuck"  # reached the target but never closed, or barely moved at all
    NOT_LOCATED = "target_not_located"  # never came within 10 cm of the target


@dataclass(frozen=True)
class TrialTrace:
    """What the referee saw during one trial (ground truth, sampled over time)."""

    target: str
    ee: FloatArray  # (T, 3) TCP positions
    gripper: FloatArray  # (T,) fingertip opening
    objects: Mapping[str, FloatArray]  # name -> (T, 3) positions


def placement_score(position: Vec3) -> float:
    """The paper's score of a target that was lifted: 1 if it ended in the box, 0.5 if it was
    dropped elsewhere."""
    return 1.0 if TRAY.contains(*position) else 0.5


@dataclass
class TraceRecorder:
    """Collects a trial's ground-truth samples into a TrialTrace."""

    target: str
    ee: list[Vec3] = field(default_factory=list)
    gripper: list[float] = field(default_factory=list)
    objects: dict[str, list[Vec3]] = field(default_factory=dict)

    @staticmethod
    def of(target: str, names: Sequence[str]) -> TraceRecorder:
        """An empty trace of the objects named (those present when the trial starts)."""
        return TraceRecorder(target, objects={n: [] for n in names})

    def add(self, ee: Vec3, gripper: float, poses: Mapping[str, Pose]) -> None:
        """One sample: the TCP position, the fingertip opening, every object's pose."""
        self.ee.append(ee)
        self.gripper.append(gripper)
        for n, track in self.objects.items():
            track.append(poses[n].position)

    def trace(self) -> TrialTrace:
        """The samples as arrays."""
        return TrialTrace(self.target, np.array(self.ee), np.array(self.gripper),
                          {n: np.array(p) for n, p in self.objects.items()})


@dataclass
class ReleaseWatch:
    """Ends a trial early: the target in the box with the gripper open for RELEASE_HOLD_NS."""

    since_ns: int | None = None

    def released(self, stamp_ns: int, target: Vec3, gripper: float) -> bool:
        """Feed one sample (sim time, target position, opening); whether the trial is over."""
        if TRAY.contains(*target) and gripper > RELEASED_WIDTH_M:
            self.since_ns = self.since_ns or stamp_ns
            return stamp_ns - self.since_ns > RELEASE_HOLD_NS
        self.since_ns = None
        return False


def score_trial(trace: TrialTrace) -> tuple[float, Outcome, dict[str, float]]:
    """The paper's score (1 / 0.5 / 0), the outcome class, and the numbers behind it."""
    tgt = trace.objects[trace.target]
    lift = float(np.max(tgt[:, 2] - tgt[0, 2]))
    final = (float(tgt[-1, 0]), float(tgt[-1, 1]), float(tgt[-1, 2]))
    closest = float(np.min(np.linalg.norm(trace.ee - tgt, axis=1)))
    closed = bool(np.any(trace.gripper < 0.07))
    path = float(np.sum(np.linalg.norm(np.diff(trace.ee, axis=0), axis=1)))
    disturbed = max((float(max(np.max(p[:, 2] - p[0, 2]),
                               np.linalg.norm(p[-1, :2] - p[0, :2])))
                     for n, p in trace.objects.items() if n != trace.target), default=0.0)
    facts = {"lift_m": lift, "closest_m": closest, "path_m": path, "other_moved_m": disturbed}
    if lift >= LIFT_M:
        return placement_score(final), Outcome.SUCCESS, facts
    if disturbed > LIFT_M:
        return 0.0, Outcome.WRONG_OBJECT, facts
    if closest > NEAR_M:
        return 0.0, (Outcome.STUCK if path < 0.05 else Outcome.NOT_LOCATED), facts
    return 0.0, (Outcome.INACCURATE_GRASP if closed else Outcome.STUCK), facts


def wilson_interval(successes: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success proportion (successes may be fractional)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize_trials(rows: Sequence[Mapping[str, object]]) -> dict[str, object]:
    """Per-object and overall success, mean score and failure classes of trial rows
    (each with "object", "success", "score", "outcome")."""
    def block(sel: Sequence[Mapping[str, object]]) -> dict[str, object]:
        n = len(sel)
        k = sum(1 for r in sel if r["success"])
        lo, hi = wilson_interval(k, n)
        scores = [float(r["score"]) for r in sel]  # type: ignore[arg-type]
        placed = sum(1 for s in scores if s >= 1.0)
        return {"trials": n, "successes": k, "success_rate": k / n if n else None,
                "ci95": [lo, hi], "mean_score": sum(scores) / n if n else None,
                "placed": placed, "placed_rate": placed / n if n else None,
                "placed_ci95": list(wilson_interval(placed, n))}

    objects = sorted({str(r["object"]) for r in rows})
    outcomes = {o.value: sum(1 for r in rows if r["outcome"] == o.value) for o in Outcome}
    return {"overall": block(rows),
            "per_object": {o: block([r for r in rows if r["object"] == o]) for o in objects},
            "outcomes": outcomes}


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pairs of a paired comparison.

    b: pairs where only the first arm succeeded, c: only the second. Under the null each
    discordant pair goes either way with probability 1/2 (a binomial test on b of b + c).
    """
    if b < 0 or c < 0:
        raise ValueError(f"discordant counts must be >= 0, got {b}, {c}")
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def paired_outcomes(first: Mapping[object, bool], second: Mapping[object, bool]
                    ) -> dict[str, int]:
    """Counts of a paired comparison over the keys both arms ran (the same scene seeds):
    both succeeded, only the first, only the second, neither."""
    keys = sorted(set(first) & set(second), key=str)
    out = {"pairs": len(keys), "both": 0, "only_first": 0, "only_second": 0, "neither": 0}
    for key in keys:
        a, b = bool(first[key]), bool(second[key])
        out["both" if a and b else "only_first" if a else "only_second" if b else "neither"] += 1
    return out


def fit_log_mixture(p_srp: Sequence[float], rates: Sequence[float]) -> tuple[float, float]:
    """Least-squares fit of the paper's mixture law SR = k ln(1 - p_srp) + b; (k, b).

    Needs at least two distinct p_srp below 1.
    """
    if len(set(p_srp)) < 2 or any(p >= 1.0 or p < 0.0 for p in p_srp):
        raise ValueError("need at least two distinct p_srp in [0, 1)")
    xs = [math.log(1.0 - p) for p in p_srp]
    n = len(xs)
    mx, my = sum(xs) / n, sum(rates) / n
    k = sum((x - mx) * (y - my) for x, y in zip(xs, rates, strict=True)) / \
        sum((x - mx) ** 2 for x in xs)
    return k, my - k * mx
