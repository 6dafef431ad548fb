"""The demo's figures (matplotlib, written atomically): cost, mixtures, the seen-object policy,
replay, the SRP comparison beside the shipped study, and the summary of the three."""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from craft_ros.atomic import write_bytes_atomic

GREY, GREEN, BLUE, ORANGE = "#888", "#2a7", "#27a", "#e8731a"


@dataclass(frozen=True)
class Rate:
    """k of n trials placed (score 1), with the 95% Wilson interval."""

    label: str
    placed: int
    trials: int
    lo: float
    hi: float

    @property
    def rate(self) -> float:
        return self.placed / self.trials if self.trials else 0.0

    def text(self) -> str:
        """`33/40 = 0.82 [0.68, 0.91]`."""
        return f"{self.placed}/{self.trials} = {self.rate:.2f} [{self.lo:.2f}, {self.hi:.2f}]"

    @staticmethod
    def of(label: str, block: dict[str, Any]) -> Rate:
        """From a summarize_trials block."""
        lo, hi = block["placed_ci95"]
        return Rate(label, int(block["placed"]), int(block["trials"]), float(lo), float(hi))


@dataclass(frozen=True)
class KindCost:
    """What one kind of episode cost to collect."""

    label: str
    episodes: int
    episode_wall_s: float  # mean wall seconds inside an episode (from its bag)
    sim_s: float  # mean sim seconds of an episode
    worker_s: float  # worker-seconds per complete episode, everything included


@dataclass(frozen=True)
class MixBar:
    """A mixture: full-stage and SRP-only episodes in it."""

    label: str
    full: int
    srp: int
    p_srp: float


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, path: Path) -> Path:
    """Write the figure as PNG (atomically) and close it."""
    plt = _pyplot()
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_bytes_atomic(path, buf.getvalue())


def _bars(ax: Any, rates: Sequence[Rate], colours: Sequence[str], x: Sequence[float] | None = None,
          width: float = 0.6, label: str | None = None) -> None:
    xs = list(range(len(rates))) if x is None else list(x)
    ys = [r.rate for r in rates]
    err = [[r.rate - r.lo for r in rates], [r.hi - r.rate for r in rates]]
    ax.bar(xs, ys, width, yerr=err, capsize=5, color=list(colours), label=label)
    for xi, r in zip(xs, rates, strict=True):
        ax.text(xi, r.hi + 0.02, f"{r.placed}/{r.trials}", ha="center", fontsize=8)


def _cost_axes(ax: Any, costs: Sequence[KindCost]) -> None:
    xs = range(len(costs))
    ax.bar([x - 0.2 for x in xs], [c.worker_s for c in costs], 0.4, color=BLUE,
           label="wall s / episode (worker, all included)")
    ax.bar([x + 0.2 for x in xs], [c.sim_s for c in costs], 0.4, color=ORANGE,
           label="sim s / episode")
    for x, c in zip(xs, costs, strict=True):
        ax.text(x - 0.2, c.worker_s, f"{c.worker_s:.1f}", ha="center", va="bottom", fontsize=8)
        ax.text(x + 0.2, c.sim_s, f"{c.sim_s:.1f}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(list(xs), [c.label for c in costs])
    ax.set_ylabel("seconds per episode")
    ax.legend(fontsize=8)


def cost_plot(path: Path, costs: Sequence[KindCost]) -> Path:
    """Wall and sim seconds per episode of each kind, side by side."""
    fig, ax = _pyplot().subplots(figsize=(5.5, 3.8))
    _cost_axes(ax, costs)
    if len(costs) == 2 and costs[1].worker_s > 0:
        ax.set_title(f"collection cost: {costs[1].label} is "
                     f"{costs[0].worker_s / costs[1].worker_s:.1f}x cheaper")
    return save(fig, path)


def mix_plot(path: Path, mixes: Sequence[MixBar]) -> Path:
    """Full-stage and SRP-only episodes per mixture, stacked, with p_srp."""
    fig, ax = _pyplot().subplots(figsize=(5.5, 3.8))
    xs = list(range(len(mixes)))
    ax.bar(xs, [m.full for m in mixes], 0.6, color=BLUE, label="full-stage")
    ax.bar(xs, [m.srp for m in mixes], 0.6, bottom=[m.full for m in mixes], color=GREEN,
           label="SRP-only")
    for x, m in zip(xs, mixes, strict=True):
        ax.text(x, m.full + m.srp, f"p_srp {m.p_srp:.2f}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(xs, [m.label for m in mixes], fontsize=8)
    ax.set_ylabel("episodes")
    ax.set_ylim(0, max(m.full + m.srp for m in mixes) * 1.2)
    ax.legend(fontsize=8)
    ax.set_title("the mixtures trained on")
    return save(fig, path)


def _eval_axes(ax: Any, rates: Sequence[Rate], title: str, goal: float | None) -> None:
    _bars(ax, rates, [BLUE] * (len(rates) - 1) + [GREEN])
    ax.set_xticks(range(len(rates)), [r.label for r in rates], fontsize=8)
    if goal is not None:
        ax.axhline(goal, ls="--", color="#555", lw=1)
        ax.text(len(rates) - 0.5, goal + 0.01, f"goal {goal:.1f}", ha="right", fontsize=8)
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("placed (score 1), 95% Wilson")
    ax.set_title(title, fontsize=10)


def eval_plot(path: Path, rates: Sequence[Rate], title: str, goal: float | None) -> Path:
    """Placed per object and overall (the last), with intervals."""
    fig, ax = _pyplot().subplots(figsize=(5.5, 3.8))
    _eval_axes(ax, rates, title, goal)
    return save(fig, path)


def replay_plot(path: Path, topics: Sequence[str], original: Sequence[int],
                again: Sequence[int]) -> Path:
    """Messages per topic in the bag and in its re-recording."""
    fig, ax = _pyplot().subplots(figsize=(6.5, 0.2 * len(topics) + 1.2))
    ys = list(range(len(topics)))
    ax.barh([y - 0.2 for y in ys], original, 0.4, color=BLUE, label="recorded")
    ax.barh([y + 0.2 for y in ys], again, 0.4, color=GREEN, label="replayed and re-recorded")
    ax.set_yticks(ys, topics, fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("messages (log scale)")
    ax.set_title("replay at full speed into a recorder: messages per topic", fontsize=10)
    ax.invert_yaxis()
    ax.legend(fontsize=8)
    return save(fig, path)


def _srp_axes(ax: Any, groups: Sequence[tuple[str, Rate, Rate]]) -> None:
    xs = list(range(len(groups)))
    _bars(ax, [g[1] for g in groups], [GREY] * len(groups), [x - 0.2 for x in xs], 0.4,
          "w/o SRP")
    _bars(ax, [g[2] for g in groups], [GREEN] * len(groups), [x + 0.2 for x in xs], 0.4,
          "w/ SRP")
    ax.set_xticks(xs, [g[0] for g in groups], fontsize=8)
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("zero-shot placed (score 1), 95% Wilson")
    ax.legend(fontsize=8, loc="upper left")


def srp_plot(path: Path, groups: Sequence[tuple[str, Rate, Rate]]) -> Path:
    """w/o against w/ SRP: this demo's pair, then the shipped study's for scale."""
    fig, ax = _pyplot().subplots(figsize=(6.5, 4))
    _srp_axes(ax, groups)
    ax.set_title("SRP comparison: the demo's small version and the shipped study", fontsize=10)
    return save(fig, path)


def summary_plot(path: Path, costs: Sequence[KindCost], seen: Sequence[Rate], seen_title: str,
                 goal: float, groups: Sequence[tuple[str, Rate, Rate]]) -> Path:
    """The report's main picture: cost, the seen-object policy, the SRP comparison."""
    fig, axes = _pyplot().subplots(1, 3, figsize=(15, 4.2),
                                   gridspec_kw={"width_ratios": [1, 1.1, 1.4]})
    _cost_axes(axes[0], costs)
    axes[0].set_title("1. collection cost per episode", fontsize=10)
    _eval_axes(axes[1], seen, f"2. {seen_title}", goal)
    _srp_axes(axes[2], groups)
    axes[2].set_title("3. SRP comparison (demo, then the shipped study)", fontsize=10)
    return save(fig, path)


def collect_plot(path: Path, labels: Sequence[str], complete: Sequence[int],
                 discarded: Sequence[int], skipped: Sequence[int]) -> Path:
    """Per collection: complete episodes, attempts discarded and retried, scenes skipped."""
    fig, ax = _pyplot().subplots(figsize=(6.5, 3.8))
    xs = list(range(len(labels)))
    for dx, values, colour, name in ((-0.25, complete, BLUE, "complete episodes"),
                                     (0.0, discarded, ORANGE, "attempts discarded, retried"),
                                     (0.25, skipped, GREY, "scenes skipped (no feasible grasp, "
                                                           "detection)")):
        ax.bar([x + dx for x in xs], values, 0.25, color=colour, label=name)
        for x, v in zip(xs, values, strict=True):
            ax.text(x + dx, v, str(v), ha="center", va="bottom", fontsize=8)
    ax.set_xticks(xs, labels, fontsize=8)
    ax.set_ylabel("count")
    ax.legend(fontsize=8)
    ax.set_title("the collections")
    return save(fig, path)


def export_plot(path: Path, kinds: Sequence[str], srp: Sequence[int], pip: Sequence[int]) -> Path:
    """Frames per exported episode, by subtask (the stage tags), episodes in dataset order."""
    fig, ax = _pyplot().subplots(figsize=(7, 3.6))
    xs = list(range(len(kinds)))
    ax.bar(xs, srp, 0.8, color=GREEN, label="subtask SRP")
    ax.bar(xs, pip, 0.8, bottom=list(srp), color=BLUE, label="subtask PIP")
    changes = [i for i in range(1, len(kinds)) if kinds[i] != kinds[i - 1]]
    for i in changes:
        ax.axvline(i - 0.5, color="#555", lw=1, ls="--")
    for start, end in zip([0, *changes], [*changes, len(kinds)], strict=True):
        ax.text((start + end - 1) / 2, max(s + p for s, p in zip(srp, pip, strict=True)) * 1.08,
                f"{kinds[start]} ({end - start})", ha="center", fontsize=8)
    ax.set_xlabel("episode of the LeRobot dataset")
    ax.set_ylabel("frames")
    ax.set_ylim(0, max(s + p for s, p in zip(srp, pip, strict=True)) * 1.35)
    ax.legend(fontsize=8, loc="upper center", ncol=2)
    return save(fig, path)
