"""The arm the sim loads: the Panda URDF's kinematics, inertia and collision shapes, with six
links drawn coarse (real PyBullet)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as pb
import pybullet_data
from pybullet_utils.bullet_client import BulletClient

from sim_bridge.world import COARSE_LINKS, URDF, CameraConfig, SimWorld, render_urdf

ORIGINAL = Path(pybullet_data.getDataPath()) / URDF


def _meshes(root: ET.Element, element: str) -> dict[str, list[str]]:
    return {link.get("name", ""): [m.get("filename", "") for m in link.iter("mesh")
                                   if m in {x for e in link.iter(element) for x in e.iter()}]
            for link in root.iter("link")}


def test_only_the_coarse_links_visual_meshes_change_and_every_path_exists() -> None:
    original, loaded = ET.parse(ORIGINAL).getroot(), ET.fromstring(render_urdf(ORIGINAL))
    for tag in ("joint", "inertial", "limit", "origin"):
        assert [ET.tostring(e) for e in original.iter(tag)] == \
            [ET.tostring(e) for e in loaded.iter(tag)], tag
    absolute = {name: [m.replace("package://", f"{ORIGINAL.parent}/") for m in meshes]
                for name, meshes in _meshes(original, "collision").items()}
    assert _meshes(loaded, "collision") == absolute  # the same collision files
    changed = []
    for name, meshes in _meshes(loaded, "visual").items():
        before = [m.replace("package://", f"{ORIGINAL.parent}/")
                  for m in _meshes(original, "visual")[name]]
        if meshes != before:
            changed.append(name)
            assert meshes == [m.replace("/visual/", "/collision/") for m in before]
        assert all(Path(m).is_file() for m in meshes), name
    assert sorted(changed) == sorted(f"panda_{k}" for k in COARSE_LINKS)


def test_the_loaded_arm_has_the_original_masses_joints_and_link_poses() -> None:
    world = SimWorld(CameraConfig(), np.random.default_rng(0))
    ref = BulletClient(connection_mode=pb.DIRECT)
    try:
        ref.setAdditionalSearchPath(pybullet_data.getDataPath())
        robot = ref.loadURDF(URDF, (0, 0, 0), useFixedBase=True,
                             flags=pb.URDF_USE_INERTIA_FROM_FILE)
        c, arm = world.client, world.robot
        assert c.getNumJoints(arm) == ref.getNumJoints(robot)
        rng = np.random.default_rng(1)
        for i in range(ref.getNumJoints(robot)):
            assert c.getJointInfo(arm, i)[:14] == ref.getJointInfo(robot, i)[:14]
            ours, theirs = c.getDynamicsInfo(arm, i), ref.getDynamicsInfo(robot, i)
            assert ours[0] == theirs[0]  # mass
            assert ours[2:5] == theirs[2:5]  # inertia (the fingers' friction is the sim's own)
            q = float(rng.uniform(-0.5, 0.5))
            c.resetJointState(arm, i, q)
            ref.resetJointState(robot, i, q)
        for i in range(ref.getNumJoints(robot)):
            ours = c.getLinkState(arm, i, computeForwardKinematics=True)
            theirs = ref.getLinkState(robot, i, computeForwardKinematics=True)
            assert np.allclose(ours[4], theirs[4], atol=1e-9)
            assert np.allclose(ours[5], theirs[5], atol=1e-9)
        # Drawn with far fewer triangles, but drawn: the arm is in the table camera's view.
        visuals = {v[1]: v[4] for v in c.getVisualShapeData(arm)}
        for link in COARSE_LINKS:
            assert b"/collision/" in visuals[world.link_index[f"panda_{link}"]]
    finally:
        ref.disconnect()
        world.close()
