"""Joint trajectories as plain values, and sampling them in time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from craft_ros.errors import CraftError


class TrajectoryError(CraftError, ValueError):
    """A trajectory is malformed."""


@dataclass(frozen=True)
class JointTrajectory:
    """Waypoints of a set of joints; times in seconds from the trajectory start."""

    joint_names: tuple[str, ...]
    times: NDArray[np.float64]  # (n,), strictly increasing, >= 0
    positions: NDArray[np.float64]  # (n, dof)
    velocities: NDArray[np.float64] | None = None  # (n, dof)

    def __post_init__(self) -> None:
        n = len(self.times)
        if n == 0:
            raise TrajectoryError("trajectory has no points")
        if self.positions.shape != (n, len(self.joint_names)):
            raise TrajectoryError(
                f"positions have shape {self.positions.shape}, "
                f"expected ({n}, {len(self.joint_names)})"
            )
        if self.velocities is not None and self.velocities.shape != self.positions.shape:
            raise TrajectoryError("velocities and positions differ in shape")
        if self.times[0] < 0 or np.any(np.diff(self.times) <= 0):
            raise TrajectoryError("time_from_start must be >= 0 and strictly increasing")

    @property
    def duration(self) -> float:
        """Time of the last point."""
        return float(self.times[-1])

    def sample(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Position and velocity at time t (linear between points, held after the end)."""
        times = self.times
        if t >= times[-1]:
            return self.positions[-1].copy(), np.zeros(self.positions.shape[1])
        i = int(np.searchsorted(times, t, side="right"))
        if i == 0:
            # Before the first point: hold it (the first point is usually at t=0 anyway).
            return self.positions[0].copy(), np.zeros(self.positions.shape[1])
        t0, t1 = times[i - 1], times[i]
        a = (t - t0) / (t1 - t0)
        q = (1 - a) * self.positions[i - 1] + a * self.positions[i]
        if self.velocities is not None:
            dq = (1 - a) * self.velocities[i - 1] + a * self.velocities[i]
        else:
            dq = (self.positions[i] - self.positions[i - 1]) / (t1 - t0)
        return q, dq
