"""Sphere collision model: coverage of the real meshes, boxes, table, voxels, self, margins."""

from __future__ import annotations

import math
import os
from collections.abc import Iterator

import numpy as np
import pybullet as pb
import pybullet_data
import pytest
from pybullet_utils.bullet_client import BulletClient

from craft_ros import kinematics as kin
from craft_ros.collision import (
    FINGER_LINKS,
    ROBOT_LINKS,
    SELF_COLLISION_PAIRS,
    Box,
    CollisionChecker,
    PlanningScene,
    box_spheres,
    fingers_may_touch,
)
from craft_ros.geometry import Pose
from craft_ros.panda_spheres import LINK_SPHERES
from craft_ros.scene import HOME_Q
from sim_bridge.sphere_fit import MESH_DIR, MESH_OF, load_obj

PB_LINK = {"panda_link0": -1, **{f"panda_link{i}": i - 1 for i in range(1, 8)},
           "panda_hand": 8, "panda_leftfinger": 9, "panda_rightfinger": 10}
HOME = np.array(HOME_Q)
EMPTY = PlanningScene(table_height=None)


@pytest.fixture(scope="module")
def panda() -> Iterator[tuple[BulletClient, int]]:
    client = BulletClient(connection_mode=pb.DIRECT)
    client.setAdditionalSearchPath(pybullet_data.getDataPath())
    robot = client.loadURDF("franka_panda/panda.urdf", (0, 0, 0), useFixedBase=True)
    yield client, robot
    client.disconnect()


def set_q(client: BulletClient, robot: int, q: np.ndarray, width: float = 0.08) -> None:
    for j in range(7):
        client.resetJointState(robot, j, q[j])
    client.resetJointState(robot, 9, width / 2)
    client.resetJointState(robot, 10, width / 2)


@pytest.mark.parametrize("link", sorted(MESH_OF))
def test_spheres_cover_the_collision_mesh(link):
    mesh = load_obj(os.path.join(MESH_DIR, MESH_OF[link]))
    verts, faces = mesh.vertices, mesh.faces
    rng = np.random.default_rng(0)
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    u, v = rng.random((2, len(faces), 4))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    surface = (a[:, None] + u[..., None] * (b - a)[:, None] + v[..., None] * (c - a)[:, None])
    points = np.vstack([verts, surface.reshape(-1, 3)])
    s = np.array(LINK_SPHERES[link])
    gap = np.linalg.norm(points[:, None] - s[None, :, :3], axis=-1) - s[None, :, 3]
    assert gap.min(axis=1).max() < 1e-3


def test_spheres_follow_pybullet_link_frames(panda):
    client, robot = panda
    rng = np.random.default_rng(1)
    for width in (0.08, 0.03):
        checker = CollisionChecker(EMPTY, margin=0.0, gripper_width=width)
        for _ in range(5):
            q = rng.uniform(kin.Q_MIN, kin.Q_MAX)
            set_q(client, robot, q, width)
            centres = checker.spheres(q)[0]
            for li, link in enumerate(ROBOT_LINKS):
                if link == "panda_link0":
                    pos, orn = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
                else:
                    st = client.getLinkState(robot, PB_LINK[link], computeForwardKinematics=1)
                    pos, orn = st[4], st[5]
                local = np.array(LINK_SPHERES[link])[:, :3]
                expected = Pose(tuple(pos), tuple(orn)).transform_point(local)
                np.testing.assert_allclose(centres[checker._link == li], expected, atol=1e-5)


def test_self_collision_is_conservative_against_pybullet(panda):
    client, robot = panda
    checker = CollisionChecker(EMPTY, margin=0.0)
    rng = np.random.default_rng(2)
    qs = rng.uniform(kin.Q_MIN, kin.Q_MAX, size=(300, 7))
    valid = checker.valid(qs)
    mesh_hits = 0
    for q, ok in zip(qs, valid, strict=True):
        set_q(client, robot, q)
        hit = any(client.getClosestPoints(robot, robot, 0.0, PB_LINK[a], PB_LINK[b])
                  for a, b in SELF_COLLISION_PAIRS)
        mesh_hits += hit
        if hit:
            assert not ok, q
    assert mesh_hits > 0  # the sample does exercise self-collisions
    assert CollisionChecker(EMPTY, self_collision=False).valid(qs).all()


def test_home_pose_is_clear_of_the_table():
    for margin in (0.0, 0.01, 0.05):
        checker = CollisionChecker(PlanningScene(), margin=margin)
        assert checker.is_valid(HOME)
        assert checker.contacts(HOME) == []


def test_arm_through_a_box_collides():
    tcp = kin.fk(HOME)[:3, 3]
    box = Box("block", (0.05, 0.05, 0.05), Pose(tuple(tcp)))
    checker = CollisionChecker(PlanningScene((box,)))
    assert not checker.is_valid(HOME)
    links = {c.link for c in checker.contacts(HOME) if c.obstacle == "block"}
    assert set(FINGER_LINKS) <= links
    far = Box("far", (0.05, 0.05, 0.05), Pose((0.5, 0.6, 0.05)))
    assert CollisionChecker(PlanningScene((far,))).is_valid(HOME)


def test_box_orientation_matters():
    # A thin plate under the fingertips: harmless flat, in the way when turned upright.
    tcp = kin.fk(HOME)[:3, 3]
    centre = (float(tcp[0]), float(tcp[1]), float(tcp[2]) - 0.06)
    flat = Box("plate", (0.1, 0.1, 0.005), Pose(centre))
    s = math.sin(math.pi / 4)
    upright = Box("plate", (0.1, 0.1, 0.005), Pose(centre, (s, 0.0, 0.0, s)))
    assert CollisionChecker(PlanningScene((flat,))).is_valid(HOME)
    assert not CollisionChecker(PlanningScene((upright,))).is_valid(HOME)


def lowest_point(checker: CollisionChecker, q: np.ndarray, links: tuple[str, ...]) -> float:
    c = checker.spheres(q)[0]
    sel = np.isin(checker._link, [ROBOT_LINKS.index(n) for n in links])
    return float(np.min(c[sel, 2] - checker.radius[sel]))


def test_margin_inflates_against_table_and_boxes():
    bare = CollisionChecker(EMPTY, margin=0.0)
    bottom = lowest_point(bare, HOME, ROBOT_LINKS[1:])  # link0 is exempt from the table
    table = PlanningScene(table_height=bottom - 0.02)
    assert CollisionChecker(table, margin=0.01).is_valid(HOME)
    assert not CollisionChecker(table, margin=0.03).is_valid(HOME)
    assert CollisionChecker(table, margin=0.03).contacts(HOME)[0].obstacle == "table"
    tcp = kin.fk(HOME)[:3, 3]
    bottom = lowest_point(bare, HOME, ("panda_hand", *FINGER_LINKS))
    block = Box("block", (0.1, 0.1, 0.01),
                Pose((float(tcp[0]), float(tcp[1]), bottom - 0.02 - 0.01)))
    scene = PlanningScene((block,), table_height=None)
    assert CollisionChecker(scene, margin=0.01).is_valid(HOME)
    assert not CollisionChecker(scene, margin=0.03).is_valid(HOME)


def test_arm_below_the_table_collides():
    q = HOME.copy()
    q[1] = 1.2  # shoulder forward and down: the hand goes through the table
    checker = CollisionChecker(PlanningScene())
    assert not checker.is_valid(q)
    assert "table" in {c.obstacle for c in checker.contacts(q)}
    assert CollisionChecker(EMPTY).is_valid(q)


def grasp_box(half_width: float) -> Box:
    """A box between the fingertips at HOME, aligned with the hand."""
    t = kin.fk(HOME)
    return Box("target", (0.01, half_width, 0.01), Pose.from_matrix(t))


def test_allowed_finger_contact_with_the_grasp_target():
    scene = PlanningScene((grasp_box(0.035),))
    assert not CollisionChecker(scene, margin=0.005).is_valid(HOME)
    allowed = CollisionChecker(scene, margin=0.005, allowed=fingers_may_touch("target"))
    assert allowed.is_valid(HOME)
    # Allowing another box changes nothing; the hand is never allowed by fingers_may_touch.
    assert not CollisionChecker(scene, margin=0.005,
                                allowed=fingers_may_touch("other")).is_valid(HOME)
    with pytest.raises(ValueError, match="unknown robot link"):
        CollisionChecker(scene, allowed=[("panda_toe", "target")])


def test_gripper_opening_moves_the_fingers():
    scene = PlanningScene((grasp_box(0.02),))
    assert CollisionChecker(scene, margin=0.002, gripper_width=0.08).is_valid(HOME)
    closed = CollisionChecker(scene, margin=0.002, gripper_width=0.02)
    assert not closed.is_valid(HOME)
    assert {c.link for c in closed.contacts(HOME)} == set(FINGER_LINKS)


def test_voxels_behave_like_the_box_they_fill():
    tcp = kin.fk(HOME)[:3, 3]
    size = 0.01
    g = np.arange(-0.04, 0.041, size)
    cube = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) + tcp
    checker = CollisionChecker(PlanningScene(voxels=cube, voxel_size=size, table_height=None))
    assert not checker.is_valid(HOME)
    assert "voxels" in {c.obstacle for c in checker.contacts(HOME)}
    far = cube + np.array([0.0, 0.7, -tcp[2] + 0.05])
    assert CollisionChecker(PlanningScene(voxels=far, voxel_size=size)).is_valid(HOME)
    # Conservative: whatever collides with the box collides with its voxels.
    box = Box("cube", (0.045, 0.045, 0.045), Pose(tuple(tcp)))
    rng = np.random.default_rng(3)
    qs = np.clip(HOME + rng.normal(0.0, 0.3, size=(300, 7)), kin.Q_MIN, kin.Q_MAX)
    by_box = CollisionChecker(PlanningScene((box,), table_height=None)).valid(qs)
    by_vox = checker.valid(qs)
    assert not np.any(by_vox & ~by_box)
    assert by_box.any()
    assert (~by_box).any()


def test_batched_single_and_contacts_agree():
    scene = PlanningScene((Box.on_table("a", (0.1, 0.1, 0.2), 0.45, 0.1),
                           Box.on_table("b", (0.3, 0.03, 0.4), 0.4, -0.15)))
    checker = CollisionChecker(scene, margin=0.01)
    rng = np.random.default_rng(4)
    qs = np.clip(HOME + rng.normal(0.0, 0.6, size=(200, 7)), kin.Q_MIN, kin.Q_MAX)
    batch = checker.valid(qs)
    single = np.array([checker.is_valid(q) for q in qs])
    brute = np.array([not checker.contacts(q) for q in qs])
    np.testing.assert_array_equal(batch, single)
    np.testing.assert_array_equal(batch, brute)
    assert batch.any()
    assert (~batch).any()


def test_joint_limits_make_a_state_invalid():
    q = HOME.copy()
    q[3] = 0.1  # joint 4 must stay below -0.0698
    assert not CollisionChecker(EMPTY).is_valid(q)


def test_motion_through_a_box_is_invalid_even_if_the_ends_are_free():
    a, b = HOME.copy(), HOME.copy()
    a[0], b[0] = 0.6, -0.6
    tcp = kin.fk(HOME)[:3, 3]
    wall = Box("wall", (0.15, 0.01, 0.1), Pose(tuple(tcp)))
    checker = CollisionChecker(PlanningScene((wall,)))
    assert checker.is_valid(a)
    assert checker.is_valid(b)
    assert not checker.motion_valid(a, b)
    assert not checker.path_valid(np.stack([a, b]))
    assert checker.motion_valid(a, a + 0.01)


def test_attached_object_is_checked_against_the_scene():
    q = HOME.copy()
    tcp_z = float(kin.fk(q)[2, 3])
    held = Box("held", (0.03, 0.03, tcp_z / 2 + 0.02), Pose((0.0, 0.0, tcp_z / 2)))
    assert CollisionChecker(PlanningScene()).is_valid(q)
    checker = CollisionChecker(PlanningScene(), attached=held)
    assert not checker.is_valid(q)
    assert ("attached", "table") in {(c.link, c.obstacle) for c in checker.contacts(q)}


def test_box_spheres_cover_the_box():
    box = Box("b", (0.05, 0.02, 0.1), Pose((0.1, 0.2, 0.3)))
    s = box_spheres(box)
    rng = np.random.default_rng(5)
    pts = box.pose.transform_point(rng.uniform(-1, 1, size=(2000, 3)) * box.half_extents)
    gap = np.linalg.norm(pts[:, None] - s[None, :, :3], axis=-1) - s[None, :, 3]
    assert gap.min(axis=1).max() <= 1e-9


def test_scene_values_validate():
    with pytest.raises(ValueError, match="positive"):
        Box("bad", (0.1, -0.1, 0.1))
    with pytest.raises(ValueError, match="unique"):
        PlanningScene((Box("a", (0.1, 0.1, 0.1)), Box("a", (0.1, 0.1, 0.1))))
    with pytest.raises(ValueError, match="shape"):
        PlanningScene(voxels=np.zeros((4, 2)))
    scene = PlanningScene((Box("a", (0.1, 0.1, 0.1)),))
    assert scene.with_box(Box("b", (0.1, 0.1, 0.1))).without("a").box("b").name == "b"
    with pytest.raises(KeyError, match="no box"):
        scene.box("zzz")
