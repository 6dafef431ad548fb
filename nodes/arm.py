"""The arm as the motion nodes see it: joint states in, trajectory and gripper goals out.

Speaks only what a ros2_control robot offers (FollowJointTrajectory, joint states), so it
drives the sim and a real arm alike; /sim/pause is used when it exists (planning then takes no
sim time) and skipped otherwise.
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable, Iterator

import numpy as np
from control_msgs.action import FollowJointTrajectory, GripperCommand
from control_msgs.msg import GripperCommand as GripperCommandMsg
from control_msgs.msg import JointTolerance
from numpy.typing import NDArray
from rclpy.action import ActionClient
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint

from craft_ros.errors import CraftError
from craft_ros.kinematics import Q_MAX, Q_MIN
from craft_ros.ticks import newest_before
from craft_ros.trajectory import JointTrajectory
from msgs_py import contract as c
from msgs_py.messages import from_time, header, to_duration, to_time
from nodes.common import LoopNode, NodeTimeoutError, publisher, subscription
from nodes.goals import GoalCanceledError, canceled, goal_result, send_goal

FloatArray = NDArray[np.float64]
GRIPPER_EFFORT_N = 40.0  # the sim's finger force; a real gripper takes it as max_effort
LIMIT_SLACK = 0.03  # rad: measured joints this close outside the limits count as at the limit
PROGRESS_HEARTBEAT_S = 0.5  # wall s; well inside the sim's pacer_warn_s (2 s)


class MotionError(CraftError):
    """The arm did not run a trajectory: its controller rejected or aborted the goal."""


def trajectory_msg(traj: JointTrajectory, start_ns: int) -> JointTrajectoryMsg:
    """trajectory_msgs/JointTrajectory of a craft trajectory starting at start_ns (sim time)."""
    msg = JointTrajectoryMsg(header=header(start_ns, c.BASE_FRAME),
                             joint_names=list(traj.joint_names))
    vel = traj.velocities
    for i, t in enumerate(traj.times):
        pt = JointTrajectoryPoint(positions=[float(v) for v in traj.positions[i]],
                                  time_from_start=to_time(round(t * 1e9)))
        if vel is not None:
            pt.velocities = [float(v) for v in vel[i]]
        msg.points.append(pt)
    return msg


def planning_start(q: FloatArray) -> FloatArray:
    """Measured joints as a planning start: clamped into the planner's limits when just
    outside them (a PD controller sags a little past a limit)."""
    q = np.array(q, dtype=float)
    over = (q < Q_MIN - LIMIT_SLACK) | (q > Q_MAX + LIMIT_SLACK)
    if over.any():
        return q  # genuinely out of limits: let the planner say so
    return np.clip(q, Q_MIN, Q_MAX)


class ArmInterface:
    """Joint-state tracking, trajectory execution with completion checks, gripper, pause."""

    def __init__(self, node: LoopNode) -> None:
        self.node = node
        self.q: FloatArray | None = None
        self.dq: FloatArray | None = None
        self.width = 0.0
        self.stamp_ns = 0
        self.widths: deque[tuple[int, float]] = deque(maxlen=512)  # (stamp, opening)
        subscription(node, c.JOINT_STATES, self._on_joints)
        self._fjt = ActionClient(node, FollowJointTrajectory, c.FOLLOW_JOINT_TRAJECTORY.name)
        self.pub_goal = publisher(node, c.ARM_GOAL)
        self._grip = ActionClient(node, GripperCommand, c.GRIPPER_ACTION.name)
        self.pub_grip_goal = publisher(node, c.GRIPPER_GOAL)
        self._pause = node.create_client(SetBool, c.SIM_PAUSE.name)
        self.pub_progress = publisher(node, c.MOTION_PROGRESS)
        self._can_pause: bool | None = None

    def _on_joints(self, msg: JointState) -> None:
        idx = {n: i for i, n in enumerate(msg.name)}
        try:
            self.q = np.array([msg.position[idx[j]] for j in c.ARM_JOINTS])
            self.dq = np.array([msg.velocity[idx[j]] for j in c.ARM_JOINTS]) \
                if len(msg.velocity) == len(msg.name) else np.zeros(7)
            self.width = float(sum(msg.position[idx[j]] for j in c.FINGER_JOINTS))
        except (KeyError, IndexError):
            return
        self.stamp_ns = from_time(msg.header.stamp)
        self.widths.append((self.stamp_ns, self.width))

    def width_at(self, stamp_ns: int) -> float | None:
        """The fingertip opening measured at or just before stamp_ns, while still held."""
        return newest_before(self.widths, stamp_ns + 1)

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Wait for the first joint state."""
        self.node.spin_until(lambda: self.q is not None, timeout_s, "joint states")

    def wait_ready_held(self, timeout_s: float = 10.0,
                        also: Callable[[], bool] = lambda: True) -> None:
        """Wait for the first joint state (and also()) in a node serving a request sent while
        the requester holds the sim: a sim paused before this node first heard from it
        publishes nothing, so it runs until they have arrived here and is held again (only
        ever before a node's first request)."""
        def ready() -> bool:
            return self.q is not None and also()

        try:
            self.node.spin_until(ready, min(timeout_s, 1.0), "joint states")
            return
        except NodeTimeoutError:
            pass
        self.pause(False)
        try:
            self.node.spin_until(ready, timeout_s, "joint states and the planning scene")
        finally:
            self.pause(True)

    def current(self) -> FloatArray:
        """Measured arm joints, clamped into the planner's limits when just outside them."""
        if self.q is None:
            raise NodeTimeoutError("no joint states yet")
        return planning_start(self.q)

    def pause(self, on: bool) -> None:
        """Pause or resume the simulator, if there is one."""
        if self._can_pause is None:
            self._can_pause = self._pause.wait_for_service(timeout_sec=0.5)
        if self._can_pause:
            self.node.call(self._pause, SetBool.Request(data=on), timeout_s=10.0)

    @contextlib.contextmanager
    def paused(self, enabled: bool = True) -> Iterator[None]:
        """Hold the sim (if there is one and enabled) for the duration of the block."""
        if enabled:
            self.pause(True)
        try:
            yield
        finally:
            if enabled:
                self.pause(False)

    def execute(self, traj: JointTrajectory, hold: bool = False, tolerance: float = 0.02,
                goal_time_s: float = 2.0, stop: Callable[[], bool] = lambda: False) -> float:
        """Run a trajectory as a FollowJointTrajectory goal that starts when accepted (stamp 0:
        a node's clock may lag the controller's, and a stamped goal would start in the past);
        the final joint error (rad). MotionError if the controller rejects or aborts it;
        GoalCanceledError if stop() came true first (the goal is canceled: the arm holds).

        Sent while the sim holds, the goal's acceptance is the barrier: it starts at the same
        physics step in every run, and the sim is resumed here. A sim that holds at the step a
        goal ends stays held with hold (the lockstep hand-off), else it runs on.
        """
        msg = trajectory_msg(traj, 0)  # stamp 0: "start now", when the controller accepts it
        goal = FollowJointTrajectory.Goal(
            trajectory=msg, goal_time_tolerance=to_duration(round(goal_time_s * 1e9)),
            goal_tolerance=[JointTolerance(name=j, position=tolerance, velocity=-1.0)
                            for j in traj.joint_names])
        handle = send_goal(self.node, self._fjt, goal, c.FOLLOW_JOINT_TRAJECTORY.name)
        if handle is None:
            raise MotionError("the arm controller rejected the trajectory")
        self.pub_goal.publish(msg)  # the record of what the arm was asked to do
        self.resume()
        status, result = goal_result(self.node, handle, 120.0 + 4 * traj.duration,
                                     "trajectory execution", stop)
        if not hold:
            self.resume()
        if canceled(status):
            raise GoalCanceledError("canceled while the arm moved; it holds where it was")
        if result.error_code != FollowJointTrajectory.Result.SUCCESSFUL:
            raise MotionError(f"the arm controller aborted the trajectory "
                              f"({result.error_code}): {result.error_string}")
        assert self.q is not None
        return float(np.max(np.abs(self.q - traj.positions[-1])))

    def gripper(self, width: float, settle_s: float = 0.6) -> float:
        """Command the fingertip opening through the gripper action (half the width, as
        franka_gripper takes it) and let settle_s of sim time pass from the command; the
        opening reached.

        Sent while the sim holds, the goal's acceptance is the barrier: the command takes
        effect at the same physics step in every run, and so does the end of the wait.
        """
        self.pause(True)
        start = self.node.now_ns()
        goal = GripperCommand.Goal(command=GripperCommandMsg(position=float(width) / 2,
                                                             max_effort=GRIPPER_EFFORT_N))
        handle = send_goal(self.node, self._grip, goal, c.GRIPPER_ACTION.name)
        if handle is None:
            raise MotionError(f"the gripper rejected a goal of {width:.3f} m")
        self.pub_grip_goal.publish(Float64(data=float(width)))  # the record of the command
        self.resume()
        goal_result(self.node, handle, 60.0 + 10 * settle_s, "the gripper goal")
        self.resume()  # a sim that holds at a goal's end
        self.wait_sim_until(start + int(settle_s * 1e9))
        return self.width

    def wait_sim(self, seconds: float) -> None:
        """Let `seconds` of sim time pass, ending at the same physics step in every run."""
        self.wait_sim_until(self.node.now_ns() + int(seconds * 1e9))

    def wait_sim_until(self, end_ns: int) -> None:
        """Wait (pacing the sim) until a joint state at or after end_ns has arrived."""
        seconds = max(0.0, (end_ns - self.stamp_ns) / 1e9)
        self.paced_wait(lambda: self.stamp_ns >= end_ns, 60.0 + 10 * seconds,
                        f"sim time {end_ns / 1e9:.3f} s")

    def paced_wait(self, done: Callable[[], bool], timeout_s: float, what: str,
                   hold: bool = False) -> None:
        """Wait for done() while pacing the sim: it never runs more than its motion lead past
        the last joint state seen here, so the wait ends at the same step in every run.

        hold: keep pacing after done (the sim stops at its lead) for a hand_off to follow;
        otherwise the sim is released."""
        sent, sent_at = -1, 0.0

        def check() -> bool:
            nonlocal sent, sent_at
            # Once per new joint state (the sim only needs news), and a heartbeat while the
            # sim is held by someone else, so that it never takes this pacer for gone.
            now = time.monotonic()
            if self.stamp_ns != sent or now - sent_at > PROGRESS_HEARTBEAT_S:
                sent, sent_at = self.stamp_ns, now
                self.pub_progress.publish(Clock(clock=to_time(max(1, sent))))
            return done()

        try:
            self.node.spin_until(check, timeout_s, what)
        except BaseException:
            self.release()
            raise
        if not hold:
            self.release()

    def release(self) -> None:
        """Stop pacing the sim."""
        self.pub_progress.publish(Clock(clock=to_time(0)))

    def hand_off(self, after_ns: int | None = None) -> None:
        """Hold the sim before reporting a result, so that whatever the next node decides
        happens at the same sim time in every run (it resumes when its motion starts).

        after_ns (after a paced_wait with hold): pause exactly at the first joint state after
        that stamp, where a sim whose motion lead is one joint-state period holds: the pause
        then lands at the same step whatever the load. Without it the pause lands where the
        sim is when it is served."""
        if after_ns is None:
            self.pause(True)
            return
        stamp = to_time(max(1, after_ns))
        beat = 0.0

        def arrived() -> bool:
            nonlocal beat
            if time.monotonic() - beat > PROGRESS_HEARTBEAT_S:
                beat = time.monotonic()
                self.pub_progress.publish(Clock(clock=stamp))
            return self.stamp_ns > after_ns

        try:
            self.node.spin_until(arrived, 60.0, "the sim to reach its hold point")
            self.pause(True)
        finally:
            self.release()

    def resume(self) -> None:
        """Let the sim run (after a hand-off, before waiting on sim time)."""
        self.pause(False)
