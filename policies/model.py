"""The behaviour-cloning policy: two small CNNs (table, wrist) conditioned on the instruction
by FiLM, a proprioception MLP and an MLP head giving an action chunk.

Inputs are raw: images (B, 3, H, W) uint8, proprio (B, 17) in physical units, token ids (B, L).
The model holds its normalisation (dataset mean and std of proprio and of the six continuous
action fields) as buffers, so a state dict carries it. Output (B, chunk, 7): the six continuous
fields normalised, then the gripper logit (sigmoid = probability of open).
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import nn
from torch.nn import functional

from craft_ros.errors import CraftError
from craft_ros.mixing.actions import ACTION_DIM
from policies.tokenizer import PAD_ID, default_vocab

CONTINUOUS = ACTION_DIM - 1  # dx dy dz r1 r2 r3; the last field is the gripper
PROPRIO_DIM = 17


class PolicyError(CraftError):
    """A policy cannot be built, trained, loaded or run as asked."""


class PolicyConfigError(PolicyError, ValueError):
    """A PolicyConfig value is out of range."""


@dataclass(frozen=True)
class PolicyConfig:
    """Architecture of the policy (validated on construction)."""

    image_size: tuple[int, int] = (64, 64)  # (width, height), as the cache's
    chunk: int = 4
    vocab_size: int = len(default_vocab())
    proprio_dim: int = PROPRIO_DIM
    channels: tuple[int, ...] = (16, 32, 64, 64)  # one stride-2 3x3 conv block each
    image_features: int = 128
    text_dim: int = 32
    proprio_hidden: int = 64
    head_hidden: int = 256
    film: bool = True  # FiLM the conv blocks after the first with the instruction

    def __post_init__(self) -> None:
        w, h = self.image_size
        n = len(self.channels)
        if n < 1 or n > 6:
            raise PolicyConfigError(f"1..6 conv blocks, got {n}")
        if min(w, h) < 2 ** n or max(w, h) > 1024:
            raise PolicyConfigError(f"image size {w}x{h} needs each side in "
                                    f"[{2 ** n}..1024] for {n} conv blocks")
        if not 1 <= self.chunk <= 256:
            raise PolicyConfigError(f"chunk must be in [1..256], got {self.chunk}")
        if self.vocab_size < 2:
            raise PolicyConfigError(f"vocab_size must be >= 2, got {self.vocab_size}")
        widths = {"channels": min(self.channels), "image_features": self.image_features,
                  "text_dim": self.text_dim, "proprio_hidden": self.proprio_hidden,
                  "head_hidden": self.head_hidden, "proprio_dim": self.proprio_dim}
        for name, v in widths.items():
            if not 1 <= v <= 4096:
                raise PolicyConfigError(f"{name} must be in [1..4096], got {v}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        d = asdict(self)
        d["image_size"] = list(self.image_size)
        d["channels"] = list(self.channels)
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> PolicyConfig:
        """Inverse of to_dict (PolicyConfigError on bad input)."""
        try:
            kw = dict(d)
            kw["image_size"] = tuple(int(v) for v in kw["image_size"])
            kw["channels"] = tuple(int(v) for v in kw["channels"])
            return PolicyConfig(**kw)
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, PolicyConfigError):
                raise
            raise PolicyConfigError(f"bad policy config {d!r}: {e}") from None


def _groups(c: int) -> int:
    return next(g for g in (8, 4, 2, 1) if c % g == 0)


class Encoder(nn.Module):
    """Strided conv blocks (conv, GroupNorm, optional FiLM, ReLU) -> flatten -> linear."""

    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        chans = (3, *cfg.channels)
        self.convs = nn.ModuleList(nn.Conv2d(a, b, 3, stride=2, padding=1)
                                   for a, b in itertools.pairwise(chans))
        self.norms = nn.ModuleList(nn.GroupNorm(_groups(c), c) for c in cfg.channels)
        self.filmed = list(cfg.channels[1:]) if cfg.film else []
        self.film = nn.Linear(cfg.text_dim, 2 * sum(self.filmed)) if self.filmed else None
        w, h = cfg.image_size
        for _ in cfg.channels:
            w, h = (w + 1) // 2, (h + 1) // 2
        self.out = nn.Linear(cfg.channels[-1] * w * h, cfg.image_features)

    def forward(self, image: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) float in [-0.5, 0.5] and (B, text_dim) -> (B, image_features)."""
        params = self.film(text).split([2 * c for c in self.filmed], dim=1) \
            if self.film is not None else ()
        x = image
        for k, (conv, norm) in enumerate(zip(self.convs, self.norms, strict=True)):
            x = norm(conv(x))
            if self.film is not None and k >= 1:
                gamma, beta = params[k - 1].chunk(2, dim=1)
                x = x * (1 + gamma[:, :, None, None]) + beta[:, :, None, None]
            x = functional.relu(x)
        return functional.relu(self.out(x.flatten(1)))


class BCPolicy(nn.Module):
    """The behaviour-cloning network (see the module docstring for inputs and outputs)."""

    proprio_mean: torch.Tensor
    proprio_std: torch.Tensor
    action_mean: torch.Tensor
    action_std: torch.Tensor

    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Embedding(cfg.vocab_size, cfg.text_dim, padding_idx=PAD_ID)
        self.table = Encoder(cfg)
        self.wrist = Encoder(cfg)
        self.proprio = nn.Sequential(nn.Linear(cfg.proprio_dim, cfg.proprio_hidden), nn.ReLU(),
                                     nn.Linear(cfg.proprio_hidden, cfg.proprio_hidden), nn.ReLU())
        fused = 2 * cfg.image_features + cfg.text_dim + cfg.proprio_hidden
        self.head = nn.Sequential(nn.Linear(fused, cfg.head_hidden), nn.ReLU(),
                                  nn.Linear(cfg.head_hidden, cfg.head_hidden), nn.ReLU(),
                                  nn.Linear(cfg.head_hidden, cfg.chunk * ACTION_DIM))
        self.register_buffer("proprio_mean", torch.zeros(cfg.proprio_dim))
        self.register_buffer("proprio_std", torch.ones(cfg.proprio_dim))
        self.register_buffer("action_mean", torch.zeros(CONTINUOUS))
        self.register_buffer("action_std", torch.ones(CONTINUOUS))

    def set_normalisation(self, proprio_mean: torch.Tensor, proprio_std: torch.Tensor,
                          action_mean: torch.Tensor, action_std: torch.Tensor) -> None:
        """Store dataset statistics (std values must be positive)."""
        for name, v, n in (("proprio_mean", proprio_mean, self.cfg.proprio_dim),
                           ("proprio_std", proprio_std, self.cfg.proprio_dim),
                           ("action_mean", action_mean, CONTINUOUS),
                           ("action_std", action_std, CONTINUOUS)):
            v = torch.as_tensor(v, dtype=torch.float32)
            if v.shape != (n,) or not torch.isfinite(v).all():
                raise PolicyError(f"{name} must be {n} finite values, got shape {tuple(v.shape)}")
            if name.endswith("std") and not (v > 0).all():
                raise PolicyError(f"{name} must be positive")
            getattr(self, name).copy_(v)

    def text_features(self, tokens: torch.Tensor) -> torch.Tensor:
        """Mean of the token embeddings, padding excluded: (B, L) -> (B, text_dim)."""
        mask = (tokens != PAD_ID).unsqueeze(-1).float()
        return (self.embed(tokens) * mask).sum(1) / mask.sum(1).clamp(min=1.0)

    def forward(self, table: torch.Tensor, wrist: torch.Tensor, proprio: torch.Tensor,
                tokens: torch.Tensor) -> torch.Tensor:
        """uint8 images, raw proprio and token ids -> (B, chunk, 7): normalised continuous
        fields and the gripper logit."""
        text = self.text_features(tokens)
        t = self.table(table.float() / 255.0 - 0.5, text)
        w = self.wrist(wrist.float() / 255.0 - 0.5, text)
        p = self.proprio((proprio.float() - self.proprio_mean) / self.proprio_std)
        out = self.head(torch.cat([t, w, text, p], dim=1))
        return out.view(-1, self.cfg.chunk, ACTION_DIM)

    def denormalise(self, out: torch.Tensor) -> torch.Tensor:
        """Network output -> physical actions (continuous fields; gripper probability of open)."""
        cont = out[..., :CONTINUOUS] * self.action_std + self.action_mean
        return torch.cat([cont, torch.sigmoid(out[..., CONTINUOUS:])], dim=-1)


def parameter_count(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
