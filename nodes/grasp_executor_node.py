"""grasp executor node: the physical interaction phase (PIP).

A Grasp goal on /craft/grasp/execute (craft_msgs/action/Grasp; from g_app, already reached)
runs a near-linear TCP motion to g with the fingers and hand allowed to touch the target,
closes the gripper, and lifts straight up, with feedback at each phase. The result says
whether something is held between the fingers and when the lift ended (the end of PIP); a
malformed goal is rejected (the reason logged), a cancel stops it at the next phase or motion.
Planning pauses the sim, as in the planner. Each goal and its end are recorded as JSON on
/craft/grasp/goal_record and /craft/grasp/status_record.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from craft_msgs.action import Grasp

from craft_ros.collision import CollisionChecker
from craft_ros.errors import ConfigError, CraftError
from craft_ros.geometry import Pose
from craft_ros.grasp_planning import grasp_contacts
from craft_ros.kinematics import fk_pose
from craft_ros.motion import GraspRequest, GraspStatus, MotionState
from craft_ros.planning.cartesian import plan_cartesian
from craft_ros.planning.options import Limits
from craft_ros.planning.timing import load_timing, smooth_time_parameterize
from msgs_py import contract as c
from nodes.arm import ArmInterface
from nodes.common import LoopNode, main_for, publish_message, publisher
from nodes.goal_messages import ENDINGS, grasp_request, grasp_result
from nodes.goals import GoalCanceledError, GoalQueue
from nodes.parameters import declare_config, param
from nodes.scene_sources import GroundTruthScene


@dataclass(frozen=True)
class GraspExecutorConfig:
    """Parameters of the grasp executor node."""

    seed: int = param(0, "seed of the executor's random choices", lo=0)
    speed: float = param(0.25, "fraction of the Panda's limits near the object", lo=0.0, hi=1.0)
    min_held_width: float = param(
        0.004, "fingers stopped wider than this (m) = something is held", lo=0.0, live=True)
    close_settle_s: float = param(0.6, "sim seconds the closing gripper settles", lo=0.0,
                                  live=True)
    pause_sim: bool = param(True, "pause the sim while planning", live=True)

    def __post_init__(self) -> None:
        if not 0 < self.speed <= 1:
            raise ConfigError(f"speed must be in (0, 1], got {self.speed}")
        if self.min_held_width < 0 or self.close_settle_s <= 0:
            raise ConfigError("min_held_width must be >= 0 and close_settle_s > 0")


class GraspExecutorNode(LoopNode):
    """Executes grasps: approach to g, close, lift."""

    def __init__(self) -> None:
        super().__init__("grasp_executor")
        self.config = declare_config(self, GraspExecutorConfig)
        self.rng = np.random.default_rng(self.config.seed)
        self.arm = ArmInterface(self)
        self.scene_source = GroundTruthScene(self)
        self.pub_status = publisher(self, c.GRASP_STATUS_RECORD)
        s = self.config.speed
        self.limits = Limits().scaled(s, s, s)
        load_timing()
        # Served last: a client finds the server once the node is about to spin.
        self.goals = GoalQueue(self, Grasp, c.GRASP.name, grasp_request, c.GRASP_GOAL_RECORD)

    def report(self, status: GraspStatus) -> None:
        """Record a status (and log failures)."""
        publish_message(self.pub_status, status)
        if status.state is not MotionState.SUCCEEDED:
            self.get_logger().warning(f"{status.request_id}: {status.state.value}: "
                                      f"{status.reason}")

    def tick(self) -> None:
        if self.goals.pending:
            handle, req = self.goals.pending.popleft()
            try:
                status = self.grasp(req, lambda: handle.is_cancel_requested,
                                    lambda name: handle.publish_feedback(
                                        Grasp.Feedback(phase=name)))
            except CraftError as e:
                state = (MotionState.CANCELED if isinstance(e, GoalCanceledError)
                         else MotionState.FAILED)
                status = GraspStatus(req.request_id, state, reason=str(e), width=self.arm.width)
            self.report(status)
            self.goals.finish(handle, ENDINGS[status.state], grasp_result(status))

    def move_linear(self, target: Pose, checker: CollisionChecker,
                    stop: Callable[[], bool]) -> None:
        """Plan (sim paused) and execute a near-linear TCP motion; the sim runs on after it."""
        with self.arm.paused(self.config.pause_sim):
            path = plan_cartesian(self.arm.current(), target, checker, self.rng)
            traj = smooth_time_parameterize(path, checker, self.limits)
            self.arm.execute(traj, stop=stop)

    def grasp(self, req: GraspRequest, stop: Callable[[], bool] = lambda: False,
              feedback: Callable[[str], None] = lambda _: None) -> GraspStatus:
        """g_app -> g, close, lift; the outcome. feedback(phase) as each phase begins;
        GoalCanceledError once stop() holds (checked at each phase and during motions)."""
        def phase(name: str) -> None:
            if stop():
                raise GoalCanceledError(f"canceled before the {name}")
            feedback(name)

        self.arm.wait_ready_held(10.0, self.scene_source.ready)
        scene = self.scene_source.scene()
        if req.target not in {b.name for b in scene.boxes}:
            raise CraftError(f"target {req.target} is not in the planning scene")
        near = CollisionChecker(scene, margin=0.0, allowed=grasp_contacts(req.target))
        phase(Grasp.Feedback.APPROACH)
        self.move_linear(req.grasp, near, stop)
        phase(Grasp.Feedback.CLOSE)
        width = self.arm.gripper(req.close_width, self.config.close_settle_s)
        held = width > self.config.min_held_width
        # Lift with the target out of the scene (it moves with the hand).
        tcp = fk_pose(self.arm.current())
        lift = Pose((tcp.position[0], tcp.position[1], tcp.position[2] + req.lift_height),
                    tcp.orientation)
        phase(Grasp.Feedback.LIFT)
        self.move_linear(lift, CollisionChecker(scene.without(req.target), margin=0.0,
                                                gripper_width=max(width, 0.0)), stop)
        self.arm.wait_sim(0.2)
        width = self.arm.width
        held = held and width > self.config.min_held_width
        if self.config.pause_sim:
            self.arm.hand_off()
        lifted_at = self.now_ns()
        return GraspStatus(req.request_id, MotionState.SUCCEEDED, grasped=held, width=width,
                           reason="" if held else "fingers closed on nothing",
                           lifted_at_ns=lifted_at)


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(GraspExecutorNode, "grasp_executor", args))


if __name__ == "__main__":
    main()
