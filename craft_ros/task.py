"""The task side's decisions, without ROS: which seeds a worker runs, each episode kind's random
streams and announcement, the moves of each stage, and how an episode is judged.

The nodes (nodes/task_manager_node.py, nodes/evaluator_node.py) only carry these over the
graph: their flows (nodes/full_flow.py, nodes/srp_flow.py, nodes/eval_flow.py) call them.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from craft_ros.episode import EpisodeSummary, episode_id, next_attempt
from craft_ros.errors import ConfigError, CraftError
from craft_ros.evaluation import LIFT_M
from craft_ros.geometry import Pose
from craft_ros.grasp_planning import STANDOFF_M, Approach, GraspPlan, GraspSelection
from craft_ros.motion import MotionKind, MotionRequest
from craft_ros.scene import SettledState
from craft_ros.types import EpisodeKind, Split

# Each draw has its own stream of (seed, split), so one never shifts another.
PLAN_STREAM = 7  # full-stage grasp planning
INSTRUCTION_STREAM = 11  # the words of a collected episode's instruction
EVAL_STREAM = 13  # an evaluation trial: near init, then its instruction


@dataclass(frozen=True)
class TaskManagerConfig:
    """Parameters of the task manager node (one collection worker)."""

    episodes: int = 1
    first_seed: int = 0
    seed_stride: int = 1  # parallel workers interleave seeds
    split: Split = Split.TRAIN
    kind: EpisodeKind = EpisodeKind.FULL  # full or srp (evaluation trials: the evaluator)
    approach: Approach = Approach.RELAXED_LINEAR
    grasp_selection: GraspSelection = GraspSelection.ANY
    episode_prefix: str = "ep"
    grasp_cache: str = "bags/grasp_cache"
    max_retries: int = 2  # new grasps for an episode whose motion failed after BEGIN
    settle_s: float = 0.3  # sim time for objects to come to rest after a reset
    # SRP-only: sim time past settling before the sim holds for detection and sampling (at
    # least one table camera period, so the detector has a frame of the settled scene)
    detection_wait_s: float = 0.05
    recorder_timeout_s: float = 30.0
    max_scenes_factor: int = 4  # give up after episodes * this many scenes
    done_seeds: tuple[int, ...] = ()  # seeds with a complete bag already (resume): skipped
    taken_ids: tuple[str, ...] = ()  # names of every bag in the output directory
    reach_tolerance_m: float = 0.01  # SRP success: TCP within this of the sampled pose
    reach_tolerance_deg: float = 5.0
    seed_queue: bool = False  # seeds from /craft/seed_queue (a Ray worker) instead of the above
    skip_dir: str = ""  # each scene skipped, and why, as a line in a file of this directory

    def __post_init__(self) -> None:
        if self.episodes < 0 or self.first_seed < 0 or self.seed_stride < 1:
            raise ConfigError("need episodes >= 0, first_seed >= 0 and seed_stride >= 1")
        if self.max_retries < 0:
            raise ConfigError(f"max_retries must be >= 0, got {self.max_retries}")
        if not 0 < self.detection_wait_s <= 1.0:
            raise ConfigError(f"detection_wait_s must be in (0, 1] s, got "
                              f"{self.detection_wait_s}")
        if not 0 < self.reach_tolerance_m < 0.1 or not 0 < self.reach_tolerance_deg < 45:
            raise ConfigError("reach tolerances must be in (0, 0.1) m and (0, 45) deg")
        if self.kind is EpisodeKind.EVAL:
            raise ConfigError("kind must be full or srp (evaluation trials run in the "
                              "evaluator node)")


class Init(StrEnum):
    """Where the arm starts an evaluation trial."""

    RANDOM = "random"  # the scene's random arm pose
    NEAR = "near"  # end effector within 0.15 m of the target


@dataclass(frozen=True)
class EvaluatorConfig:
    """Parameters of the evaluator node."""

    trials: int = 1
    first_seed: int = 0
    seed_stride: int = 1
    split: Split = Split.TEST
    init: Init = Init.RANDOM
    episode_prefix: str = "eval"
    max_trial_s: float = 20.0  # sim seconds
    policy: str = ""  # recorded in each summary
    settle_s: float = 0.3
    recorder_timeout_s: float = 30.0
    record: bool = True  # False: no recorder in the graph, nothing waits for one
    # Subscribers (policy, detector, recorder) that must have matched before the first trial,
    # so that no trial starts before the graph can hear it.
    episode_subscribers: int = 1
    instruction_subscribers: int = 1
    results: str = ""  # JSON-lines file: one line per trial, appended and fsynced
    seed_queue: bool = False  # trial seeds from /craft/seed_queue (a Ray worker) instead
    done_seeds: tuple[int, ...] = ()  # seeds of the stream with a result already (resume)
    # names of every bag in the output directory: a trial run again after its graph died
    # gets the next attempt's name (eval_test_100007.a1), never the interrupted bag's
    taken_ids: tuple[str, ...] = ()

    def seeds(self) -> list[int]:
        """This evaluator's trial seeds: its stream, less those done already."""
        done = set(self.done_seeds)
        stream = (self.first_seed + i * self.seed_stride for i in range(self.trials))
        return [s for s in stream if s not in done]

    def __post_init__(self) -> None:
        if self.trials < 0 or self.first_seed < 0 or self.seed_stride < 1:
            raise ConfigError("need trials >= 0, first_seed >= 0, seed_stride >= 1")
        if self.max_trial_s <= 0:
            raise ConfigError(f"max_trial_s must be > 0, got {self.max_trial_s}")


class EpisodeFailedError(CraftError):
    """A motion of the episode failed; the episode is discarded."""


def stream_rng(seed: int, split: Split, stream: int) -> np.random.Generator:
    """The generator of one draw of a scene: the same seed draws the same numbers whatever
    another draw took."""
    return np.random.default_rng([seed, split.stream, stream])


def scene_budget(episodes: int, n_done: int, max_scenes_factor: int) -> int:
    """How many scene indices a collection of `episodes` (n_done of them complete already)
    may try before it gives up; the done ones are among them and skipped. A resume retries
    scenes discarded before, so the budget grows with what is done, not with what is left."""
    return (episodes + n_done) * max_scenes_factor


def scene_seeds(first_seed: int, stride: int, episodes: int, done: frozenset[int],
                max_scenes_factor: int) -> Iterator[int]:
    """The seeds a worker tries, in order: first_seed, first_seed + stride, ..., skipping
    those with a complete bag (done), within scene_budget. The caller stops once it has
    recorded its episodes."""
    for k in range(scene_budget(episodes, len(done), max_scenes_factor)):
        seed = first_seed + k * stride
        if seed not in done:
            yield seed


class EpisodeIds:
    """Ids (and bag names) of a worker's episodes: a seed's attempt in this run is the first
    whose ids no existing bag has (resume), and retries count within it."""

    def __init__(self, prefix: str, split: Split, taken: tuple[str, ...] = ()) -> None:
        self.prefix = prefix
        self.split = split
        self.taken = taken
        self._attempts: dict[int, int] = {}

    def lease(self, seed: int, attempt: int) -> None:
        """The attempt at a seed, as the cluster's queue numbered it (--ray)."""
        self._attempts[seed] = attempt

    def attempt_of(self, seed: int) -> int:
        """This run's attempt at a seed."""
        if seed not in self._attempts:
            self._attempts[seed] = next_attempt(self.prefix, self.split, seed, self.taken)
        return self._attempts[seed]

    def __call__(self, seed: int, retry: int = 0) -> str:
        """Id of a retry at a scene, in this run's attempt at it."""
        return episode_id(self.prefix, self.split, seed, self.attempt_of(seed), retry)


@dataclass(frozen=True)
class SceneReset:
    """What the sim's reset answered: the target's name, when, and the settled world."""

    target: str
    stamp_ns: int
    settled: SettledState

    @staticmethod
    def from_dict(d: dict[str, Any]) -> SceneReset:
        """Parse the reset's scene JSON (SceneError if the settled state is malformed)."""
        return SceneReset(str(d["target"]), int(d["stamp_ns"]),
                          SettledState.from_dict(d["settled"]))

    def settled_ns(self, settle_s: float) -> int:
        """Sim time by which the objects have had settle_s to come to rest."""
        return self.stamp_ns + int(settle_s * 1e9)


@dataclass
class Timings:
    """Wall-clock split of an episode."""

    planning_s: float = 0.0
    phases: dict[str, float] = field(default_factory=dict)

    def info(self) -> dict[str, Any]:
        """The END event's planning_s and wall_s."""
        return {"planning_s": round(self.planning_s, 4),
                "wall_s": {k: round(v, 3) for k, v in self.phases.items()}}


@dataclass
class Counts:
    """What a collection worker has done so far."""

    episodes: int = 0
    succeeded: int = 0
    discarded: int = 0
    no_grasp: int = 0
    holed: int = 0  # recorded with data missing (kept as incomplete, collected again)

    def recorded(self, success: bool) -> None:
        """One episode recorded with an outcome."""
        self.episodes += 1
        self.succeeded += int(success)

    def __str__(self) -> str:
        return (f"{self.episodes} episodes, {self.succeeded} succeeded, "
                f"{self.discarded} discarded, {self.no_grasp} without a grasp, "
                f"{self.holed} with data missing")


@dataclass(frozen=True)
class Move:
    """One request to the planner, short of its id."""

    kind: MotionKind
    target: Pose
    joint_goal: tuple[float, ...] = ()
    attached: str = ""
    gripper_width: float | None = None  # None: the request's default

    def request(self, request_id: str) -> MotionRequest:
        """The MotionRequest carrying this move."""
        extra: dict[str, Any] = {}
        if self.joint_goal:
            extra["joint_goal"] = self.joint_goal
        if self.attached:
            extra["attached"] = self.attached
        if self.gripper_width is not None:
            extra["gripper_width"] = self.gripper_width
        return MotionRequest(request_id, self.kind, self.target, **extra)


def approach_moves(approach: Approach, plan: GraspPlan) -> tuple[Move, ...]:
    """SRP: the moves that reach g_app the configured way."""
    if approach is Approach.RELAXED_LINEAR:
        return (Move(MotionKind.FREE, plan.standoff, plan.q_standoff),
                Move(MotionKind.LINEAR, plan.approach))
    if approach is Approach.RANDOM_DIRECTION:
        return (Move(MotionKind.FREE, plan.approach, plan.q_approach),)
    return (Move(MotionKind.LINEAR, plan.approach),)


def srp_approach_moves(approach: Approach, pose: Pose, q: tuple[float, ...],
                       q_standoff: tuple[float, ...] = ()) -> tuple[Move, ...]:
    """SRP-only: the moves to a sampled g_app (IK solution q; q_standoff at the relaxed
    stand-off, if the sampler solved it), the path shaped as the full-stage approach_moves
    shape it, so the last centimetres before g_app agree."""
    if approach is Approach.RELAXED_LINEAR:
        return (Move(MotionKind.FREE, pose * Pose((0.0, 0.0, -STANDOFF_M)), q_standoff),
                Move(MotionKind.LINEAR, pose))
    return (Move(MotionKind.FREE, pose, q),)


def transfer_moves(plan: GraspPlan, held_width: float) -> tuple[Move, ...]:
    """SRP again: carry the target (held at held_width) over the box, down to the release."""
    width = max(held_width, 0.0)
    return (Move(MotionKind.FREE, plan.above_tray, attached=plan.target, gripper_width=width),
            Move(MotionKind.LINEAR, plan.release, attached=plan.target, gripper_width=width))


def lift_success(grasped: bool, lifted_m: float) -> bool:
    """A full-stage episode succeeds when the executor holds the target and it rose 5 cm."""
    return grasped and lifted_m >= LIFT_M


def full_summary(episode_id: str, seed: int, split: Split, target: str, instruction: str,
                 approach: Approach, selection: GraspSelection, plan: GraspPlan,
                 attempt: int, retry: int) -> EpisodeSummary:
    """What a full-stage episode announces."""
    return EpisodeSummary(episode_id, EpisodeKind.FULL, seed, split, target, instruction,
                          info={"approach": approach.value, "grasp_selection": selection.value,
                                "grasp_label": plan.label_index, "attempt": attempt,
                                "retry": retry})


def reach_error(goal: Pose, measured: Pose | None) -> tuple[float, float]:
    """Position (m) and orientation (rad) error of a measured TCP from a goal (inf, inf
    without a measurement)."""
    if measured is None:
        return float("inf"), float("inf")
    d = goal.inverse() * measured
    pos = float(np.linalg.norm(d.position))
    ang = 2 * math.acos(min(1.0, abs(d.orientation[3])))
    return pos, ang


def reached(pos_err: float, ang_err: float, tolerance_m: float, tolerance_deg: float) -> bool:
    """SRP success: the TCP within both tolerances of the sampled approach pose."""
    return pos_err <= tolerance_m and ang_err <= math.radians(tolerance_deg)

