"""Motion planning for the Panda: OMPL RRTConnect in joint space, straight Cartesian segments,
and time parameterisation with ruckig. Pure logic (no rclpy, no pybullet).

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

Time parameterisation. ``smooth_time_parameterize`` (what the motion nodes use) times a whole
path as ONE profile through its waypoints: a natural cubic spline in joint space through the
waypoints (chord-length parameter), timed time-optimally by toppra under the joint velocity and
acceleration limits, at rest only at the two ends. The spline is collision-checked densely; where
it leaves the collision-free corridor the colliding polyline segments are split (the spline then
hugs the checked polyline) and the check repeated; if that does not converge, or toppra fails,
the path is retimed by ``time_parameterize`` instead.

``time_parameterize`` (the fallback) is path scaling with ruckig, whose community version has no
intermediate waypoints: the path is split at its corners (consecutive joint-space directions
more than ``corner_angle`` apart; every vertex of an OMPL path, none inside a dense Cartesian
path), and each piece is traversed from rest to rest along its own polyline with a 1-DOF ruckig
profile of the arc length s, whose velocity/acceleration/jerk limits are the joint limits
divided by the largest |dq_j/ds| on the piece. Straight pieces are then exactly time-optimal
under the box limits and the robot never leaves the collision-checked polyline.

Either way the samples lie on one 120 Hz grid that starts at the start and ends exactly at the
goal, at rest, and their finite-difference velocities and accelerations are verified against
the limits (the spline's timing is stretched, ruckig's limits scaled down, until they hold).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from enum import StrEnum
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import DurationDiscretization, InputParameter, Result, Ruckig, Trajectory

from craft_ros import rotations
from craft_ros.collision import CollisionChecker, Contact
from craft_ros.errors import CraftError
from craft_ros.geometry import Pose
from craft_ros.kinematics import (
    A_MAX,
    DOF,
    J_MAX,
    Q_MAX,
    Q_MIN,
    V_MAX,
    IKError,
    IKFailure,
    IKOptions,
    fk,
    solve_ik,
)
from craft_ros.trajectory import JointTrajectory
from msgs_py.contract import ARM_JOINTS

FloatArray = NDArray[np.float64]

SAMPLE_HZ = 120.0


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
    same path on any machine; `timeout` is only a safety cap (see the module docstring)."""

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


# --- helpers --------------------------------------------------------------------------------
def _as_q(q: ArrayLike, what: str) -> FloatArray:
    a = np.asarray(q, dtype=np.float64).reshape(-1)
    if a.shape != (DOF,) or not np.all(np.isfinite(a)):
        raise PlanningError(PlanningFailure.INVALID_REQUEST,
                            f"{what} must be 7 finite joint positions, got {q!r}")
    return a


def _check_endpoint(checker: CollisionChecker, q: FloatArray, which: str) -> None:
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


# --- joint-space planning -------------------------------------------------------------------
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
    q0, q1 = _as_q(start, "start"), _as_q(goal, "goal")
    _check_endpoint(checker, q0, "start")
    _check_endpoint(checker, q1, "goal")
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
    q0 = _as_q(start, "start")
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


# --- Cartesian segments ---------------------------------------------------------------------
def _within_step(previous: FloatArray, max_step: float, q: FloatArray) -> bool:
    return bool(np.max(np.abs(q - previous)) <= max_step)


def plan_cartesian(
    start: ArrayLike,
    target: Pose,
    checker: CollisionChecker,
    rng: np.random.Generator,
    step: float = 0.005,
    angle_step: float = math.radians(2.0),
    max_joint_step: float = 0.15,
    resolution: float = math.radians(1.0),
    ik_iterations: int = 60,
    retry_seeds: int = 16,
) -> FloatArray:
    """Joint waypoints (n, 7) moving the TCP on a straight line (slerped orientation) from its
    pose at start to target, one IK per `step` metres (or `angle_step`) seeded with the
    previous solution (no random restarts, so the arm keeps its branch). A waypoint that this
    misses is solved again with `retry_seeds` random restarts and more iterations, keeping only
    solutions within `max_joint_step` of the previous waypoint (the same branch).

    Raises PlanningError: NO_IK (a waypoint is unreachable), CARTESIAN_DISCONTINUITY (a joint
    moves more than `max_joint_step` rad between waypoints: a branch flip or singularity),
    CARTESIAN_COLLISION (the joint-space polyline collides at `resolution`).
    """
    q0 = _as_q(start, "start")
    _check_endpoint(checker, q0, "start")
    t0 = fk(q0)
    t1 = target.matrix()
    p0, p1 = t0[:3, 3], t1[:3, 3]
    r0, r1 = rotations.matrix_to_quat(t0[:3, :3]), np.asarray(target.orientation, np.float64)
    angle = float(rotations.quat_angle(r0, r1))
    n = max(1, math.ceil(max(float(np.linalg.norm(p1 - p0)) / step, angle / angle_step)))
    s = np.linspace(0.0, 1.0, n + 1)
    frames = rotations.quat_to_matrix(rotations.quat_slerp(r0, r1, s))
    ik_opt = IKOptions(n_seeds=0, max_iterations=ik_iterations)
    retry_opt = IKOptions(n_seeds=retry_seeds, max_iterations=max(200, ik_iterations))
    out = [q0]
    q = q0
    for k in range(1, n + 1):
        tk = np.eye(4)
        tk[:3, :3] = frames[k]
        tk[:3, 3] = p0 + s[k] * (p1 - p0)
        try:
            qk = solve_ik(tk, q, rng, ik_opt)
        except IKError as first:
            if first.reason is IKFailure.OUT_OF_REACH or retry_seeds <= 0:
                raise PlanningError(PlanningFailure.NO_IK, f"Cartesian waypoint {k}/{n} at "
                                    f"{tk[:3, 3].round(4)}: {first}") from first
            try:
                qk = solve_ik(tk, q, rng, retry_opt,
                              accept=partial(_within_step, q, max_joint_step))
            except IKError as e:
                raise PlanningError(PlanningFailure.NO_IK,
                                    f"Cartesian waypoint {k}/{n} at {tk[:3, 3].round(4)}: {e} "
                                    f"(also with {retry_seeds} restarts)") from e
        jump = float(np.max(np.abs(qk - q)))
        if jump > max_joint_step:
            raise PlanningError(PlanningFailure.CARTESIAN_DISCONTINUITY,
                                f"joint jump of {jump:.3f} rad at waypoint {k}/{n} "
                                f"(limit {max_joint_step} rad)")
        out.append(qk)
        q = qk
    path = np.vstack(out)
    dense = interpolate_path(path, resolution)
    ok = checker.valid(dense)
    if not ok.all():
        bad = dense[int(np.argmin(ok))]
        contacts = tuple(checker.contacts(bad))
        pairs = ", ".join(f"{c.link}/{c.obstacle}" for c in contacts[:4])
        raise PlanningError(PlanningFailure.CARTESIAN_COLLISION,
                            f"straight line to {target.position} collides: {pairs}", contacts)
    return path


# --- time parameterisation ------------------------------------------------------------------
def _split_at_corners(path: FloatArray, corner_angle: float) -> list[FloatArray]:
    d = np.diff(path, axis=0)
    keep = np.linalg.norm(d, axis=1) > 1e-12
    p = np.vstack([path[:1], path[1:][keep]])
    if len(p) < 2:
        return []
    u = np.diff(p, axis=0)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    cos = np.clip(np.sum(u[:-1] * u[1:], axis=1), -1.0, 1.0)
    cuts = np.flatnonzero(np.arccos(cos) > corner_angle) + 1  # vertex indices in p
    bounds = [0, *cuts.tolist(), len(p) - 1]
    return [p[a:b + 1] for a, b in itertools.pairwise(bounds)]


def _retime_piece(piece: FloatArray, lim: Limits, scale: float,
                  hz: float) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities at k/hz, k = 0..K, rest to rest along a polyline piece."""
    seg = np.diff(piece, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    u = seg / lengths[:, None]
    s_knots = np.concatenate([[0.0], np.cumsum(lengths)])
    total = float(s_knots[-1])
    g = np.max(np.abs(u), axis=0)  # max |dq_j/ds| over the piece
    g = np.where(g < 1e-12, 1e-12, g)
    otg = Ruckig(1, 1.0 / hz)
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [total], [0.0], [0.0]
    inp.max_velocity = [scale * float(np.min(lim.velocity / g))]
    inp.max_acceleration = [scale * float(np.min(lim.acceleration / g))]
    inp.max_jerk = [scale * float(np.min(lim.jerk / g))]
    inp.duration_discretization = DurationDiscretization.Discrete
    traj = Trajectory(1)
    res = otg.calculate(inp, traj)
    if res not in (Result.Working, Result.Finished):
        raise PlanningError(PlanningFailure.TIME_PARAMETERIZATION, f"ruckig: {res}")
    k = max(1, round(traj.duration * hz))
    t = np.arange(k + 1) / hz
    sv = np.array([traj.at_time(float(ti))[:2] for ti in t])[:, :, 0]  # (K+1, 2): s, ds/dt
    s, ds = np.clip(sv[:, 0], 0.0, total), sv[:, 1]
    s[-1], ds[-1], ds[0] = total, 0.0, 0.0
    i = np.clip(np.searchsorted(s_knots, s, side="right") - 1, 0, len(seg) - 1)
    q = piece[i] + (s - s_knots[i])[:, None] * u[i]
    q[0], q[-1] = piece[0], piece[-1]
    return q, u[i] * ds[:, None]


def time_parameterize(
    path: ArrayLike,
    limits: Limits | None = None,
    hz: float = SAMPLE_HZ,
    corner_angle: float = math.radians(10.0),
    max_retries: int = 8,
) -> JointTrajectory:
    """Time-parameterise a joint path (n, 7) with ruckig, sampled at `hz` (default 120 Hz).

    Path scaling (see the module docstring): rest-to-rest pieces between corners, each a
    1-DOF jerk-limited ruckig profile of the arc length along the piece. Returns a
    JointTrajectory over ARM_JOINTS with times k/hz, positions and velocities, starting and
    ending at rest exactly at the path's first and last waypoints. Finite-difference
    velocities and accelerations of the samples respect `limits` (checked; the limits are
    scaled down and the piece retimed otherwise). Raises PlanningError(TIME_PARAMETERIZATION).
    """
    lim = limits or Limits()
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != DOF or len(p) == 0 or not np.all(np.isfinite(p)):
        raise PlanningError(PlanningFailure.INVALID_REQUEST,
                            f"path must be (n, 7) finite, got shape {p.shape}")
    pieces = _split_at_corners(p, corner_angle)
    qs, vs = [p[:1]], [np.zeros((1, DOF))]
    for piece in pieces:
        scale = 1.0
        for _ in range(max_retries + 1):
            q, v = _retime_piece(piece, lim, scale, hz)
            fv = np.diff(q, axis=0) * hz
            fa = np.diff(np.vstack([np.zeros(DOF), fv, np.zeros(DOF)]), axis=0) * hz
            over = max(float(np.max(np.abs(fv) / lim.velocity)),
                       float(np.max(np.abs(fa) / lim.acceleration)))
            if over <= 1.0 + 1e-9:
                break
            scale *= min(0.9, 0.98 / over)
        else:
            raise PlanningError(PlanningFailure.TIME_PARAMETERIZATION,
                                f"limits exceeded by {over:.2f}x after {max_retries} retries")
        qs.append(q[1:])
        vs.append(v[1:])
    positions = np.vstack(qs)
    velocities = np.vstack(vs)
    if len(positions) == 1:  # a path that does not move: one point at t = 0
        return JointTrajectory(ARM_JOINTS, np.zeros(1), positions, velocities)
    times = np.arange(len(positions)) / hz
    return JointTrajectory(ARM_JOINTS, times, positions, velocities)


class Timing(StrEnum):
    """How a path was timed."""

    SPLINE = "spline"  # one toppra profile along a spline through the waypoints
    PIECEWISE = "piecewise"  # fallback: ruckig rest-to-rest between corners


@dataclass(frozen=True)
class TimingInfo:
    """Diagnostics of smooth_time_parameterize."""

    timing: Timing
    refinements: int  # rounds of polyline splitting before the spline stayed collision-free
    reason: str = ""  # why the fallback was taken


_TOPPRA_GRID_STEP = 0.01  # rad of chord length between toppra gridpoints (at most)


def _dedupe(path: FloatArray) -> FloatArray:
    keep = np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9
    return np.vstack([path[:1], path[1:][keep]])


def _chord(path: FloatArray) -> FloatArray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def load_timing() -> None:
    """Import toppra now (it takes seconds: matplotlib, scipy) rather than in the first plan."""
    import toppra

    toppra.setup_logging("ERROR")


def _spline(path: FloatArray) -> Any:
    import toppra

    return toppra.SplineInterpolator(_chord(path), path, bc_type="natural")


def _spline_collisions(spline: Any, chord: FloatArray, checker: CollisionChecker,
                       resolution: float) -> NDArray[np.intp]:
    """Indices of the polyline segments whose stretch of the spline is invalid (checked every
    resolution / 2 of chord length, which bounds each joint's step near the polyline)."""
    n = max(2, math.ceil(2.0 * float(chord[-1]) / resolution) + 1)
    ss = np.linspace(0.0, float(chord[-1]), n)
    bad = ~checker.valid(spline(ss))
    if not bad.any():
        return np.zeros(0, np.intp)
    seg = np.clip(np.searchsorted(chord, ss[bad], side="right") - 1, 0, len(chord) - 2)
    return np.unique(seg)


def _toppra_profile(spline: Any, length: float, lim: Limits) -> Any:
    import toppra.algorithm as algo
    import toppra.constraint as tc

    grid = np.linspace(0.0, length, max(100, math.ceil(length / _TOPPRA_GRID_STEP) + 1))
    vel = tc.JointVelocityConstraint(np.stack([-lim.velocity, lim.velocity], axis=1))
    acc = tc.JointAccelerationConstraint(
        np.stack([-lim.acceleration, lim.acceleration], axis=1),
        discretization_scheme=tc.DiscretizationType.Interpolation)
    inst = algo.TOPPRA([vel, acc], spline, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory(0.0, 0.0)


def _sample_profile(profile: Any, start: FloatArray, goal: FloatArray, lim: Limits,
                    hz: float, max_retries: int) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities of a toppra trajectory on the hz grid, stretched in time (a
    whole number of periods, then more if a finite difference exceeds the limits)."""
    duration = float(profile.duration)
    stretch = 1.0
    for _ in range(max_retries + 1):
        k = max(1, math.ceil(duration * stretch * hz - 1e-9))
        f = k / hz / duration  # >= stretch: time runs f times slower than the profile
        t = np.arange(k + 1) / hz / f
        q = np.asarray(profile(t), dtype=np.float64)
        v = np.asarray(profile(t, 1), dtype=np.float64) / f
        q[0], q[-1], v[0], v[-1] = start, goal, 0.0, 0.0
        fv = np.diff(q, axis=0) * hz
        fa = np.diff(np.vstack([np.zeros(DOF), fv, np.zeros(DOF)]), axis=0) * hz
        over = max(float(np.max(np.abs(fv) / lim.velocity)),
                   float(np.sqrt(np.max(np.abs(fa) / lim.acceleration))))
        if over <= 1.0 + 1e-9:
            return q, v
        stretch = f * over * 1.001
    raise PlanningError(PlanningFailure.TIME_PARAMETERIZATION,
                        f"the spline's samples exceed the limits by {over:.3f}x")


def smooth_time_parameterize(
    path: ArrayLike,
    checker: CollisionChecker,
    limits: Limits | None = None,
    hz: float = SAMPLE_HZ,
    resolution: float = math.radians(1.0),
    max_refinements: int = 4,
    max_retries: int = 8,
    info: Callable[[TimingInfo], None] | None = None,
) -> JointTrajectory:
    """One continuous profile (rest at the two ends only) through a joint path (n, 7).

    A natural cubic spline through the waypoints, timed by toppra under `limits` (velocity and
    acceleration; toppra has no jerk limit), sampled at `hz`. The spline is checked against
    `checker` every `resolution`/2 of joint motion; the segments where it collides are split
    (up to `max_refinements` rounds). If it still collides or toppra fails, the path is timed
    by time_parameterize (rest-to-rest between corners, on the checked polyline). `info`, if
    given, receives TimingInfo. Deterministic: the same path gives the same trajectory.
    """
    lim = limits or Limits()
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != DOF or len(p) == 0 or not np.all(np.isfinite(p)):
        raise PlanningError(PlanningFailure.INVALID_REQUEST,
                            f"path must be (n, 7) finite, got shape {p.shape}")
    knots = _dedupe(p)
    reason = ""
    rounds = 0
    if len(knots) < 2:
        reason = "the path does not move"
    else:
        while True:
            spline = _spline(knots)
            chord = _chord(knots)
            bad = _spline_collisions(spline, chord, checker, resolution)
            if len(bad) == 0:
                break
            if rounds == max_refinements:
                reason = f"the spline leaves the free corridor after {rounds} refinements"
                break
            rounds += 1
            mids = 0.5 * (knots[bad] + knots[bad + 1])
            knots = np.insert(knots, bad + 1, mids, axis=0)
        if not reason:
            try:
                profile = _toppra_profile(spline, float(chord[-1]), lim)
            except (ValueError, RuntimeError) as e:
                profile, reason = None, f"toppra: {e}"
            if profile is None:
                reason = reason or "toppra found no parameterisation"
            else:
                try:
                    q, v = _sample_profile(profile, p[0], p[-1], lim, hz, max_retries)
                except PlanningError as e:
                    reason = str(e)
                else:
                    if info:
                        info(TimingInfo(Timing.SPLINE, rounds))
                    return JointTrajectory(ARM_JOINTS, np.arange(len(q)) / hz, q, v)
    if info:
        info(TimingInfo(Timing.PIECEWISE, 0, reason))
    return time_parameterize(p, lim, hz)


def cartesian_deviation(traj: JointTrajectory, a: ArrayLike, b: ArrayLike) -> float:
    """Largest distance (m) of the TCP at the trajectory samples from the segment a-b."""
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    p = fk(traj.positions)[:, :3, 3]
    d = pb - pa
    t = np.clip((p - pa) @ d / max(float(d @ d), 1e-12), 0.0, 1.0)
    return float(np.max(np.linalg.norm(p - (pa + t[:, None] * d), axis=1)))


__all__ = [
    "SAMPLE_HZ",
    "Limits",
    "PlanInfo",
    "PlannerOptions",
    "PlanningError",
    "PlanningFailure",
    "Timing",
    "TimingInfo",
    "cartesian_deviation",
    "interpolate_path",
    "load_timing",
    "plan_cartesian",
    "plan_joint_path",
    "plan_to_pose",
    "seed_ompl",
    "smooth_time_parameterize",
    "solve_goal",
    "time_parameterize",
]
