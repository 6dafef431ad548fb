"""`craft demo`'s configuration (configs/demo.yaml): the sizes of every step, validated, and
what they cost on 2 cores."""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import StrEnum
from pathlib import Path

from craft_ros.catalog import resolve_objects
from craft_ros.errors import ConfigError
from craft_ros.grasp_planning import GraspSelection
from craft_ros.task import Init
from craft_ros.types import Split
from runs.experiment_config import ExperimentConfig, enum_member, read_mapping

MIN_SEEN_TRIALS = 30  # the seen-object policy's interval must say something
BUDGET_MIN = 18.0  # the estimate of a fresh demo on 2 cores must stay below this

# Measured by the demo of 2026-12-21 on 2 cores (15.9 min; bags/results/demo/report.md): wall
# seconds per episode and per trial with 2 worker graphs, optimiser steps per second with one
# thread, everything else (inspect, mix, replay, export, the detector's pass over the bags).
FULL_EPISODE_WALL_S = 16.0
SRP_EPISODE_WALL_S = 8.0
TRAIN_STEPS_PER_S = 35.0
TRIAL_WALL_S = 2.7
FIXED_WALL_S = 90.0


@dataclass(frozen=True)
class DemoConfig:
    """The demo: one full-stage and one SRP-only collection per task, shared by the seen-object
    policy and the SRP comparison (the small version of configs/experiment.yaml)."""

    tasks: tuple[str, ...] = ("yellow_can", "green_cylinder")
    full_episodes: int = 10  # full-stage demos per task: the seen-object policy trains on all
    train_steps: int = 3000  # optimiser steps of every policy the demo trains
    # torch threads while training: on 2 cores two threads spin against any other process
    # (measured beside a test run: 0.8 optimiser steps/s with 2 threads, 37 with 1)
    train_threads: int = 1
    seen_split: Split = Split.TEST
    seen_trials: int = 40  # the seen-object policy's closed-loop trials
    srp_n1: int = 3  # SRP comparison: full-stage episodes per task (drawn from the above)
    srp_ratio: int = 2  # SRP-only episodes per task: srp_ratio * srp_n1
    srp_trials: int = 20  # per arm of the comparison, paired scenes
    srp_split: Split = Split.ZEROSHOT  # the comparison's scenes and its SRP-only data's
    eval_init: Init = Init.RANDOM
    max_trial_s: float = 20.0
    export_fps: int = 10  # the LeRobot export's frame rate
    workers: int = 2
    seed: int = 0
    grasps: GraspSelection = GraspSelection.TOP_DOWN
    study: Path = Path("bags/results/srp_study")  # the shipped study shown beside the comparison

    def __post_init__(self) -> None:
        if not self.tasks:
            raise ConfigError("tasks must name at least one seen object")
        resolve_objects(self.tasks)
        for name in ("full_episodes", "train_steps", "train_threads", "srp_n1", "srp_ratio",
                     "srp_trials"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.seen_trials < MIN_SEEN_TRIALS:
            raise ConfigError(f"seen_trials must be >= {MIN_SEEN_TRIALS} (an informative "
                              f"interval), got {self.seen_trials}")
        if self.srp_n1 > self.full_episodes:
            raise ConfigError(f"srp_n1 ({self.srp_n1}) cannot exceed full_episodes "
                              f"({self.full_episodes}): the comparison draws from them")
        if not 1 <= self.workers <= 16:
            raise ConfigError(f"workers must be in 1..16, got {self.workers}")
        if not 1 <= self.export_fps <= 240:
            raise ConfigError(f"export_fps must be in 1..240, got {self.export_fps}")
        if self.max_trial_s <= 0:
            raise ConfigError(f"max_trial_s must be > 0, got {self.max_trial_s}")

    @property
    def srp_episodes(self) -> int:
        """SRP-only episodes per task."""
        return self.srp_ratio * self.srp_n1

    def experiment(self) -> ExperimentConfig:
        """The SRP comparison as `craft experiment` runs it (its seeds are the demo's)."""
        return ExperimentConfig(
            tasks=self.tasks, n1=(self.srp_n1,), name="demo_srp", arms=("wo_srp", "w_srp"),
            srp_ratio=self.srp_ratio, train_steps=self.train_steps, grasps=self.grasps,
            srp_split=self.srp_split, eval_split=self.srp_split, eval_init=self.eval_init,
            eval_trials=self.srp_trials, max_trial_s=self.max_trial_s, workers=self.workers,
            seed=self.seed)

    def estimate_minutes(self) -> float:
        """Wall minutes of a fresh demo on 2 cores (the measured rates above)."""
        n = len(self.tasks)
        scale = 2 / min(self.workers, 2)
        seconds = (n * self.full_episodes * FULL_EPISODE_WALL_S * scale
                   + n * self.srp_episodes * SRP_EPISODE_WALL_S * scale
                   + 3 * self.train_steps / TRAIN_STEPS_PER_S
                   + (self.seen_trials + 2 * self.srp_trials) * TRIAL_WALL_S * scale
                   + FIXED_WALL_S)
        return seconds / 60

    @staticmethod
    def load(path: Path) -> DemoConfig:
        """Read a YAML config; ConfigError naming the file and the problem."""
        data = read_mapping(path, {f.name for f in fields(DemoConfig)})
        try:
            if "tasks" in data:
                v = data["tasks"]
                data["tasks"] = tuple(v) if isinstance(v, list) else (v,)
            for key, enum in ENUM_KEYS.items():
                if key in data:
                    data[key] = enum_member(enum, key, data[key])
            if "study" in data:
                data["study"] = Path(str(data["study"]))
            return DemoConfig(**data)
        except ConfigError as e:
            raise ConfigError(f"{path}: {e}") from None
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{path}: {e}") from None


ENUM_KEYS: dict[str, type[StrEnum]] = {
    "seen_split": Split, "srp_split": Split, "eval_init": Init, "grasps": GraspSelection}
