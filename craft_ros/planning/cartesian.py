"""Straight Cartesian lines of the TCP as joint waypoints (plan_cartesian: one seeded IK per
step, staying on the arm's branch, then collision-checked), and how far a timed trajectory strays
from such a line (cartesian_deviation). Pure logic (no rclpy, no pybullet).
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros import rotations
from craft_ros.collision import CollisionChecker
from craft_ros.geometry import Pose
from craft_ros.kinematics import IKError, IKFailure, IKOptions, fk, solve_ik
from craft_ros.planning.joint_space import interpolate_path
from craft_ros.planning.options import PlanningError, PlanningFailure, as_q, check_endpoint
from craft_ros.trajectory import JointTrajectory

FloatArray = NDArray[np.float64]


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
    q0 = as_q(start, "start")
    check_endpoint(checker, q0, "start")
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

def cartesian_deviation(traj: JointTrajectory, a: ArrayLike, b: ArrayLike) -> float:
    """Largest distance (m) of the TCP at the trajectory samples from the segment a-b."""
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    p = fk(traj.positions)[:, :3, 3]
    d = pb - pa
    t = np.clip((p - pa) @ d / max(float(d @ d), 1e-12), 0.0, 1.0)
    return float(np.max(np.linalg.norm(p - (pa + t[:, None] * d), axis=1)))
