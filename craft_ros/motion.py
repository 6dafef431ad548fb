"""Requests between the task side and the motion nodes, as typed values.

On the wire they are craft_msgs goals (nodes/goal_messages.py reads them through the codec,
craft_ros.codec, so every field is checked); in bags they are recorded as JSON of these
dataclasses, request_id being the goal's id.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from craft_ros.codec import CodecError, Message
from craft_ros.geometry import Pose
from msgs_py.contract import GRIPPER_OPEN_WIDTH as MAX_OPENING


class MotionKind(StrEnum):
    """How the planner reaches a pose."""

    FREE = "free"  # collision-free joint-space path (OMPL RRTConnect), any shape
    LINEAR = "linear"  # near-straight Cartesian line of the TCP


class MotionState(StrEnum):
    """Progress of a request."""

    ACCEPTED = "accepted"  # planned, trajectory sent, executing
    SUCCEEDED = "succeeded"  # executed; the arm is at the goal
    FAILED = "failed"  # not planned or not executed; reason says why
    CANCELED = "canceled"  # the client canceled the goal (it gave up waiting, say)


@dataclass(frozen=True)
class MotionRequest(Message):
    """Move the TCP to `target` (base frame)."""

    request_id: str
    kind: MotionKind
    target: Pose
    allow_contact: tuple[str, ...] = ()  # obstacles the fingers may touch (the grasp target)
    gripper_width: float = 0.08  # opening assumed by the collision model
    speed: float = 1.0  # fraction of the Panda's velocity/acceleration limits
    attached: str = ""  # name of a held object (moves with the hand)
    joint_goal: tuple[float, ...] = ()  # a known IK solution of target, used as the goal

    def __post_init__(self) -> None:
        if self.joint_goal and len(self.joint_goal) != 7:
            raise CodecError(f"joint_goal needs 7 values, got {len(self.joint_goal)}")
        if not self.request_id:
            raise CodecError("request_id is empty")
        if not 0 < self.speed <= 1:
            raise CodecError(f"speed must be in (0, 1], got {self.speed}")
        # A measured opening (a held object's width) may sit a little past the full opening.
        if not 0 <= self.gripper_width <= MAX_OPENING + 0.02:
            raise CodecError(f"gripper_width must be in [0, 0.1] m, got {self.gripper_width}")


@dataclass(frozen=True)
class MotionStatus(Message):
    """What became of a request."""

    request_id: str
    state: MotionState
    reason: str = ""
    planning_s: float = 0.0  # wall seconds spent planning
    duration_s: float = 0.0  # sim seconds of the trajectory
    final_error_m: float = 0.0  # TCP distance from the goal after execution


@dataclass(frozen=True)
class GraspRequest(Message):
    """PIP: from g_app, a near-linear move to g, close the gripper, lift."""

    request_id: str
    grasp: Pose  # g, TCP pose at the grasp (base frame)
    target: str  # object being grasped (the fingers may touch it)
    lift_height: float = 0.10  # m straight up after closing
    close_width: float = 0.0  # commanded opening when closing (0 = squeeze)

    def __post_init__(self) -> None:
        if not self.request_id or not self.target:
            raise CodecError("request_id and target must not be empty")
        if not 0 <= self.lift_height <= 0.5:
            raise CodecError(f"lift_height must be in [0, 0.5] m, got {self.lift_height}")
        if not 0 <= self.close_width <= MAX_OPENING:
            raise CodecError(f"close_width must be in [0, {MAX_OPENING}] m, "
                             f"got {self.close_width}")


@dataclass(frozen=True)
class GraspStatus(Message):
    """What became of a grasp: state, and whether something is between the fingers."""

    request_id: str
    state: MotionState
    grasped: bool = False
    width: float = 0.0  # fingertip opening after closing (m)
    reason: str = ""
    lifted_at_ns: int = 0  # sim time the lift ended (the end of PIP)

