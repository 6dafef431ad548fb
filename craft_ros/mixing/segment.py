"""Stage segmentation of untagged trajectories with the paper's CALVIN rule.

With the gripper approach vector a (the TCP's z axis) and v from the gripper to the target,
frames before the manipulation are PIP when |v| <= 0.2 m and angle(a, v) <= pi/3 (the run of
such frames that leads into the manipulation), SRP before that. The manipulation starts when
the gripper closes or the target starts to move, and is PIP until the interaction is over: the
target is lifted (issue 4: "PIP ends when the grasped target is lifted") or the gripper opens
again. After it, SRP again. Without a manipulation the whole trajectory is SRP.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from craft_ros.episode import Segment
from craft_ros.errors import CraftError
from craft_ros.mixing.episodes import CODE_STAGES, STAGE_CODES, UNTAGGED, Trajectory
from craft_ros.rotations import z_axes
from craft_ros.types import Stage

F64 = NDArray[np.float64]
Codes = NDArray[np.int8]

SRP, PIP = STAGE_CODES[Stage.SRP], STAGE_CODES[Stage.PIP]


class SegmentError(CraftError, ValueError):
    """A trajectory cannot be segmented (e.g. no target position)."""


@dataclass(frozen=True)
class SegmentRule:
    """Thresholds of the rule."""

    radius_m: float = 0.2  # |v| <= radius
    max_angle_rad: float = math.pi / 3  # angle(a, v) <= max_angle
    close_eps_m: float = 0.004  # width drop (from its last maximum) that means "closing"
    move_eps_m: float = 0.01  # target displacement that means "moving"
    lift_m: float = 0.05  # target raised this much above its rest: interaction over

    def __post_init__(self) -> None:
        if self.radius_m <= 0 or not 0 < self.max_angle_rad <= math.pi:
            raise SegmentError("need radius_m > 0 and 0 < max_angle_rad <= pi")
        if min(self.close_eps_m, self.move_eps_m, self.lift_m) <= 0:
            raise SegmentError("close_eps_m, move_eps_m and lift_m must be > 0")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


def approach_vectors(quat: F64) -> F64:
    """z axis of each orientation (x, y, z, w): (T, 4) -> (T, 3)."""
    return z_axes(quat)


def near_target(ee_pos: F64, ee_quat: F64, target_pos: F64, rule: SegmentRule) -> NDArray[np.bool_]:
    """Per frame: |v| <= radius and angle(a, v) <= max_angle (False where the target is NaN)."""
    v = target_pos - ee_pos
    dist = np.linalg.norm(v, axis=1)
    a = approach_vectors(ee_quat)
    a /= np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    cos = np.einsum("ij,ij->i", a, v) / np.maximum(dist, 1e-12)
    angle = np.where(dist < 1e-9, 0.0, np.arccos(np.clip(cos, -1.0, 1.0)))
    ok = (dist <= rule.radius_m) & (angle <= rule.max_angle_rad)
    return ok & np.isfinite(target_pos).all(axis=1)


def gripper_closed(width: F64, eps: float = 0.004) -> NDArray[np.bool_]:
    """Per frame: closing/closed by hysteresis on the width (drop of eps from the last maximum
    closes, a rise of eps from the last minimum opens); starts open."""
    out = np.zeros(len(width), bool)
    closed = False
    ref = float(width[0]) if len(width) else 0.0
    for i, w in enumerate(width):
        w = float(w)
        if not closed:
            if w < ref - eps:
                closed = True
                ref = w
            else:
                ref = max(ref, w)
        elif w > ref + eps:
            closed = False
            ref = w
        else:
            ref = min(ref, w)
        out[i] = closed
    return out


def _first(mask: NDArray[np.bool_], start: int = 0) -> int | None:
    hits = np.flatnonzero(mask[start:])
    return int(hits[0]) + start if len(hits) else None


def segment_stages(ee_pos: F64, ee_quat: F64, target_pos: F64, gripper_width: F64,
                   rule: SegmentRule | None = None) -> Codes:
    """Stage code per frame (see the module docstring)."""
    rule = rule or SegmentRule()
    n = len(ee_pos)
    if not (len(ee_quat) == len(target_pos) == len(gripper_width) == n):
        raise SegmentError("ee_pos, ee_quat, target_pos and gripper_width differ in length")
    out = np.full(n, SRP, np.int8)
    if n == 0:
        return out
    closed = gripper_closed(gripper_width, rule.close_eps_m)
    finite = np.asarray(np.isfinite(target_pos).all(axis=1), dtype=bool)
    rest = target_pos[_first(finite) or 0] if finite.any() else None
    moved = np.zeros(n, bool)
    lifted = np.zeros(n, bool)
    if rest is not None:
        with np.errstate(invalid="ignore"):
            moved = finite & (np.linalg.norm(target_pos - rest, axis=1) > rule.move_eps_m)
            lifted = finite & (target_pos[:, 2] - rest[2] >= rule.lift_m)
    events = [i for i in (_first(closed), _first(moved)) if i is not None]
    if not events:
        return out
    m = min(events)
    near = near_target(ee_pos, ee_quat, target_pos, rule)
    k = m
    while k > 0 and near[k - 1]:
        k -= 1
    opened = np.asarray(np.logical_not(closed), dtype=bool)
    released = _first(opened, m) if closed[m] else None
    ends = [i for i in (_first(lifted, m), released) if i is not None and i > m]
    e = min(ends) if ends else n
    out[k:e] = PIP
    return out


def segment_trajectory(traj: Trajectory, rule: SegmentRule | None = None) -> Codes:
    """segment_stages of a loaded trajectory; SegmentError naming the bag without a target."""
    if traj.target_pos is None:
        raise SegmentError(f"{traj.bag}: no position of target {traj.summary.target!r} in "
                           "/sim/objects; the rule needs it")
    return segment_stages(traj.ee_pos, traj.ee_quat, traj.target_pos, traj.gripper_width, rule)


def codes_to_segments(stamps_ns: NDArray[np.int64], codes: Codes,
                      end_ns: int | None = None) -> tuple[Segment, ...]:
    """Runs of equal codes as Segments [first frame stamp, next run's first stamp)."""
    out: list[Segment] = []
    n = len(codes)
    i = 0
    while i < n:
        j = i
        while j < n and codes[j] == codes[i]:
            j += 1
        stop = int(stamps_ns[j]) if j < n else (end_ns if end_ns is not None else
                                                 int(stamps_ns[-1]) + 1)
        if int(codes[i]) != UNTAGGED:
            out.append(Segment(int(stamps_ns[i]), stop, CODE_STAGES[int(codes[i])]))
        i = j
    return tuple(out)


def runs(codes: Codes) -> list[tuple[int, int, int]]:
    """(start, stop, code) of each run of equal codes."""
    out: list[tuple[int, int, int]] = []
    i, n = 0, len(codes)
    while i < n:
        j = i
        while j < n and codes[j] == codes[i]:
            j += 1
        out.append((i, j, int(codes[i])))
        i = j
    return out


@dataclass(frozen=True)
class Agreement:
    """Frame agreement of predicted stages with recorded tags."""

    frames: int  # frames with a recorded tag
    matching: int
    confusion: tuple[tuple[int, int], tuple[int, int]]  # [recorded SRP/PIP][predicted SRP/PIP]

    @property
    def fraction(self) -> float:
        """Matching share of the tagged frames (1.0 when there are none)."""
        return self.matching / self.frames if self.frames else 1.0

    def __add__(self, other: Agreement) -> Agreement:
        (a, b), (c, d) = self.confusion
        (e, f), (g, h) = other.confusion
        return Agreement(self.frames + other.frames, self.matching + other.matching,
                         ((a + e, b + f), (c + g, d + h)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"frames": self.frames, "matching": self.matching,
                "fraction": round(self.fraction, 6),
                "confusion": {"recorded_SRP": {"SRP": self.confusion[0][0],
                                               "PIP": self.confusion[0][1]},
                              "recorded_PIP": {"SRP": self.confusion[1][0],
                                               "PIP": self.confusion[1][1]}}}


def agreement(predicted: Codes, recorded: Codes) -> Agreement:
    """Agreement over the frames that carry a recorded SRP/PIP tag."""
    if len(predicted) != len(recorded):
        raise SegmentError(f"{len(predicted)} predicted vs {len(recorded)} recorded frames")
    tagged = recorded != UNTAGGED
    p, r = predicted[tagged], recorded[tagged]
    cm = [[int(np.sum((r == a) & (p == b))) for b in (SRP, PIP)] for a in (SRP, PIP)]
    return Agreement(int(tagged.sum()), int(np.sum(p == r)),
                     ((cm[0][0], cm[0][1]), (cm[1][0], cm[1][1])))
