"""Joint-space motion planning for the Panda with OMPL RRTConnect: plan_joint_path between two
configurations, plan_to_pose to an IK solution of a TCP pose (solve_goal), and the helpers they
share (seed_ompl, interpolate_path). Pure logic (no rclpy, no pybullet).

Determinism. OMPL draws every random number from RNG instances whose seeds come from one
process-wide seed generator; ``ompl.util.RNG.setSeed(s)`` re-seeds that generator even after
RNGs exist (it then logs "Random number generation already started", which is muted here).
Every plan call draws ``s`` from the injected numpy Generator, re-seeds, and builds a fresh
SimpleSetup (planner, samplers, nearest-neighbour structure, simplifier), so the same
(start, goal, scene, generator state) gives the same path, in this process or another, on any
machine under any load. Nothing that decides the path depends on wall time: RRTConnect stops
after ``PlannerOptions.max_iterations`` iterations (it evaluates its termination condition once
per iteration; a counting condition ends it: ITERATION_LIMIT) and the simplifier after
``simplify_steps`` evaluations of its condition (it usually converges long before). The wall
clock is only a safety cap on RRTConnect (``timeout``; TIMEOUT, the one machine-dependent
outcome). This holds as long as no other thread creates OMPL RNGs meanwhile (OMPL's seed
generator is global).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.collision import CollisionChecker
from craft_ros.geometry import Pose
from craft_ros.kinematics import DOF, Q_MAX, Q_MIN, IKError, IKOptions, solve_ik
from craft_ros.planning.options import (
    PlanInfo,
    PlannerOptions,
    PlanningError,
    PlanningFailure,
    as_q,
    check_endpoint,
)

FloatArray = NDArray[np.float64]


class _Stop(StrEnum):
    """What ended a _WorkBudget."""

    RUNNING = "running"
    WORK = "work"  # its evaluations were used up
    WALL_CLOCK = "wall_clock"  # its deadline passed first


class _WorkBudget:
    """An OMPL termination condition that counts its evaluations: true once `steps` have been
    evaluated, or (with a deadline) once the wall clock passes it; `ended` says which."""

    def __init__(self, steps: int, deadline: float | None = None) -> None:
        self.steps, self.deadline = steps, deadline
        self.evaluations = 0
        self.ended = _Stop.RUNNING

    def __call__(self) -> bool:
        if self.ended is not _Stop.RUNNING:
            return True
        if self.evaluations >= self.steps:
            self.ended = _Stop.WORK
            return True
        if self.deadline is not None and time.perf_counter() >= self.deadline:
            self.ended = _Stop.WALL_CLOCK
            return True
        self.evaluations += 1
        return False


@contextmanager
def _ompl_quiet() -> Iterator[None]:
    import ompl.util as ou

    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        yield
    finally:
        ou.setLogLevel(level)


def seed_ompl(rng: np.random.Generator) -> int:
    """Re-seed OMPL's global seed generator from rng; returns the seed used (> 0)."""
    import ompl.util as ou

    seed = int(rng.integers(1, 2**31 - 1))
    with _ompl_quiet():
        ou.RNG.setSeed(seed)
    return seed


def interpolate_path(path: ArrayLike, resolution: float) -> FloatArray:
    """Waypoints (n, 7) densified so no joint moves more than `resolution` between states."""
    p = np.asarray(path, dtype=np.float64)
    out = [p[:1]]
    for a, b in itertools.pairwise(p):
        n = max(1, math.ceil(float(np.max(np.abs(b - a))) / resolution))
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.vstack(out)


def plan_joint_path(
    start: ArrayLike,
    goal: ArrayLike,
    checker: CollisionChecker,
    rng: np.random.Generator,
    options: PlannerOptions | None = None,
    info: Callable[[PlanInfo], None] | None = None,
) -> FloatArray:
    """Collision-free joint path (n, 7) from start to goal (both included exactly).

    If the straight motion is free it is returned as is (`options.try_direct`); otherwise
    OMPL RRTConnect over the joint-limit box, each motion checked in one vectorised batch at
    `options.resolution`, for at most `options.max_iterations` iterations (ITERATION_LIMIT;
    the wall-clock cap `options.timeout` gives TIMEOUT), then OMPL's simplifier for at most
    `options.simplify_steps` steps. The result is re-checked at half the resolution. `info`, if
    given, receives PlanInfo. Raises PlanningError.
    """
    import ompl.base as ob
    import ompl.geometric as og

    opt = options or PlannerOptions()
    q0, q1 = as_q(start, "start"), as_q(goal, "goal")
    check_endpoint(checker, q0, "start")
    check_endpoint(checker, q1, "goal")
    if opt.try_direct and checker.motion_valid(q0, q1, opt.resolution):
        if info:
            info(PlanInfo(0, 0, 0, False, 0.0, 0.0, 2, 2))
        return np.vstack([q0, q1])

    seed = seed_ompl(rng)
    space = ob.RealVectorStateSpace(DOF)
    bounds = ob.RealVectorBounds(DOF)
    for i in range(DOF):
        bounds.setLow(i, float(Q_MIN[i]))
        bounds.setHigh(i, float(Q_MAX[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    resolution = opt.resolution

    def to_np(s: object) -> FloatArray:
        return np.array([s[i] for i in range(DOF)])  # type: ignore[index]

    def state_valid(s: object) -> bool:
        return checker.is_valid(to_np(s))

    class _BatchMotionValidator(ob.MotionValidator):
        """Checks a whole straight motion in one vectorised call (end state included)."""

        def checkMotion(self, s1: object, s2: object, *last_valid: object) -> bool:  # noqa: N802
            a, b = to_np(s1), to_np(s2)
            n = max(1, math.ceil(float(np.max(np.abs(b - a))) / resolution))
            pts = a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a)
            return bool(checker.valid(pts).all())

    ss.setStateValidityChecker(state_valid)
    validator = _BatchMotionValidator(si)
    si.setMotionValidator(validator)
    planner = og.RRTConnect(si)
    if opt.range > 0:
        planner.setRange(opt.range)
    ss.setPlanner(planner)
    st, gl = space.allocState(), space.allocState()
    for i in range(DOF):
        st[i] = float(q0[i])
        gl[i] = float(q1[i])
    ss.setStartAndGoalStates(st, gl)

    with _ompl_quiet():
        t0 = time.perf_counter()
        # RRTConnect evaluates the condition once per iteration: it counts iterations.
        budget = _WorkBudget(opt.max_iterations, t0 + opt.timeout)
        status = ss.solve(ob.PlannerTerminationCondition(budget))
        t_plan = time.perf_counter() - t0
        if not ss.haveExactSolutionPath():
            done = f"after {budget.evaluations} iterations in {t_plan:.2f} s"
            if budget.ended is _Stop.WORK:
                raise PlanningError(PlanningFailure.ITERATION_LIMIT,
                                    f"no path within {opt.max_iterations} RRTConnect iterations "
                                    f"({t_plan:.2f} s)")
            if budget.ended is _Stop.WALL_CLOCK:
                raise PlanningError(PlanningFailure.TIMEOUT,
                                    f"the {opt.timeout:.2f} s safety cap ended RRTConnect {done}"
                                    f" (budget {opt.max_iterations}): a slow or loaded machine")
            raise PlanningError(PlanningFailure.NO_PATH,
                                f"OMPL RRTConnect: {status.asString()} {done}")
        raw = np.array([to_np(s) for s in ss.getSolutionPath().getStates()])
        t_simp = 0.0
        path = raw
        simp = _WorkBudget(opt.simplify_steps)
        if opt.simplify and opt.simplify_steps > 0:
            t0 = time.perf_counter()
            ss.simplifySolution(ob.PlannerTerminationCondition(simp))
            t_simp = time.perf_counter() - t0
            path = np.array([to_np(s) for s in ss.getSolutionPath().getStates()])
    path[0], path[-1] = q0, q1
    if not checker.path_valid(path, resolution / 2):
        path = raw.copy()
        path[0], path[-1] = q0, q1
        if not checker.path_valid(path, resolution / 2):
            raise PlanningError(PlanningFailure.NO_PATH,
                                "the planned path fails the fine-resolution re-check")
    if info:
        info(PlanInfo(seed, budget.evaluations, simp.evaluations, simp.ended is _Stop.WORK, t_plan,
                      t_simp, len(raw), len(path)))
    return path


def plan_to_pose(
    start: ArrayLike,
    target: Pose,
    checker: CollisionChecker,
    rng: np.random.Generator,
    options: PlannerOptions | None = None,
    ik_options: IKOptions | None = None,
) -> FloatArray:
    """Joint path (n, 7) from start to a collision-free IK solution of the TCP at target
    (the one nearest start). Raises PlanningError (NO_IK, GOAL_IN_COLLISION, ...)."""
    q0 = as_q(start, "start")
    goal = solve_goal(target, q0, checker, rng, ik_options)
    return plan_joint_path(q0, goal, checker, rng, options)


def solve_goal(target: Pose, seed: ArrayLike, checker: CollisionChecker,
               rng: np.random.Generator, ik_options: IKOptions | None = None) -> FloatArray:
    """Collision-free IK solution (7,) of the TCP at target nearest seed; PlanningError(NO_IK,
    or GOAL_IN_COLLISION when solutions exist but all collide)."""
    try:
        return solve_ik(target, seed, rng, ik_options, accept=checker.is_valid)
    except IKError as e:
        if e.reason.value == "rejected":
            raise PlanningError(PlanningFailure.GOAL_IN_COLLISION,
                                f"every IK solution for {target} collides ({e})") from e
        raise PlanningError(PlanningFailure.NO_IK, f"{target}: {e}") from e
