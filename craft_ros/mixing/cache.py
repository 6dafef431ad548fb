"""The materialised training cache of a mixture, MIX/cache/: one .npy per array.

Frames are stored once, in manifest order; repeats are weights (weight.npy = the repeat count of
each frame's segment), so a reader can duplicate or sample them. Arrays (F frames):
table, wrist (F, h, w, 3) uint8; proprio (F, 17) float32 (PROPRIO_FIELDS); actions
(F, chunk, 7) float32 (ACTION_FIELDS); stage (F,) int8 (0 SRP, 1 PIP); episode, segment,
frame (F,) int32; weight (F,) int32. index.json holds the episodes (instruction, offsets) and
segments, and key.json the cache key: a hash of the manifest and the cache settings, so a
stale or missing cache is rebuilt (ensure_cache). Arrays open with np.load(mmap_mode="r").
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from craft_ros.atomic import dump_json, write_text_atomic
from craft_ros.errors import CraftError
from craft_ros.mixing.actions import ACTION_DIM, ACTION_FIELDS, ActionConfig, action_labels
from craft_ros.mixing.episodes import STAGE_CODES, EpisodeLoadError, load_trajectory
from craft_ros.mixing.manifest import read_manifest, sha256_file
from craft_ros.types import Stage
from msgs_py.contract import JOINT_NAMES

CACHE_DIR = "cache"
CACHE_FORMAT = "craft-mix-cache/1"
KEY_FILE = "key.json"
INDEX_FILE = "index.json"
PROPRIO_FIELDS: tuple[str, ...] = (*JOINT_NAMES, "gripper_width", "ee_x", "ee_y", "ee_z",
                                   "ee_qx", "ee_qy", "ee_qz", "ee_qw")
ARRAYS: tuple[str, ...] = ("table", "wrist", "proprio", "actions", "stage", "episode", "segment",
                           "frame", "weight")

Progress = Callable[[str], None]


class CacheError(CraftError):
    """The cache cannot be built or read; the message names the bag or file."""


@dataclass(frozen=True)
class CacheConfig:
    """What the cache holds: image size (width, height) and how actions are labelled."""

    image_size: tuple[int, int] = (64, 64)
    actions: ActionConfig = field(default_factory=ActionConfig)

    def __post_init__(self) -> None:
        w, h = self.image_size
        if not (4 <= w <= 1024 and 4 <= h <= 1024):
            raise CacheError(f"cache image size {w}x{h} out of range [4..1024]")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"image_size": list(self.image_size), "actions": self.actions.to_dict()}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> CacheConfig:
        """Inverse of to_dict."""
        try:
            w, h = (int(v) for v in d["image_size"])
            return CacheConfig((w, h), ActionConfig.from_dict(d["actions"]))
        except (KeyError, TypeError, ValueError) as e:
            raise CacheError(f"bad cache config {d!r}: {e}") from None


def cache_key(manifest: dict[str, Any], config: CacheConfig) -> str:
    """sha256 of the manifest and the cache settings (what the arrays depend on)."""
    text = json.dumps({"format": CACHE_FORMAT, "manifest": manifest, "config": config.to_dict()},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _config_of(manifest: dict[str, Any], config: CacheConfig | None) -> CacheConfig:
    if config is not None:
        return config
    return CacheConfig.from_dict(manifest["cache"]) if "cache" in manifest else CacheConfig()


def cache_status(mix_dir: Path, config: CacheConfig | None = None) -> str | None:
    """None if the cache is present and fresh, else why it must be rebuilt."""
    manifest = read_manifest(mix_dir)
    cfg = _config_of(manifest, config)
    path = Path(mix_dir) / CACHE_DIR
    try:
        stored = json.loads((path / KEY_FILE).read_text())["key"]
    except FileNotFoundError:
        return "missing"
    except (OSError, json.JSONDecodeError, KeyError, TypeError):
        return "key file unreadable"
    if stored != cache_key(manifest, cfg):
        return "stale (manifest or cache settings changed)"
    missing = [a for a in ARRAYS if not (path / f"{a}.npy").exists()]
    if missing or not (path / INDEX_FILE).exists():
        return f"incomplete (missing {', '.join(missing) or INDEX_FILE})"
    return None


@dataclass(frozen=True)
class CacheInfo:
    """Outcome of ensure_cache / build_cache."""

    path: Path
    key: str
    frames: int
    rebuilt: bool
    seconds: float = 0.0
    bytes_read: int = 0  # .mcap bytes decoded

    @property
    def mb_per_s(self) -> float:
        """Bag megabytes per second of the build (0 when not rebuilt)."""
        return self.bytes_read / 1e6 / self.seconds if self.seconds > 0 else 0.0


def _resizer(size: tuple[int, int]) -> Callable[[NDArray[np.uint8]], NDArray[np.uint8]]:
    w, h = size

    def resize(img: NDArray[np.uint8]) -> NDArray[np.uint8]:
        if img.shape[1] == w and img.shape[0] == h:
            return np.array(img, np.uint8)
        return np.asarray(cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA), np.uint8)

    return resize


def _check_sources(manifest: dict[str, Any]) -> int:
    """Verify every source .mcap against its manifest checksum; total bytes."""
    total = 0
    for src in manifest["sources"]:
        for f in src["mcap"]:
            path = Path(src["bag"]) / f["file"]
            try:
                digest = sha256_file(path)
            except OSError as e:
                raise CacheError(f"{src['bag']}: {f['file']} unreadable: {e.strerror}") from None
            if digest != f["sha256"]:
                raise CacheError(f"{src['bag']}: {f['file']} changed since the mix was made "
                                 "(sha256 differs); make the mix again")
            total += int(f["bytes"])
    return total


def build_cache(mix_dir: Path, config: CacheConfig | None = None,
                progress: Progress | None = None, verify: bool = True) -> CacheInfo:
    """Decode the mixture's episodes into MIX/cache (replacing any old cache)."""
    t0 = time.perf_counter()
    mix_dir = Path(mix_dir)
    manifest = read_manifest(mix_dir)
    cfg = _config_of(manifest, config)
    say = progress or (lambda _line: None)
    total_bytes = _check_sources(manifest) if verify else sum(
        int(f["bytes"]) for s in manifest["sources"] for f in s["mcap"])
    episodes = manifest["episodes"]
    n = sum(int(ep["frames"]) for ep in episodes)
    w, h = cfg.image_size
    chunk = cfg.actions.chunk
    tmp = mix_dir / f".{CACHE_DIR}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        arrays = _allocate(tmp, n, w, h, chunk)
        index = _fill(arrays, manifest, cfg, say, total_bytes, t0)
        for a in arrays.values():
            a.flush()
        del arrays
        key = cache_key(manifest, cfg)
        write_text_atomic(tmp / INDEX_FILE, dump_json({**index, "key": key}))
        write_text_atomic(tmp / KEY_FILE, dump_json({"key": key, "format": CACHE_FORMAT}))
        final = mix_dir / CACHE_DIR
        shutil.rmtree(final, ignore_errors=True)
        os.rename(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    dt = time.perf_counter() - t0
    info = CacheInfo(final, key, n, True, dt, total_bytes)
    say(f"cache: {n} frames from {len(episodes)} episodes in {dt:.1f} s "
        f"({info.mb_per_s:.1f} MB/s of bags) -> {final}")
    return info


def _allocate(path: Path, n: int, w: int, h: int, chunk: int) -> dict[str, np.memmap[Any, Any]]:
    shapes: dict[str, tuple[tuple[int, ...], Any]] = {
        "table": ((n, h, w, 3), np.uint8), "wrist": ((n, h, w, 3), np.uint8),
        "proprio": ((n, len(PROPRIO_FIELDS)), np.float32),
        "actions": ((n, chunk, ACTION_DIM), np.float32), "stage": ((n,), np.int8),
        "episode": ((n,), np.int32), "segment": ((n,), np.int32), "frame": ((n,), np.int32),
        "weight": ((n,), np.int32),
    }
    return {name: np.lib.format.open_memmap(path / f"{name}.npy", mode="w+", dtype=dtype,
                                            shape=shape)
            for name, (shape, dtype) in shapes.items()}


def _fill(arrays: dict[str, np.memmap[Any, Any]], manifest: dict[str, Any], cfg: CacheConfig,
          say: Progress, total_bytes: int, t0: float) -> dict[str, Any]:
    resize = _resizer(cfg.image_size)
    src_bytes = {s["bag"]: sum(int(f["bytes"]) for f in s["mcap"]) for s in manifest["sources"]}
    episodes_out: list[dict[str, Any]] = []
    segments_out: list[dict[str, Any]] = []
    off = 0
    done_bytes = 0
    last_say = 0.0
    for e, ep in enumerate(manifest["episodes"]):
        try:
            traj = load_trajectory(Path(ep["bag"]), resize=resize)
        except EpisodeLoadError as err:
            raise CacheError(str(err)) from None
        t = traj.n_frames
        if t != int(ep["frames"]) or traj.episode_id != ep["episode_id"]:
            raise CacheError(f"{ep['bag']}: {traj.episode_id} has {t} frames, the manifest "
                             f"says {ep['episode_id']} with {ep['frames']}; make the mix again")
        assert traj.table is not None
        assert traj.wrist is not None
        sl = slice(off, off + t)
        arrays["table"][sl] = traj.table
        arrays["wrist"][sl] = traj.wrist
        arrays["proprio"][sl] = np.concatenate(
            [traj.joint_pos, traj.gripper_width[:, None], traj.ee_pos, traj.ee_quat], axis=1)
        arrays["actions"][sl] = action_labels(traj, cfg.actions)
        arrays["episode"][sl] = e
        arrays["frame"][sl] = np.arange(t, dtype=np.int32)
        for seg in ep["segments"]:
            a, b = off + int(seg["frame_start"]), off + int(seg["frame_end"])
            arrays["stage"][a:b] = STAGE_CODES[Stage(seg["stage"])]
            arrays["segment"][a:b] = len(segments_out)
            arrays["weight"][a:b] = int(seg["repeat"])
            segments_out.append({"episode": e, "stage": seg["stage"], "start": a, "stop": b,
                                 "repeat": int(seg["repeat"])})
        episodes_out.append({"episode_id": ep["episode_id"], "bag": ep["bag"], "kind": ep["kind"],
                             "target": ep["target"], "instruction": ep["instruction"],
                             "start": off, "stop": off + t})
        off += t
        done_bytes += src_bytes.get(ep["bag"], 0)
        now = time.perf_counter()
        if now - last_say > 1.0 or e + 1 == len(manifest["episodes"]):
            last_say = now
            rate = done_bytes / 1e6 / max(now - t0, 1e-9)
            say(f"cache: {e + 1}/{len(manifest['episodes'])} episodes, {off} frames, "
                f"{done_bytes / 1e6:.1f}/{total_bytes / 1e6:.1f} MB ({rate:.1f} MB/s)")
    return {"format": CACHE_FORMAT, "frames": off, "config": cfg.to_dict(),
            "proprio_fields": list(PROPRIO_FIELDS), "action_fields": list(ACTION_FIELDS),
            "stage_codes": {s.value: c for s, c in STAGE_CODES.items()},
            "episodes": episodes_out, "segments": segments_out}


def ensure_cache(mix_dir: Path, config: CacheConfig | None = None,
                 progress: Progress | None = None) -> CacheInfo:
    """The cache, rebuilt first if it is missing or stale."""
    reason = cache_status(mix_dir, config)
    path = Path(mix_dir) / CACHE_DIR
    if reason is None:
        index = json.loads((path / INDEX_FILE).read_text())
        return CacheInfo(path, index["key"], int(index["frames"]), False)
    if progress:
        progress(f"cache {reason}: rebuilding")
    return build_cache(mix_dir, config, progress)


@dataclass(frozen=True)
class Cache:
    """Opened cache arrays (memory-mapped by default) and its index."""

    path: Path
    arrays: dict[str, NDArray[Any]]
    index: dict[str, Any]

    def __getitem__(self, name: str) -> NDArray[Any]:
        return self.arrays[name]

    @property
    def frames(self) -> int:
        """Number of distinct frames."""
        return int(self.index["frames"])


def open_cache(mix_dir: Path, config: CacheConfig | None = None, mmap: bool = True) -> Cache:
    """Open a fresh cache (CacheError if missing or stale: use ensure_cache)."""
    reason = cache_status(mix_dir, config)
    if reason is not None:
        raise CacheError(f"{mix_dir}: cache {reason}; rebuild it (ensure_cache)")
    path = Path(mix_dir) / CACHE_DIR
    arrays = {a: np.load(path / f"{a}.npy", mmap_mode="r" if mmap else None) for a in ARRAYS}
    return Cache(path, arrays, json.loads((path / INDEX_FILE).read_text()))
