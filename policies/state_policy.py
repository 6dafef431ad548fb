"""The state + detection policy (the CPU default): an MLP from the state observation and the
instruction to a chunk of future hand poses and gripper commands.

Input: craft_ros.observation's vector (TCP pose, last gripper command, detected target) and the
instruction's token ids (mean embedding). Output (B, chunk, 7): per future step, the TCP pose
relative to now (dx, dy, dz, rotation vector; normalised per chunk step and field by the
training statistics held as buffers) and the gripper logit (sigmoid = probability of open).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import nn

from craft_ros.mixing.actions import ACTION_DIM
from craft_ros.observation import OBS_DIM
from policies.model import PolicyError
from policies.tokenizer import PAD_ID, default_vocab

STATE_FORMAT = "craft-state-policy/1"  # the checkpoint format of a state policy
CONTINUOUS = ACTION_DIM - 1


class StatePolicyConfigError(PolicyError, ValueError):
    """A StatePolicyConfig value is out of range."""


@dataclass(frozen=True)
class StatePolicyConfig:
    """Architecture of the state policy (validated on construction)."""

    chunk: int = 16
    obs_dim: int = OBS_DIM
    vocab_size: int = len(default_vocab())
    text_dim: int = 32
    hidden: int = 512
    layers: int = 3

    def __post_init__(self) -> None:
        if not 1 <= self.chunk <= 128:
            raise StatePolicyConfigError(f"chunk must be in [1..128], got {self.chunk}")
        if self.vocab_size < 2 or self.obs_dim < 1:
            raise StatePolicyConfigError("vocab_size must be >= 2 and obs_dim >= 1")
        if not 1 <= self.layers <= 8 or not 8 <= self.hidden <= 4096 \
                or not 1 <= self.text_dim <= 1024:
            raise StatePolicyConfigError(
                f"need layers in 1..8, hidden in 8..4096, text_dim in 1..1024, got "
                f"{self.layers}, {self.hidden}, {self.text_dim}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> StatePolicyConfig:
        """Inverse of to_dict."""
        try:
            return StatePolicyConfig(**{k: int(v) for k, v in d.items()})
        except (TypeError, ValueError) as e:
            if isinstance(e, StatePolicyConfigError):
                raise
            raise StatePolicyConfigError(f"bad state policy config {d!r}: {e}") from None


class StateBCPolicy(nn.Module):
    """The network (see the module docstring)."""

    obs_mean: torch.Tensor
    obs_std: torch.Tensor
    action_mean: torch.Tensor
    action_std: torch.Tensor

    def __init__(self, cfg: StatePolicyConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Embedding(cfg.vocab_size, cfg.text_dim, padding_idx=PAD_ID)
        layers: list[nn.Module] = []
        width = cfg.obs_dim + cfg.text_dim
        for _ in range(cfg.layers):
            layers += [nn.Linear(width, cfg.hidden), nn.LayerNorm(cfg.hidden), nn.GELU()]
            width = cfg.hidden
        layers.append(nn.Linear(width, cfg.chunk * ACTION_DIM))
        self.mlp = nn.Sequential(*layers)
        self.register_buffer("obs_mean", torch.zeros(cfg.obs_dim))
        self.register_buffer("obs_std", torch.ones(cfg.obs_dim))
        self.register_buffer("action_mean", torch.zeros(cfg.chunk, CONTINUOUS))
        self.register_buffer("action_std", torch.ones(cfg.chunk, CONTINUOUS))

    def set_normalisation(self, obs_mean: torch.Tensor, obs_std: torch.Tensor,
                          action_mean: torch.Tensor, action_std: torch.Tensor) -> None:
        """Store training statistics (stds positive)."""
        c = self.cfg
        for name, v, shape in (("obs_mean", obs_mean, (c.obs_dim,)),
                               ("obs_std", obs_std, (c.obs_dim,)),
                               ("action_mean", action_mean, (c.chunk, CONTINUOUS)),
                               ("action_std", action_std, (c.chunk, CONTINUOUS))):
            t = torch.as_tensor(v, dtype=torch.float32)
            if tuple(t.shape) != shape or not torch.isfinite(t).all():
                raise PolicyError(f"{name} must be {shape} finite values, got {tuple(t.shape)}")
            if name.endswith("std") and not (t > 0).all():
                raise PolicyError(f"{name} must be positive")
            getattr(self, name).copy_(t)

    def forward(self, obs: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """(B, obs_dim) raw observations, (B, L) token ids -> (B, chunk, 7) normalised pose
        fields and gripper logits."""
        mask = (tokens != PAD_ID).unsqueeze(-1).float()
        text = (self.embed(tokens) * mask).sum(1) / mask.sum(1).clamp(min=1.0)
        x = (obs.float() - self.obs_mean) / self.obs_std
        return self.mlp(torch.cat([x, text], dim=1)).view(-1, self.cfg.chunk, ACTION_DIM)

    def denormalise(self, out: torch.Tensor) -> torch.Tensor:
        """Network output -> physical units (gripper as the probability of open)."""
        cont = out[..., :CONTINUOUS] * self.action_std + self.action_mean
        return torch.cat([cont, torch.sigmoid(out[..., CONTINUOUS:])], dim=-1)
