"""Executing action chunks: ACT-style temporal ensembling and the gripper's wait.

At every control step k the policy predicts the TCP pose of steps k+1 .. k+chunk (relative to
the pose at k). `TemporalEnsembler` turns each prediction into absolute poses and, for a step
s, averages the predictions made for s by the last `window` steps with weights
exp(-m * age_rank) (the oldest weighs most, as in ACT; m = 0 averages uniformly). The window
matters because the arm lags its commands: a pose predicted many steps ago, for a hand that
was meant to be further along by now, pulls it back. For the same reason the gripper follows
the same window: a close predicted a second ago for "now" would fire before the hand
arrives. `GripperWait` holds the arm after a gripper command until the
fingers stop moving, which is what the training data shows (still frames while the gripper
acts are dropped from it) and what a real gripper action does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.rotations import quat_multiply, rotvec_to_quat

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class PoseTarget:
    """An ensembled target: TCP position, quaternion (x, y, z, w), P(gripper open)."""

    position: F64
    quat: F64
    p_open: float
    votes: int


@dataclass
class TemporalEnsembler:
    """Absolute predictions per future step, averaged on demand."""

    m: float = 0.01
    window: int = 4
    _pred: dict[int, list[tuple[int, F64, F64, float]]] = field(default_factory=dict)

    def add(self, step: int, position: ArrayLike, quat: ArrayLike, chunk: ArrayLike) -> None:
        """A chunk predicted at `step` from the TCP pose there ((chunk, 7): relative pose of
        steps step+1.., rotation vector, P(open))."""
        c = np.asarray(chunk, np.float64)
        p0 = np.asarray(position, np.float64)
        pos = p0 + c[:, :3]
        quats = quat_multiply(rotvec_to_quat(c[:, 3:6]), np.asarray(quat, np.float64))
        for j in range(len(c)):
            self._pred.setdefault(step + 1 + j, []).append((step, pos[j], quats[j], c[j, 6]))
        for s in [s for s in self._pred if s <= step]:
            del self._pred[s]

    def target(self, step: int) -> PoseTarget | None:
        """The ensembled target of `step`, None without predictions for it."""
        preds = [p for p in self._pred.get(step, []) if step - p[0] <= self.window]
        if not preds:
            return None
        preds = sorted(preds, key=lambda p: p[0])  # oldest first
        w = np.exp(-self.m * np.arange(len(preds)))
        w /= w.sum()
        pos = np.sum([wi * p[1] for wi, p in zip(w, preds, strict=True)], axis=0)
        q = np.array([p[2] for p in preds])
        q[np.sum(q * q[0], axis=1) < 0] *= -1  # one hemisphere before averaging
        quat = np.sum(w[:, None] * q, axis=0)
        quat /= np.linalg.norm(quat)
        p_open = float(np.sum([wi * p[3] for wi, p in zip(w, preds, strict=True)]))
        return PoseTarget(pos, quat, p_open, len(preds))

    def clear(self) -> None:
        """Forget every prediction (after the gripper acted, or a new episode)."""
        self._pred.clear()


def gripper_decision(is_open: bool, p_open: float, band: float = 0.1) -> bool:
    """The gripper command after a predicted P(open), with hysteresis around 0.5."""
    if is_open:
        return not p_open < 0.5 - band
    return p_open > 0.5 + band


@dataclass
class GripperWait:
    """Holds the arm from a gripper command until the fingertip opening settles."""

    settle_m: float = 0.0005  # change per check below which the fingers count as still
    min_s: float = 0.2
    max_s: float = 1.5
    _since_ns: int | None = None
    _last: float | None = None

    def start(self, now_ns: int, width: float) -> None:
        """The gripper was just commanded."""
        self._since_ns = now_ns
        self._last = width

    @property
    def waiting(self) -> bool:
        """Whether the arm is held."""
        return self._since_ns is not None

    def update(self, now_ns: int, width: float) -> bool:
        """Check the fingers (once per control step); True while still waiting."""
        if self._since_ns is None:
            return False
        dt = (now_ns - self._since_ns) / 1e9
        still = self._last is not None and abs(width - self._last) < self.settle_m
        self._last = width
        if dt >= self.max_s or (dt >= self.min_s and still):
            self._since_ns = None
        return self._since_ns is not None

    def reset(self) -> None:
        """No wait in progress."""
        self._since_ns = None
        self._last = None
