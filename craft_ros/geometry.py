"""Rigid transforms: positions in metres, quaternions (x, y, z, w) as in ROS.

The rotation maths is craft_ros.rotations; these are its scalar (tuple) forms for Pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from craft_ros import rotations

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def quat_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    """Quaternion of fixed-axis roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    return _quat(rotations.rpy_to_quat((roll, pitch, yaw)))


def quat_to_matrix(q: Quat) -> NDArray[np.float64]:
    """3x3 rotation matrix of a quaternion (x, y, z, w); ValueError for a zero one."""
    return rotations.quat_to_matrix(q)


def matrix_to_quat(m: NDArray[np.float64]) -> Quat:
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix, w >= 0."""
    return _quat(rotations.matrix_to_quat(m))


def _quat(q: NDArray[np.float64]) -> Quat:
    x, y, z, w = (float(v) for v in q)
    return (x, y, z, w)


@dataclass(frozen=True)
class Pose:
    """A rigid transform: child frame expressed in a parent frame."""

    position: Vec3 = (0.0, 0.0, 0.0)
    orientation: Quat = (0.0, 0.0, 0.0, 1.0)

    @staticmethod
    def from_matrix(t: NDArray[np.float64]) -> Pose:
        """Pose of a 4x4 homogeneous matrix."""
        p = t[:3, 3]
        return Pose((float(p[0]), float(p[1]), float(p[2])), matrix_to_quat(t[:3, :3]))

    def matrix(self) -> NDArray[np.float64]:
        """4x4 homogeneous matrix."""
        t = np.eye(4)
        t[:3, :3] = quat_to_matrix(self.orientation)
        t[:3, 3] = self.position
        return t

    def __mul__(self, other: Pose) -> Pose:
        return Pose.from_matrix(self.matrix() @ other.matrix())

    def inverse(self) -> Pose:
        """The inverse transform."""
        r = quat_to_matrix(self.orientation)
        t = np.eye(4)
        t[:3, :3] = r.T
        t[:3, 3] = -r.T @ np.asarray(self.position)
        return Pose.from_matrix(t)

    def transform_point(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Apply to one point (3,) or many points (n, 3)."""
        r = quat_to_matrix(self.orientation)
        return np.asarray(p) @ r.T + np.asarray(self.position)


def look_at(eye: Vec3, target: Vec3, up: Vec3 = (0.0, 0.0, 1.0)) -> Pose:
    """Pose of an REP-103 optical frame (z forward, x right, y down) at eye looking at target."""
    e, t, u = (np.asarray(v, np.float64) for v in (eye, target, up))
    z = t - e
    z /= np.linalg.norm(z)
    x = np.cross(z, u)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: view direction parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4, dtype=np.float64)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, e
    return Pose.from_matrix(m)
