"""The one codec of the JSON String topics: round trips, and every malformation named."""

from __future__ import annotations

import json

import pytest

from craft_ros.approach import ApproachRequest, ApproachResult, ApproachSource
from craft_ros.codec import CodecError, Message
from craft_ros.episode import (
    EpisodeEvent,
    EpisodeMessage,
    EpisodeSummary,
    RecorderState,
    RecorderStatus,
    begin_event,
    end_event,
)
from craft_ros.geometry import Pose
from craft_ros.motion import (
    GraspRequest,
    GraspStatus,
    MotionKind,
    MotionRequest,
    MotionState,
    MotionStatus,
)
from craft_ros.perception import DetectionReport
from craft_ros.types import EpisodeKind, Split
from msgs_py import contract as c

POSE = Pose((0.4, 0.1, 0.2), (1.0, 0.0, 0.0, 0.0))
SUMMARY = EpisodeSummary("ep_train_000082.a1", EpisodeKind.FULL, 82, Split.TRAIN, "red_cube",
                         "pick up the red cube", info={"attempt": 0})

# One example of every message, by the contract topic that carries it.
EXAMPLES: dict[str, Message] = {
    c.EPISODE.name: EpisodeMessage.from_dict(begin_event(SUMMARY)),
    c.MOTION_GOAL_RECORD.name: MotionRequest("tm-1", MotionKind.LINEAR, POSE, ("red_cube",),
                                             joint_goal=(0.0,) * 7),
    c.MOTION_STATUS_RECORD.name: MotionStatus("tm-1", MotionState.FAILED, "no IK", 0.5),
    c.GRASP_GOAL_RECORD.name: GraspRequest("tm-2", POSE, "red_cube"),
    c.GRASP_STATUS_RECORD.name: GraspStatus("tm-2", MotionState.SUCCEEDED, True, 0.03),
    c.APPROACH_REQUEST_RECORD.name: ApproachRequest("tm-3", 5, 82),
    c.APPROACH_RESULT_RECORD.name: ApproachResult("tm-3", True, pose=POSE, q=(0.1,) * 7,
                                           distance=0.07, tries=3, target=(0.5, 0.0, 0.02),
                                           source=ApproachSource.LABELS, label_index=12,
                                           object_yaw=-0.4, grasp=POSE),
    c.RECORDER_STATUS.name: RecorderStatus(RecorderState.RECORDING, "ep_train_000082.a1",
                                           "/tmp/x"),
    c.DETECTION.name: DetectionReport(5, "red_cube", True, (0.1, 0.2, 0.03), 0.9, (1, 2, 3, 4)),
}


def test_every_json_string_topic_of_the_contract_has_a_message():
    json_topics = {t.name for t in c.TOPICS
                   if t.type == "std_msgs/msg/String" and "JSON" in t.description
                   and not t.is_ground_truth}
    assert json_topics == set(EXAMPLES)


@pytest.mark.parametrize("topic", sorted(EXAMPLES))
def test_round_trip(topic):
    msg = EXAMPLES[topic]
    assert type(msg).from_json(msg.to_json()) == msg


def test_episode_events_as_the_task_side_sends_them():
    begin = EpisodeMessage.from_json(json.dumps(begin_event(SUMMARY)))
    assert begin.event is EpisodeEvent.BEGIN
    assert begin.seed == 82
    end = EpisodeMessage.from_json(json.dumps(end_event("ep_train_000082.a1", True, 1.0,
                                                        lifted_m=0.1)))
    assert end.event is EpisodeEvent.END
    assert end.info == {"lifted_m": 0.1}


@pytest.mark.parametrize(("cls", "text", "problem"), [
    (MotionRequest, "not json", "not JSON"),
    (MotionRequest, "[1, 2]", "expected a JSON object, got a list"),
    (MotionRequest, '{"kind": "free"}', "lacks required field 'request_id'"),
    (MotionRequest, '{"request_id": "a", "kind": "teleport", "target": {}}',
     "'teleport' is not one of 'free', 'linear'"),
    (MotionRequest, '{"request_id": "a", "kind": "free", "target": {"position": [1, 2]}}',
     r"MotionRequest.target.position: expected 3 values, got 2"),
    (MotionRequest, '{"request_id": "a", "kind": "free", "target": {"orientation": [0,0,0,0]}}',
     "zero quaternion"),
    (MotionRequest, '{"request_id": "a", "kind": "free", "target": {}, "speed": NaN}',
     "not finite"),
    (MotionRequest, '{"request_id": "a", "kind": "free", "target": {}, "speed": 3}',
     r"speed must be in \(0, 1\]"),
    (MotionRequest, '{"request_id": "a", "kind": "free", "target": {}, "joint_goal": [1]}',
     "joint_goal needs 7 values"),
    (MotionRequest, '{"request_id": "a", "kind": "free", "target": {}, "speed": "1"}',
     "speed: expected a number, got a string"),
    (MotionRequest, '{"request_id": "a", "kind": "free", "target": {}, "gripper_width": -1}',
     r"gripper_width must be in \[0, 0.1\] m"),
    (GraspRequest, '{"request_id": "a", "grasp": {}, "target": ""}', "target must not be empty"),
    (GraspRequest, '{"request_id": "a", "grasp": {}, "target": "x", "lift_height": -0.1}',
     "lift_height must be in"),
    (GraspRequest, '{"request_id": "a", "grasp": {}, "target": "x", "close_width": 0.5}',
     "close_width must be in"),
    (MotionStatus, '{"request_id": "a", "state": "done", "extra": 1}', "unknown field"),
    (GraspStatus, '{"request_id": "a", "state": "failed", "grasped": 1}',
     "grasped: expected true/false, got an integer"),
    (ApproachResult, '{"request_id": "a", "ok": true}', "needs a pose and 7 joint values"),
    (ApproachRequest, '{"request_id": "a", "after_ns": 1.5}', "expected an integer"),
    (ApproachRequest, '{"request_id": "a", "seed": -1}', "seed must be >= 0"),
    (RecorderStatus, '{"state": "sleeping"}', "'sleeping' is not one of"),
    (EpisodeMessage, '{"event": "begin", "episode_id": "x"}', "needs kind, seed and split"),
    (EpisodeMessage, '{"event": "end", "episode_id": "../etc"}', "episode id"),
    (DetectionReport, '{"stamp_ns": 1, "target": "a", "found": true, "box": [1, 2, 3, "4"]}',
     r"box\[3\]: expected an integer"),
    (DetectionReport, "[" * 5000, "not JSON|nested too deeply"),
])
def test_malformed_messages_are_named(cls, text, problem):
    with pytest.raises(CodecError, match=problem):
        cls.from_json(text)
