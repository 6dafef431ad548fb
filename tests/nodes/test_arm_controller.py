"""The sim's FollowJointTrajectory server as a real process, driven by a plain rclpy
ActionClient as any ros2_control client would: joint_trajectory_controller's validation
codes, tolerances, preemption, cancel, and the hold at the step a goal ends."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory, GripperCommand
from control_msgs.msg import GripperCommand as GripperCommandMsg
from control_msgs.msg import JointTolerance
from rclpy.action import ActionClient
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from launch_py.graphs import sim_graph
from msgs_py import contract as c
from msgs_py.messages import from_time, to_time

pytestmark = pytest.mark.graph
Code = FollowJointTrajectory.Result


def goal(q0: np.ndarray, delta: float, seconds: float, *, names: list[str] | None = None,
         stamp_ns: int = 0, times: list[float] | None = None,
         final_velocity: float = 0.0) -> FollowJointTrajectory.Goal:
    """A straight joint-space move of every arm joint by delta over seconds."""
    times = times or [seconds * (i + 1) / 5 for i in range(5)]
    traj = JointTrajectory(joint_names=names or list(c.ARM_JOINTS))
    traj.header.stamp = to_time(stamp_ns)
    for i, t in enumerate(times):
        a = (i + 1) / len(times)
        point = JointTrajectoryPoint(positions=[float(v) for v in q0 + a * delta],
                                     time_from_start=to_time(round(t * 1e9)))
        point.velocities = [final_velocity if i == len(times) - 1 else 0.0] * len(q0)
        traj.points.append(point)
    return FollowJointTrajectory.Goal(trajectory=traj)


class Arm:
    """The probe as an action client of the sim's arm."""

    def __init__(self, probe: Any) -> None:
        self.probe = probe
        self.client = ActionClient(probe.node, FollowJointTrajectory,
                                   c.FOLLOW_JOINT_TRAJECTORY.name)
        self.js = probe.subscribe(c.JOINT_STATES)
        assert probe.spin_until(lambda: self.client.server_is_ready() and len(self.js) > 5,
                                timeout=60)

    def q(self) -> np.ndarray:
        return np.array(self.js[-1].position[:7])

    def send(self, g: FollowJointTrajectory.Goal) -> Any:
        future = self.client.send_goal_async(g)
        assert self.probe.spin_until(future.done, timeout=30)
        return future.result()

    def result(self, handle: Any, timeout: float = 60) -> Any:
        future = handle.get_result_async()
        assert self.probe.spin_until(future.done, timeout=timeout)
        return future.result()

    def run(self, g: FollowJointTrajectory.Goal) -> Any:
        handle = self.send(g)
        assert handle.accepted
        return self.result(handle)

    def resume(self) -> None:
        self.probe.call(SetBool, c.SIM_PAUSE.name, SetBool.Request(data=False))


@pytest.fixture
def arm(launch, probe_factory):
    graph = launch(sim_graph().with_overrides("sim", cameras_enabled=False, seed=3))
    return Arm(probe_factory(graph.domain_id))


def test_rejected_goals_carry_the_controllers_error_codes(arm):
    q0 = arm.q()
    now = from_time(arm.js[-1].header.stamp)
    cases = {
        "unknown joint": (goal(q0, 0.1, 1.0, names=[*c.ARM_JOINTS[:6], "fr3_joint7"]),
                          Code.INVALID_JOINTS),
        "missing joint": (goal(q0[:6], 0.1, 1.0, names=list(c.ARM_JOINTS[:6])),
                          Code.INVALID_JOINTS),
        "times not increasing": (goal(q0, 0.1, 1.0, times=[0.2, 0.4, 0.4, 0.8, 1.0]),
                                 Code.INVALID_GOAL),
        "non-zero final velocity": (goal(q0, 0.1, 1.0, final_velocity=0.1), Code.INVALID_GOAL),
        "not finite": (goal(q0, math.nan, 1.0), Code.INVALID_GOAL),
        "ends in the past": (goal(q0, 0.1, 0.1, stamp_ns=max(1, now - 2_000_000_000)),
                             Code.OLD_HEADER_TIMESTAMP),
    }
    for what, (g, code) in cases.items():
        result = arm.run(g)
        assert result.status == GoalStatus.STATUS_ABORTED, what
        assert result.result.error_code == code, (what, result.result.error_string)
        assert result.result.error_string, what
    np.testing.assert_allclose(arm.q(), q0, atol=2e-3)  # nothing moved


def test_goal_succeeds_and_the_sim_holds_at_its_last_step(arm):
    q0 = arm.q()
    g = goal(q0, 0.2, 1.0)
    g.goal_tolerance = [JointTolerance(name=j, position=0.02) for j in c.ARM_JOINTS]
    g.goal_time_tolerance = Duration(sec=1)
    handle = arm.send(g)
    accepted_ns = from_time(arm.js[-1].header.stamp)
    result = arm.result(handle)
    assert result.status == GoalStatus.STATUS_SUCCEEDED
    assert result.result.error_code == Code.SUCCESSFUL
    arm.probe.spin_for(0.5)  # held: no newer joint state arrives
    end_ns = from_time(arm.js[-1].header.stamp)
    assert end_ns - accepted_ns == pytest.approx(1.0e9, abs=0.1e9)
    n = len(arm.js)
    arm.probe.spin_for(0.5)
    assert len(arm.js) == n
    np.testing.assert_allclose(arm.q(), q0 + 0.2, atol=0.02)
    arm.resume()
    assert arm.probe.spin_until(lambda: len(arm.js) > n, timeout=20)


def test_new_goal_preempts_and_cancel_holds(arm):
    q0 = arm.q()
    first = arm.send(goal(q0, 0.4, 4.0))
    assert first.accepted
    arm.probe.spin_for(0.3)
    second = arm.send(goal(q0, -0.1, 4.0))
    assert second.accepted
    preempted = arm.result(first)
    assert preempted.status == GoalStatus.STATUS_ABORTED
    assert preempted.result.error_code == Code.INVALID_GOAL
    assert "preempted" in preempted.result.error_string
    cancel = second.cancel_goal_async()
    assert arm.probe.spin_until(cancel.done, timeout=20)
    canceled = arm.result(second)
    assert canceled.status == GoalStatus.STATUS_CANCELED


def test_tolerance_violations_abort(arm):
    q0 = arm.q()
    fast = goal(q0, 0.6, 0.05)  # far faster than the arm can follow
    fast.path_tolerance = [JointTolerance(name=j, position=0.01) for j in c.ARM_JOINTS]
    result = arm.run(fast)
    assert result.result.error_code == Code.PATH_TOLERANCE_VIOLATED, result.result.error_string
    arm.resume()
    q1 = arm.q()
    late = goal(q1, 0.3, 0.1)
    late.goal_tolerance = [JointTolerance(name=j, position=1e-4) for j in c.ARM_JOINTS]
    late.goal_time_tolerance = Duration(nanosec=5_000_000)
    result = arm.run(late)
    assert result.result.error_code == Code.GOAL_TOLERANCE_VIOLATED, result.result.error_string


def test_reject_invalid_goals_as_jazzy_does(launch, probe_factory):
    graph = launch(sim_graph().with_overrides("sim", cameras_enabled=False,
                                              reject_invalid_goals=True))
    arm = Arm(probe_factory(graph.domain_id))
    handle = arm.send(goal(arm.q(), 0.1, 1.0, names=[*c.ARM_JOINTS[:6], "fr3_joint7"]))
    assert not handle.accepted
    assert arm.run(goal(arm.q(), 0.05, 0.5)).result.error_code == Code.SUCCESSFUL


def test_gripper_action_reaches_an_opening_and_the_sim_holds(arm):
    client = ActionClient(arm.probe.node, GripperCommand, c.GRIPPER_ACTION.name)
    assert arm.probe.spin_until(client.server_is_ready, timeout=30)
    future = client.send_goal_async(GripperCommand.Goal(
        command=GripperCommandMsg(position=0.01, max_effort=20.0)))  # half of a 2 cm opening
    assert arm.probe.spin_until(future.done, timeout=30)
    done = future.result().get_result_async()
    assert arm.probe.spin_until(done.done, timeout=60)
    result = done.result()
    assert result.status == GoalStatus.STATUS_SUCCEEDED
    assert result.result.reached_goal
    assert not result.result.stalled
    assert result.result.position == pytest.approx(0.01, abs=0.001)
    arm.probe.spin_for(0.3)
    width = arm.js[-1].position[7] + arm.js[-1].position[8]
    assert width == pytest.approx(0.02, abs=0.003)
    arm.resume()
    bad = client.send_goal_async(GripperCommand.Goal(
        command=GripperCommandMsg(position=math.nan, max_effort=20.0)))
    assert arm.probe.spin_until(bad.done, timeout=30)
    refused = bad.result().get_result_async()
    assert arm.probe.spin_until(refused.done, timeout=30)
    assert refused.result().status == GoalStatus.STATUS_ABORTED
    n = len(arm.js)
    assert arm.probe.spin_until(lambda: len(arm.js) > n + 30, timeout=30)  # still stepping
    width = arm.js[-1].position[7] + arm.js[-1].position[8]
    assert width == pytest.approx(0.02, abs=0.003)  # the fingers kept their command
