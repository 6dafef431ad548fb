"""task manager node: sequences the stages of every episode and tells the recorder about them.

reset -> approach [SRP] -> grasp [PIP] -> transfer and place [SRP] -> done, for `episodes`
scenes with seeds first_seed, first_seed + seed_stride, ... It publishes the instruction and
/craft/stage, announces each episode on /craft/episode (BEGIN only once the object-centric
plan exists; the recorder must confirm before anything moves) and ends it with the outcome:
success (target lifted >= 5 cm and held) and the paper's score (1 placed in the box, 0.5
dropped during transfer, 0 otherwise). Episodes whose motions fail to plan are ended as
discarded and retried with another grasp (ep_train_000082_r1, ...).

Resume: seeds that already have a complete bag (done_seeds) are skipped; a seed whose earlier
attempt was interrupted is collected again, with the same scene, as a new attempt whose id no
existing bag has (taken_ids): ep_train_000082.a1, .a2, ...
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from std_msgs.msg import String
from std_srvs.srv import Trigger

from craft_ros.approach import ApproachRequest, ApproachResult
from craft_ros.episode import (
    EpisodeSummary,
    RecorderState,
    RecorderStatus,
    begin_event,
    end_event,
    episode_id,
    next_attempt,
)
from craft_ros.errors import ConfigError, CraftError
from craft_ros.geometry import Pose
from craft_ros.grasp_planning import (
    Approach,
    GraspPlan,
    GraspPlanningError,
    GraspSelection,
    plan_grasp,
)
from craft_ros.grasps import GraspCache
from craft_ros.instructions import instruction_for
from craft_ros.motion import (
    GraspRequest,
    GraspStatus,
    MotionKind,
    MotionRequest,
    MotionState,
    MotionStatus,
)
from craft_ros.scene import SettledState
from craft_ros.types import EpisodeKind, Split, Stage
from craft_ros.workspace import TRAY
from msgs_py import contract as c
from msgs_py.contract import GRIPPER_OPEN_WIDTH
from msgs_py.messages import json_string, pose_of
from nodes.arm import ArmInterface, planning_start
from nodes.common import (
    FatalNodeError,
    LoopNode,
    declare_config,
    main_for,
    message_subscription,
    publish_message,
    publisher,
    subscription,
)
from nodes.scene_sources import GroundTruthScene

LIFT_SUCCESS_M = 0.05


@dataclass(frozen=True)
class TaskManagerConfig:
    """Parameters of the task manager node."""

    episodes: int = 1
    first_seed: int = 0
    seed_stride: int = 1  # parallel workers interleave seeds
    split: Split = Split.TRAIN
    kind: EpisodeKind = EpisodeKind.FULL
    approach: Approach = Approach.RELAXED_LINEAR
    grasp_selection: GraspSelection = GraspSelection.ANY
    episode_prefix: str = "ep"
    grasp_cache: str = "bags/grasp_cache"
    max_retries: int = 2  # new grasps for an episode whose motion failed after BEGIN
    settle_s: float = 0.3  # sim time for objects to come to rest after a reset
    recorder_timeout_s: float = 30.0
    max_scenes_factor: int = 4  # give up after episodes * this many scenes
    done_seeds: tuple[int, ...] = ()  # seeds with a complete bag already (resume): skipped
    taken_ids: tuple[str, ...] = ()  # names of every bag in the output directory
    reach_tolerance_m: float = 0.01  # SRP success: TCP within this of the sampled pose
    reach_tolerance_deg: float = 5.0

    def __post_init__(self) -> None:
        if self.episodes < 0 or self.first_seed < 0 or self.seed_stride < 1:
            raise ConfigError("need episodes >= 0, first_seed >= 0 and seed_stride >= 1")
        if self.max_retries < 0:
            raise ConfigError(f"max_retries must be >= 0, got {self.max_retries}")
        if not 0 < self.reach_tolerance_m < 0.1 or not 0 < self.reach_tolerance_deg < 45:
            raise ConfigError("reach tolerances must be in (0, 0.1) m and (0, 45) deg")


class EpisodeFailedError(CraftError):
    """A motion of the episode failed; the episode is discarded."""


class RecorderError(FatalNodeError):
    """The recorder cannot open or write a bag (a full disk, say): collecting more is futile."""


@dataclass
class Timings:
    """Wall-clock split of an episode."""

    planning_s: float = 0.0
    phases: dict[str, float] = field(default_factory=dict)


class TaskManagerNode(LoopNode):
    """Runs the episodes of one collection worker."""

    def __init__(self, node_name: str = "task_manager",
                 config_type: type[Any] = TaskManagerConfig) -> None:
        super().__init__(node_name)
        self.config = declare_config(self, config_type)
        self.arm = ArmInterface(self)
        # Ground truth for full-stage episodes and for the evaluation referee (simulation
        # only); SRP episodes use perception alone.
        kind = getattr(self.config, "kind", EpisodeKind.EVAL)
        self.truth = GroundTruthScene(self) if kind is not EpisodeKind.SRP else None
        self.ee: Pose | None = None
        subscription(self, c.EE_POSE, self.on_ee_pose)
        self.approaches: dict[str, ApproachResult] = {}
        message_subscription(self, c.APPROACH_RESULT, ApproachResult, self.on_approach)
        self.pub_approach = publisher(self, c.APPROACH_REQUEST)
        self.pub_stage = publisher(self, c.STAGE)
        self.pub_instruction = publisher(self, c.INSTRUCTION)
        self.pub_episode = publisher(self, c.EPISODE)
        self.pub_motion = publisher(self, c.MOTION_REQUEST)
        self.pub_grasp = publisher(self, c.GRASP_REQUEST)
        self.motion: dict[str, MotionStatus] = {}
        self.grasps: dict[str, GraspStatus] = {}
        self.recorder = RecorderStatus(RecorderState.IDLE)
        message_subscription(self, c.MOTION_STATUS, MotionStatus, self.on_motion_status)
        message_subscription(self, c.GRASP_STATUS, GraspStatus, self.on_grasp_status)
        message_subscription(self, c.RECORDER_STATUS, RecorderStatus, self.on_recorder_status)
        self.set_params = self.create_client(SetParameters, "/sim/set_parameters")
        self.reset = self.create_client(Trigger, c.SIM_RESET.name)
        self.cache = GraspCache(getattr(self.config, "grasp_cache", "bags/grasp_cache"))
        self.stage = Stage.IDLE
        self.counts = {"episodes": 0, "succeeded": 0, "discarded": 0, "no_grasp": 0}
        self._request = 0
        self._attempts: dict[int, int] = {}
        self._open = ""  # the episode the recorder is writing

    # --- subscriptions ------------------------------------------------------------------
    def on_motion_status(self, status: MotionStatus) -> None:
        self.motion[status.request_id] = status

    def on_grasp_status(self, status: GraspStatus) -> None:
        self.grasps[status.request_id] = status

    def on_ee_pose(self, msg: Any) -> None:
        self.ee = pose_of(msg)

    def on_approach(self, result: ApproachResult) -> None:
        self.approaches[result.request_id] = result

    def on_recorder_status(self, status: RecorderStatus) -> None:
        self.recorder = status

    # --- helpers ------------------------------------------------------------------------
    def spin_until(self, done: Callable[[], bool], timeout_s: float,
                   what: str = "condition") -> None:
        """LoopNode.spin_until, but a recorder that fails mid-episode stops every wait: its
        bag is already marked incomplete, and further motions would record nothing."""

        def check() -> bool:
            r = self.recorder
            if self._open and r.state is RecorderState.ERROR and r.episode_id == self._open:
                raise RecorderError(f"recorder could not write {self._open}: {r.reason}")
            return done()

        super().spin_until(check, timeout_s, what)

    def set_stage(self, stage: Stage) -> None:
        """Publish a stage transition."""
        self.stage = stage
        self.pub_stage.publish(String(data=stage.value))


    def next_id(self) -> str:
        self._request += 1
        return f"{self.get_name()}-{self._request}"

    def move(self, kind: MotionKind, target: Pose, timings: Timings,
             **extra: Any) -> MotionStatus:
        """Ask the planner for a motion and wait for the outcome."""
        rid = self.next_id()
        publish_message(self.pub_motion, MotionRequest(rid, kind, target, **extra))
        self.spin_until(lambda: rid in self.motion and self.motion[rid].state
                        is not MotionState.ACCEPTED, 180.0, f"motion {rid}")
        status = self.motion[rid]
        timings.planning_s += status.planning_s
        if status.state is MotionState.FAILED:
            raise EpisodeFailedError(f"{kind.value} motion failed: {status.reason}")
        return status

    def wait_settled(self, after_ns: int) -> None:
        """Wait until the objects had time to come to rest after a reset."""
        truth = self.truth
        if truth is None:
            self.arm.paced_wait(lambda: self.arm.stamp_ns > after_ns, 60.0, "objects to settle")
        else:
            self.arm.paced_wait(lambda: truth.stamp_ns > after_ns, 60.0, "objects to settle")

    def call_reset(self, seed: int) -> dict[str, Any]:
        """Reset the sim to the scene of (seed, split); the scene JSON."""
        params = [Parameter(name="seed", value=ParameterValue(
                      type=ParameterType.PARAMETER_INTEGER, integer_value=seed)),
                  Parameter(name="split", value=ParameterValue(
                      type=ParameterType.PARAMETER_STRING, string_value=self.config.split.value))]
        result = self.call(self.set_params, SetParameters.Request(parameters=params))
        if not all(r.successful for r in result.results):
            raise ConfigError(f"sim refused seed/split: {[r.reason for r in result.results]}")
        response = self.call(self.reset, Trigger.Request())
        if not response.success:
            raise CraftError(f"sim reset failed: {response.message}")
        self.arm.resume()  # the objects settle (and a hand-off pause ends)
        scene: dict[str, Any] = json.loads(response.message)
        return scene

    # --- the episodes -------------------------------------------------------------------
    def run(self) -> None:
        """Collect every episode, then return (the process exits 0)."""
        cfg = self.config
        self.arm.wait_ready(60.0)
        self.set_stage(Stage.IDLE)
        done, recorded, k = set(cfg.done_seeds), 0, 0
        while recorded < cfg.episodes and k < (cfg.episodes + len(done)) * cfg.max_scenes_factor:
            if not self.context.ok():
                return
            seed = cfg.first_seed + k * cfg.seed_stride
            k += 1
            if seed not in done:
                recorded += int(self.run_scene(seed))
        self.arm.resume()
        self.get_logger().info(
            f"done: {self.counts['episodes']} episodes, {self.counts['succeeded']} succeeded, "
            f"{self.counts['discarded']} discarded, {self.counts['no_grasp']} without a grasp")

    def instruction_rng(self, seed: int) -> np.random.Generator:
        """The instruction's own stream: the same seed says the same words whatever planning
        drew before."""
        return np.random.default_rng([seed, self.config.split.stream, 11])

    def episode_id(self, seed: int, retry: int = 0) -> str:
        """Id (and bag name) of a retry at a scene, in this run's attempt at it."""
        return episode_id(self.config.episode_prefix, self.config.split, seed,
                          self.attempt_of(seed), retry)

    def attempt_of(self, seed: int) -> int:
        """This run's attempt at a seed: the first whose ids no existing bag has."""
        if seed not in self._attempts:
            cfg = self.config
            self._attempts[seed] = next_attempt(cfg.episode_prefix, cfg.split, seed,
                                                cfg.taken_ids)
        return self._attempts[seed]

    def run_scene(self, seed: int) -> bool:
        """One scene: plan, then up to 1 + max_retries tries; True once one is recorded."""
        if self.truth is None:
            return self.run_srp_scene(seed)
        cfg = self.config
        rng = np.random.default_rng([seed, cfg.split.stream, 7])
        for retry in range(cfg.max_retries + 1):
            scene = self.call_reset(seed)
            # The plan starts from the state the reset settled the world in (one physics step,
            # not whatever a topic held when read), so the same seed plans the same grasp
            # however loaded the machine is.
            settled = SettledState.from_dict(scene["settled"])
            self.wait_settled(int(scene["stamp_ns"]) + int(cfg.settle_s * 1e9))
            target = str(scene["target"])
            eid = self.episode_id(seed, retry)
            timings = Timings()
            t0 = time.perf_counter()
            try:
                # Held from here until the first motion starts: no idle frames, same timeline.
                self.arm.hand_off()
                plan = plan_grasp(self.cache.labels_of(target), target, settled.objects,
                                  planning_start(np.array(settled.arm)), rng,
                                  selection=cfg.grasp_selection)
            except GraspPlanningError as e:
                self.counts["no_grasp"] += 1
                self.get_logger().warning(f"seed {seed}: {e}; scene skipped")
                return False
            timings.planning_s += time.perf_counter() - t0
            instruction = instruction_for(target, self.instruction_rng(seed))
            summary = EpisodeSummary(eid, cfg.kind, seed, cfg.split, target, instruction,
                                     info={"approach": cfg.approach.value,
                                           "grasp_selection": cfg.grasp_selection.value,
                                           "grasp_label": plan.label_index,
                                           "attempt": self.attempt_of(seed),
                                           "retry": retry})
            if self.run_episode(summary, plan, timings):
                return True
        self.get_logger().warning(f"seed {seed}: gave up after {cfg.max_retries + 1} tries")
        return False

    def run_srp_scene(self, seed: int) -> bool:
        """An SRP-only episode from perception: detect, sample an approach pose, reach it.

        Only the target's name comes from the reset (an operator would say it); its position
        comes from the detector, the obstacles from depth.
        """
        cfg = self.config
        scene = self.call_reset(seed)
        settled = int(scene["stamp_ns"]) + int(cfg.settle_s * 1e9)
        target = str(scene["target"])
        summary = EpisodeSummary(self.episode_id(seed), cfg.kind, seed, cfg.split, target,
                                 instruction_for(target, self.instruction_rng(seed)),
                                 info={"approach": "sampled"})
        self.begin(summary)  # publishes the instruction the detector needs
        self.wait_settled(settled)
        timings = Timings()
        t0 = time.perf_counter()
        rid = self.next_id()
        publish_message(self.pub_approach, ApproachRequest(rid, settled, seed))
        self.spin_until(lambda: rid in self.approaches, 60.0, f"approach {rid}")
        result = self.approaches[rid]
        timings.planning_s += time.perf_counter() - t0
        if not result.ok or result.pose is None:
            self.counts["discarded"] += 1
            self.end(summary, None, None, discarded=result.reason)
            self.get_logger().warning(f"{summary.episode_id}: {result.reason}; discarded")
            return False
        pose = result.pose
        try:
            self.move(MotionKind.FREE, pose, timings, joint_goal=result.q)
        except EpisodeFailedError as e:
            self.counts["discarded"] += 1
            self.end(summary, None, None, discarded=str(e), planning_s=timings.planning_s)
            return False
        self.arm.resume()
        self.arm.wait_sim(0.1)
        pos_err, ang_err = self.reach_error(pose)
        success = (pos_err <= cfg.reach_tolerance_m
                   and ang_err <= math.radians(cfg.reach_tolerance_deg))
        timings.phases["approach"] = time.perf_counter() - t0
        self.counts["episodes"] += 1
        self.counts["succeeded"] += int(success)
        self.end(summary, success, None, reach_error_m=round(pos_err, 5),
                 reach_error_deg=round(math.degrees(ang_err), 3),
                 target_estimate=list(result.target), approach_distance=result.distance,
                 planning_s=round(timings.planning_s, 4),
                 wall_s={k: round(v, 3) for k, v in timings.phases.items()})
        self.get_logger().info(f"{summary.episode_id}: reached the approach pose within "
                               f"{pos_err * 100:.2f} cm / {math.degrees(ang_err):.2f} deg")
        return True

    def reach_error(self, goal: Pose) -> tuple[float, float]:
        """Position (m) and orientation (rad) error of the measured TCP from a goal."""
        if self.ee is None:
            return float("inf"), float("inf")
        d = goal.inverse() * self.ee
        pos = float(np.linalg.norm(d.position))
        ang = 2 * math.acos(min(1.0, abs(d.orientation[3])))
        return pos, ang

    def begin(self, summary: EpisodeSummary) -> None:
        """Announce the episode and wait until the recorder records it."""
        self.pub_instruction.publish(String(data=summary.instruction))
        self.set_stage(Stage.SRP)
        self.pub_episode.publish(json_string(begin_event(summary)))
        eid = summary.episode_id
        self.spin_until(lambda: self.recorder.episode_id == eid
                        and self.recorder.state is not RecorderState.IDLE,
                        self.config.recorder_timeout_s, f"the recorder to open {eid}")
        if self.recorder.state is RecorderState.ERROR:
            raise RecorderError(f"recorder refused {eid}: {self.recorder.reason}")
        self._open = eid

    def end(self, summary: EpisodeSummary, success: bool | None, score: float | None,
            **info: Any) -> None:
        """Close the episode and wait until the recorder has written it."""
        eid = summary.episode_id
        self._open = ""
        self.pub_episode.publish(json_string(end_event(eid, success, score, **info)))
        self.spin_until(lambda: self.recorder.episode_id == eid
                        and self.recorder.state is not RecorderState.RECORDING,
                        self.config.recorder_timeout_s, f"the recorder to close {eid}")
        self.set_stage(Stage.IDLE)
        if self.recorder.state is RecorderState.ERROR:
            raise RecorderError(f"recorder could not write {eid}: {self.recorder.reason}")

    def run_episode(self, summary: EpisodeSummary, plan: GraspPlan, timings: Timings) -> bool:
        """Record one attempt; False if it was discarded (a motion failed)."""
        self.begin(summary)
        t_start = time.perf_counter()
        assert self.truth is not None
        truth = self.truth
        z0 = truth.object_poses()[plan.target].position[2]
        try:
            self.approach(plan, timings)
            timings.phases["approach"] = time.perf_counter() - t_start
            t1 = time.perf_counter()
            self.set_stage(Stage.PIP)
            grasp = self.grasp(plan)
            lifted = truth.object_poses()[plan.target].position[2] - z0
            success = grasp.grasped and lifted >= LIFT_SUCCESS_M
            self.set_stage(Stage.SRP)
            timings.phases["grasp"] = time.perf_counter() - t1
            t2 = time.perf_counter()
            score = self.transfer(plan, timings) if success else 0.0
            timings.phases["transfer"] = time.perf_counter() - t2
        except EpisodeFailedError as e:
            self.counts["discarded"] += 1
            self.get_logger().warning(f"{summary.episode_id}: {e}; discarded")
            self.end(summary, None, None, discarded=str(e), planning_s=timings.planning_s)
            return False
        self.counts["episodes"] += 1
        self.counts["succeeded"] += int(success)
        self.end(summary, success, score, lifted_m=round(lifted, 4),
                 planning_s=round(timings.planning_s, 4),
                 wall_s={k: round(v, 3) for k, v in timings.phases.items()})
        self.get_logger().info(
            f"{summary.episode_id}: {plan.target} {'lifted' if success else 'not lifted'} "
            f"({lifted * 100:.1f} cm), score {score}")
        return True

    def approach(self, plan: GraspPlan, timings: Timings) -> None:
        """SRP: reach g_app the configured way."""
        a = self.config.approach
        if a is Approach.RELAXED_LINEAR:
            self.move(MotionKind.FREE, plan.standoff, timings, joint_goal=plan.q_standoff)
            self.move(MotionKind.LINEAR, plan.approach, timings)
        elif a is Approach.RANDOM_DIRECTION:
            self.move(MotionKind.FREE, plan.approach, timings, joint_goal=plan.q_approach)
        else:
            self.move(MotionKind.LINEAR, plan.approach, timings)

    def grasp(self, plan: GraspPlan) -> GraspStatus:
        """PIP: the grasp executor takes it from g_app."""
        rid = self.next_id()
        publish_message(self.pub_grasp, GraspRequest(rid, plan.grasp, plan.target))
        self.spin_until(lambda: rid in self.grasps, 180.0, f"grasp {rid}")
        status = self.grasps[rid]
        if status.state is MotionState.FAILED:
            raise EpisodeFailedError(f"grasp failed: {status.reason}")
        return status

    def transfer(self, plan: GraspPlan, timings: Timings) -> float:
        """SRP again: carry the target over the box, release; the paper's score."""
        held = dict(attached=plan.target, gripper_width=max(self.arm.width, 0.0))
        try:
            self.move(MotionKind.FREE, plan.above_tray, timings, **held)
            self.move(MotionKind.LINEAR, plan.release, timings, **held)
        except EpisodeFailedError as e:
            self.get_logger().warning(f"transfer: {e}")
            self.arm.resume()
        self.arm.gripper(GRIPPER_OPEN_WIDTH, 0.8)
        assert self.truth is not None
        x, y, z = self.truth.object_poses()[plan.target].position
        if TRAY.contains(x, y, z):
            return 1.0
        return 0.5  # lifted, then dropped outside the box


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(main_for(TaskManagerNode, "task_manager", args))


if __name__ == "__main__":
    main()
