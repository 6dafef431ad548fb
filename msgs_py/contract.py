"""The topic contract: the single source of truth for names, types, QoS and frames.

Units follow REP-103 (metres, radians, seconds); frames follow REP-105 and camera frames are
REP-103 optical frames (z forward, x right, y down). Every topic type here is a standard ROS 2
message, so a robot or camera driver can provide it without building anything of ours; only
the task side's goals to the craft nodes (MOVE, GRASP, SAMPLE_APPROACH) use our craft_msgs.

This module imports neither rclpy nor message packages: types are named as strings
("pkg/msg/Type") and QoS as plain values, so the recorder, tests and tools share them.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Reliability(StrEnum):
    """DDS reliability."""

    RELIABLE = "reliable"
    BEST_EFFORT = "best_effort"


class Durability(StrEnum):
    """DDS durability; TRANSIENT_LOCAL replays the last messages to late joiners."""

    VOLATILE = "volatile"
    TRANSIENT_LOCAL = "transient_local"


@dataclass(frozen=True)
class QoS:
    """A QoS profile (history KEEP_LAST of depth)."""

    reliability: Reliability
    durability: Durability
    depth: int


# Sensor streams are reliable with deep queues: the recorder must be able to prove zero loss.
SENSOR_QOS = QoS(Reliability.RELIABLE, Durability.VOLATILE, 200)
# State that a late joiner needs (instruction, stage, scene, static camera pose).
LATCHED_QOS = QoS(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, 1)
COMMAND_QOS = QoS(Reliability.RELIABLE, Durability.VOLATILE, 10)
EVENT_QOS = QoS(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, 50)


class Provider(StrEnum):
    """Who publishes a topic: what a real set-up must supply in the sim node's place."""

    SIMULATOR = "simulator (absent on a real robot)"
    ROBOT = "robot driver"
    CAMERA = "camera driver"
    CRAFT = "craft nodes"
    SIM = "sim only (ground truth)"


@dataclass(frozen=True)
class Topic:
    """One entry of the contract."""

    name: str
    type: str
    qos: QoS
    provider: Provider
    description: str
    frame_id: str = ""
    record: bool = True  # part of an episode bag by default

    @property
    def is_ground_truth(self) -> bool:
        """Simulator ground truth: recorded, never read by perception-side nodes."""
        return self.name.startswith(GROUND_TRUTH_PREFIX)


GROUND_TRUTH_PREFIX = "/sim/"


def record_topic(name: str, what: str) -> Topic:
    """A topic on which a craft server records, as JSON, what its action or service was asked
    or answered: bags hold it (rosbag2 records neither actions nor services in Jazzy)."""
    return Topic(name, "std_msgs/msg/String", COMMAND_QOS, Provider.CRAFT, f"record of {what}")

# Frames (REP-105): the robot base is the fixed frame of everything craft publishes.
BASE_FRAME = "panda_link0"
EE_FRAME = "panda_hand_tcp"  # between the fingertips, z along the approach

ARM_JOINTS: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")
JOINT_NAMES: tuple[str, ...] = ARM_JOINTS + FINGER_JOINTS
GRIPPER_OPEN_WIDTH = 0.08  # m, fingertip distance fully open
GRIPPER_CLOSED_WIDTH = 0.0

CAMERAS: tuple[str, ...] = ("table", "wrist")


def optical_frame(camera: str) -> str:
    """REP-103 optical frame of a camera's colour (and registered depth) image."""
    return f"{camera}_camera_color_optical_frame"


def color_topic(camera: str) -> str:
    """rgb8 image topic of a camera."""
    return f"/camera/{camera}/color/image_raw"


def depth_topic(camera: str) -> str:
    """32FC1 depth (metres, NaN = no reading), registered to the colour image."""
    return f"/camera/{camera}/depth/image_raw"


def info_topic(camera: str) -> str:
    """CameraInfo of the colour image (the depth image shares it)."""
    return f"/camera/{camera}/color/camera_info"


def pose_topic(camera: str) -> str:
    """Pose of the camera's optical frame in the base frame (the extrinsics)."""
    return f"/camera/{camera}/pose"


CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", SENSOR_QOS, Provider.SIMULATOR,
              "simulation time, every physics step; nodes run with use_sim_time")
JOINT_STATES = Topic("/joint_states", "sensor_msgs/msg/JointState", SENSOR_QOS, Provider.ROBOT,
                     "panda_joint1..7 + panda_finger_joint1..2, position/velocity/effort, "
                     ">= 100 Hz")
EE_POSE = Topic("/ee_pose", "geometry_msgs/msg/PoseStamped", SENSOR_QOS, Provider.ROBOT,
                f"end effector ({EE_FRAME}) in {BASE_FRAME}, with every joint state", BASE_FRAME)
ARM_TRAJECTORY = Topic("/arm/joint_trajectory", "trajectory_msgs/msg/JointTrajectory",
                       COMMAND_QOS, Provider.CRAFT,
                       "arm command: panda_joint1..7 positions (+velocities) with time_from_start")
GRIPPER_COMMAND = Topic("/gripper/command", "std_msgs/msg/Float64", COMMAND_QOS, Provider.CRAFT,
                        "gripper command: target fingertip opening in metres "
                        "(0 = grasp, 0.08 = open)")
INSTRUCTION = Topic("/craft/instruction", "std_msgs/msg/String", LATCHED_QOS, Provider.CRAFT,
                    "the language instruction of the current episode")
STAGE = Topic("/craft/stage", "std_msgs/msg/String", LATCHED_QOS, Provider.CRAFT,
              "stage tag, one of IDLE | SRP | PIP, published at each transition")
EPISODE = Topic("/craft/episode", "std_msgs/msg/String", EVENT_QOS, Provider.CRAFT,
                "episode boundaries: JSON {event: begin|end, ...summary}")
POLICY_PROGRESS = Topic("/craft/policy/progress", "rosgraph_msgs/msg/Clock", COMMAND_QOS,
                        Provider.CRAFT, "stamp of the joint state the policy last acted on; the "
                        "sim never runs more than policy_lead_s past it", record=False)
DETECTOR_PROGRESS = Topic("/craft/detector/progress", "rosgraph_msgs/msg/Clock", COMMAND_QOS,
                          Provider.CRAFT, "stamp of the table frame the detector last reported "
                          "on; the sim never runs more than detector_lead_s past it",
                          record=False)
MOTION_PROGRESS = Topic("/craft/motion/progress", "rosgraph_msgs/msg/Clock", COMMAND_QOS,
                        Provider.CRAFT, "sim time a task-side or motion node has watched the "
                        "sim up to while it waits on sim time (settling, the gripper, a "
                        "hand-off; time 0 releases the sim), so the wait ends at the same step "
                        "in every run", record=False)
DIAGNOSTICS = Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", COMMAND_QOS,
                    Provider.SIMULATOR, "sim timing, once per sim second: cumulative wall seconds "
                    "in physics, rendering, publishing, waiting for the recorder, paused")
SIM_SCENE = Topic("/sim/scene", "std_msgs/msg/String", LATCHED_QOS, Provider.SIM,
                  "ground truth: JSON of the current scene (seed, split, objects, target)")
SIM_OBJECTS = Topic("/sim/objects", "visualization_msgs/msg/MarkerArray", SENSOR_QOS,
                    Provider.SIM, "ground truth: object poses (marker text = object name)",
                    BASE_FRAME)


TARGET = Topic("/craft/target", "geometry_msgs/msg/PointStamped", SENSOR_QOS, Provider.CRAFT,
               "detected target position (object centre estimate), only when found",
               BASE_FRAME)
DETECTION = Topic("/craft/detection", "std_msgs/msg/String", SENSOR_QOS, Provider.CRAFT,
                  "detector report per table frame: JSON {target, found, position, "
                  "confidence, box, reason}")
APPROACH_REQUEST_RECORD = record_topic(
    "/craft/approach/request_record", "each SampleApproach request the sampler took: JSON "
    "ApproachRequest {request_id, after_ns, seed} (rosbag2 cannot record services)")
APPROACH_RESULT_RECORD = record_topic(
    "/craft/approach/result_record", "each SampleApproach answer: JSON ApproachResult "
    "{request_id, ok, pose, q, reason, ...}")
RECORDER_STATUS = Topic("/craft/recorder/status", "std_msgs/msg/String", LATCHED_QOS,
                        Provider.CRAFT, "recorder state: JSON {state: idle|recording|error, "
                        "episode_id, bag, reason}", record=False)
RECORDER_PROGRESS = Topic("/craft/recorder/progress", "rosgraph_msgs/msg/Clock", COMMAND_QOS,
                          Provider.CRAFT, "sim time up to which the recorder has written; the "
                          "sim never runs more than recorder_lead_s ahead of it", record=False)


TF = Topic("/tf", "tf2_msgs/msg/TFMessage", SENSOR_QOS, Provider.ROBOT,
           "the arm's moving links (parent-relative, as robot_state_publisher sends them), "
           "with every camera frame")
TF_STATIC = Topic("/tf_static", "tf2_msgs/msg/TFMessage", LATCHED_QOS, Provider.ROBOT,
                  f"fixed frames: the hand, {EE_FRAME}, both camera optical frames "
                  f"(extrinsics), latched")
ROBOT_DESCRIPTION = Topic("/robot_description", "std_msgs/msg/String", LATCHED_QOS,
                          Provider.ROBOT, "the arm's URDF (its link names are the /tf frames, "
                          "meshes as file:// URIs), latched as robot_state_publisher sends it")
GRIPPER_GOAL = Topic("/gripper/goal_width", "std_msgs/msg/Float64", COMMAND_QOS, Provider.CRAFT,
                     "record of each gripper goal accepted: the fingertip opening (m) asked "
                     "for, at the time it was")
ARM_GOAL = Topic("/arm/goal_trajectory", "trajectory_msgs/msg/JointTrajectory", COMMAND_QOS,
                 Provider.CRAFT, "record of each FollowJointTrajectory goal the arm accepted "
                 "(rosbag2 cannot record actions in Jazzy); stamp 0: it started when accepted, "
                 "at its bag time")


MOTION_GOAL_RECORD = record_topic(
    "/craft/motion/goal_record", "each Move goal the planner accepted: JSON MotionRequest, "
    "request_id = the goal id (rosbag2 cannot record actions in Jazzy)")
MOTION_STATUS_RECORD = record_topic(
    "/craft/motion/status_record", "each Move goal's progress: JSON MotionStatus (accepted = "
    "planned and executing, then succeeded, failed + reason, or canceled)")
GRASP_GOAL_RECORD = record_topic(
    "/craft/grasp/goal_record", "each Grasp goal the grasp executor accepted: JSON "
    "GraspRequest (g_app to g, close, lift), request_id = the goal id")
GRASP_STATUS_RECORD = record_topic(
    "/craft/grasp/status_record", "each Grasp goal's end: JSON GraspStatus")


def camera_topics(camera: str) -> tuple[Topic, ...]:
    """The four topics of one RGB-D camera."""
    frame = optical_frame(camera)
    return (
        Topic(color_topic(camera), "sensor_msgs/msg/Image", SENSOR_QOS, Provider.CAMERA,
              f"{camera} camera colour, rgb8", frame),
        Topic(depth_topic(camera), "sensor_msgs/msg/Image", SENSOR_QOS, Provider.CAMERA,
              f"{camera} camera depth, 32FC1 metres, registered to colour", frame),
        Topic(info_topic(camera), "sensor_msgs/msg/CameraInfo", SENSOR_QOS, Provider.CAMERA,
              f"{camera} camera intrinsics (K, P) matching the images", frame),
        Topic(pose_topic(camera), "geometry_msgs/msg/PoseStamped",
              LATCHED_QOS if camera == "table" else SENSOR_QOS,
              Provider.CAMERA if camera == "table" else Provider.ROBOT,
              f"{camera} camera extrinsics: {frame} in {BASE_FRAME}"
              + (" (static, latched)" if camera == "table" else ", with every wrist image"),
              BASE_FRAME),
    )


TOPICS: tuple[Topic, ...] = (
    CLOCK,
    JOINT_STATES,
    EE_POSE,
    *camera_topics("table"),
    *camera_topics("wrist"),
    TF,
    TF_STATIC,
    ROBOT_DESCRIPTION,
    ARM_TRAJECTORY,
    ARM_GOAL,
    GRIPPER_COMMAND,
    GRIPPER_GOAL,
    INSTRUCTION,
    STAGE,
    EPISODE,
    MOTION_GOAL_RECORD,
    MOTION_STATUS_RECORD,
    GRASP_GOAL_RECORD,
    GRASP_STATUS_RECORD,
    TARGET,
    DETECTION,
    APPROACH_REQUEST_RECORD,
    APPROACH_RESULT_RECORD,
    RECORDER_STATUS,
    RECORDER_PROGRESS,
    POLICY_PROGRESS,
    DETECTOR_PROGRESS,
    MOTION_PROGRESS,
    DIAGNOSTICS,
    SIM_SCENE,
    SIM_OBJECTS,
)

TOPICS_BY_NAME: dict[str, Topic] = {t.name: t for t in TOPICS}
RECORDED_TOPICS: tuple[Topic, ...] = tuple(t for t in TOPICS if t.record)


@dataclass(frozen=True)
class Service:
    """A service of the contract."""

    name: str
    type: str
    description: str
    provider: str = "sim only"


SIM_RESET = Service("/sim/reset", "std_srvs/srv/Trigger",
                    "reset to the scene of the sim node's `seed` and `split` parameters "
                    "(set them with the standard parameter service first); "
                    "the response message is the scene JSON")

SIM_PAUSE = Service("/sim/pause", "std_srvs/srv/SetBool",
                    "hold physics (true) or resume it (false); the task side pauses the sim "
                    "while it plans so that bags hold no idle frames and timelines repeat")

SEED_QUEUE = Service("/craft/seed_queue", "std_srvs/srv/Trigger",
                     "the next scene of a Ray cluster's one queue (`--ray`): success false = "
                     "no more; the message is JSON {seed, attempt}, or {} = ask again",
                     "craft nodes (a Ray worker)")

SAMPLE_APPROACH = Service(
    "/craft/approach/sample", "craft_msgs/srv/SampleApproach",
    "an approach pose for the detected target (the approach sampler): from detections newer "
    "than `after`, drawn with `seed`; ok false with the reason when there is none or the "
    "request is malformed", "craft nodes")

SERVICES: tuple[Service, ...] = (SIM_RESET, SIM_PAUSE, SEED_QUEUE, SAMPLE_APPROACH)


@dataclass(frozen=True)
class Action:
    """An action of the contract: what a ros2_control robot serves, and the craft nodes' goals."""

    name: str
    type: str
    description: str
    provider: Provider = Provider.ROBOT


FOLLOW_JOINT_TRAJECTORY = Action(
    "/panda_arm_controller/follow_joint_trajectory", "control_msgs/action/FollowJointTrajectory",
    "arm goals with joint_trajectory_controller's rules: its validation (unknown joints, "
    "non-increasing times, non-zero final velocity, a goal that ends in the past), path and "
    "goal tolerances, goal_time_tolerance, preemption by a new goal, cancel")
GRIPPER_ACTION = Action(
    "/panda_gripper/gripper_action", "control_msgs/action/GripperCommand",
    "gripper goals as franka_gripper's gripper_action takes them: command.position = half "
    "the fingertip opening (m); succeeds on reaching it or on stalling against an object")

MOVE = Action(
    "/craft/motion/move", "craft_msgs/action/Move",
    "planner goals: a free or linear move of the TCP to a pose, planned with the sim held; a "
    "malformed goal is rejected (the reason in the planner's log); feedback once planned; the "
    "result gives the reason of a failure; a cancel (a client that gave up) stops the arm",
    Provider.CRAFT)
GRASP = Action(
    "/craft/grasp/execute", "craft_msgs/action/Grasp",
    "grasp executor goals (PIP): g_app to g, close, lift; a malformed goal is rejected; "
    "feedback at each phase; the result says whether something is held; a cancel stops it",
    Provider.CRAFT)

ACTIONS: tuple[Action, ...] = (FOLLOW_JOINT_TRAJECTORY, GRIPPER_ACTION, MOVE, GRASP)


def contract_markdown() -> str:
    """The contract as a Markdown table (the README embeds this)."""
    rows = ["| topic | type | QoS | provided by | meaning |", "|---|---|---|---|---|"]
    for t in TOPICS:
        q = f"{t.qos.reliability.value}, {t.qos.durability.value}, depth {t.qos.depth}"
        desc = t.description.replace("|", "\\|")
        rows.append(f"| `{t.name}` | `{t.type}` | {q} | {t.provider.value} | {desc} |")
    for s in SERVICES:
        rows.append(f"| `{s.name}` (service) | `{s.type}` | - | {s.provider} | {s.description} |")
    for a in ACTIONS:
        rows.append(f"| `{a.name}` (action) | `{a.type}` | - | {a.provider.value} | "
                    f"{a.description} |")
    return "\n".join(rows)


def update_readme(path: str) -> bool:
    """Rewrite the generated contract table in a README between its markers; True if changed."""
    with open(path) as f:
        text = f.read()
    begin = text.index("<!-- contract:begin")
    begin = text.index("\n", begin) + 1
    end = text.index("<!-- contract:end -->")
    new = text[:begin] + contract_markdown() + "\n" + text[end:]
    if new != text:
        with open(path, "w") as f:
            f.write(new)
    return new != text


if __name__ == "__main__":
    import sys

    if len(sys.argv) > 1:
        print("updated" if update_readme(sys.argv[1]) else "up to date")
    else:
        print(contract_markdown())
