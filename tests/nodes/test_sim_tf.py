"""A recorded bag's /tf and /tf_static, read with rosbags and composed here, put the TCP and
both camera optical frames where the bag's own pose topics say they are; with the bag's
/robot_description they put every link of the arm where PyBullet does."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb
import pytest
from pybullet_utils.bullet_client import BulletClient
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from launch_py.graphs import record_graph
from launch_py.launcher import Launcher
from msgs_py import contract as c
from tests.conftest import Probe, TaskSide

pytestmark = pytest.mark.graph

Transform = tuple[np.ndarray, Rotation]  # child in parent: translation, rotation
TOPICS = (c.TF.name, c.TF_STATIC.name, c.EE_POSE.name, c.pose_topic("table"),
          c.pose_topic("wrist"), c.JOINT_STATES.name, c.ROBOT_DESCRIPTION.name)
TF_PERIOD_NS = 1e9 / 30  # the camera rate


def stamp_ns(header: Any) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def from_transform(t: Any) -> Transform:
    v, q = t.translation, t.rotation
    return np.array([v.x, v.y, v.z]), Rotation.from_quat([q.x, q.y, q.z, q.w])


def from_pose(p: Any) -> Transform:
    v, q = p.position, p.orientation
    return np.array([v.x, v.y, v.z]), Rotation.from_quat([q.x, q.y, q.z, q.w])


def in_base(frame: str, *edges: dict[str, tuple[str, Transform]]) -> Transform:
    """frame's pose in BASE_FRAME, walking child -> parent through the given edges."""
    p, r = np.zeros(3), Rotation.identity()
    for _ in range(64):
        if frame == c.BASE_FRAME:
            return p, r
        parent, (tp, tr) = next(e[frame] for e in edges if frame in e)
        p, r = tr.apply(p) + tp, tr * r
        frame = parent
    raise AssertionError(f"no chain from {frame} to {c.BASE_FRAME}")


def errors(a: Transform, b: Transform) -> tuple[float, float]:
    """Position (m) and orientation (rad) differences."""
    return float(np.linalg.norm(a[0] - b[0])), float((a[1].inv() * b[1]).magnitude())


def edges(msg: Any) -> dict[str, tuple[str, Transform]]:
    return {t.child_frame_id: (t.header.frame_id, from_transform(t.transform))
            for t in msg.transforms}


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[tuple[int, Any]]]:
    """An episode in which the arm moves (joints 1 and 4, 0.4 rad over 2 sim s), as
    (stamp, message) by topic."""
    out = tmp_path_factory.mktemp("sim_tf") / "bags"
    launcher = Launcher(record_graph(str(out)), log_dir=out.parent / "logs").start()
    probe = Probe(launcher.domain_id, name="tf_probe")
    try:
        TaskSide(probe).full_episode("ep_tf", srp=1.0, pip=1.0, after=0.5, delta=0.4)
    finally:
        probe.close()
        launcher.shutdown(grace=3.0)
    msgs: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with AnyReader([out / "ep_tf"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for conn, t, raw in r.messages([x for x in r.connections if x.topic in TOPICS]):
            msg = r.deserialize(raw, conn.msgtype)
            header = msg.transforms[0].header if conn.msgtype.startswith("tf2") else (
                getattr(msg, "header", None))
            msgs[conn.topic].append((t if header is None else stamp_ns(header), msg))
    return msgs


def test_tf_gives_the_recorded_tcp_at_every_shared_stamp(bag):
    assert set(TOPICS) <= set(bag), set(TOPICS) - set(bag)
    tf = dict(bag[c.TF.name])
    assert len(tf) == len(bag[c.TF.name])  # one message per stamp
    assert np.allclose(np.diff(sorted(tf)), TF_PERIOD_NS, atol=1)  # 30 Hz, none lost
    static = edges(bag[c.TF_STATIC.name][-1][1])
    assert c.EE_FRAME in static  # the TCP is fixed to the hand
    assert not set(static) & set(edges(next(iter(tf.values()))))
    shared = [(s, m) for s, m in bag[c.EE_POSE.name] if s in tf]
    assert len(shared) >= 10, len(shared)
    tcp = [from_pose(m.pose) for _, m in shared]
    assert np.linalg.norm(tcp[-1][0] - tcp[0][0]) > 0.05  # the arm did move
    worst, stale = 0.0, 0.0
    for (s, _), pose in zip(shared, tcp, strict=True):
        d_pos, d_rot = errors(in_base(c.EE_FRAME, static, edges(tf[s])), pose)
        assert d_pos < 1e-3, (s, d_pos)
        assert d_rot < 1e-3, (s, d_rot)
        worst = max(worst, d_pos)
        earlier = tf.get(s - round(TF_PERIOD_NS))
        if earlier is not None:
            stale = max(stale, errors(in_base(c.EE_FRAME, static, edges(earlier)), pose)[0])
    # The stamp matters: the /tf of one frame earlier misses the TCP by more than a mm.
    assert stale > 1e-3 > worst, (stale, worst)


def test_tf_static_holds_both_camera_optical_frames_at_their_recorded_poses(bag):
    static = edges(bag[c.TF_STATIC.name][-1][1])
    table, wrist = c.optical_frame("table"), c.optical_frame("wrist")
    assert {table, wrist} <= set(static)
    assert static[table][0] == c.BASE_FRAME
    (_, recorded), = bag[c.pose_topic("table")]  # latched: once
    d_pos, d_rot = errors(in_base(table, static), from_pose(recorded.pose))
    assert d_pos < 1e-3
    assert d_rot < 1e-3
    # The wrist camera rides on the hand: /tf at each wrist image's stamp gives its pose.
    tf = dict(bag[c.TF.name])
    checked = 0
    for s, m in bag[c.pose_topic("wrist")]:
        if s in tf:
            d_pos, d_rot = errors(in_base(wrist, static, edges(tf[s])), from_pose(m.pose))
            assert d_pos < 1e-3, (s, d_pos)
            assert d_rot < 1e-3, (s, d_rot)
            checked += 1
    assert checked >= 10, checked


def urdf_fixed_joints(urdf: ET.Element) -> dict[str, tuple[str, Transform]]:
    """child link -> (parent link, origin) of each fixed joint of a URDF."""
    out = {}
    for joint in urdf.iter("joint"):
        if joint.get("type") != "fixed":
            continue
        origin = joint.find("origin")
        xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None
                                  else "0 0 0").split()]
        rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None
                                  else "0 0 0").split()]
        child, parent = joint.find("child"), joint.find("parent")
        assert child is not None
        assert parent is not None
        # URDF rpy: roll, pitch, yaw about the fixed x, y, z axes.
        out[child.get("link", "")] = (parent.get("link", ""),
                                      (np.array(xyz), Rotation.from_euler("xyz", rpy)))
    return out


def test_description_and_tf_put_every_link_where_pybullet_does(bag, tmp_path: Path):
    (_, description), = bag[c.ROBOT_DESCRIPTION.name]  # latched: once, at bag open
    urdf = ET.fromstring(description.data)
    links = {link.get("name") for link in urdf.iter("link")}
    assert set(c.JOINT_NAMES) <= {j.get("name") for j in urdf.iter("joint")}
    meshes = [m.get("filename", "") for m in urdf.iter("mesh")]
    assert meshes
    assert all(m.startswith("file://") and Path(m.removeprefix("file://")).is_file()
               for m in meshes), meshes
    tf = dict(bag[c.TF.name])
    static = edges(bag[c.TF_STATIC.name][-1][1])
    cameras = {c.optical_frame(cam) for cam in c.CAMERAS}
    # The description's links are exactly the arm's frames on /tf and /tf_static.
    assert links == {c.BASE_FRAME} | set(edges(next(iter(tf.values())))) | (set(static) - cameras)
    assert c.EE_FRAME in links
    fixed = urdf_fixed_joints(urdf)
    assert set(fixed) == set(static) - cameras
    for child, (parent, origin) in fixed.items():
        assert static[child][0] == parent
        assert max(errors(static[child][1], origin)) < 1e-6, child

    # PyBullet's own forward kinematics of the description, at the bag's joint states.
    path = tmp_path / "robot_description.urdf"
    path.write_text(description.data)
    client = BulletClient(connection_mode=pb.DIRECT)
    try:
        robot = client.loadURDF(str(path), useFixedBase=True)
        infos = [client.getJointInfo(robot, i) for i in range(client.getNumJoints(robot))]
        joint_index = {info[1].decode(): info[0] for info in infos}
        link_index = {info[12].decode(): info[0] for info in infos}
        assert set(link_index) == links - {c.BASE_FRAME}
        joints = dict(bag[c.JOINT_STATES.name])
        shared = sorted(s for s in tf if s in joints)
        assert len(shared) >= 10, len(shared)
        sampled = [shared[int(i)] for i in np.linspace(0, len(shared) - 1, 10)]
        worst = 0.0
        for s in sampled:
            js = joints[s]
            for name, q in zip(js.name, js.position, strict=True):
                client.resetJointState(robot, joint_index[name], float(q))
            moving = edges(tf[s])
            for link, i in link_index.items():
                state = client.getLinkState(robot, i, computeForwardKinematics=True)
                want = (np.array(state[4]), Rotation.from_quat(state[5]))
                d_pos, d_rot = errors(in_base(link, fixed, moving), want)
                assert d_pos < 1e-3, (s, link, d_pos)
                assert d_rot < 1e-3, (s, link, d_rot)
                worst = max(worst, d_pos)
        first, last = (in_base(c.EE_FRAME, fixed, edges(tf[s]))[0] for s in sampled[::9])
        assert np.linalg.norm(last - first) > 0.05  # the samples span the arm's motion
    finally:
        client.disconnect()
    print(f"worst link position error over {len(sampled)} frames: {worst * 1e3:.4f} mm")
