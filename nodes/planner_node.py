"""planner node: collision-free motions of the TCP as Move goals (OMPL RRTConnect + toppra).

A Move goal on /craft/motion/move (craft_msgs/action/Move) is checked on arrival (a malformed
one is rejected, the reason logged), planned against the planning scene (FREE: joint space,
RRTConnect + simplification, to an IK solution or the given joint goal; LINEAR: a
near-straight Cartesian line), time-parameterised as one profile through its waypoints
(toppra along a collision-checked spline; ruckig rest-to-rest between corners as the fallback)
under the Panda's limits at 120 Hz, and executed as a FollowJointTrajectory goal. Feedback
comes once it is planned, the result (with the reason when planning fails) at its end; a
cancel stops the arm. The sim is paused while planning. Each goal and its progress are
recorded as JSON on /craft/motion/goal_record and /craft/motion/status_record.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from craft_msgs.action import Move
from rclpy.action.server import ServerGoalHandle

from craft_ros.collision import Box, CollisionChecker
from craft_ros.errors import ConfigError, CraftError
from craft_ros.grasp_planning import grasp_contacts, object_box
from craft_ros.kinematics import IKOptions
from craft_ros.motion import (
    MotionKind,
    MotionRequest,
    MotionState,
    MotionStatus,
)
from craft_ros.planning.cartesian import plan_cartesian
from craft_ros.planning.joint_space import plan_joint_path, solve_goal
from craft_ros.planning.options import Limits, PlannerOptions
from craft_ros.planning.timing import Timing, TimingInfo, load_timing, smooth_time_parameterize
from craft_ros.trajectory import JointTrajectory
from msgs_py import contract as c
from nodes.arm import ArmInterface
from nodes.common import LoopNode, main_for, publish_message, publisher
from nodes.depth_scene import DepthScene
from nodes.goal_messages import ENDINGS, motion_request, move_result
from nodes.goals import GoalCanceledError, GoalQueue
from nodes.parameters import declare_config, param
from nodes.scene_sources import GroundTruthScene, SceneSource


class SceneSourceKind(StrEnum):
    """Which planning scene the planner uses."""

    GROUND_TRUTH = "ground_truth"  # /sim/objects (full-stage collection in simulation)
    DEPTH = "depth"  # occupancy from the table camera's depth (SRP, real robots)


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of the planner node."""

    seed: int = param(0, "seed of the planner's random choices", lo=0)
    scene_source: SceneSourceKind = param(
        SceneSourceKind.GROUND_TRUTH, "where the planning scene comes from")
    speed: float = param(0.5, "fraction of the Panda's velocity and acceleration limits",
                         lo=0.0, hi=1.0)
    max_iterations: int = param(PlannerOptions.max_iterations,
                                "RRTConnect iterations per request before it gives up "
                                "(iteration_limit; work, not time: the same seed plans the same "
                                "path on any machine)", lo=1, live=True)
    timeout_s: float = param(PlannerOptions.timeout,
                             "wall-clock safety cap on RRTConnect per request (s; timeout)",
                             lo=0.0, live=True)
    margin: float = param(0.01, "collision margin of free motions (m)", lo=0.0, live=True)
    linear_margin: float = param(0.003, "collision margin of linear motions (m)", lo=0.0,
                                 live=True)
    pause_sim: bool = param(True, "pause the sim while planning", live=True)
    goal_tolerance: float = param(0.02, "joint position tolerance of a motion's end (rad): the "
                                  "arm controller reports success once within it", lo=0.0,
                                  live=True)

    def __post_init__(self) -> None:
        if not 0 < self.speed <= 1:
            raise ConfigError(f"speed must be in (0, 1], got {self.speed}")
        if self.timeout_s <= 0 or self.margin < 0 or self.linear_margin < 0:
            raise ConfigError("timeout_s must be > 0 and margins >= 0")
        if self.max_iterations < 1:
            raise ConfigError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if self.goal_tolerance <= 0:
            raise ConfigError(f"goal_tolerance must be > 0, got {self.goal_tolerance}")


class PlannerNode(LoopNode):
    """Plans and executes requested TCP motions."""

    def __init__(self) -> None:
        super().__init__("planner")
        self.config = declare_config(self, PlannerConfig)
        self.rng = np.random.default_rng(self.config.seed)
        self.arm = ArmInterface(self)
        self.scene_source: SceneSource = self._make_scene_source()
        self.pub_status = publisher(self, c.MOTION_STATUS_RECORD)
        self.limits = Limits().scaled(self.config.speed, self.config.speed, self.config.speed)
        load_timing()  # toppra's import takes seconds: not inside the first plan
        # Served last: a client finds the server once the node is about to spin.
        self.goals = GoalQueue(self, Move, c.MOVE.name, motion_request, c.MOTION_GOAL_RECORD)
        self.get_logger().info(f"planner ready (scene from {self.config.scene_source.value})")

    def _make_scene_source(self) -> SceneSource:
        if self.config.scene_source is SceneSourceKind.GROUND_TRUTH:
            return GroundTruthScene(self)
        return DepthScene(self, lambda: self.arm.q)

    def report(self, status: MotionStatus) -> None:
        """Record a status (and log failures)."""
        publish_message(self.pub_status, status)
        if status.state in (MotionState.FAILED, MotionState.CANCELED):
            self.get_logger().warning(f"{status.request_id}: {status.state.value}: "
                                      f"{status.reason}")

    def tick(self) -> None:
        if self.goals.pending:
            handle, req = self.goals.pending.popleft()
            status = self.serve(handle, req)
            self.report(status)
            self.goals.finish(handle, ENDINGS[status.state], move_result(status))

    def serve(self, handle: ServerGoalHandle, req: MotionRequest) -> MotionStatus:
        """Plan (sim paused) and execute one goal; its final status."""
        def status(state: MotionState, reason: str = "", *times: float) -> MotionStatus:
            return MotionStatus(req.request_id, state, reason, *times)

        if handle.is_cancel_requested:
            return status(MotionState.CANCELED, "canceled before it was planned")
        try:
            self.arm.wait_ready_held(10.0, self.scene_source.ready)
        except CraftError as e:
            return status(MotionState.FAILED, str(e))
        t0 = time.perf_counter()
        pause = self.config.pause_sim
        if pause:
            self.arm.pause(True)  # held until the goal is accepted: execute resumes it
        try:
            traj = self.plan(req)
        except CraftError as e:
            if pause:
                self.arm.resume()
            return status(MotionState.FAILED, str(e), time.perf_counter() - t0)
        planning_s = time.perf_counter() - t0
        self.report(status(MotionState.ACCEPTED, "", planning_s, traj.duration))
        handle.publish_feedback(Move.Feedback(planning_s=planning_s, duration_s=traj.duration))
        try:  # sent while held: it starts exactly where planning stopped the clock
            err = self.arm.execute(traj, hold=pause, tolerance=self.config.goal_tolerance,
                                   stop=lambda: handle.is_cancel_requested)
        except CraftError as e:
            if pause:
                self.arm.resume()
            canceled = isinstance(e, GoalCanceledError)
            return status(MotionState.CANCELED if canceled else MotionState.FAILED,
                          str(e) if canceled else f"execution: {e}", planning_s, traj.duration)
        return status(MotionState.SUCCEEDED, "", planning_s, traj.duration, err)

    def checker(self, req: MotionRequest, margin: float) -> CollisionChecker:
        """The collision checker of a request (allowed contacts, held object)."""
        scene = self.scene_source.scene()
        allowed = [pair for name in req.allow_contact for pair in grasp_contacts(name)]
        attached: Box | None = None
        if req.attached:
            poses = self.scene_source.object_poses()
            if req.attached in poses:
                from craft_ros.kinematics import fk_pose

                tcp = fk_pose(self.arm.current())
                box = object_box(req.attached, poses[req.attached])
                attached = Box(box.name, box.half_extents, tcp.inverse() * box.pose)
            scene = scene.without(req.attached)
        return CollisionChecker(scene, margin=margin, gripper_width=req.gripper_width,
                                allowed=allowed, attached=attached)

    def plan(self, req: MotionRequest) -> JointTrajectory:
        """Joint trajectory for a request; PlanningError (or another CraftError) otherwise."""
        q0 = self.arm.current()
        limits = self.limits.scaled(req.speed, req.speed, req.speed)
        if req.kind is MotionKind.LINEAR:
            checker = self.checker(req, self.config.linear_margin)
            path = plan_cartesian(q0, req.target, checker, self.rng)
        else:
            checker = self.checker(req, self.config.margin)
            if req.joint_goal and checker.is_valid(np.array(req.joint_goal)):
                goal = np.array(req.joint_goal)
            else:
                goal = solve_goal(req.target, q0, checker, self.rng,
                                  IKOptions(n_seeds=8, max_iterations=100))
            path = plan_joint_path(q0, goal, checker, self.rng,
                                   PlannerOptions(max_iterations=self.config.max_iterations,
                                                  timeout=self.config.timeout_s))
        return smooth_time_parameterize(path, checker, limits, info=self.on_timing)

    def on_timing(self, info: TimingInfo) -> None:
        """Log when a path falls back to rest-to-rest timing."""
        if info.timing is Timing.PIECEWISE and len(info.reason) > 0:
            self.get_logger().info(f"piecewise timing: {info.reason}")


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(PlannerNode, "planner", args))


if __name__ == "__main__":
    main()
