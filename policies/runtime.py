"""Running a trained policy: load a checkpoint, act on camera images, proprio and instruction.

    policy = load_policy("RUN/best.pt")  # or the run directory (its best.pt)
    chunk = policy.act(table_rgb, wrist_rgb, proprio, "pick up the red cube")  # (chunk, 7)

Images are (H, W, 3) uint8 RGB at any resolution; they are resized to the training size
exactly as the cache was built (cv2.INTER_AREA). Actions are in physical units
([dx, dy, dz, r1, r2, r3] in the base frame, metres and radians) and the gripper is the
probability that it is open.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from craft_ros.errors import CraftError
from craft_ros.mixing.cache import CacheConfig, _resizer
from craft_ros.types import PolicyKind
from policies.model import PROPRIO_DIM, BCPolicy, PolicyConfig, PolicyError
from policies.tokenizer import Tokenizer

CHECKPOINT_FORMAT = "craft-policy/1"
REQUIRED = ("epoch", "model", "config", "vocab", "cache_config", "action_fields")


class CheckpointError(PolicyError):
    """A checkpoint is missing, unreadable or not a policy checkpoint; names the path."""


class PolicyInputError(PolicyError, ValueError):
    """Policy.act was given inputs of the wrong shape or type."""


def read_checkpoint(path: Path, fmt: str = CHECKPOINT_FORMAT,
                    required: tuple[str, ...] = REQUIRED) -> dict[str, Any]:
    """The checkpoint dictionary at path (a run directory means its best.pt), of format fmt
    and holding the required keys (by default: a vision policy's)."""
    path, data = _load(path)
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise CheckpointError(f"{path}: not a {fmt} checkpoint")
    missing = [k for k in required if k not in data]
    if missing:
        raise CheckpointError(f"{path}: checkpoint lacks {', '.join(missing)}")
    return data


class Policy:
    """A loaded policy in evaluation mode (see the module docstring)."""

    def __init__(self, model: BCPolicy, tokenizer: Tokenizer, cache_config: CacheConfig,
                 path: Path, epoch: int, action_fields: tuple[str, ...],
                 threads: int | None = 1) -> None:
        if threads is not None and threads < 1:
            raise PolicyError(f"threads must be >= 1, got {threads}")
        self.threads = threads
        self.model = model.eval()
        self.tokenizer = tokenizer
        self.config: PolicyConfig = model.cfg
        self.cache_config = cache_config
        self.path = path
        self.epoch = epoch
        self.action_fields = action_fields
        self._resize = _resizer(cache_config.image_size)
        self._tokens: dict[str, torch.Tensor] = {}

    @property
    def chunk(self) -> int:
        """Actions per call."""
        return self.config.chunk

    def preprocess(self, rgb: NDArray[np.uint8], name: str) -> torch.Tensor:
        """(H, W, 3) uint8 -> (1, 3, h, w) uint8 at the training size."""
        a = np.asarray(rgb)
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8 or min(a.shape[:2]) < 1:
            raise PolicyInputError(f"{name} image must be (H, W, 3) uint8, got "
                                   f"{a.shape} {a.dtype}")
        small = self._resize(np.ascontiguousarray(a))
        return torch.from_numpy(small).permute(2, 0, 1).unsqueeze(0)

    def tokens(self, instruction: str) -> torch.Tensor:
        """(1, L) token ids of an instruction (memoised)."""
        t = self._tokens.get(instruction)
        if t is None:
            t = self.tokenizer.batch([instruction])
            if len(self._tokens) < 4096:
                self._tokens[instruction] = t
        return t

    def act(self, table_rgb: NDArray[np.uint8], wrist_rgb: NDArray[np.uint8],
            proprio: NDArray[np.floating[Any]], instruction: str) -> NDArray[np.float32]:
        """(chunk, 7) actions in physical units; the last column is P(gripper open).

        Runs with `threads` torch threads (restored afterwards): one thread is fastest for a
        single observation and does not fight a simulator for the cores.
        """
        saved = torch.get_num_threads()
        if self.threads is None or self.threads == saved:
            return self._act(table_rgb, wrist_rgb, proprio, instruction)
        torch.set_num_threads(self.threads)
        try:
            return self._act(table_rgb, wrist_rgb, proprio, instruction)
        finally:
            torch.set_num_threads(saved)

    @torch.inference_mode()
    def _act(self, table_rgb: NDArray[np.uint8], wrist_rgb: NDArray[np.uint8],
             proprio: NDArray[np.floating[Any]], instruction: str) -> NDArray[np.float32]:
        p = np.asarray(proprio, np.float32).reshape(-1)
        if p.shape != (self.config.proprio_dim,) or not np.isfinite(p).all():
            raise PolicyInputError(f"proprio must be {self.config.proprio_dim} finite values, "
                                   f"got shape {np.shape(proprio)}")
        if not isinstance(instruction, str):
            raise PolicyInputError(f"instruction must be a str, got {type(instruction).__name__}")
        out = self.model(self.preprocess(table_rgb, "table"), self.preprocess(wrist_rgb, "wrist"),
                         torch.from_numpy(p).unsqueeze(0), self.tokens(instruction))
        return self.model.denormalise(out)[0].numpy().astype(np.float32)


def load_policy(path: Path | str, threads: int | None = 1) -> Policy:
    """Load a checkpoint (file, or run directory = its best.pt) for inference;
    CheckpointError naming the path if it is missing, corrupt or incompatible.

    threads: torch threads used by act (None: leave torch's setting alone).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "best.pt"
    data = read_checkpoint(path)
    try:
        cfg = PolicyConfig.from_dict(data["config"])
        tokenizer = Tokenizer(data["vocab"])
        cache_cfg = CacheConfig.from_dict(data["cache_config"])
        if cfg.vocab_size != len(tokenizer) or cfg.proprio_dim != PROPRIO_DIM:
            raise PolicyError(f"vocabulary of {len(tokenizer)} words for a model of "
                              f"{cfg.vocab_size}, proprio {cfg.proprio_dim}")
        if cfg.image_size != cache_cfg.image_size or cfg.chunk != cache_cfg.actions.chunk:
            raise PolicyError("model and cache config disagree on image size or chunk")
        model = BCPolicy(cfg)
        model.load_state_dict(data["model"])
    except (CraftError, RuntimeError, ValueError, KeyError, TypeError) as e:
        raise CheckpointError(f"{path}: incompatible checkpoint: {e}") from None
    return Policy(model, tokenizer, cache_cfg, path, int(data["epoch"]),
                  tuple(data["action_fields"]), threads)


class StatePolicy:
    """A loaded state + detection policy (policies.state_policy) in evaluation mode.

        policy = load_state_policy("RUN/best.pt")
        chunk = policy.act(obs, "pick up the yellow can")  # (chunk, 7)

    obs is craft_ros.observation.state_observation's vector; the chunk holds future TCP poses
    relative to now (dx, dy, dz, rotation vector) and P(gripper open).
    """

    def __init__(self, model: Any, tokenizer: Tokenizer, path: Path, meta: dict[str, Any],
                 threads: int | None = 1) -> None:
        self.model = model.eval()
        self.tokenizer = tokenizer
        self.path = path
        self.meta = meta
        self.threads = threads
        self._tokens: dict[str, torch.Tensor] = {}

    @property
    def chunk(self) -> int:
        """Future steps per call."""
        return int(self.model.cfg.chunk)

    @property
    def stride(self) -> int:
        """Moving table-camera frames per policy step in the training data."""
        return int(self.meta["step_config"]["stride"])

    def act(self, obs: NDArray[np.floating[Any]], instruction: str) -> NDArray[np.float32]:
        """(chunk, 7) in physical units (see the class docstring)."""
        o = np.asarray(obs, np.float32).reshape(-1)
        if o.shape != (self.model.cfg.obs_dim,) or not np.isfinite(o).all():
            raise PolicyInputError(f"observation must be {self.model.cfg.obs_dim} finite "
                                   f"values, got shape {np.shape(obs)}")
        t = self._tokens.get(instruction)
        if t is None:
            t = self.tokenizer.batch([instruction])
            self._tokens[instruction] = t
        saved = torch.get_num_threads()
        if self.threads is not None:
            torch.set_num_threads(self.threads)
        try:
            with torch.inference_mode():
                out = self.model(torch.from_numpy(o).unsqueeze(0), t)
                return self.model.denormalise(out)[0].numpy().astype(np.float32)
        finally:
            torch.set_num_threads(saved)


def _load(path: Path | str) -> tuple[Path, Any]:
    """(file, contents) of a checkpoint file or run directory (its best.pt)."""
    path = Path(path)
    if path.is_dir():
        path = path / "best.pt"
    if not path.exists():
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        return path, torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch.load raises many types for a damaged file
        reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{path}: not a readable checkpoint ({reason[:200]})") from None


def checkpoint_kind(path: Path | str) -> PolicyKind:
    """Which policy a checkpoint (file or run directory) holds."""
    path, data = _load(path)
    if isinstance(data, dict) and data.get("kind") == PolicyKind.STATE.value:
        return PolicyKind.STATE
    if isinstance(data, dict) and data.get("format") == CHECKPOINT_FORMAT:
        return PolicyKind.VISION
    raise CheckpointError(f"{path}: not a policy checkpoint")


def load_state_policy(path: Path | str, threads: int | None = 1) -> StatePolicy:
    """Load a state-policy checkpoint (file or run directory = its best.pt)."""
    from policies.state_policy import STATE_FORMAT, StateBCPolicy, StatePolicyConfig

    path, data = _load(path)
    if not isinstance(data, dict) or data.get("format") != STATE_FORMAT:
        raise CheckpointError(f"{path}: not a {STATE_FORMAT} checkpoint")
    try:
        model = StateBCPolicy(StatePolicyConfig.from_dict(data["config"]))
        model.load_state_dict(data["model"])
        tokenizer = Tokenizer(data["vocab"])
    except (CraftError, RuntimeError, ValueError, KeyError, TypeError) as e:
        raise CheckpointError(f"{path}: incompatible checkpoint: {e}") from None
    meta = {k: data[k] for k in ("step_config", "train_config", "step", "obs_fields")
            if k in data}
    return StatePolicy(model, tokenizer, path, meta, threads)
