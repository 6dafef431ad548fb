"""Approach poses for SRP-only episodes: near the detected target, facing it, reachable, free.

The paper's real-robot recipe: sample an end-effector pose within 10 cm of the target position
with the gripper oriented towards it; IK and the (depth) planning scene reject the rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.codec import CodecError, Message
from craft_ros.collision import CollisionChecker
from craft_ros.errors import CraftError
from craft_ros.geometry import Pose, matrix_to_quat
from craft_ros.kinematics import IKError, IKOptions, solve_ik

FloatArray = NDArray[np.float64]


class ApproachError(CraftError):
    """No reachable, collision-free approach pose was found."""


@dataclass(frozen=True)
class ApproachRequest(Message):
    """/craft/approach/request: sample an approach pose from detections newer than after_ns."""

    request_id: str
    after_ns: int = 0
    seed: int | None = None  # None: the sampler's own seed

    def __post_init__(self) -> None:
        if not self.request_id:
            raise CodecError("request_id is empty")


@dataclass(frozen=True)
class ApproachResult(Message):
    """/craft/approach/result: the sampled approach (ok) or why there is none."""

    request_id: str
    ok: bool
    reason: str = ""
    pose: Pose | None = None
    q: tuple[float, ...] = ()
    distance: float = 0.0
    tries: int = 0
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the detected target position
    detection_stamp_ns: int = 0

    def __post_init__(self) -> None:
        if self.ok and (self.pose is None or len(self.q) != 7):
            raise CodecError("an ok approach result needs a pose and 7 joint values q")


@dataclass(frozen=True)
class ApproachParams:
    """The sampling region around the target."""

    distance: tuple[float, float] = (0.05, 0.10)  # m from the target centre
    elevation: tuple[float, float] = (math.radians(35), math.radians(85))  # above the horizon
    max_tries: int = 60


@dataclass(frozen=True)
class ApproachPose:
    """A sampled approach: the TCP pose, an IK solution, and how it was drawn."""

    pose: Pose
    q: tuple[float, ...]
    distance: float
    tries: int


def facing(position: FloatArray, target: FloatArray, roll: float) -> Pose:
    """TCP at position with its z axis (the approach) pointing at target, turned by roll."""
    z = target - position
    z = z / np.linalg.norm(z)
    ref = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.95 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll), math.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    return Pose(tuple(float(v) for v in position),  # type: ignore[arg-type]
                matrix_to_quat(np.column_stack([x, y, z])))


def sample_approach(target: ArrayLike, q_seed: ArrayLike, checker: CollisionChecker,
                    rng: np.random.Generator,
                    params: ApproachParams = ApproachParams()) -> ApproachPose:
    """Draw poses around target until one has a collision-free IK solution."""
    t = np.asarray(target, dtype=np.float64)
    # Face the robot's side of the target half the time: most of those are reachable.
    base_azimuth = math.atan2(-t[1], -t[0])
    ik = IKOptions(n_seeds=4, max_iterations=80)
    for k in range(1, params.max_tries + 1):
        d = float(rng.uniform(*params.distance))
        el = float(rng.uniform(*params.elevation))
        az = float(base_azimuth + rng.uniform(-math.pi / 2, math.pi / 2)
                   if rng.random() < 0.5 else rng.uniform(-math.pi, math.pi))
        u = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        pose = facing(t + d * u, t, float(rng.uniform(-math.pi, math.pi)))
        try:
            q = solve_ik(pose, q_seed, rng, ik, accept=checker.is_valid)
        except IKError:
            continue
        return ApproachPose(pose, tuple(float(v) for v in q), d, k)
    raise ApproachError(f"no reachable, collision-free pose within "
                        f"{params.distance[1]:.2f} m of {np.round(t, 3).tolist()} "
                        f"in {params.max_tries} tries")
