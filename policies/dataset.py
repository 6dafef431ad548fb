"""A torch Dataset streaming a mixture's cache (memory-mapped), with per-stage sampling weights.

Items are dicts of tensors: table and wrist images (3, h, w) uint8, proprio (17,) float32,
actions (chunk, 7) float32, stage () int64 (0 SRP, 1 PIP), episode () int64, and the
instruction as a string (or token ids (L,) int64 when a tokenizer is given).
With repeats=True (the default) each frame appears as often as its segment's repeat count,
which is how PIP segments are duplicated floor(N2/N1) times.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch.utils.data import Dataset, WeightedRandomSampler

from craft_ros.mixing.cache import CacheConfig, Progress, ensure_cache, open_cache
from craft_ros.mixing.episodes import STAGE_CODES
from craft_ros.types import Stage

Tokenizer = Callable[[str], Sequence[int]]


class MixDataset(Dataset[dict[str, Any]]):
    """Frames of a MIX directory's cache (rebuilt first when missing or stale)."""

    def __init__(self, mix_dir: Path, *, repeats: bool = True, tokenizer: Tokenizer | None = None,
                 config: CacheConfig | None = None, rebuild: bool = True,
                 progress: Progress | None = None) -> None:
        self.mix_dir = Path(mix_dir)
        self.config = config
        if rebuild:
            ensure_cache(self.mix_dir, config, progress)
        cache = open_cache(self.mix_dir, config)
        self.index = cache.index
        self.tokenizer = tokenizer
        weight = np.asarray(cache["weight"], np.int64)
        self.stage_of_frame: NDArray[np.int8] = np.array(cache["stage"])
        frames = np.arange(len(weight))
        self.indices: NDArray[np.int64] = np.repeat(frames, np.maximum(weight, 1)) if repeats \
            else frames
        self.instructions = [ep["instruction"] for ep in self.index["episodes"]]
        self._arrays: dict[str, NDArray[Any]] | None = None  # opened lazily (per worker)

    def _open(self) -> dict[str, NDArray[Any]]:
        if self._arrays is None:
            self._arrays = dict(open_cache(self.mix_dir, self.config).arrays)
        return self._arrays

    def __len__(self) -> int:
        return len(self.indices)

    @property
    def stages(self) -> NDArray[np.int8]:
        """Stage code of each dataset index."""
        return self.stage_of_frame[self.indices]

    def __getitem__(self, i: int) -> dict[str, Any]:
        a = self._open()
        f = int(self.indices[i])
        episode = int(a["episode"][f])
        text = self.instructions[episode]
        item: dict[str, Any] = {
            "table": torch.from_numpy(np.array(a["table"][f])).permute(2, 0, 1).contiguous(),
            "wrist": torch.from_numpy(np.array(a["wrist"][f])).permute(2, 0, 1).contiguous(),
            "proprio": torch.from_numpy(np.array(a["proprio"][f])),
            "actions": torch.from_numpy(np.array(a["actions"][f])),
            "stage": torch.tensor(int(a["stage"][f]), dtype=torch.int64),
            "episode": torch.tensor(episode, dtype=torch.int64),
            "instruction": text,
        }
        if self.tokenizer is not None:
            item["instruction"] = torch.tensor(list(self.tokenizer(text)), dtype=torch.int64)
        return item

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_arrays"] = None  # memory maps are reopened in each worker
        return state


def stage_sample_weights(stages: NDArray[np.int8],
                         stage_weights: Mapping[Stage, float]) -> NDArray[np.float64]:
    """Per-index weights so that stage s is drawn with probability w_s / sum(w) (over the
    stages present); stages missing from the mapping get weight 0."""
    out = np.zeros(len(stages))
    present = {s: w for s, w in stage_weights.items() if np.any(stages == STAGE_CODES[s])}
    total = sum(present.values())
    if total <= 0:
        raise ValueError("stage weights must give a positive weight to a stage present")
    for s, w in present.items():
        if w < 0:
            raise ValueError(f"negative weight for stage {s.value}")
        mask = stages == STAGE_CODES[s]
        out[mask] = w / total / mask.sum()
    return out


def stage_sampler(dataset: MixDataset, stage_weights: Mapping[Stage, float],
                  num_samples: int | None = None,
                  generator: torch.Generator | None = None) -> WeightedRandomSampler:
    """A WeightedRandomSampler drawing stages in the given proportions (with replacement)."""
    w = stage_sample_weights(dataset.stages, stage_weights)
    return WeightedRandomSampler(w.tolist(), num_samples or len(dataset),
                                 replacement=True, generator=generator)

