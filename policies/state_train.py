"""Training the state + detection policy: a fixed number of optimiser steps, seeded, resumable.

Every arm of an experiment trains the same number of steps whatever its data size (no confound
between arms), with linear warm-up then cosine decay of the learning rate, and the checkpoint
used is the final one (RUN/best.pt = the last step: a rule that does not look at which arm it
is). Batch k is drawn from a generator seeded by (seed, k), with probability proportional to
each step's weight (its segment's repeat count in the mixture), so a resumed run draws exactly
the batches an uninterrupted one would. Loss: L1 on the normalised pose fields plus binary
cross-entropy on the gripper, both masked on padding past an episode's end.

Augmentation. (0) Half the instruction's words are dropped in each sample, so that no
episode's template can serve as a key to memorise its trajectory. (1) The covariate shift of
closed loop: the observed TCP position is perturbed by Gaussian noise and the labels are
corrected by the same offset, so the policy learns to return to the demonstrated path instead
of only following it. (2) Translation: before the grasp, reaching the target depends on where
the target is relative to the hand, not on where both are on the table; a random horizontal
shift of hand and target together (labels are relative, so they stay) makes a few dozen
demonstrations cover the table. (3) Rotation about the target: the same samples may also be
turned about the vertical axis through the target (hand position, hand orientation and the
relative labels together, uniform within yaw_deg), so that the few hand yaws and approach sides
of the demonstrations do not become the only ones the policy can finish a grasp from; valid for
the symmetric objects of the study, as the state holds no object yaw. Label steps after the
gripper closes (the way to the box does depend on the workspace) are masked in moved samples.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch.nn import functional

from craft_ros.mixing.state_cache import StateCache, ensure_state_cache
from craft_ros.mixing.states import StepConfig
from policies import training
from policies.runtime import read_checkpoint
from policies.state_policy import CONTINUOUS, STATE_FORMAT, StateBCPolicy, StatePolicyConfig
from policies.tokenizer import PAD_ID, Tokenizer
from policies.training import TrainError, TrainProgress

STD_FLOOR = 1e-3


@dataclass(frozen=True)
class StateTrainConfig:
    """Hyper-parameters (the same for every arm of an experiment)."""

    steps: int = 6000
    batch_size: int = 256
    lr: float = 1e-3
    warmup: int = 200
    weight_decay: float = 1e-4
    pos_noise_m: float = 0.01
    shift_m: float = 0.12  # horizontal translation augmentation before the grasp (uniform)
    shift_fraction: float = 0.75  # of pre-grasp samples shifted and/or turned
    yaw_deg: float = 180.0  # rotation about the target of those samples (uniform +-)
    word_dropout: float = 0.5  # instruction words dropped per sample: no template as a key
    checkpoint_every: int = 1000
    seed: int = 0
    val_fraction: float = 0.1

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch_size < 1 or not self.lr > 0:
            raise TrainError(f"need steps >= 1, batch size >= 1, lr > 0, got {self.steps}, "
                             f"{self.batch_size}, {self.lr}")
        if self.warmup < 0 or self.pos_noise_m < 0 or self.checkpoint_every < 1:
            raise TrainError("need warmup >= 0, pos_noise_m >= 0, checkpoint_every >= 1")
        if self.shift_m < 0 or not 0 <= self.shift_fraction <= 1 \
                or not 0 <= self.word_dropout < 1:
            raise TrainError("need shift_m >= 0, shift_fraction in [0, 1] and "
                             "word_dropout in [0, 1)")
        if not 0 <= self.val_fraction < 0.5:
            raise TrainError(f"val_fraction must be in [0, 0.5), got {self.val_fraction}")
        if not 0 <= self.yaw_deg <= 180:
            raise TrainError(f"yaw_deg must be in [0, 180], got {self.yaw_deg}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dict(self.__dict__)


def learning_rate(step: int, cfg: StateTrainConfig) -> float:
    """Linear warm-up to lr, then cosine decay to 5% of it at the last step."""
    if step < cfg.warmup:
        return cfg.lr * (step + 1) / cfg.warmup
    frac = (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup)
    return cfg.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(frac, 1.0))))


class _Data:
    """Training tensors of a state cache."""

    def __init__(self, cache: StateCache, tokenizer: Tokenizer, rows: NDArray[np.int64]) -> None:
        self.obs = torch.from_numpy(np.asarray(cache["obs"][rows], np.float32))
        self.actions = torch.from_numpy(np.asarray(cache["actions"][rows], np.float32))
        self.mask = torch.from_numpy(np.asarray(cache["mask"][rows], np.bool_))
        self.pregrasp = torch.from_numpy(np.asarray(cache["pregrasp"][rows], np.bool_))
        episode = np.asarray(cache["episode"][rows], np.int64)
        texts = [ep["instruction"] for ep in cache.index["episodes"]]
        tokens = tokenizer.batch(texts)
        self.tokens = tokens[torch.from_numpy(episode)]
        w = np.asarray(cache["weight"][rows], np.float64) * self.mask.numpy().any(axis=1)
        self.p = torch.from_numpy(w / w.sum()) if w.sum() > 0 else None

    def __len__(self) -> int:
        return len(self.obs)


def _loss(model: StateBCPolicy, obs: torch.Tensor, tokens: torch.Tensor, actions: torch.Tensor,
          mask: torch.Tensor) -> torch.Tensor:
    out = model(obs, tokens)
    m = mask.float()
    denom = m.sum().clamp(min=1.0)
    cont = (actions[..., :CONTINUOUS] - model.action_mean) / model.action_std
    l1 = (functional.l1_loss(out[..., :CONTINUOUS], cont, reduction="none").mean(-1) * m).sum()
    bce = (functional.binary_cross_entropy_with_logits(
        out[..., CONTINUOUS], actions[..., CONTINUOUS], reduction="none") * m).sum()
    return (l1 + bce) / denom


def _perturb(obs: torch.Tensor, actions: torch.Tensor, sigma: float,
             g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Shift the observed TCP by noise; the future poses stay put, so labels shift back."""
    if sigma <= 0:
        return obs, actions
    eps = torch.randn((len(obs), 3), generator=g) * sigma
    obs = obs.clone()
    obs[:, 0:3] += eps
    obs[:, 13:16] -= eps  # target minus TCP
    actions = actions.clone()
    actions[..., 0:3] -= eps[:, None, :]
    return obs, actions


def _rotate_z(v: torch.Tensor, c: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """(n, ..., 3) vectors turned about z by the angles with cosines c and sines s, (n,)."""
    shape = (len(v),) + (1,) * (v.dim() - 2)
    c, s = c.view(shape), s.view(shape)
    x, y = v[..., 0], v[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y, v[..., 2]], dim=-1)


def _relocate(obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor,
              pregrasp: torch.Tensor, cfg: StateTrainConfig,
              g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Move hand and target together before the grasp: turned about the target, then shifted
    (see the module docstring). Returns observations, labels and the label mask."""
    if (cfg.shift_m <= 0 and cfg.yaw_deg <= 0) or cfg.shift_fraction <= 0:
        return obs, actions, mask
    n = len(obs)
    pick = pregrasp & (torch.rand(n, generator=g) < cfg.shift_fraction)
    delta = (torch.rand((n, 2), generator=g) * 2 - 1) * cfg.shift_m * pick[:, None]
    obs = obs.clone()
    if cfg.yaw_deg > 0:
        theta = (torch.rand(n, generator=g) * 2 - 1) * math.radians(cfg.yaw_deg) * pick
        c, s = torch.cos(theta), torch.sin(theta)
        target = obs[:, 10:13]
        obs[:, 0:3] = target + _rotate_z(obs[:, 0:3] - target, c, s)
        obs[:, 3:6] = _rotate_z(obs[:, 3:6], c, s)  # the TCP's x and y axes
        obs[:, 6:9] = _rotate_z(obs[:, 6:9], c, s)
        obs[:, 13:16] = _rotate_z(obs[:, 13:16], c, s)  # target minus TCP
        actions = actions.clone()
        # World-frame displacements and rotation vectors (R_fut R_now^T) both turn with Rz.
        actions[..., 0:3] = _rotate_z(actions[..., 0:3], c, s)
        actions[..., 3:6] = _rotate_z(actions[..., 3:6], c, s)
    obs[:, 0:2] += delta
    obs[:, 10:12] += delta
    # After the close, the chunk heads for the box, which did not move: drop those labels.
    closed = torch.cumsum((actions[..., 6] < 0.5).int(), dim=1) > 0
    lifted = torch.cumsum(closed.int(), dim=1) > 3  # keep the close and the start of the lift
    return obs, actions, mask & ~(pick[:, None] & lifted)


@dataclass(frozen=True)
class StateTrainResult:
    """Outcome of train_state."""

    out_dir: Path
    steps: int
    train_loss: float
    val_loss: float | None
    wall_seconds: float
    train_steps: int  # policy steps (samples) in the training episodes


def train_state(mix_dir: Path, out_dir: Path, cfg: StateTrainConfig,
                step_config: StepConfig | None = None,
                policy_config: StatePolicyConfig | None = None, resume: bool = False,
                progress: TrainProgress | Callable[[str], None] | None = None,
                episode_store: Path | None = None) -> StateTrainResult:
    """Train (or resume) a state policy on MIX for cfg.steps optimiser steps (out_dir and
    resume as for train(); episode_store: see ensure_state_cache)."""
    t_start = time.perf_counter()
    report = training.as_progress(progress)
    mix_dir, out_dir = Path(mix_dir), Path(out_dir)
    last = out_dir / training.LAST
    ckpt = read_checkpoint(last, STATE_FORMAT, ()) if training.check_out_dir(out_dir, resume) \
        else None
    if ckpt is not None and ckpt.get("train_config") != cfg.to_dict():
        raise TrainError(f"{last}: the run was started with other settings "
                         f"({ckpt.get('train_config')})")
    steps_cfg = StepConfig.from_dict(ckpt["step_config"]) if ckpt else (step_config or StepConfig())
    cache = ensure_state_cache(mix_dir, steps_cfg, report.line, episode_store=episode_store)
    tokenizer = Tokenizer(ckpt["vocab"]) if ckpt else Tokenizer()
    episodes = cache.index["episodes"]
    train_eps, val = training.split_episodes(len(episodes), cfg.seed, cfg.val_fraction)
    ep_of = np.asarray(cache["episode"], np.int64)
    train_rows = np.flatnonzero(~np.isin(ep_of, val))
    val_rows = np.flatnonzero(np.isin(ep_of, val))
    data = _Data(cache, tokenizer, train_rows)
    if data.p is None:
        raise TrainError(f"{mix_dir}: no training steps with labels")
    val_data = _Data(cache, tokenizer, val_rows) if len(val_rows) else None
    base = StatePolicyConfig.from_dict(ckpt["config"]) if ckpt else (
        policy_config or StatePolicyConfig())
    pcfg = StatePolicyConfig(**{**base.to_dict(), "chunk": steps_cfg.chunk,
                                "vocab_size": len(tokenizer)})
    torch.manual_seed(cfg.seed)
    model = StateBCPolicy(pcfg)
    if ckpt is None:
        om, os_ = training.normalisation(data.obs.numpy(), STD_FLOOR)
        am, as_ = training.normalisation(data.actions.numpy()[..., :CONTINUOUS], STD_FLOOR)
        model.set_normalisation(om, os_, am, as_)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    start = 0
    history: list[list[float]] = []  # [step, train loss, val loss or nan]
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        start = int(ckpt["step"])
        history = [list(map(float, h)) for h in ckpt["history"]]
    report.line(f"train: {len(data)} steps from {len(train_eps)} episodes "
                f"({len(val_rows)} validation steps from {len(val)}), {cfg.steps} optimiser "
                f"steps, batch {cfg.batch_size}")
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = {"format": STATE_FORMAT, "kind": "state", "config": pcfg.to_dict(),
            "step_config": steps_cfg.to_dict(), "train_config": cfg.to_dict(),
            "vocab": list(tokenizer.vocab), "mix_dir": str(mix_dir.resolve()),
            "cache_key": cache.index["key"], "obs_fields": cache.index["obs_fields"]}
    running = float("nan")
    model.train()
    for step in range(start, cfg.steps):
        g = torch.Generator().manual_seed(training.stream_seeds(cfg.seed, step, 1)[0])
        idx = torch.multinomial(data.p, cfg.batch_size, replacement=True, generator=g)
        obs, acts = _perturb(data.obs[idx], data.actions[idx], cfg.pos_noise_m, g)
        obs, acts, mask = _relocate(obs, acts, data.mask[idx], data.pregrasp[idx], cfg, g)
        for group in opt.param_groups:
            group["lr"] = learning_rate(step, cfg)
        tokens = data.tokens[idx]
        if cfg.word_dropout > 0:
            drop = torch.rand(tokens.shape, generator=g) < cfg.word_dropout
            tokens = tokens.masked_fill(drop, PAD_ID)
        lv = training.optimiser_step(model, opt, _loss(model, obs, tokens, acts, mask))
        running = lv if math.isnan(running) else 0.98 * running + 0.02 * lv
        done = step + 1
        report.batch("train", done, cfg.steps, running)
        if done % cfg.checkpoint_every == 0 or done == cfg.steps:
            vl = _evaluate(model, val_data)
            history.append([done, running, float("nan") if vl is None else vl])
            training.save_progress(out_dir, f"step_{done:06d}.pt", {
                **meta, "step": done, "model": model.state_dict(),
                "optimizer": opt.state_dict(), "history": history})
            report.line(f"step {done}/{cfg.steps}: train {running:.4f}"
                        + ("" if vl is None else f" val {vl:.4f}"))
    final = read_checkpoint(last, STATE_FORMAT, ())
    training.save_checkpoint(out_dir / training.BEST,
                             {k: v for k, v in final.items() if k != "optimizer"})
    wall = time.perf_counter() - t_start
    vals = [h[2] for h in history if not math.isnan(h[2])]
    training.write_summary(out_dir, {
        **{k: v for k, v in meta.items() if k != "vocab"}, "history": history,
        "train_steps": len(data), "val_steps": len(val_rows), "wall_seconds": round(wall, 1),
        "checkpoint_rule": "final step"})
    training.plot_losses(out_dir / training.LOSS_PNG, [h[0] for h in history],
                         [h[1] for h in history], [h[2] for h in history], "optimiser step",
                         "masked L1 + BCE", train_label="train (running)")
    return StateTrainResult(out_dir, cfg.steps, history[-1][1] if history else float("nan"),
                            vals[-1] if vals else None, wall, len(data))


@torch.no_grad()
def _evaluate(model: StateBCPolicy, data: _Data | None) -> float | None:
    if data is None or len(data) == 0:
        return None
    model.eval()
    total = 0.0
    for a in range(0, len(data), 1024):
        sl = slice(a, a + 1024)
        total += float(_loss(model, data.obs[sl], data.tokens[sl], data.actions[sl],
                             data.mask[sl])) * len(data.obs[sl])
    model.train()
    return total / len(data)
