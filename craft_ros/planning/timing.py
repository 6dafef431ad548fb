"""Time parameterisation of joint paths into JointTrajectory samples on a 120 Hz grid.

``smooth_time_parameterize`` (what the motion nodes use) times a whole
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
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import DurationDiscretization, InputParameter, Result, Ruckig, Trajectory

from craft_ros.collision import CollisionChecker
from craft_ros.kinematics import DOF
from craft_ros.planning.options import Limits, PlanningError, PlanningFailure
from craft_ros.trajectory import JointTrajectory
from msgs_py.contract import ARM_JOINTS

FloatArray = NDArray[np.float64]

SAMPLE_HZ = 120.0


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
