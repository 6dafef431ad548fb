"""The SRP study's design, pure: which arms an experiment trains, the data each needs, and the
comparisons its results are read with.

An arm is one training mixture: N1 full-stage episodes per task of its full-stage tasks plus
N2 SRP-only episodes per task of its SRP tasks (PIP segments repeated floor(N2/N1) times by the
mixer). The study holds three groups:

- the N1 sweep: at every N1, w/o SRP (N2 = 0), w/ SRP (N2 = srp_ratio N1) and, if asked, the
  upper bound (upper_ratio N1 full-stage);
- the mixture curve: a fixed total T = N1 + N2 per task, p_srp = N2 / T from 0 towards 0.9;
- the novel target: an object with no full-stage data, trained beside the full-stage data of
  the tasks, without ("none") and with ("srp") its SRP-only episodes, evaluated on it alone.

Arms that are the same mixture (the mixture curve's p_srp = 0 is the upper bound at N1 =
mixture_total / upper_ratio, its p_srp = 0.67 the w/ SRP arm at N1 = mixture_total / 3) share
one training run, and one evaluation when they are evaluated on the same objects.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from craft_ros.errors import ConfigError


class ArmKind(StrEnum):
    """What an arm is in the study."""

    WO_SRP = "wo_srp"
    W_SRP = "w_srp"
    UPPER = "upper"
    MIXTURE = "mixture"
    NOVEL_NONE = "novel_none"
    NOVEL_SRP = "novel_srp"


SWEEP_KINDS = (ArmKind.WO_SRP, ArmKind.W_SRP, ArmKind.UPPER)
LABELS = {ArmKind.WO_SRP: "w/o SRP", ArmKind.W_SRP: "w/ SRP", ArmKind.UPPER: "upper bound",
          ArmKind.MIXTURE: "mixture", ArmKind.NOVEL_NONE: "novel: no data",
          ArmKind.NOVEL_SRP: "novel: SRP only"}


@dataclass(frozen=True)
class Arm:
    """One training mixture and what it is evaluated on."""

    key: str  # its directory under mix/, runs/ and eval/, e.g. "n1_05/w_srp"
    kind: ArmKind
    n1: int  # full-stage episodes per full-stage task
    n2: int  # SRP-only episodes per SRP task
    full_tasks: tuple[str, ...]
    srp_tasks: tuple[str, ...]
    eval_objects: tuple[str, ...]

    @property
    def p_srp(self) -> float:
        """SRP share of the episodes per task (of a task that has both kinds)."""
        return self.n2 / (self.n1 + self.n2)

    @property
    def label(self) -> str:
        """Human-readable name."""
        if self.kind is ArmKind.MIXTURE:
            return f"p_srp={self.p_srp:.2f}"
        return f"{LABELS[self.kind]} (N1={self.n1})"


@dataclass(frozen=True)
class StudyDesign:
    """The arms of a study, from its configuration."""

    tasks: tuple[str, ...]
    n1_sweep: tuple[int, ...]
    sweep_kinds: tuple[ArmKind, ...] = (ArmKind.WO_SRP, ArmKind.W_SRP, ArmKind.UPPER)
    srp_ratio: int = 2
    upper_ratio: int = 3
    mixture_total: int = 0  # 0: no mixture curve
    mixture_p: tuple[float, ...] = (0.0, 0.33, 0.5, 0.67, 0.8, 0.9)
    novel: str = ""  # "": no novel-target arm
    novel_n2: int = 0  # SRP episodes of the novel target; 0: srp_ratio * min(n1_sweep)
    upper_n1: tuple[int, ...] = ()  # sweep points with an upper-bound arm; (): every one

    def __post_init__(self) -> None:
        if not self.tasks:
            raise ConfigError("the study needs at least one task (target object)")
        if len(set(self.tasks)) != len(self.tasks):
            raise ConfigError(f"tasks repeat: {list(self.tasks)}")
        if not self.n1_sweep or min(self.n1_sweep) < 1:
            raise ConfigError(f"n1 must be one or more values >= 1, got {list(self.n1_sweep)}")
        if len(set(self.n1_sweep)) != len(self.n1_sweep):
            raise ConfigError(f"n1 values repeat: {list(self.n1_sweep)}")
        bad = [k for k in self.sweep_kinds if k not in SWEEP_KINDS]
        if bad or not self.sweep_kinds:
            raise ConfigError(f"arms must be among {', '.join(SWEEP_KINDS)}, got "
                              f"{[str(k) for k in self.sweep_kinds]}")
        if self.srp_ratio < 1 or self.upper_ratio < 1:
            raise ConfigError("need srp_ratio >= 1 and upper_ratio >= 1")
        if self.mixture_total < 0:
            raise ConfigError(f"mixture_total must be >= 0, got {self.mixture_total}")
        if self.mixture_total:
            if any(not 0.0 <= p < 1.0 for p in self.mixture_p) or len(self.mixture_p) < 2:
                raise ConfigError("mixture_p needs two or more values in [0, 1)")
            n1s = [self.mixture_total - round(p * self.mixture_total) for p in self.mixture_p]
            if min(n1s) < 1:
                raise ConfigError(f"mixture_total {self.mixture_total} leaves no full-stage "
                                  f"episode at p_srp={max(self.mixture_p)}")
            if len(set(n1s)) != len(n1s):
                raise ConfigError(f"mixture_total {self.mixture_total} is too small to tell "
                                  f"p_srp {list(self.mixture_p)} apart")
        if self.novel and self.novel in self.tasks:
            raise ConfigError(f"the novel target {self.novel} must not be a task")
        if self.novel_n2 < 0:
            raise ConfigError(f"novel_n2 must be >= 0, got {self.novel_n2}")
        stray = sorted(set(self.upper_n1) - set(self.n1_sweep))
        if stray:
            raise ConfigError(f"upper_n1 {stray} are not sweep points {list(self.n1_sweep)}")

    def arms(self) -> tuple[Arm, ...]:
        """Every arm, in the order they run: the sweep, the mixture curve, the novel target."""
        out: list[Arm] = []
        t = self.tasks
        for n1 in self.n1_sweep:
            for kind in self.sweep_kinds:
                key = f"n1_{n1:02d}/{kind.value}"
                if kind is ArmKind.WO_SRP:
                    out.append(Arm(key, kind, n1, 0, t, (), t))
                elif kind is ArmKind.W_SRP:
                    out.append(Arm(key, kind, n1, self.srp_ratio * n1, t, t, t))
                elif not self.upper_n1 or n1 in self.upper_n1:
                    out.append(Arm(key, kind, self.upper_ratio * n1, 0, t, (), t))
        if self.mixture_total:
            total = self.mixture_total
            for p in self.mixture_p:
                n2 = round(p * total)
                out.append(Arm(f"mixture/p_{round(100 * n2 / total):02d}", ArmKind.MIXTURE,
                               total - n2, n2, t, t if n2 else (), t))
        if self.novel:
            n1 = min(self.n1_sweep)
            n2 = self.novel_n2 or self.srp_ratio * n1
            v = (self.novel,)
            out.append(Arm("novel/none", ArmKind.NOVEL_NONE, n1, 0, t, (), v))
            out.append(Arm("novel/srp", ArmKind.NOVEL_SRP, n1, n2, t, v, v))
        return tuple(out)

    def data_needed(self) -> tuple[dict[str, int], dict[str, int]]:
        """Full-stage and SRP-only episodes to collect per object (the largest any arm uses;
        smaller arms draw from the same pools)."""
        full: dict[str, int] = {}
        srp: dict[str, int] = {}
        for arm in self.arms():
            for task in arm.full_tasks:
                full[task] = max(full.get(task, 0), arm.n1)
            for task in arm.srp_tasks:
                srp[task] = max(srp.get(task, 0), arm.n2)
        return full, srp

    def headline(self) -> tuple[Arm, ...]:
        """The arms of the smallest sweep point's w/o and w/ SRP comparison (the limited-PIP
        regime the paper's claim is about), which get the most evaluation trials."""
        n1 = min(self.n1_sweep)
        return tuple(a for a in self.arms() if a.key in (f"n1_{n1:02d}/wo_srp",
                                                        f"n1_{n1:02d}/w_srp"))

    def sweep_pairs(self) -> tuple[tuple[int, Arm, Arm], ...]:
        """(N1, w/o SRP, w/ SRP) at every sweep point that has both."""
        by_key = {a.key: a for a in self.arms()}
        pairs = []
        for n1 in self.n1_sweep:
            wo, w = by_key.get(f"n1_{n1:02d}/wo_srp"), by_key.get(f"n1_{n1:02d}/w_srp")
            if wo is not None and w is not None:
                pairs.append((n1, wo, w))
        return tuple(pairs)


def training_source(arm: Arm, arms: tuple[Arm, ...]) -> Arm:
    """The first arm of `arms` with the same mixture as `arm` (itself if none comes earlier):
    the one whose training run it uses."""
    same = (arm.n1, arm.n2, arm.full_tasks, arm.srp_tasks)
    return next(a for a in arms if (a.n1, a.n2, a.full_tasks, a.srp_tasks) == same)


def evaluation_source(arm: Arm, arms: tuple[Arm, ...]) -> Arm:
    """The first arm with the same mixture evaluated on the same objects: the one whose
    evaluation it reports."""
    same = (arm.n1, arm.n2, arm.full_tasks, arm.srp_tasks, arm.eval_objects)
    return next(a for a in arms
                if (a.n1, a.n2, a.full_tasks, a.srp_tasks, a.eval_objects) == same)
