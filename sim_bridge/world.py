"""The simulated world: a Franka Panda on a table, a tray, catalog objects and two RGB-D cameras.

One BulletClient (DIRECT) per SimWorld, bodies looked up by name, one injected RNG; nothing here
touches global random state or the default PyBullet connection.
"""

from __future__ import annotations

import contextlib
import math
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pybullet as pb
import pybullet_data
from numpy.typing import NDArray
from pybullet_utils.bullet_client import BulletClient

from craft_ros.catalog import CatalogObject, get_object
from craft_ros.errors import ConfigError, CraftError
from craft_ros.geometry import Pose, look_at
from craft_ros.scene import Scene
from craft_ros.workspace import TABLE_CENTRE, TABLE_SIZE, TRAY
from msgs_py.contract import ARM_JOINTS, FINGER_JOINTS, GRIPPER_OPEN_WIDTH
from sim_bridge import quiet_stdout
from sim_bridge.shapes import create_object_shape


class RobotLink(NamedTuple):
    """A link of the loaded URDF, its parent link, and whether the joint between is fixed."""

    name: str
    parent: str
    fixed: bool


class SimError(CraftError):
    """The simulator failed or was asked something impossible."""


HAND_LINK = "panda_hand"
TCP_LINK = "panda_grasptarget"
URDF = "franka_panda/panda.urdf"  # in pybullet_data
FINGER_FORCE = 40.0  # N per finger
# Wrist camera mounted on the hand, looking along the approach towards the fingertips.
WRIST_CAMERA_IN_HAND = look_at((0.06, 0.0, 0.02), (0.0, 0.0, 0.20), (1.0, 0.0, 0.0))
TABLE_CAMERA_POSE = look_at((1.20, 0.0, 0.55), (0.42, 0.0, 0.02))
# Links drawn with their collision mesh (300 triangles each) instead of their visual one
# (12.5k-21.6k): TinyRenderer's time grows with the triangles in the scene, and these six were
# ~90% of them. The hand and fingers, which fill the wrist camera, keep their visual meshes.
COARSE_LINKS = tuple(f"link{k}" for k in range(1, 7))


def render_urdf(urdf: Path) -> str:
    """The Panda URDF as the sim loads it: COARSE_LINKS drawn with their collision meshes, and
    every mesh path absolute (PyBullet resolves them against the URDF's directory, and this
    text is loaded from a temporary file). Kinematics, inertia and collision shapes are the
    file's own."""
    coarse = "|".join(COARSE_LINKS)
    text = re.sub(rf"package://meshes/visual/({coarse})\.obj",
                  r"package://meshes/collision/\1.obj", urdf.read_text())
    return text.replace("package://", f"{urdf.parent}/")


@dataclass(frozen=True)
class CameraConfig:
    """Pinhole RGB-D camera; depth registered to colour."""

    width: int = 128
    height: int = 128
    fov_deg: float = 60.0  # vertical field of view
    near: float = 0.02
    far: float = 3.0

    def __post_init__(self) -> None:
        if not (8 <= self.width <= 1920 and 8 <= self.height <= 1080):
            raise ConfigError(
                f"image size {self.width}x{self.height} out of range [8..1920]x[8..1080]")
        if not 10.0 <= self.fov_deg <= 150.0:
            raise ConfigError(f"fov_deg {self.fov_deg} out of range [10, 150]")
        if not 0 < self.near < self.far:
            raise ConfigError(f"need 0 < near < far, got near={self.near} far={self.far}")

    def intrinsics(self) -> NDArray[np.float64]:
        """K of the images TinyRenderer renders, in the ROS/OpenCV convention (pixel centres at
        integer coordinates).

        TinyRenderer samples each pixel at a corner and flips rows bottom-up: pixel (u, v)
        shows the ray through the point (u, v + 1) of the image plane, counted in pixels
        from its top-left corner, where centred samples would be at (u + 0.5, v + 0.5).
        Hence cx = W/2 and cy = H/2 - 1, not (W-1)/2 and (H-1)/2 (measured in
        tests/sim_bridge/test_camera.py; at 128 px the old K moved detections by 4-7 mm).
        """
        fy = 0.5 * self.height / math.tan(math.radians(self.fov_deg) / 2)
        return np.array([[fy, 0.0, self.width / 2], [0.0, fy, self.height / 2 - 1],
                         [0.0, 0.0, 1.0]])


class Frame(NamedTuple):
    """One rendered RGB-D frame and the camera pose it was rendered from."""

    rgb: NDArray[np.uint8]  # (h, w, 3)
    depth: NDArray[np.float32]  # (h, w), metres along the optical axis; NaN = nothing
    pose: Pose  # optical frame in the base frame
    segmentation: NDArray[np.int32] | None


class JointReading(NamedTuple):
    """Positions, velocities and efforts in contract joint order."""

    position: list[float]
    velocity: list[float]
    effort: list[float]


def _gl_view(pose: Pose) -> list[float]:
    """OpenGL view matrix (column-major) of an optical-frame pose."""
    t = pose.matrix()
    t[:3, 1] *= -1  # optical y down -> GL y up
    t[:3, 2] *= -1  # optical z forward -> GL looks along -z
    return [float(v) for v in np.linalg.inv(t).T.ravel()]


class SimWorld:
    """The PyBullet world of one sim node."""

    def __init__(self, camera: CameraConfig, rng: np.random.Generator,
                 physics_hz: int = 240, shadows: bool = False) -> None:
        self.camera = camera
        self.shadows = shadows
        self.rng = rng
        self.physics_hz = physics_hz
        with quiet_stdout():
            self.client = BulletClient(connection_mode=pb.DIRECT)
        self.client.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.client.setGravity(0, 0, -9.81)
        self.client.setTimeStep(1.0 / physics_hz)
        self.bodies: dict[str, int] = {}
        self.steps = 0
        self._objects: dict[str, int] = {}
        self._rest_orn: dict[str, tuple[float, ...]] = {}
        self._scene: Scene | None = None
        self._light: dict[str, Any] = {}
        self._build_static()
        self._build_robot()
        self._projection = self.client.computeProjectionMatrixFOV(
            camera.fov_deg, camera.width / camera.height, camera.near, camera.far)

    # --- construction -------------------------------------------------------------------
    def _box(self, name: str, half: tuple[float, float, float], pos: tuple[float, float, float],
             rgba: tuple[float, float, float, float]) -> int:
        c = self.client
        col = c.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
        vis = c.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        body = c.createMultiBody(0, col, vis, basePosition=pos)
        self.bodies[name] = body
        return int(body)

    def _build_static(self) -> None:
        sx, sy, sz = TABLE_SIZE
        self._box("table", (sx / 2, sy / 2, sz / 2), (TABLE_CENTRE[0], TABLE_CENTRE[1], -sz / 2),
                  (0.62, 0.5, 0.38, 1))
        self._box("floor", (3, 3, 0.01), (0, 0, -0.76), (0.4, 0.4, 0.4, 1))
        self._box("backdrop", (0.01, 3, 1.5), (-0.9, 0, 0.0), (0.85, 0.87, 0.9, 1))
        # The tray: a floor plate and four walls in one static body.
        c = self.client
        parts = TRAY.walls()
        col = c.createCollisionShapeArray(
            [pb.GEOM_BOX] * len(parts), halfExtents=[p[1] for p in parts],
            collisionFramePositions=[p[2].position for p in parts])
        vis = c.createVisualShapeArray(
            [pb.GEOM_BOX] * len(parts), halfExtents=[p[1] for p in parts],
            visualFramePositions=[p[2].position for p in parts],
            rgbaColors=[(0.2, 0.2, 0.25, 1)] * len(parts))
        self.bodies["tray"] = int(c.createMultiBody(0, col, vis))

    def _build_robot(self) -> None:
        c = self.client
        with tempfile.NamedTemporaryFile("w", suffix=".urdf") as f:
            f.write(render_urdf(Path(pybullet_data.getDataPath()) / URDF))
            f.flush()
            robot = c.loadURDF(f.name, (0, 0, 0), useFixedBase=True,
                               flags=pb.URDF_USE_INERTIA_FROM_FILE)
        self.bodies["robot"] = int(robot)
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        self.max_force: dict[str, float] = {}
        base = c.getBodyInfo(robot)[0].decode()
        names = [c.getJointInfo(robot, i)[12].decode() for i in range(c.getNumJoints(robot))]
        self.links: list[RobotLink] = []
        for i in range(c.getNumJoints(robot)):
            info = c.getJointInfo(robot, i)
            jname, lname = info[1].decode(), info[12].decode()
            self.joint_index[jname] = i
            self.link_index[lname] = i
            self.max_force[jname] = float(info[10])
            parent = base if info[16] < 0 else names[info[16]]
            self.links.append(RobotLink(lname, parent, info[2] == pb.JOINT_FIXED))
        missing = [j for j in ARM_JOINTS + FINGER_JOINTS if j not in self.joint_index]
        if missing:
            raise SimError(f"panda.urdf lacks joints {missing}")
        self._arm = [self.joint_index[j] for j in ARM_JOINTS]
        self._fingers = [self.joint_index[j] for j in FINGER_JOINTS]
        for j in self._fingers:
            c.changeDynamics(robot, j, lateralFriction=1.5, spinningFriction=0.01)
        for link in self.links:
            if link.name.removeprefix("panda_") in COARSE_LINKS:  # white, as the Panda is
                c.changeVisualShape(robot, self.link_index[link.name], rgbaColor=(1, 1, 1, 1))
        self.robot = int(robot)

    def _make_object(self, obj: CatalogObject) -> int:
        c = self.client
        col, vis, base_orn = create_object_shape(c, obj)
        if col < 0 or vis < 0:
            raise SimError(f"could not create the shape of {obj.name}")
        body = int(c.createMultiBody(obj.mass, col, vis, basePosition=(0, 0, 1.0),
                                     baseOrientation=base_orn))
        c.changeDynamics(body, -1, lateralFriction=1.0, spinningFriction=0.005,
                         rollingFriction=0.0005)
        self._rest_orn[obj.name] = base_orn
        return body

    # --- scenes -------------------------------------------------------------------------
    def reset(self, scene: Scene, settle_s: float = 0.6) -> None:
        """Rebuild the world for a scene: objects, arm start, colours, lighting."""
        c = self.client
        for body in self._objects.values():
            c.removeBody(body)
        for name in self._objects:
            self.bodies.pop(name, None)
        self._objects = {}
        a = scene.appearance
        c.changeVisualShape(self.bodies["table"], -1, rgbaColor=a.table_rgba)
        c.changeVisualShape(self.bodies["backdrop"], -1, rgbaColor=a.background_rgba)
        self._light = {
            "lightDirection": list(a.light_direction),
            "lightAmbientCoeff": a.ambient,
            "lightDiffuseCoeff": a.diffuse,
            "lightSpecularCoeff": 0.1,
            "shadow": int(self.shadows),
        }
        for placed in scene.objects:
            obj = get_object(placed.name)
            body = self._make_object(obj)
            rest = self._rest_orn[obj.name]
            yaw = c.getQuaternionFromEuler((0, 0, placed.yaw))
            _, orn = c.multiplyTransforms((0, 0, 0), yaw, (0, 0, 0), rest)
            c.resetBasePositionAndOrientation(body, (placed.x, placed.y, 0.5), orn)
            lo, _ = c.getAABB(body)
            c.resetBasePositionAndOrientation(body, (placed.x, placed.y, 0.5 - lo[2] + 0.001), orn)
            self._objects[placed.name] = body
            self.bodies[placed.name] = body
        for j, q in zip(self._arm, scene.arm_start, strict=True):
            c.resetJointState(self.robot, j, q)
        for j in self._fingers:
            c.resetJointState(self.robot, j, GRIPPER_OPEN_WIDTH / 2)
        self.hold_arm(list(scene.arm_start))
        self.command_gripper(GRIPPER_OPEN_WIDTH)
        self._scene = scene
        for _ in range(int(settle_s * self.physics_hz)):
            c.stepSimulation()

    @property
    def scene(self) -> Scene:
        """The scene of the last reset."""
        if self._scene is None:
            raise SimError("world has not been reset to a scene yet")
        return self._scene

    # --- control ------------------------------------------------------------------------
    def hold_arm(self, q: list[float], dq: list[float] | None = None) -> None:
        """Position targets (and feed-forward velocities) for the seven arm joints."""
        self.client.setJointMotorControlArray(
            self.robot, self._arm, pb.POSITION_CONTROL, targetPositions=q,
            targetVelocities=dq if dq is not None else [0.0] * len(q),
            forces=[self.max_force[j] for j in ARM_JOINTS],
            positionGains=[0.3] * len(q), velocityGains=[1.0] * len(q))

    def command_gripper(self, width: float) -> None:
        """Fingertip opening target (metres), each finger driven with FINGER_FORCE."""
        half = float(np.clip(width, 0.0, GRIPPER_OPEN_WIDTH)) / 2
        self.client.setJointMotorControlArray(
            self.robot, self._fingers, pb.POSITION_CONTROL, targetPositions=[half, half],
            forces=[FINGER_FORCE, FINGER_FORCE], positionGains=[0.2, 0.2])

    def step(self) -> None:
        """Advance physics by one step."""
        self.client.stepSimulation()
        self.steps += 1

    # --- state --------------------------------------------------------------------------
    def joints(self) -> JointReading:
        """Arm and finger joints in contract order."""
        states = self.client.getJointStates(self.robot, self._arm + self._fingers)
        return JointReading([s[0] for s in states], [s[1] for s in states],
                            [s[3] for s in states])

    def link_pose(self, link: str) -> Pose:
        """World (= base frame; the robot stands at the origin) pose of a robot link frame."""
        s = self.client.getLinkState(self.robot, self.link_index[link], computeForwardKinematics=1)
        return Pose(tuple(s[4]), tuple(s[5]))

    def link_transforms(self, links: list[RobotLink]) -> list[Pose]:
        """Each link's pose in its parent link (one forward-kinematics query for all)."""
        c, index = self.client, self.link_index
        wanted = sorted({index[link.name] for link in links}
                        | {index[link.parent] for link in links if link.parent in index})
        states = c.getLinkStates(self.robot, wanted, computeForwardKinematics=1)
        world = {i: (s[4], s[5]) for i, s in zip(wanted, states, strict=True)}
        origin = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        out = []
        for link in links:
            parent = world.get(index.get(link.parent, -1), origin)
            inv_p, inv_o = c.invertTransform(*parent)
            p, o = c.multiplyTransforms(inv_p, inv_o, *world[index[link.name]])
            out.append(Pose(tuple(p), tuple(o)))
        return out

    def ee_pose(self) -> Pose:
        """The tool centre point between the fingertips."""
        return self.link_pose(TCP_LINK)

    def object_poses(self) -> dict[str, Pose]:
        """Ground-truth poses of the scene's objects."""
        out = {}
        for name, body in self._objects.items():
            p, o = self.client.getBasePositionAndOrientation(body)
            out[name] = Pose(tuple(p), tuple(o))
        return out

    # --- cameras ------------------------------------------------------------------------
    def camera_pose(self, camera: str) -> Pose:
        """Optical-frame pose of "table" or "wrist" in the base frame."""
        if camera == "table":
            return TABLE_CAMERA_POSE
        if camera == "wrist":
            return self.link_pose(HAND_LINK) * WRIST_CAMERA_IN_HAND
        raise SimError(f"unknown camera {camera!r}")

    def render(self, camera: str, segmentation: bool = False) -> Frame:
        """Render one RGB-D frame with TinyRenderer."""
        cfg = self.camera
        pose = self.camera_pose(camera)
        flags = 0 if segmentation else pb.ER_NO_SEGMENTATION_MASK
        _, _, rgba, zbuf, seg = self.client.getCameraImage(
            cfg.width, cfg.height, _gl_view(pose), self._projection,
            renderer=pb.ER_TINY_RENDERER, flags=flags, **self._light)
        rgb = np.asarray(rgba, np.uint8).reshape(cfg.height, cfg.width, 4)[:, :, :3].copy()
        z = np.asarray(zbuf, np.float32).reshape(cfg.height, cfg.width)
        depth = (cfg.far * cfg.near / (cfg.far - (cfg.far - cfg.near) * z)).astype(np.float32)
        depth[z >= 1.0] = np.nan
        mask = np.asarray(seg, np.int32).reshape(cfg.height, cfg.width) if segmentation else None
        return Frame(rgb, depth, pose, mask)

    def close(self) -> None:
        """Disconnect the client."""
        with contextlib.suppress(pb.error):
            self.client.disconnect()
