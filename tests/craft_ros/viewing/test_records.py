"""What the views show of single messages and frames (no viewer involved)."""

from __future__ import annotations

from pathlib import Path

from craft_ros.bags.writer import typestore
from craft_ros.perception import DetectionReport
from craft_ros.types import Stage
from craft_ros.viewing.bag import message_records
from craft_ros.viewing.dataset import DatasetMeta, frame_records
from craft_ros.viewing.records import (
    DETECTION_CONFIDENCE,
    GRIPPER_WIDTH,
    Boxes,
    Scalar,
    detection_entity,
    joint_entity,
    stage_band_points,
    stage_entity,
)
from msgs_py import contract as c

TYPES = typestore().types


def test_stage_bands_step_up_and_down_at_each_segment():
    segs = [(10, 20, Stage.SRP), (20, 30, Stage.PIP), (30, 40, Stage.SRP)]
    points = list(stage_band_points(segs))
    srp = [(p.time_ns, p.value) for p in points if p.entity == stage_entity(Stage.SRP)]
    pip = [(p.time_ns, p.value) for p in points if p.entity == stage_entity(Stage.PIP)]
    assert srp == [(10, 1.0), (20, 0.0), (30, 1.0), (40, 0.0)]
    assert pip == [(10, 0.0), (20, 1.0), (30, 0.0)]
    assert list(stage_band_points([])) == []


def test_a_detection_is_a_box_with_its_confidence_at_the_frame_stamp():
    hit = DetectionReport(5_000, "red_cube", True, (0.4, 0.0, 0.02), 0.8, (1, 2, 3, 4))
    boxes, conf = message_records(c.DETECTION.name, 9_000,
                                  TYPES["std_msgs/msg/String"](data=hit.to_json()))
    assert isinstance(boxes, Boxes)
    assert (boxes.entity, boxes.time_ns, boxes.boxes) == (detection_entity(), 5_000,
                                                          ((1, 2, 3, 4),))
    assert boxes.labels == ("red_cube 0.80",)
    assert conf == Scalar(DETECTION_CONFIDENCE, 5_000, 0.8)
    miss = DetectionReport(6_000, "red_cube", False, reason="not seen")
    boxes, conf = message_records(c.DETECTION.name, 9_000,
                                  TYPES["std_msgs/msg/String"](data=miss.to_json()))
    assert isinstance(boxes, Boxes)
    assert boxes.boxes == ()  # clears the last box
    assert conf.value == 0.0  # type: ignore[union-attr]
    (log,) = message_records(c.DETECTION.name, 9_000, TYPES["std_msgs/msg/String"](data="{"))
    assert "unreadable detection" in log.text  # type: ignore[union-attr]


def test_joint_states_plot_each_joint_and_the_fingertip_opening():
    header = TYPES["std_msgs/msg/Header"](stamp=TYPES["builtin_interfaces/msg/Time"](
        sec=2, nanosec=5), frame_id="")
    positions = [0.1 * i for i in range(len(c.JOINT_NAMES) - 2)] + [0.03, 0.035]
    msg = TYPES["sensor_msgs/msg/JointState"](header=header, name=list(c.JOINT_NAMES),
                                              position=positions, velocity=[], effort=[])
    records = {r.entity: r for r in message_records(c.JOINT_STATES.name, 0, msg)}
    assert records[joint_entity("panda_joint3")] == Scalar(joint_entity("panda_joint3"),
                                                           2_000_000_005, 0.2)
    assert records[GRIPPER_WIDTH].value == 0.065  # type: ignore[union-attr]


def test_dataset_frames_set_the_subtask_bands_only_when_they_change():
    meta = DatasetMeta(Path("ds"), {"fps": 30, "features": {
        "observation.state": {"names": [*c.JOINT_NAMES, "gripper_width"]},
        "action": {"names": ["dx"]}}}, [], ["SRP", "PIP"])
    row = {"index": 3, "observation.state": [0.0] * 10, "action": [0.5], "subtask_index": 1}
    first = frame_records(meta, row, {}, None)
    bands = {r.entity: r.value for r in first if r.entity.startswith("stage/")}  # type: ignore[union-attr]
    assert bands == {stage_entity(Stage.SRP): 0.0, stage_entity(Stage.PIP): 1.0}
    assert all(r.time_ns == 100_000_000 for r in first)  # type: ignore[union-attr]
    again = frame_records(meta, row, {}, 1)
    assert not [r for r in again if r.entity.startswith("stage/")]
    assert Scalar("action/dx", 100_000_000, 0.5, 3) in again
