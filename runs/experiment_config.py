"""An SRP study's configuration (YAML): its arms, data, training and evaluation, validated."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import yaml

from craft_ros.catalog import CATALOG, resolve_objects
from craft_ros.errors import ConfigError
from craft_ros.experiment import Arm, ArmKind, StudyDesign
from craft_ros.grasp_planning import GraspSelection
from craft_ros.task import Init
from craft_ros.types import EpisodeKind, PolicyKind, Split

SRP_SEED_BASE = 500_000  # SRP-only scenes: far from full-stage (0..) and evaluation (100_000..)
OBJECT_SEED_STRIDE = 10_000  # each object's scenes from its own seed range


def read_mapping(path: Path, known: set[str]) -> dict[str, Any]:
    """A YAML config file's top-level mapping; ConfigError naming the file and the problem
    (unreadable, not YAML, not a mapping, keys outside known)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as e:
        raise ConfigError(f"cannot read {path}: {e.strerror}") from None
    except yaml.YAMLError:
        raise ConfigError(f"{path}: invalid YAML") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"{path}: unknown keys {unknown}")
    return data


@dataclass(frozen=True)
class ExperimentConfig:
    """An experiment; loaded from YAML (every field optional but tasks and n1)."""

    tasks: tuple[str, ...]
    n1: tuple[int, ...]  # the N1 sweep (full-stage episodes per task); one value is fine
    name: str = "experiment"
    arms: tuple[str, ...] = ("wo_srp", "w_srp", "upper")  # at every N1
    srp_ratio: int = 2  # N2 = srp_ratio * N1 (the paper's best: 2, p_srp = 66%)
    upper_ratio: int = 3
    mixture_total: int = 0  # N1 + N2 per task of the mixture curve; 0: no curve
    mixture_p: tuple[float, ...] = (0.0, 0.33, 0.5, 0.67, 0.8, 0.9)
    novel: str = ""  # an object with SRP-only data; "": no novel-target arms
    novel_n2: int = 0  # its SRP episodes; 0: srp_ratio * min(n1)
    upper_n1: tuple[int, ...] = ()  # sweep points with the upper bound (if in arms); (): all
    train_seeds: tuple[int, ...] = (0,)
    policy: PolicyKind = PolicyKind.STATE
    train_steps: int = 6000  # state policy: optimiser steps, the same for every arm
    srp_tail_min: int = 0  # state policy: StepConfig.srp_tail_min, the same for every arm
    shift_m: float = 0.12  # state policy: StateTrainConfig.shift_m (0: no translation aug.)
    yaw_deg: float = 180.0  # state policy: StateTrainConfig.yaw_deg (rotation about the target)
    # State policy: episodes held out for a validation loss. 0 by default: the checkpoint is
    # the final step's, so validation decides nothing, and holding out would take different
    # full-stage demonstrations from different arms (a fifth of a task's PIP data at N1 = 5).
    val_fraction: float = 0.0
    epochs: int = 10  # vision policy
    batch_size: int = 64  # vision policy (the state policy uses its own default, 256)
    lr: float = 1e-3
    grasps: GraspSelection = GraspSelection.TOP_DOWN  # full-stage demos: one grasp per object
    srp_split: Split = Split.ZEROSHOT  # where the SRP-only scenes come from
    bags: bool = False  # one bag per evaluation trial
    eval_split: Split = Split.ZEROSHOT
    eval_init: Init = Init.RANDOM
    eval_trials: int = 200  # per training seed, for the headline pair (smallest N1)
    point_trials: int = 0  # per training seed, for every other arm; 0: eval_trials
    reference_split: Split | None = None  # also evaluated on this split (e.g. test)
    reference_trials: int = 0
    max_trial_s: float = 20.0
    workers: int = 2
    seed: int = 0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        resolve_objects(self.tasks)
        if self.novel:
            resolve_objects((self.novel,))
        self.design()  # validates the arms
        if self.epochs < 1 or self.eval_trials < 1 or self.workers < 1 or self.train_steps < 1:
            raise ConfigError("need epochs, train_steps, eval_trials and workers >= 1")
        if self.point_trials < 0:
            raise ConfigError(f"point_trials must be >= 0, got {self.point_trials}")
        if not 0.0 <= self.val_fraction < 0.5:
            raise ConfigError(f"val_fraction must be in [0, 0.5), got {self.val_fraction}")
        if self.srp_tail_min < 0:
            raise ConfigError(f"srp_tail_min must be >= 0, got {self.srp_tail_min}")
        if self.shift_m < 0:
            raise ConfigError(f"shift_m must be >= 0, got {self.shift_m}")
        if not 0.0 <= self.yaw_deg <= 180.0:
            raise ConfigError(f"yaw_deg must be in [0, 180], got {self.yaw_deg}")
        if not self.train_seeds or len(set(self.train_seeds)) != len(self.train_seeds):
            raise ConfigError(f"train_seeds must be distinct, got {list(self.train_seeds)}")
        if (self.reference_split is None) != (self.reference_trials == 0):
            raise ConfigError("reference_split and reference_trials > 0 go together")

    def design(self) -> StudyDesign:
        """The study's arms."""
        try:
            kinds = tuple(ArmKind(a) for a in self.arms)
        except ValueError:
            raise ConfigError(f"arms must be among wo_srp, w_srp, upper, got "
                              f"{list(self.arms)}") from None
        return StudyDesign(self.tasks, self.n1, kinds, self.srp_ratio, self.upper_ratio,
                           self.mixture_total, self.mixture_p, self.novel, self.novel_n2,
                           self.upper_n1)

    @staticmethod
    def load(path: Path) -> ExperimentConfig:
        """Read a YAML config; ConfigError naming the problem."""
        data = read_mapping(path, {f for f in ExperimentConfig.__dataclass_fields__
                                   if f != "extra"})
        try:
            for key in ("tasks", "arms", "mixture_p", "train_seeds", "n1", "upper_n1"):
                if key in data:
                    v = data[key]
                    data[key] = tuple(v) if isinstance(v, list) else (v,)
            for key, enum in ENUM_KEYS.items():
                if data.get(key) is not None:
                    data[key] = enum_member(enum, key, data[key])
            return ExperimentConfig(**data)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{path}: {e}") from None


ENUM_KEYS: dict[str, type[StrEnum]] = {
    "eval_split": Split, "srp_split": Split, "reference_split": Split,
    "policy": PolicyKind, "grasps": GraspSelection, "eval_init": Init}


def enum_member(enum: type[StrEnum], key: str, value: object) -> StrEnum:
    """A config value as a member of enum; ConfigError naming the key and the choices."""
    try:
        return enum(str(value))
    except ValueError:
        raise ConfigError(f"{key} must be one of {', '.join(m.value for m in enum)}, "
                          f"got {value!r}") from None


def object_seed(config: ExperimentConfig, name: str, kind: EpisodeKind) -> int:
    """First scene seed of an object's collection: a range per object (its catalog position)
    and per kind, so adding a task or a sweep point never changes another's scenes."""
    index = [o.name for o in CATALOG].index(name)
    return (config.seed + (SRP_SEED_BASE if kind is EpisodeKind.SRP else 0)
            + OBJECT_SEED_STRIDE * index)


def eval_splits(config: ExperimentConfig, design: StudyDesign | None = None,
            arm: Arm | None = None) -> list[tuple[Split, int]]:
    """(split, trials per training seed) an arm is evaluated on: the headline pair gets
    eval_trials, every other arm point_trials (if set)."""
    trials = config.eval_trials
    if arm is not None and design is not None and config.point_trials \
            and arm not in design.headline():
        trials = config.point_trials
    out = [(config.eval_split, trials)]
    if config.reference_split is not None and config.reference_split != config.eval_split:
        out.append((config.reference_split, config.reference_trials))
    return out


