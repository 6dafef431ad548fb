"""What both trainers share: the run directory, the validation split, normalisation, seeds and
RNG state, atomic checkpoints, the summary, the loss plot and progress reporting.
Checkpoints are read back with policies.runtime.read_checkpoint (what deployment uses).

A run directory OUT holds checkpoints/ (one file per epoch or per checkpoint step), last.pt
(the newest), best.pt (the one to deploy), train.json (the summary) and loss.png. The model-
and data-specific parts live in policies/train.py (the image policy) and
policies/state_train.py (the state policy).
"""

from __future__ import annotations

import json
import random
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, TextIO, runtime_checkable

import numpy as np
import torch
from numpy.typing import NDArray

from craft_ros.atomic import write_atomic, write_json_atomic
from policies.model import PolicyError

CHECKPOINTS = "checkpoints"
LAST = "last.pt"
BEST = "best.pt"
TRAIN_JSON = "train.json"
LOSS_PNG = "loss.png"
GRAD_CLIP = 1.0
VAL_STREAM = 991  # the validation draw's own stream of the seed


class TrainError(PolicyError):
    """Training cannot start or continue as asked; the message names the file or setting."""


def check_out_dir(out_dir: Path, resume: bool) -> bool:
    """Whether to resume: a run with last.pt; a directory holding no checkpoint yet (a run
    stopped before its first checkpoint) starts afresh. A new run needs OUT absent or empty."""
    if resume:
        if (out_dir / LAST).exists():
            return True
        if not out_dir.is_dir() or any(out_dir.rglob("*.pt")):
            raise TrainError(f"{out_dir / LAST}: no run to resume")
        return False
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise TrainError(f"{out_dir}: exists already, refusing to overwrite a run "
                         "(use --resume to continue it)")
    return False


def split_episodes(n_episodes: int, seed: int, fraction: float) -> tuple[list[int], list[int]]:
    """(train, val) sorted episode indices: round(fraction * n) validation episodes, at least
    one and at most n - 1, drawn from the seed's own stream; none when fraction is 0 or there
    are fewer than 2 episodes."""
    if n_episodes < 2 or fraction <= 0:
        return list(range(n_episodes)), []
    n_val = min(max(1, round(fraction * n_episodes)), n_episodes - 1)
    rng = np.random.default_rng([seed, VAL_STREAM])
    val = sorted(int(i) for i in rng.choice(n_episodes, n_val, replace=False))
    held = set(val)
    return [i for i in range(n_episodes) if i not in held], val


def normalisation(x: NDArray[Any], floor: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and standard deviation over the first axis (float64, returned as float32), the
    deviation raised to at least `floor` so that a constant field does not divide by zero."""
    x64 = np.asarray(x, np.float64)
    return (torch.tensor(x64.mean(axis=0), dtype=torch.float32),
            torch.tensor(np.maximum(x64.std(axis=0), floor), dtype=torch.float32))


def stream_seeds(seed: int, k: int, n: int) -> list[int]:
    """n independent seeds for the k-th epoch or step of a run seeded by `seed`, so that a
    resumed run draws what an uninterrupted one would."""
    return [int(s) for s in np.random.SeedSequence([seed, k]).generate_state(n)]


def rng_state() -> dict[str, Any]:
    """The torch, numpy and Python global RNG states (checkpoint-ready)."""
    kind, keys, pos, has_gauss, cached = np.random.get_state(legacy=True)
    return {"torch": torch.get_rng_state(),
            "numpy": [kind, [int(k) for k in keys], int(pos), int(has_gauss), float(cached)],
            "python": random.getstate()}


def set_rng_state(state: Mapping[str, Any]) -> None:
    """Restore what rng_state captured."""
    torch.set_rng_state(state["torch"])
    kind, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((kind, np.array(keys, np.uint32), pos, has_gauss, cached))
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))


def optimiser_step(model: torch.nn.Module, optimizer: torch.optim.Optimizer,
                   loss: torch.Tensor) -> float:
    """Backpropagate, clip the gradient norm to GRAD_CLIP, step; the loss as a float."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), GRAD_CLIP)
    optimizer.step()
    return float(loss.detach())


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """torch.save, atomically (craft_ros.atomic)."""
    try:
        write_atomic(path, lambda f: torch.save(payload, f))
    except OSError as e:
        raise TrainError(f"{path}: cannot write checkpoint: {e.strerror}") from None


def save_progress(out_dir: Path, name: str, payload: dict[str, Any]) -> None:
    """A checkpoint as OUT/checkpoints/NAME and as OUT/last.pt."""
    (out_dir / CHECKPOINTS).mkdir(parents=True, exist_ok=True)
    save_checkpoint(out_dir / CHECKPOINTS / name, payload)
    save_checkpoint(out_dir / LAST, payload)


def write_summary(out_dir: Path, summary: Mapping[str, Any]) -> None:
    """OUT/train.json (atomic; tuples become lists)."""
    try:
        write_json_atomic(out_dir / TRAIN_JSON, json.loads(json.dumps(summary)))
    except OSError as e:
        raise TrainError(f"{out_dir / TRAIN_JSON}: cannot write: {e.strerror}") from None


def plot_losses(path: Path, x: Sequence[float], train_loss: Sequence[float],
                val_loss: Sequence[float], xlabel: str, ylabel: str, title: str = "",
                train_label: str = "train", mark_best: bool = False) -> None:
    """Train and validation loss against x (epochs or steps) to a PNG, written atomically;
    validation points that are not finite are left out, mark_best stars the lowest."""
    if not len(x):
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    xs, val = np.asarray(x, np.float64), np.asarray(val_loss, np.float64)
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(xs, train_loss, "o-", label=train_label)
    finite = np.isfinite(val)
    if finite.any():
        ax.plot(xs[finite], val[finite], "s-", label="validation")
        if mark_best:
            best = int(np.argmin(np.where(finite, val, np.inf)))
            ax.plot([xs[best]], [val[best]], "k*", markersize=12,
                    label=f"best ({xlabel} {xs[best]:g})")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    try:
        write_atomic(path, lambda f: fig.savefig(f, format="png", dpi=100))
    except OSError as e:
        raise TrainError(f"{path}: cannot write plot: {e.strerror}") from None
    finally:
        plt.close(fig)


@runtime_checkable
class TrainProgress(Protocol):
    """Receives batch progress and finished lines."""

    def batch(self, label: str, done: int, total: int, loss: float) -> None:
        """After each optimiser step: `done` of `total` in the part named by label
        ("epoch 2/10", "train")."""

    def line(self, text: str) -> None:
        """A finished line (epoch or checkpoint summary, cache building, ...)."""


class _Lines:
    """Adapts a plain line callback to TrainProgress."""

    def __init__(self, say: Callable[[str], None]) -> None:
        self.say = say

    def batch(self, label: str, done: int, total: int, loss: float) -> None:
        """Batches are not reported."""

    def line(self, text: str) -> None:
        """Forward the line."""
        self.say(text)


def as_progress(progress: TrainProgress | Callable[[str], None] | None) -> TrainProgress:
    """A TrainProgress from what a trainer was given: itself, a line callback, or None
    (silent)."""
    if progress is None:
        return _Lines(lambda _line: None)
    if isinstance(progress, TrainProgress):
        return progress
    return _Lines(progress)


class StderrProgress:
    """A progress bar on a stream (stderr): redrawn in place on a terminal; otherwise only the
    finished lines are written."""

    def __init__(self, stream: TextIO | None = None, width: int = 30) -> None:
        self.stream = stream or sys.stderr
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = 0.0

    def batch(self, label: str, done: int, total: int, loss: float) -> None:
        """Redraw the bar (terminals only, at most 10 times a second)."""
        now = time.monotonic()
        if not self.tty or (now - self._last < 0.1 and done < total):
            return
        self._last = now
        filled = int(self.width * done / max(total, 1))
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{label} [{bar}] {done}/{total} loss {loss:.4f}")
        self.stream.flush()

    def line(self, text: str) -> None:
        """Write a line (clearing the bar first)."""
        if self.tty:
            self.stream.write("\r\033[K")
        self.stream.write(text + "\n")
        self.stream.flush()
