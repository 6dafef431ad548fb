"""The one rotation module: quaternions (x, y, z, w) as in ROS, matrices, rotation vectors, rpy.

Every function takes batches (any leading shape) and returns arrays; scipy's Rotation does the
conversions. Quaternions returned are unit and canonical (w >= 0). Roll-pitch-yaw are fixed
axes: R = Rz(yaw) Ry(pitch) Rx(roll) (ROS's, URDF's and PyBullet's convention).
craft_ros.geometry holds the scalar (tuple) forms used by Pose.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

F64 = NDArray[np.float64]


def _rotation(q: ArrayLike) -> tuple[Rotation, tuple[int, ...]]:
    a = np.asarray(q, np.float64)
    if a.shape[-1:] != (4,):
        raise ValueError(f"quaternions must have shape (..., 4), got {a.shape}")
    if np.any(np.einsum("...i,...i->...", a, a) < 1e-24):
        raise ValueError("zero quaternion")
    return Rotation.from_quat(a.reshape(-1, 4)), a.shape[:-1]


def _matrices(m: ArrayLike) -> tuple[Rotation, tuple[int, ...]]:
    a = np.asarray(m, np.float64)
    if a.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrices must have shape (..., 3, 3), got {a.shape}")
    return Rotation.from_matrix(a.reshape(-1, 3, 3)), a.shape[:-2]


def _quat_out(r: Rotation, shape: tuple[int, ...]) -> F64:
    return np.asarray(r.as_quat(canonical=True), np.float64).reshape(*shape, 4)


def quat_multiply(a: ArrayLike, b: ArrayLike) -> F64:
    """Hamilton products a*b (rotate by b, then by a) of (..., 4) quaternions; not normalised."""
    p, q = np.asarray(a, np.float64), np.asarray(b, np.float64)
    x1, y1, z1, w1 = np.moveaxis(p, -1, 0)
    x2, y2, z2, w2 = np.moveaxis(q, -1, 0)
    return np.stack([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                     w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2], axis=-1)


def quat_conjugate(q: ArrayLike) -> F64:
    """Conjugates (the inverses of unit quaternions), (..., 4)."""
    out = np.array(q, np.float64)
    out[..., :3] *= -1.0
    return out


def quat_to_matrix(q: ArrayLike) -> F64:
    """(..., 3, 3) rotation matrices of (..., 4) quaternions (normalised first)."""
    r, shape = _rotation(q)
    return np.asarray(r.as_matrix(), np.float64).reshape(*shape, 3, 3)


def matrix_to_quat(m: ArrayLike) -> F64:
    """(..., 4) unit quaternions, w >= 0, of (..., 3, 3) rotation matrices."""
    return _quat_out(*_matrices(m))


def rotvec_to_quat(v: ArrayLike) -> F64:
    """(..., 4) unit quaternions, w >= 0, of (..., 3) rotation vectors (axis * angle)."""
    a = np.asarray(v, np.float64)
    return _quat_out(Rotation.from_rotvec(a.reshape(-1, 3)), a.shape[:-1])


def quat_to_rotvec(q: ArrayLike) -> F64:
    """(..., 3) rotation vectors, angle in [0, pi], of (..., 4) quaternions."""
    r, shape = _rotation(q)
    return np.asarray(r.as_rotvec(), np.float64).reshape(*shape, 3)


def rotvec_to_matrix(v: ArrayLike) -> F64:
    """(..., 3, 3) rotation matrices of (..., 3) rotation vectors."""
    a = np.asarray(v, np.float64)
    return np.asarray(Rotation.from_rotvec(a.reshape(-1, 3)).as_matrix(),
                      np.float64).reshape(*a.shape[:-1], 3, 3)


def matrix_to_rotvec(m: ArrayLike) -> F64:
    """(..., 3) rotation vectors, angle in [0, pi], of (..., 3, 3) rotation matrices."""
    r, shape = _matrices(m)
    return np.asarray(r.as_rotvec(), np.float64).reshape(*shape, 3)


def rpy_to_quat(rpy: ArrayLike) -> F64:
    """(..., 4) unit quaternions, w >= 0, of (..., 3) fixed-axis roll, pitch, yaw."""
    a = np.asarray(rpy, np.float64)
    return _quat_out(Rotation.from_euler("xyz", a.reshape(-1, 3)), a.shape[:-1])


def quat_to_rpy(q: ArrayLike) -> F64:
    """(..., 3) fixed-axis roll, pitch, yaw (pitch in [-pi/2, pi/2]) of (..., 4) quaternions."""
    r, shape = _rotation(q)
    return np.asarray(r.as_euler("xyz"), np.float64).reshape(*shape, 3)


def rotation_error(r_target: ArrayLike, r: ArrayLike) -> F64:
    """(..., 3) rotation vectors taking r to r_target in the base frame: log(Rt R^T)."""
    rt, rr = np.asarray(r_target, np.float64), np.asarray(r, np.float64)
    return matrix_to_rotvec(rt @ np.swapaxes(rr, -1, -2))


def z_axes(q: ArrayLike) -> F64:
    """(..., 3) z axis (third column of R) of (..., 4) quaternions: a gripper's approach."""
    return quat_to_matrix(q)[..., :, 2]


def quat_angle(a: ArrayLike, b: ArrayLike) -> F64:
    """Angles (rad, in [0, pi]) of the rotations taking orientations a to b, (...)."""
    p, q = np.asarray(a, np.float64), np.asarray(b, np.float64)
    p = p / np.linalg.norm(p, axis=-1, keepdims=True)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return 2.0 * np.arccos(np.clip(np.abs(np.einsum("...i,...i->...", p, q)), 0.0, 1.0))


def quat_slerp(q0: ArrayLike, q1: ArrayLike, s: ArrayLike) -> F64:
    """(n, 4) unit quaternions, w >= 0, along the shortest arc from q0 (s = 0) to q1 (s = 1)."""
    key = Rotation.from_quat(np.stack([np.asarray(q0, np.float64), np.asarray(q1, np.float64)]))
    return np.asarray(Slerp([0.0, 1.0], key)(np.asarray(s, np.float64)).as_quat(canonical=True),
                      np.float64)
