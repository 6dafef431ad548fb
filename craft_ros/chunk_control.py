"""From a policy's action chunk to arm commands (the policy node's control math, without ROS).

State policies: each tick's chunk joins the temporal ensemble (craft_ros.ensemble); a gripper
change predicted for the next step is commanded alone (the arm holds while the fingers act),
otherwise the next `horizon` ensembled TCP poses become joint waypoints by IK, each seeded by
the one before. Vision policies: the first n relative steps of the chunk are composed into one
TCP target, its translation clamped to max_step_m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from craft_ros.ensemble import PoseTarget, TemporalEnsembler, gripper_decision
from craft_ros.geometry import Pose, matrix_to_quat, quat_to_matrix
from craft_ros.kinematics import Q_MAX, Q_MIN, IKError, IKOptions, solve_ik
from craft_ros.rotations import rotvec_to_matrix

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class StateCommand:
    """What one state-policy tick commands: a gripper change, or arm waypoints (maybe none)."""

    gripper_open: bool | None = None  # not None: command it, hold the arm, wait for the fingers
    waypoints: tuple[F64, ...] = ()  # arm joints, one per control step from now on


def ik_waypoints(targets: list[PoseTarget], q_arm: F64, rng: np.random.Generator,
                 ik: IKOptions) -> list[F64]:
    """Arm joints reaching each target in turn, each solve seeded by the one before; stops at
    the first target without a solution."""
    seed = np.clip(q_arm, Q_MIN, Q_MAX)
    waypoints = []
    for t in targets:
        try:
            seed = solve_ik(Pose(tuple(float(v) for v in t.position),  # type: ignore[arg-type]
                                 tuple(float(v) for v in t.quat)),  # type: ignore[arg-type]
                            seed, rng, ik)
        except IKError:
            break
        waypoints.append(seed)
    return waypoints


def state_command(ensembler: TemporalEnsembler, k: int, ee: Pose, chunk: NDArray[np.floating],
                  is_open: bool, q_arm: F64, horizon: int, rng: np.random.Generator,
                  ik: IKOptions) -> StateCommand:
    """Ensemble the chunk predicted at step k from the TCP pose ee, then command step k+1.."""
    ensembler.add(k, ee.position, ee.orientation, chunk)
    nxt = ensembler.target(k + 1)
    assert nxt is not None
    want_open = gripper_decision(is_open, nxt.p_open, band=0.05)
    if want_open != is_open:
        ensembler.clear()
        return StateCommand(gripper_open=want_open)
    targets = [t for j in range(1, max(1, horizon) + 1)
               if (t := ensembler.target(k + j)) is not None]
    return StateCommand(waypoints=tuple(ik_waypoints(targets, q_arm, rng, ik)))


def chunk_pose(ee: Pose, chunk: NDArray[np.floating], n: int, max_step_m: float) -> Pose:
    """The TCP target of a vision chunk's first n steps (relative translation, rotation
    vector), the summed translation clamped to max_step_m."""
    d = np.sum(chunk[:n, :3], axis=0)
    norm = float(np.linalg.norm(d))
    if norm > max_step_m:
        d *= max_step_m / norm
    rot = np.eye(3)
    for r in chunk[:n, 3:6]:
        rot = rotvec_to_matrix(np.asarray(r, np.float64)) @ rot
    return Pose(tuple(float(v) for v in np.asarray(ee.position) + d),  # type: ignore[arg-type]
                matrix_to_quat(rot @ quat_to_matrix(ee.orientation)))
