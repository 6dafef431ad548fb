"""Franka Panda kinematics in numpy: forward kinematics, Jacobian, numerical IK and limits.

The chain uses Franka's published (Craig / modified) DH parameters, which equal the joint
origins of pybullet_data's ``franka_panda/panda.urdf``: ``panda_link8`` (flange) is 0.107 m
past joint 7, ``panda_hand`` is the flange turned by -45 deg about z, and the TCP
(``panda_grasptarget`` in that URDF, ``EE_FRAME`` of the contract) is 0.105 m along the hand's z
axis (the URDF's value, not Franka's 0.1034 m).

Every function takes joint vectors of shape (7,) or batches (..., 7) and works in the base frame
``panda_link0``. Nothing here imports pybullet or rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.errors import CraftError
from craft_ros.geometry import Pose
from craft_ros.rotations import rotation_error

FloatArray = NDArray[np.float64]

DOF = 7

# Franka datasheet limits (the URDF's position limits are a little wider; these are the ones
# the real controller enforces).
Q_MIN: FloatArray = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX: FloatArray = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
V_MAX: FloatArray = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])  # rad/s
A_MAX: FloatArray = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])  # rad/s^2
J_MAX: FloatArray = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])  # rad/s^3
for _a in (Q_MIN, Q_MAX, V_MAX, A_MAX, J_MAX):
    _a.setflags(write=False)

# Modified DH: T_i = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(q_i) TransZ(d_i).
DH_A: FloatArray = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088])
DH_D: FloatArray = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0])
DH_ALPHA: FloatArray = np.array([0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2,
                                 math.pi / 2, math.pi / 2])
FLANGE_OFFSET = 0.107  # panda_link8 along link7 z
HAND_YAW = -math.pi / 4  # panda_hand relative to panda_link8
TCP_OFFSET = 0.105  # panda_grasptarget along panda_hand z
FINGER_OFFSET = 0.0584  # finger joint origins along panda_hand z

# Indices of the frames fk_frames returns.
LINK_NAMES: tuple[str, ...] = (
    "panda_link0", "panda_link1", "panda_link2", "panda_link3", "panda_link4", "panda_link5",
    "panda_link6", "panda_link7", "panda_link8", "panda_hand", "panda_grasptarget",
)
LINK_INDEX: dict[str, int] = {n: i for i, n in enumerate(LINK_NAMES)}
HAND = LINK_INDEX["panda_hand"]
TCP = LINK_INDEX["panda_grasptarget"]


def _fixed(z: float, yaw: float = 0.0) -> FloatArray:
    t = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    t[:2, :2] = [[c, -s], [s, c]]
    t[2, 3] = z
    return t


_T_FLANGE = _fixed(FLANGE_OFFSET)
_T_HAND = _fixed(FLANGE_OFFSET, HAND_YAW)  # link7 -> hand
_T_TCP = _fixed(TCP_OFFSET)
_CA, _SA = np.cos(DH_ALPHA).round(15), np.sin(DH_ALPHA).round(15)


def fk_frames(q: ArrayLike) -> FloatArray:
    """Base-frame 4x4 poses of every frame in LINK_NAMES, shape (..., 11, 4, 4)."""
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape[-1] != DOF:
        raise ValueError(f"expected joint vectors of length 7, got shape {qa.shape}")
    batch = qa.shape[:-1]
    c, s = np.cos(qa), np.sin(qa)
    joint = np.zeros((*batch, DOF, 4, 4))
    joint[..., 0, 0] = c
    joint[..., 0, 1] = -s
    joint[..., 0, 3] = DH_A
    joint[..., 1, 0] = s * _CA
    joint[..., 1, 1] = c * _CA
    joint[..., 1, 2] = -_SA
    joint[..., 1, 3] = -_SA * DH_D
    joint[..., 2, 0] = s * _SA
    joint[..., 2, 1] = c * _SA
    joint[..., 2, 2] = _CA
    joint[..., 2, 3] = _CA * DH_D
    joint[..., 3, 3] = 1.0
    out = np.empty((*batch, len(LINK_NAMES), 4, 4))
    out[..., 0, :, :] = np.eye(4)
    t = joint[..., 0, :, :]
    out[..., 1, :, :] = t
    for i in range(1, DOF):
        t = t @ joint[..., i, :, :]
        out[..., i + 1, :, :] = t
    out[..., 8, :, :] = t @ _T_FLANGE
    hand = t @ _T_HAND
    out[..., 9, :, :] = hand
    out[..., 10, :, :] = hand @ _T_TCP
    return out


def fk(q: ArrayLike, link: str = "panda_grasptarget") -> FloatArray:
    """Base-frame 4x4 pose of one link (default the TCP), shape (..., 4, 4)."""
    return fk_frames(q)[..., LINK_INDEX[link], :, :]


def fk_pose(q: ArrayLike, link: str = "panda_grasptarget") -> Pose:
    """Pose of one link for a single configuration."""
    return Pose.from_matrix(fk(q, link))


def jacobian_from_frames(frames: FloatArray, link: int = TCP) -> FloatArray:
    """Geometric Jacobian (..., 6, 7) of frame `link` (rows: linear, angular; base frame)."""
    axes = frames[..., 1:8, :3, 2]  # joint i turns about z of frame i
    origins = frames[..., 1:8, :3, 3]
    p = frames[..., link, None, :3, 3]
    jac = np.empty((*frames.shape[:-3], 6, DOF))
    jac[..., :3, :] = np.swapaxes(np.cross(axes, p - origins), -1, -2)
    jac[..., 3:, :] = np.swapaxes(axes, -1, -2)
    return jac


def jacobian(q: ArrayLike, link: str = "panda_grasptarget") -> FloatArray:
    """Geometric Jacobian (..., 6, 7) of a link at q (linear rows first)."""
    return jacobian_from_frames(fk_frames(q), LINK_INDEX[link])


class IKFailure(StrEnum):
    """Why inverse kinematics found no solution."""

    OUT_OF_REACH = "out_of_reach"  # farther from the shoulder than the arm reaches
    NO_CONVERGENCE = "no_convergence"  # no seed converged within tolerance and joint limits
    REJECTED = "rejected"  # solutions exist but the caller's filter rejected all of them


class IKError(CraftError):
    """Inverse kinematics failed; `reason` says why."""

    def __init__(self, reason: IKFailure, message: str) -> None:
        super().__init__(f"IK {reason.value}: {message}")
        self.reason = reason


@dataclass(frozen=True)
class IKOptions:
    """Tuning of solve_ik."""

    n_seeds: int = 8  # random restarts besides the given seed, solved together
    max_iterations: int = 100
    position_tolerance: float = 1e-3  # m
    orientation_tolerance: float = math.radians(0.5)  # rad
    orientation_weight: float = 0.5  # m per rad in the least-squares error
    damping: float = 1e-3  # constant part of the (error-adaptive) damping lambda
    max_step: float = 0.4  # rad per iteration, per joint
    patience: int = 15  # iterations to keep going after a first solution from a random seed
    max_reseeds: int = 16  # fresh random seeds to replace solutions that `accept` rejects


# Shoulder (joint 2 axis) to TCP at full stretch, plus 1 cm of slack.
_MAX_REACH = (math.hypot(0.316, 0.0825) + math.hypot(0.384, 0.0825)
              + math.hypot(0.088, FLANGE_OFFSET + TCP_OFFSET) + 0.01)


def _errors(frames: FloatArray, target: FloatArray, link: int) -> FloatArray:
    t = frames[..., link, :, :]
    e = np.empty((*t.shape[:-2], 6))
    e[..., :3] = target[:3, 3] - t[..., :3, 3]
    e[..., 3:] = rotation_error(target[:3, :3], t[..., :3, :3])
    return e


def pose_error(q: ArrayLike, target: Pose | FloatArray,
               link: str = "panda_grasptarget") -> tuple[FloatArray, FloatArray]:
    """Position error (m) and orientation error (rad) of `link` at q (..., 7) from target."""
    tgt = target.matrix() if isinstance(target, Pose) else np.asarray(target, dtype=np.float64)
    e = _errors(fk_frames(q), tgt, LINK_INDEX[link])
    return np.linalg.norm(e[..., :3], axis=-1), np.linalg.norm(e[..., 3:], axis=-1)


def solve_ik(
    target: Pose | FloatArray,
    seed: ArrayLike,
    rng: np.random.Generator,
    options: IKOptions | None = None,
    link: str = "panda_grasptarget",
    accept: Callable[[FloatArray], bool] | None = None,
) -> FloatArray:
    """Joint vector (7,) putting `link` at `target` (Pose or 4x4), close to `seed`.

    Levenberg-Marquardt-damped least squares (damping grows with the error) with joint-limit
    clamping runs from the seed and from `options.n_seeds` configurations drawn uniformly
    within the limits by `rng`, all seeds at once (vectorised). It stops as soon as the seed's
    own run converges, or `patience` iterations after a first solution from a random seed.
    Among the solutions within tolerance (1 mm, 0.5 deg by default) that `accept(q) -> bool`
    (if given, e.g. a collision check) accepts, the one nearest the seed (Euclidean in joint
    space) is returned; rejected solutions are replaced by fresh random seeds.
    Raises IKError(OUT_OF_REACH | NO_CONVERGENCE | REJECTED).
    """
    opt = options or IKOptions()
    tgt = target.matrix() if isinstance(target, Pose) else np.asarray(target, dtype=np.float64)
    li = LINK_INDEX[link]
    q0 = np.clip(np.asarray(seed, dtype=np.float64).reshape(DOF), Q_MIN, Q_MAX)
    shoulder = np.array([0.0, 0.0, DH_D[0]])
    dist = float(np.linalg.norm(tgt[:3, 3] - shoulder))
    if dist > _MAX_REACH:
        raise IKError(IKFailure.OUT_OF_REACH,
                      f"target is {dist:.3f} m from the shoulder, reach is {_MAX_REACH:.3f} m")
    q = np.vstack([q0, rng.uniform(Q_MIN, Q_MAX, size=(opt.n_seeds, DOF))])
    n = len(q)
    w = np.array([1.0, 1.0, 1.0, *([opt.orientation_weight] * 3)])
    eye6 = np.eye(6)
    pos_tight, ang_tight = 0.1 * opt.position_tolerance, 0.1 * opt.orientation_tolerance
    frozen = np.zeros(n, dtype=bool)  # converged (accepted or not): no more steps
    good = np.zeros(n, dtype=bool)  # converged, within tolerance, accepted
    rejected = reseeds = 0
    first_good: int | None = None

    def judge(i: int, pe: float, ae: float) -> None:
        nonlocal rejected, reseeds
        if pe > opt.position_tolerance or ae > opt.orientation_tolerance:
            return
        frozen[i] = True
        if accept is None or accept(q[i]):
            good[i] = True
        elif i > 0 and reseeds < opt.max_reseeds:
            rejected += 1
            reseeds += 1
            q[i] = rng.uniform(Q_MIN, Q_MAX)
            frozen[i] = False
        else:
            rejected += 1

    for it in range(opt.max_iterations):
        frames = fk_frames(q)
        e = _errors(frames, tgt, li)
        pe = np.linalg.norm(e[:, :3], axis=1)
        ae = np.linalg.norm(e[:, 3:], axis=1)
        # Converge well past the tolerance, so a solution is comfortably inside it.
        for i in np.flatnonzero((pe < pos_tight) & (ae < ang_tight) & ~frozen):
            judge(int(i), float(pe[i]), float(ae[i]))
        if good.any() and first_good is None:
            first_good = it
        if good[0] or frozen.all() or (first_good is not None and it - first_good >= opt.patience):
            break
        jac = jacobian_from_frames(frames, li) * w[:, None]
        ew = e * w
        lam2 = 0.5 * np.sum(ew * ew, axis=1) + opt.damping**2
        jt = np.swapaxes(jac, 1, 2)
        y = np.linalg.solve(jac @ jt + lam2[:, None, None] * eye6, ew[..., None])
        dq = (jt @ y)[..., 0]
        big = np.max(np.abs(dq), axis=1, keepdims=True)
        dq *= np.minimum(1.0, opt.max_step / np.maximum(big, 1e-12))
        dq[frozen] = 0.0
        q = np.clip(q + dq, Q_MIN, Q_MAX)
    else:
        pe, ae = pose_error(q, tgt, link)
        for i in np.flatnonzero(~frozen):
            judge(int(i), float(pe[i]), float(ae[i]))
    if not good.any():
        if rejected:
            raise IKError(IKFailure.REJECTED, f"all {rejected} IK solutions were rejected")
        pe, ae = pose_error(q, tgt, link)
        best = int(np.argmin(pe + ae * opt.orientation_weight))
        raise IKError(IKFailure.NO_CONVERGENCE,
                      f"no solution within tolerance from {n + reseeds} seeds (best: position "
                      f"error {pe[best] * 1e3:.1f} mm, "
                      f"orientation {math.degrees(ae[best]):.2f} deg)")
    cand = q[good]
    return cand[int(np.argmin(np.linalg.norm(cand - q0, axis=1)))].copy()


def within_limits(q: ArrayLike, tol: float = 1e-9) -> bool:
    """True if every joint of q (7,) or (..., 7) is within the datasheet position limits."""
    qa = np.asarray(q, dtype=np.float64)
    return bool(np.all(qa >= Q_MIN - tol) and np.all(qa <= Q_MAX + tol))
