"""The sim node as a real process: contract topics, sim-time rates, cameras, reset, control."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from launch_py.graphs import sim_graph
from msgs_py import contract as c
from msgs_py.messages import from_time, image_array, msg_class, to_time
from nodes.common import qos_profile
from nodes.poses import pose_of

pytestmark = pytest.mark.graph

SIM_PUBLISHED = [t for t in c.TOPICS if t.provider is not c.Provider.CRAFT]


def stamps(msgs: list) -> np.ndarray:
    return np.array([from_time(m.header.stamp) for m in msgs]) / 1e9


def rate(msgs: list) -> float:
    s = stamps(msgs)
    return (len(s) - 1) / (s[-1] - s[0])


def test_every_contract_topic_with_types_and_sim_time_rates(launch, probe_factory):
    graph = launch(sim_graph())
    probe = probe_factory(graph.domain_id)
    got = {t.name: probe.subscribe(t) for t in SIM_PUBLISHED}
    clock = got["/clock"]
    assert probe.spin_until(
        lambda: len(clock) > 2 and from_time(clock[-1].clock) - from_time(clock[0].clock) > 2e9
        and all(got.values()), timeout=180), {k: len(v) for k, v in got.items()}

    for topic in SIM_PUBLISHED:
        assert got[topic.name], f"nothing on {topic.name}"
        assert isinstance(got[topic.name][0], msg_class(topic.type)), topic.name

    js: list[JointState] = got["/joint_states"]
    assert list(js[0].name) == list(c.JOINT_NAMES)
    assert len(js[0].position) == len(c.JOINT_NAMES)
    assert rate(js) == pytest.approx(120, rel=0.02)
    assert rate(got["/ee_pose"]) == pytest.approx(120, rel=0.02)
    for cam in c.CAMERAS:
        for topic in (c.color_topic(cam), c.depth_topic(cam), c.info_topic(cam)):
            assert rate(got[topic]) == pytest.approx(30, rel=0.02), topic
    # Sim time is monotonic and never falls back to wall clock (2026 would be ~1.8e9 s).
    ts = stamps(js)
    assert np.all(np.diff(ts) > 0)
    assert ts[-1] < 1e6


def test_camera_info_depth_and_extrinsics_agree_with_ground_truth(launch, probe_factory):
    graph = launch(sim_graph().with_overrides("sim", seed=11))
    probe = probe_factory(graph.domain_id)
    topics = [*c.camera_topics("table"), c.SIM_OBJECTS]
    got = {t.name: probe.subscribe(t) for t in topics}
    assert probe.spin_until(lambda: all(got.values()), timeout=60)
    probe.spin_for(0.5)
    image: Image = got[c.color_topic("table")][-1]
    depth_msg: Image = got[c.depth_topic("table")][-1]
    info: CameraInfo = got[c.info_topic("table")][-1]
    assert (image.encoding, depth_msg.encoding) == ("rgb8", "32FC1")
    assert (info.width, info.height) == (image.width, image.height) == (128, 128)
    assert image.header.frame_id == info.header.frame_id == c.optical_frame("table")
    k = np.array(info.k).reshape(3, 3)
    p = np.array(info.p).reshape(3, 4)
    np.testing.assert_allclose(p[:, :3], k)
    depth = image_array(depth_msg)
    rgb = image_array(image)
    assert rgb.shape == (128, 128, 3)
    assert depth.dtype == np.float32
    camera = pose_of(got[c.pose_topic("table")][-1])
    world_to_cam = camera.inverse()
    markers = got[c.SIM_OBJECTS.name][-1].markers
    assert len(markers) >= 4
    hits = 0
    for mk in markers:
        centre = np.array([mk.pose.position.x, mk.pose.position.y, mk.pose.position.z])
        pc = world_to_cam.transform_point(centre)
        u, v = (k @ pc)[:2] / pc[2]
        if not (2 <= u < 126 and 2 <= v < 126):
            continue  # out of view
        measured = float(np.nanmedian(depth[round(v) - 1:round(v) + 2,
                                            round(u) - 1:round(u) + 2]))
        # The visible surface lies in front of the centre, by at most the object's size.
        assert 0.0 <= pc[2] - measured < 0.06, (mk.text, pc[2], measured)
        hits += 1
    assert hits >= 3


def set_params(probe, **values):
    params = []
    for name, value in values.items():
        if isinstance(value, int):
            pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
        else:
            pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        params.append(Parameter(name=name, value=pv))
    request = SetParameters.Request(parameters=params)
    result = probe.call(SetParameters, "/sim/set_parameters", request)
    assert all(r.successful for r in result.results), [r.reason for r in result.results]


def object_poses(probe, got, after_ns):
    assert probe.spin_until(
        lambda: got and got[-1].markers and from_time(got[-1].markers[0].header.stamp) > after_ns,
        timeout=30)
    return {mk.text: (mk.pose.position.x, mk.pose.position.y, mk.pose.position.z)
            for mk in got[-1].markers}


def test_reset_same_seed_and_split_gives_same_object_poses(launch, probe_factory):
    graph = launch(sim_graph().with_overrides("sim", cameras_enabled=False))
    probe = probe_factory(graph.domain_id)
    got = probe.subscribe(c.SIM_OBJECTS)
    scenes = []
    poses = []
    for seed, split in ((5, "train"), (6, "train"), (5, "train"), (5, "zeroshot")):
        set_params(probe, seed=seed, split=split)
        response = probe.call(Trigger, c.SIM_RESET.name, Trigger.Request())
        assert response.success, response.message
        scene = json.loads(response.message)
        scenes.append(scene)
        poses.append(object_poses(probe, got, scene["stamp_ns"]))
    assert scenes[0]["objects"] == scenes[2]["objects"]
    assert scenes[0]["objects"] != scenes[1]["objects"]
    assert scenes[0]["objects"] != scenes[3]["objects"]
    assert poses[0].keys() == poses[2].keys()
    for name, p in poses[0].items():
        assert np.allclose(p, poses[2][name], atol=1e-3), name


def test_reset_refuses_bad_seed_or_split(launch, probe_factory):
    graph = launch(sim_graph().with_overrides("sim", cameras_enabled=False))
    probe = probe_factory(graph.domain_id)
    bad = Parameter(name="split", value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value="nonsense"))
    result = probe.call(SetParameters, "/sim/set_parameters",
                        SetParameters.Request(parameters=[bad]))
    assert not result.results[0].successful
    assert "split" in result.results[0].reason
    # What `ros2 param set /sim camera_hz 10` sends: refused, the node cannot apply it live.
    rate = Parameter(name="camera_hz", value=ParameterValue(
        type=ParameterType.PARAMETER_INTEGER, integer_value=10))
    result = probe.call(SetParameters, "/sim/set_parameters",
                        SetParameters.Request(parameters=[rate]))
    assert not result.results[0].successful
    assert "read-only" in result.results[0].reason


def test_executes_joint_trajectory_and_gripper_command(launch, probe_factory):
    graph = launch(sim_graph().with_overrides("sim", cameras_enabled=False, seed=2))
    probe = probe_factory(graph.domain_id)
    js = probe.subscribe(c.JOINT_STATES)
    assert probe.spin_until(lambda: len(js) > 10, timeout=60)
    traj_pub = probe.node.create_publisher(JointTrajectory, c.ARM_TRAJECTORY.name,
                                           qos_profile(c.ARM_TRAJECTORY.qos))
    grip_pub = probe.node.create_publisher(Float64, c.GRIPPER_COMMAND.name,
                                           qos_profile(c.GRIPPER_COMMAND.qos))
    assert probe.spin_until(lambda: traj_pub.get_subscription_count() > 0
                            and grip_pub.get_subscription_count() > 0, timeout=20)
    q0 = np.array(js[-1].position[:7])
    goal = q0 + np.array([0.3, -0.2, 0.1, 0.2, 0.0, -0.1, 0.3])
    msg = JointTrajectory(joint_names=list(c.ARM_JOINTS))
    for i in range(11):
        a = i / 10
        msg.points.append(JointTrajectoryPoint(positions=list((1 - a) * q0 + a * goal),
                                               time_from_start=to_time(int(a * 1.5e9))))
    traj_pub.publish(msg)
    grip_pub.publish(Float64(data=0.02))
    # The sim runs free, so this probe may see it late: wait for the arm at rest, then 1 s more.
    n = len(js)
    assert probe.spin_until(lambda: len(js) > n and np.max(np.abs(js[-1].velocity[:7])) < 1e-3
                            and np.max(np.abs(np.array(js[-1].position[:7]) - q0)) > 0.1,
                            timeout=60)
    t_rest = from_time(js[-1].header.stamp)
    assert probe.spin_until(lambda: from_time(js[-1].header.stamp) - t_rest > 1e9, timeout=60)
    final = np.array(js[-1].position)
    np.testing.assert_allclose(final[:7], goal, atol=0.01)
    assert final[7] + final[8] == pytest.approx(0.02, abs=0.002)
    assert math.isfinite(final[0])
