"""The state-policy cache of a mixture, MIX/state_cache/: policy steps of every episode.

Arrays (S steps, craft_ros.mixing.states): obs (S, OBS_DIM) float32, actions (S, chunk, 7)
float32, mask (S, chunk) bool, stage (S,) int8 (0 SRP, 1 PIP: the stage of the step's
frame), episode (S,) int32, weight (S,) int32 (the repeat count of the frame's segment: how
the mixture repeats PIP segments), pregrasp (S,) bool (the hand has not closed yet in this
episode: what happens there is relative to the target, not to the workspace). index.json
holds the episodes (id, kind, target, instruction, offsets, still fraction), the episodes
skipped with the reason (the detector never found the target, say: one bad bag does not stop
a build, and the count is kept), and the key (manifest + step config hash), so a stale cache
is rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from craft_ros.atomic import dump_json, write_text_atomic
from craft_ros.errors import CraftError
from craft_ros.mixing.episodes import STAGE_CODES, EpisodeLoadError, load_trajectory
from craft_ros.mixing.manifest import read_manifest
from craft_ros.mixing.states import EpisodeSteps, StepConfig, StepError, episode_steps
from craft_ros.observation import OBS_FIELDS
from craft_ros.types import Stage

STATE_CACHE_DIR = "state_cache"
STATE_CACHE_FORMAT = "craft-state-cache/2"
ARRAYS = ("obs", "actions", "mask", "stage", "episode", "weight", "pregrasp")

Progress = Callable[[str], None]


class StateCacheError(CraftError):
    """The state cache cannot be built or read; the message names the bag or file."""


def state_cache_key(manifest: dict[str, Any], config: StepConfig) -> str:
    """sha256 of what the arrays depend on."""
    text = json.dumps({"format": STATE_CACHE_FORMAT, "manifest": manifest,
                       "config": config.to_dict()}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class StateCache:
    """Opened arrays and index."""

    path: Path
    arrays: dict[str, NDArray[Any]]
    index: dict[str, Any]

    def __getitem__(self, name: str) -> NDArray[Any]:
        return self.arrays[name]

    @property
    def config(self) -> StepConfig:
        """The step config the cache was built with."""
        return StepConfig.from_dict(self.index["config"])


def _fresh(path: Path, key: str) -> bool:
    try:
        index = json.loads((path / "index.json").read_text())
    except (OSError, json.JSONDecodeError):
        return False
    return bool(index.get("key") == key and all((path / f"{a}.npy").exists() for a in ARRAYS))


def ensure_state_cache(mix_dir: Path, config: StepConfig, progress: Progress | None = None,
                       episode_store: Path | None = None) -> StateCache:
    """The state cache of MIX, built first if missing or stale.

    episode_store: a directory of per-episode steps shared by several mixtures of the same
    bags (an experiment's arms), so the detector runs over each bag once.
    """
    mix_dir = Path(mix_dir)
    manifest = read_manifest(mix_dir)
    key = state_cache_key(manifest, config)
    path = mix_dir / STATE_CACHE_DIR
    if not _fresh(path, key):
        build_state_cache(mix_dir, manifest, config, key, progress or (lambda _l: None),
                          episode_store=episode_store)
    index = json.loads((path / "index.json").read_text())
    arrays = {a: np.load(path / f"{a}.npy") for a in ARRAYS}
    return StateCache(path, arrays, index)


def _progress(results: Iterator[EpisodeSteps | str], eps: list[dict[str, Any]],
              say: Progress, t0: float) -> Iterator[EpisodeSteps | str]:
    for e, r in enumerate(results):
        if isinstance(r, str):
            say(f"state cache: skipped {r}")
        say(f"state cache: {e + 1}/{len(eps)} episodes ({time.perf_counter() - t0:.0f} s)")
        yield r


def episode_key(source: dict[str, Any], config: StepConfig) -> str:
    """sha256 of what one episode's steps depend on: its MCAP files' digests and the config."""
    text = json.dumps({"format": STATE_CACHE_FORMAT, "mcap": source["mcap"],
                       "config": config.to_dict()}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _steps_of(bag: str, config: StepConfig, stored: Path | None = None) -> EpisodeSteps | str:
    """One episode's steps, or the one-line reason it has none (runs in a worker process);
    read from, or else written to, `stored` (an .npz of the episode store) when given."""
    if stored is not None and stored.exists():
        with np.load(stored) as z:
            if "reason" in z:
                return str(z["reason"])
            return EpisodeSteps(z["frames"], z["obs"], z["actions"], z["mask"],
                                float(z["still_fraction"]))
    try:
        steps: EpisodeSteps | str = episode_steps(load_trajectory(Path(bag), depth=True), config)
    except (EpisodeLoadError, StepError) as err:
        steps = str(err)
    if stored is not None:
        tmp = stored.with_name(f".{stored.name}.{os.getpid()}.tmp.npz")
        if isinstance(steps, str):
            np.savez(tmp, reason=np.array(steps))
        else:
            np.savez(tmp, frames=steps.frames, obs=steps.obs, actions=steps.actions,
                     mask=steps.mask, still_fraction=np.array(steps.still_fraction))
        os.replace(tmp, stored)
    return steps


def build_state_cache(mix_dir: Path, manifest: dict[str, Any], config: StepConfig, key: str,
                      say: Progress, workers: int | None = None,
                      episode_store: Path | None = None) -> None:
    """Run the detector over every episode's table frames (episodes in parallel processes,
    one per core by default; each once per episode_store) and write the step arrays."""
    t0 = time.perf_counter()
    parts: dict[str, list[NDArray[Any]]] = {a: [] for a in ARRAYS}
    episodes: list[dict[str, Any]] = []
    off = 0
    eps = manifest["episodes"]
    stored: list[Path | None] = [None] * len(eps)
    if episode_store is not None:
        episode_store.mkdir(parents=True, exist_ok=True)
        sources = {src["bag"]: src for src in manifest["sources"]}
        stored = [episode_store / f"{episode_key(sources[ep['bag']], config)}.npz"
                  for ep in eps]
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(eps)))
    with ProcessPoolExecutor(n_workers, mp_context=get_context("spawn")) as pool:
        results = pool.map(_steps_of, [ep["bag"] for ep in eps], [config] * len(eps), stored)
        done = list(_progress(results, eps, say, t0))
    skipped = [{"episode_id": ep["episode_id"], "reason": r}
                for ep, r in zip(eps, done, strict=True) if isinstance(r, str)]
    if len(skipped) == len(eps):
        raise StateCacheError(f"no usable episode in {mix_dir}: {skipped[0]['reason']}")
    for ep, steps in zip(eps, done, strict=True):
        if isinstance(steps, str):
            continue
        n = len(steps.frames)
        stage = np.zeros(n, np.int8)
        weight = np.ones(n, np.int32)
        for seg in ep["segments"]:
            sel = (steps.frames >= int(seg["frame_start"])) & (steps.frames < int(seg["frame_end"]))
            stage[sel] = STAGE_CODES[Stage(seg["stage"])]
            weight[sel] = int(seg["repeat"])
        closed = np.flatnonzero(steps.obs[:, OBS_FIELDS.index("gripper_cmd")] < 0.5)
        pregrasp = np.arange(n) < (closed[0] if len(closed) else n)
        for name, arr in (("obs", steps.obs), ("actions", steps.actions), ("mask", steps.mask),
                          ("stage", stage), ("episode", np.full(n, len(episodes), np.int32)),
                          ("weight", weight), ("pregrasp", pregrasp)):
            parts[name].append(arr)
        episodes.append({"episode_id": ep["episode_id"], "bag": ep["bag"], "kind": ep["kind"],
                         "target": ep["target"], "instruction": ep["instruction"],
                         "start": off, "stop": off + n,
                         "still_fraction": round(steps.still_fraction, 4)})
        off += n
    path = mix_dir / STATE_CACHE_DIR
    tmp = mix_dir / f".{STATE_CACHE_DIR}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        for name, arrs in parts.items():
            np.save(tmp / f"{name}.npy", np.concatenate(arrs))
        write_text_atomic(tmp / "index.json", dump_json({
            "format": STATE_CACHE_FORMAT, "key": key, "steps": off, "config": config.to_dict(),
            "obs_fields": list(OBS_FIELDS), "episodes": episodes, "skipped": skipped}))
        shutil.rmtree(path, ignore_errors=True)
        tmp.rename(path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    say(f"state cache: {off} steps from {len(eps)} episodes in "
        f"{time.perf_counter() - t0:.1f} s -> {path}")
