"""What a planning request is made of and how it fails: the failure reasons (PlanningFailure,
PlanningError), the joint planner's options and diagnostics (PlannerOptions, PlanInfo), the
limits a trajectory is timed under (Limits), and the checks every planner makes of its start and
goal (as_q, check_endpoint). Plain values: no OMPL, ruckig or toppra here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.collision import CollisionChecker, Contact
from craft_ros.errors import CraftError
from craft_ros.kinematics import A_MAX, DOF, J_MAX, Q_MAX, Q_MIN, V_MAX

FloatArray = NDArray[np.float64]


class PlanningFailure(StrEnum):
    """Why a motion could not be planned."""

    INVALID_REQUEST = "invalid_request"  # malformed input (shape, non-finite, bad option)
    START_OUT_OF_LIMITS = "start_out_of_limits"
    GOAL_OUT_OF_LIMITS = "goal_out_of_limits"
    START_IN_COLLISION = "start_in_collision"
    GOAL_IN_COLLISION = "goal_in_collision"
    NO_IK = "no_ik"  # no (collision-free) joint configuration reaches the pose
    NO_PATH = "no_path"  # the planner gave up without an exact solution
    # No path within the iteration budget (RRTConnect cannot prove none exists); the same seed
    # fails the same way on any machine.
    ITERATION_LIMIT = "iteration_limit"
    # The wall-clock safety cap ended RRTConnect before its iteration budget: depends on the
    # machine and its load (a cap hit on a healthy machine means the budget is too large).
    TIMEOUT = "timeout"
    CARTESIAN_DISCONTINUITY = "cartesian_discontinuity"  # IK jumped between line waypoints
    CARTESIAN_COLLISION = "cartesian_collision"
    TIME_PARAMETERIZATION = "time_parameterization"  # ruckig failed or limits unmet


class PlanningError(CraftError):
    """A motion could not be planned; `reason` is a PlanningFailure, `contacts` the colliding
    (link, obstacle) pairs when the reason is a collision."""

    def __init__(self, reason: PlanningFailure, message: str,
                 contacts: tuple[Contact, ...] = ()) -> None:
        super().__init__(f"{reason.value}: {message}")
        self.reason = reason
        self.contacts = contacts


def _is_count(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


@dataclass(frozen=True)
class PlannerOptions:
    """Tuning of plan_joint_path. The budgets count work, never time, so the same seed plans the
    same path on any machine; `timeout` is only a safety cap (see the docstring of
    craft_ros.planning.joint_space)."""

    # RRTConnect iterations (one sample, one extension, one connection attempt each) before
    # ITERATION_LIMIT. Measured (600 seeded plans: the collection's free motions over 200
    # scenes, the tests' wall): p50 3-6, p99 20-22, max 49. An iteration takes 2-6 ms, so a
    # plan that cannot succeed costs about what the former 2 s time limit did.
    max_iterations: int = 500
    # s, wall-clock safety cap on RRTConnect (TIMEOUT): several times the budget's 1-3 s, so
    # only a badly overloaded machine hits it.
    timeout: float = 20.0
    resolution: float = math.radians(1.5)  # rad: max joint step between checked states
    simplify: bool = True
    # Evaluations of the simplifier's termination condition (between its shortcut, better-goal,
    # B-spline and vertex-reduction passes): it converged after 42-94 in the 600 plans above.
    simplify_steps: int = 1000
    range: float = 0.0  # rad (L2), RRTConnect's extension length; 0 = OMPL default
    try_direct: bool = True  # return [start, goal] without sampling if that motion is free

    def __post_init__(self) -> None:
        if not _is_count(self.max_iterations) or self.max_iterations < 1:
            raise ValueError(f"max_iterations must be an integer >= 1, got {self.max_iterations!r}")
        if not _is_count(self.simplify_steps) or self.simplify_steps < 0:
            raise ValueError(f"simplify_steps must be an integer >= 0, got {self.simplify_steps!r}")
        if not self.timeout > 0:
            raise ValueError(f"timeout must be > 0 s, got {self.timeout!r}")
        if not self.resolution > 0:
            raise ValueError(f"resolution must be > 0 rad, got {self.resolution!r}")
        if not self.range >= 0:
            raise ValueError(f"range must be >= 0 rad, got {self.range!r}")


@dataclass(frozen=True)
class Limits:
    """Per-joint velocity, acceleration and jerk limits (defaults: the Panda datasheet)."""

    velocity: FloatArray = field(default_factory=lambda: V_MAX.copy())
    acceleration: FloatArray = field(default_factory=lambda: A_MAX.copy())
    jerk: FloatArray = field(default_factory=lambda: J_MAX.copy())

    def scaled(self, velocity: float = 1.0, acceleration: float = 1.0,
               jerk: float = 1.0) -> Limits:
        """Limits scaled by factors in (0, 1] (like MoveIt's scaling factors)."""
        for v in (velocity, acceleration, jerk):
            if not 0 < v <= 1:
                raise ValueError(f"scaling factors must be in (0, 1], got {v}")
        return Limits(self.velocity * velocity, self.acceleration * acceleration,
                      self.jerk * jerk)


@dataclass(frozen=True)
class PlanInfo:
    """Diagnostics of a successful plan_joint_path call (zeros for a direct motion). The counts
    are the same for the same seed on any machine; the times are not."""

    seed: int
    iterations: int  # RRTConnect iterations to the solution (of max_iterations)
    simplify_steps: int  # evaluations of the simplifier's termination condition
    simplify_hit_limit: bool  # simplify_steps ended the simplifier before it converged
    planning_time: float  # s, RRTConnect
    simplify_time: float  # s
    raw_waypoints: int
    waypoints: int


def as_q(q: ArrayLike, what: str) -> FloatArray:
    """q as 7 finite joint positions; PlanningError(INVALID_REQUEST) otherwise."""
    a = np.asarray(q, dtype=np.float64).reshape(-1)
    if a.shape != (DOF,) or not np.all(np.isfinite(a)):
        raise PlanningError(PlanningFailure.INVALID_REQUEST,
                            f"{what} must be 7 finite joint positions, got {q!r}")
    return a


def check_endpoint(checker: CollisionChecker, q: FloatArray, which: str) -> None:
    """PlanningError unless q, the "start" or the "goal", is within the joint limits and
    collision-free (START/GOAL_OUT_OF_LIMITS, START/GOAL_IN_COLLISION with the contacts)."""
    if np.any(q < Q_MIN - 1e-9) or np.any(q > Q_MAX + 1e-9):
        bad = [f"joint{i + 1}={q[i]:.4f}" for i in range(DOF)
               if not Q_MIN[i] - 1e-9 <= q[i] <= Q_MAX[i] + 1e-9]
        reason = (PlanningFailure.START_OUT_OF_LIMITS if which == "start"
                  else PlanningFailure.GOAL_OUT_OF_LIMITS)
        raise PlanningError(reason, f"{which} outside the joint limits: {', '.join(bad)}")
    if not checker.is_valid(q):
        contacts = tuple(checker.contacts(q))
        pairs = ", ".join(f"{c.link}/{c.obstacle} ({c.depth * 1e3:.0f} mm)" for c in contacts[:4])
        reason = (PlanningFailure.START_IN_COLLISION if which == "start"
                  else PlanningFailure.GOAL_IN_COLLISION)
        raise PlanningError(reason, f"{which} configuration collides: {pairs}", contacts)
