"""Requests between the task manager and the motion nodes, as typed values carried in JSON.

On the wire they travel as std_msgs/String (standard types only); these dataclasses are the
one definition of their fields.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from craft_ros.errors import CraftError
from craft_ros.geometry import Pose


class MotionMessageError(CraftError, ValueError):
    """A motion request or status is malformed."""


class MotionKind(StrEnum):
    """How the planner reaches a pose."""

    FREE = "free"  # collision-free joint-space path (OMPL RRTConnect), any shape
    LINEAR = "linear"  # near-straight Cartesian line of the TCP


class MotionState(StrEnum):
    """Progress of a request."""

    ACCEPTED = "accepted"  # planned, trajectory sent, executing
    SUCCEEDED = "succeeded"  # executed; the arm is at the goal
    FAILED = "failed"  # not planned or not executed; reason says why


def _pose(d: Any) -> Pose:
    try:
        p, q = d["position"], d["orientation"]
        return Pose((float(p[0]), float(p[1]), float(p[2])),
                    (float(q[0]), float(q[1]), float(q[2]), float(q[3])))
    except (KeyError, IndexError, TypeError, ValueError) as e:
        raise MotionMessageError(f"bad pose {d!r}: {e}") from None


def pose_dict(p: Pose) -> dict[str, list[float]]:
    """JSON form of a pose."""
    return {"position": list(p.position), "orientation": list(p.orientation)}


def _load(text: str) -> dict[str, Any]:
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise MotionMessageError(f"not JSON: {e.msg}") from None
    if not isinstance(d, dict):
        raise MotionMessageError("not a JSON object")
    return d


@dataclass(frozen=True)
class MotionRequest:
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
            raise MotionMessageError(f"joint_goal needs 7 values, got {len(self.joint_goal)}")
        if not self.request_id:
            raise MotionMessageError("request_id is empty")
        if not 0 < self.speed <= 1:
            raise MotionMessageError(f"speed must be in (0, 1], got {self.speed}")

    def to_json(self) -> str:
        """Compact JSON."""
        return json.dumps({"request_id": self.request_id, "kind": self.kind.value,
                           "target": pose_dict(self.target),
                           "allow_contact": list(self.allow_contact),
                           "gripper_width": self.gripper_width, "speed": self.speed,
                           "attached": self.attached, "joint_goal": list(self.joint_goal)},
                          sort_keys=True)

    @staticmethod
    def from_json(text: str) -> MotionRequest:
        """Parse; MotionMessageError naming the problem."""
        d = _load(text)
        try:
            return MotionRequest(str(d["request_id"]), MotionKind(d["kind"]), _pose(d["target"]),
                                 tuple(str(x) for x in d.get("allow_contact", ())),
                                 float(d.get("gripper_width", 0.08)), float(d.get("speed", 1.0)),
                                 str(d.get("attached", "")),
                                 tuple(float(v) for v in d.get("joint_goal", ())))
        except KeyError as e:
            raise MotionMessageError(f"motion request lacks {e.args[0]!r}") from None
        except ValueError as e:
            raise MotionMessageError(f"bad motion request: {e}") from None


@dataclass(frozen=True)
class MotionStatus:
    """What became of a request."""

    request_id: str
    state: MotionState
    reason: str = ""
    planning_s: float = 0.0  # wall seconds spent planning
    duration_s: float = 0.0  # sim seconds of the trajectory
    final_error_m: float = 0.0  # TCP distance from the goal after execution

    def to_json(self) -> str:
        """Compact JSON."""
        return json.dumps({"request_id": self.request_id, "state": self.state.value,
                           "reason": self.reason, "planning_s": self.planning_s,
                           "duration_s": self.duration_s,
                           "final_error_m": self.final_error_m}, sort_keys=True)

    @staticmethod
    def from_json(text: str) -> MotionStatus:
        """Parse; MotionMessageError naming the problem."""
        d = _load(text)
        try:
            return MotionStatus(str(d["request_id"]), MotionState(d["state"]),
                                str(d.get("reason", "")), float(d.get("planning_s", 0.0)),
                                float(d.get("duration_s", 0.0)),
                                float(d.get("final_error_m", 0.0)))
        except (KeyError, ValueError) as e:
            raise MotionMessageError(f"bad motion status: {e}") from None


@dataclass(frozen=True)
class GraspRequest:
    """PIP: from g_app, a near-linear move to g, close the gripper, lift."""

    request_id: str
    grasp: Pose  # g, TCP pose at the grasp (base frame)
    target: str  # object being grasped (the fingers may touch it)
    lift_height: float = 0.10  # m straight up after closing
    close_width: float = 0.0  # commanded opening when closing (0 = squeeze)

    def to_json(self) -> str:
        """Compact JSON."""
        return json.dumps({"request_id": self.request_id, "grasp": pose_dict(self.grasp),
                           "target": self.target, "lift_height": self.lift_height,
                           "close_width": self.close_width}, sort_keys=True)

    @staticmethod
    def from_json(text: str) -> GraspRequest:
        """Parse; MotionMessageError naming the problem."""
        d = _load(text)
        try:
            return GraspRequest(str(d["request_id"]), _pose(d["grasp"]), str(d["target"]),
                                float(d.get("lift_height", 0.10)),
                                float(d.get("close_width", 0.0)))
        except (KeyError, ValueError) as e:
            raise MotionMessageError(f"bad grasp request: {e}") from None


@dataclass(frozen=True)
class GraspStatus:
    """What became of a grasp: state, and whether something is between the fingers."""

    request_id: str
    state: MotionState
    grasped: bool = False
    width: float = 0.0  # fingertip opening after closing (m)
    reason: str = ""
    lifted_at_ns: int = 0  # sim time the lift ended (the end of PIP)

    def to_json(self) -> str:
        """Compact JSON."""
        return json.dumps({"request_id": self.request_id, "state": self.state.value,
                           "grasped": self.grasped, "width": self.width, "reason": self.reason,
                           "lifted_at_ns": self.lifted_at_ns}, sort_keys=True)

    @staticmethod
    def from_json(text: str) -> GraspStatus:
        """Parse; MotionMessageError naming the problem."""
        d = _load(text)
        try:
            return GraspStatus(str(d["request_id"]), MotionState(d["state"]),
                               bool(d.get("grasped", False)), float(d.get("width", 0.0)),
                               str(d.get("reason", "")), int(d.get("lifted_at_ns", 0)))
        except (KeyError, ValueError) as e:
            raise MotionMessageError(f"bad grasp status: {e}") from None
