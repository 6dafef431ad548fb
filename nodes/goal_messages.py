"""The task side's goals as craft_msgs carries them, to and from the core's typed requests.

A goal arriving at a server is read through the codec (craft_ros.codec), so it is checked
field by field exactly as the JSON requests were: a NaN in a pose, an unknown motion kind or
a joint goal of the wrong length raises CodecError naming the field, and the goal is rejected.
The same values are what the servers record as JSON in bags.
"""

from __future__ import annotations

from typing import Any

from action_msgs.msg import GoalStatus
from craft_msgs.action import Grasp, Move
from craft_msgs.srv import SampleApproach
from geometry_msgs.msg import Point
from geometry_msgs.msg import Pose as PoseMsg

from craft_ros.approach import ApproachRequest, ApproachResult
from craft_ros.geometry import Pose
from craft_ros.motion import GraspRequest, GraspStatus, MotionRequest, MotionState, MotionStatus
from msgs_py.messages import from_time, pose_fields, to_time
from nodes.goals import Ending, canceled

ENDINGS = {MotionState.SUCCEEDED: Ending.SUCCEED, MotionState.CANCELED: Ending.CANCEL,
           MotionState.FAILED: Ending.ABORT}


def pose_msg(pose: Pose) -> PoseMsg:
    """geometry_msgs/Pose of a Pose."""
    msg = PoseMsg()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in pose.position)
    o = msg.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in pose.orientation)
    return msg


def _pose(msg: Any) -> dict[str, list[float]]:
    position, orientation = pose_fields(msg)
    return {"position": list(position), "orientation": list(orientation)}


def state_of(status: int) -> MotionState:
    """The state a goal's final action status says."""
    if status == GoalStatus.STATUS_SUCCEEDED:
        return MotionState.SUCCEEDED
    return MotionState.CANCELED if canceled(status) else MotionState.FAILED


def move_goal(req: MotionRequest) -> Move.Goal:
    """The Move goal of a motion request."""
    return Move.Goal(kind=req.kind.value, target=pose_msg(req.target),
                     allow_contact=list(req.allow_contact), gripper_width=req.gripper_width,
                     speed=req.speed, attached=req.attached,
                     joint_goal=[float(v) for v in req.joint_goal])


def motion_request(goal: Move.Goal, request_id: str) -> MotionRequest:
    """The checked motion request of a Move goal; CodecError if it is malformed."""
    return MotionRequest.from_dict({
        "request_id": request_id, "kind": goal.kind, "target": _pose(goal.target),
        "allow_contact": list(goal.allow_contact), "gripper_width": goal.gripper_width,
        "speed": goal.speed, "attached": goal.attached, "joint_goal": list(goal.joint_goal)})


def move_result(status: MotionStatus) -> Move.Result:
    """The Move result of a final status."""
    return Move.Result(reason=status.reason, planning_s=status.planning_s,
                       duration_s=status.duration_s, final_error=status.final_error_m)


def motion_status(request_id: str, status: int, result: Move.Result) -> MotionStatus:
    """The status of a goal that ended (status: its action status)."""
    return MotionStatus(request_id, state_of(status), result.reason, result.planning_s,
                        result.duration_s, result.final_error)


def grasp_goal(req: GraspRequest) -> Grasp.Goal:
    """The Grasp goal of a grasp request."""
    return Grasp.Goal(grasp=pose_msg(req.grasp), target=req.target,
                      lift_height=req.lift_height, close_width=req.close_width)


def grasp_request(goal: Grasp.Goal, request_id: str) -> GraspRequest:
    """The checked grasp request of a Grasp goal; CodecError if it is malformed."""
    return GraspRequest.from_dict({
        "request_id": request_id, "grasp": _pose(goal.grasp), "target": goal.target,
        "lift_height": goal.lift_height, "close_width": goal.close_width})


def grasp_result(status: GraspStatus) -> Grasp.Result:
    """The Grasp result of a final status."""
    return Grasp.Result(grasped=status.grasped, width=status.width, reason=status.reason,
                        lifted_at=to_time(max(0, status.lifted_at_ns)))


def grasp_status(request_id: str, status: int, result: Grasp.Result) -> GraspStatus:
    """The status of a grasp goal that ended."""
    return GraspStatus(request_id, state_of(status), result.grasped, result.width,
                       result.reason, from_time(result.lifted_at))


def sample_request(after_ns: int, seed: int | None) -> SampleApproach.Request:
    """The SampleApproach request for detections newer than after_ns."""
    return SampleApproach.Request(after=to_time(max(0, after_ns)),
                                  seed=[] if seed is None else [seed])


def approach_request(msg: SampleApproach.Request, request_id: str) -> ApproachRequest:
    """The checked approach request of a SampleApproach request; CodecError if malformed."""
    seed = list(msg.seed)
    return ApproachRequest.from_dict({"request_id": request_id,
                                      "after_ns": from_time(msg.after),
                                      "seed": seed[0] if seed else None})


def sample_response(result: ApproachResult) -> SampleApproach.Response:
    """The SampleApproach response of a result."""
    x, y, z = result.target
    return SampleApproach.Response(
        ok=result.ok, reason=result.reason,
        pose=pose_msg(result.pose) if result.pose is not None else PoseMsg(),
        q=[float(v) for v in result.q], distance=result.distance, tries=result.tries,
        target=Point(x=float(x), y=float(y), z=float(z)),
        detection_stamp=to_time(max(0, result.detection_stamp_ns)),
        source=result.source.value if result.source is not None else "",
        label_index=result.label_index,
        object_yaw=[] if result.object_yaw is None else [result.object_yaw],
        grasp=[] if result.grasp is None else [pose_msg(result.grasp)],
        q_standoff=[float(v) for v in result.q_standoff])


def approach_result(msg: SampleApproach.Response) -> ApproachResult:
    """The result a SampleApproach response carries (its request_id empty: the id is the
    sampler's, in its records)."""
    return ApproachResult.from_dict({
        "request_id": "", "ok": msg.ok, "reason": msg.reason,
        "pose": _pose(msg.pose) if msg.ok else None, "q": list(msg.q),
        "distance": msg.distance, "tries": msg.tries,
        "target": [msg.target.x, msg.target.y, msg.target.z],
        "detection_stamp_ns": from_time(msg.detection_stamp),
        "source": msg.source or None, "label_index": msg.label_index,
        "object_yaw": msg.object_yaw[0] if len(msg.object_yaw) else None,
        "grasp": _pose(msg.grasp[0]) if len(msg.grasp) else None,
        "q_standoff": list(msg.q_standoff)})
