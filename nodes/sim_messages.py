"""Messages the sim node builds beyond the contract's plain ones: object markers, its timing
diagnostics, and the trajectories it executes."""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from visualization_msgs.msg import Marker, MarkerArray

from craft_ros.catalog import Shape, get_object
from craft_ros.geometry import Pose
from craft_ros.scene import Scene, SettledState
from craft_ros.trajectory import JointTrajectory, TrajectoryError
from msgs_py import contract as c
from msgs_py import messages as m
from nodes.poses import pose_stamped

_MARKER_TYPES = {Shape.BOX: Marker.CUBE, Shape.CYLINDER: Marker.CYLINDER,
                 Shape.SPHERE: Marker.SPHERE, Shape.CAPSULE: Marker.CYLINDER,
                 Shape.MESH: Marker.SPHERE}


def object_markers(poses: dict[str, Pose], now: int) -> MarkerArray:
    """Ground-truth object poses as markers (text = object name)."""
    markers = MarkerArray()
    for i, (name, pose) in enumerate(sorted(poses.items())):
        obj = get_object(name)
        mk = Marker(header=m.header(now, c.BASE_FRAME), ns="objects", id=i, text=name,
                    type=_MARKER_TYPES[obj.shape], action=Marker.ADD)
        mk.pose = pose_stamped(pose, now, c.BASE_FRAME).pose
        sx, sy, sz = obj.size
        if obj.shape is Shape.BOX:
            mk.scale.x, mk.scale.y, mk.scale.z = sx, sy, sz
        elif obj.shape in (Shape.CYLINDER, Shape.CAPSULE):
            mk.scale.x = mk.scale.y = 2 * sx
            mk.scale.z = sy
        else:
            mk.scale.x = mk.scale.y = mk.scale.z = 2 * sx if obj.shape is Shape.SPHERE else 0.05
        mk.color.r, mk.color.g, mk.color.b, mk.color.a = obj.rgba
        markers.markers.append(mk)
    return markers


def scene_payload(scene: Scene, stamp_ns: int, settled: SettledState) -> dict[str, object]:
    """/sim/scene's JSON (and /sim/reset's answer): the scene, when, and the world it settled
    into."""
    return {**scene.to_dict(), "stamp_ns": stamp_ns, "settled": settled.to_dict()}


def timing_diagnostics(timing: dict[str, float], steps: int, now: int) -> DiagnosticArray:
    """Cumulative wall time by activity (the collection benchmark reads it from bags)."""
    values = [KeyValue(key=f"{k}_s", value=f"{v:.6f}") for k, v in timing.items()]
    values.append(KeyValue(key="steps", value=str(steps)))
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name="sim: timing",
                              message="cumulative wall seconds", hardware_id="pybullet",
                              values=values)
    return DiagnosticArray(header=m.header(now, ""), status=[status])


def to_trajectory(msg: JointTrajectoryMsg) -> JointTrajectory:
    """craft_ros trajectory of the seven arm joints from a JointTrajectory message."""
    names = list(msg.joint_names)
    missing = [j for j in c.ARM_JOINTS if j not in names]
    if missing:
        raise TrajectoryError(f"trajectory lacks joints {missing}")
    if not msg.points:
        raise TrajectoryError("trajectory has no points")
    idx = [names.index(j) for j in c.ARM_JOINTS]
    times = np.array([m.from_time(p.time_from_start) / 1e9 for p in msg.points])
    pos = np.array([[p.positions[i] for i in idx] for p in msg.points], float)
    vel = None
    if all(len(p.velocities) == len(names) for p in msg.points):
        vel = np.array([[p.velocities[i] for i in idx] for p in msg.points], float)
    return JointTrajectory(c.ARM_JOINTS, times, pos, vel)
