"""A trained policy in closed loop, one control tick at a time, as plain values.

The policy node feeds each tick what a robot offers (joints, TCP pose, instruction, and the
detection or the images) and publishes the Command it gets back; the state it keeps between
ticks (chunk ensembling, the gripper wait, the tracked target) lives here, testable without
ROS. The policies are anything with the right `act` (policies.runtime's, in the graph).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from craft_ros.chunk_control import chunk_pose, state_command
from craft_ros.ensemble import GripperWait, TemporalEnsembler
from craft_ros.geometry import Pose
from craft_ros.kinematics import Q_MAX, Q_MIN, IKError, IKOptions, solve_ik
from craft_ros.observation import TargetTracker, state_observation

F64 = NDArray[np.float64]
Vec3 = tuple[float, float, float]
IK = IKOptions(n_seeds=0, max_iterations=40)  # from the current joints: no restarts


class StateActor(Protocol):
    def act(self, obs: NDArray[np.float32], instruction: str) -> NDArray[np.floating]: ...


class VisionActor(Protocol):
    def act(self, table: NDArray[np.uint8], wrist: NDArray[np.uint8],
            proprio: NDArray[np.float32], instruction: str) -> NDArray[np.floating]: ...


@dataclass(frozen=True)
class Command:
    """What one tick commands: the arm from `start` through `waypoints`, one every period_s
    (none: the arm keeps its last command), and the gripper (None: unchanged)."""

    start: F64 | None = None
    waypoints: tuple[F64, ...] = ()
    period_s: float = 0.0
    gripper_open: bool | None = None


class GripperState:
    """The last gripper command given: a change is commanded once."""

    def __init__(self) -> None:
        self.open: bool | None = None

    def change(self, want_open: bool) -> bool | None:
        """want_open if it changes the state (then it is the state), else None."""
        if want_open == self.open:
            return None
        self.open = want_open
        return want_open


class StateController:
    """The state policy: observe, predict a chunk, ensemble, command `horizon` steps as one
    trajectory (IK from the current joints); a gripper change holds the arm until the fingers
    settle, as the training data does."""

    def __init__(self, policy: StateActor, rate_hz: float, horizon: int, ensemble_m: float,
                 ensemble_window: int) -> None:
        self.policy = policy
        self.period_s = 1.0 / rate_hz
        self.horizon = horizon
        self.ensembler = TemporalEnsembler(ensemble_m, ensemble_window)
        self.tracker = TargetTracker()
        self.wait = GripperWait()
        self.gripper = GripperState()
        self.rng = np.random.default_rng(0)
        self.k = 0  # policy steps of this episode

    def reset(self, seed: int | None) -> None:
        """A new episode (IK restarts repeat per episode seed)."""
        self.ensembler.clear()
        self.tracker.reset()
        self.wait.reset()
        self.gripper = GripperState()
        self.k = 0
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def tick(self, now: int, q: F64, ee: Pose, instruction: str,
             detection: Vec3 | None) -> Command:
        """One tick at sim time now; q: the 9 joints in the contract's order."""
        first = self.gripper.change(True) if self.gripper.open is None else None  # start open
        is_open = bool(self.gripper.open)
        width = float(q[7] + q[8])
        if self.wait.update(now, width):
            return Command(gripper_open=first)
        target = self.tracker.update(detection, is_open)
        if target is None:
            return Command(gripper_open=first)  # no detection yet: the arm holds
        obs = state_observation(ee.position, ee.orientation, float(is_open), target)
        chunk = self.policy.act(obs, instruction)
        k, self.k = self.k, self.k + 1
        cmd = state_command(self.ensembler, k, ee, chunk, is_open, q[:7], self.horizon,
                            self.rng, IK)
        if cmd.gripper_open is not None:
            self.wait.start(now, width)
            return Command(q[:7], (q[:7],), 0.05, self.gripper.change(cmd.gripper_open))
        return Command(q[:7], tuple(cmd.waypoints), self.period_s, first)


class VisionController:
    """The image policy: predict a chunk from both cameras, command the pose `horizon` steps
    into it (0: its end), at most max_step_m away."""

    def __init__(self, policy: VisionActor, rate_hz: float, horizon: int,
                 max_step_m: float) -> None:
        self.policy = policy
        self.rate_hz = rate_hz
        self.horizon = horizon
        self.max_step_m = max_step_m
        self.gripper = GripperState()
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int | None) -> None:
        """A new episode."""
        self.gripper = GripperState()
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def tick(self, q: F64, ee: Pose, instruction: str, table: NDArray[np.uint8],
             wrist: NDArray[np.uint8]) -> Command:
        """One tick; proprioception as in the training cache: joints (9), gripper opening,
        TCP position and quaternion."""
        proprio = np.array([*q, q[7] + q[8], *ee.position, *ee.orientation], np.float32)
        chunk = self.policy.act(table, wrist, proprio, instruction)
        n = len(chunk) if self.horizon == 0 else min(self.horizon, len(chunk))
        q0 = np.clip(np.asarray(proprio[:7], np.float64), Q_MIN, Q_MAX)
        grip = self.gripper.change(bool(chunk[0, 6] > 0.5))
        try:
            goal = solve_ik(chunk_pose(ee, chunk, n, self.max_step_m), q0, self.rng, IK)
        except IKError:
            return Command(gripper_open=grip)
        return Command(q0, (goal,), n / self.rate_hz, grip)
