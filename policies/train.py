"""Behaviour-cloning training on a mixture's cache: seeded, checkpointed per epoch, resumable.

The run directory is policies/training.py's: checkpoints/epoch_XXX.pt (one per epoch), last.pt,
best.pt (lowest validation loss), train.json (losses, wall time, split) and loss.png.
Validation is by episode (training.split_episodes: about 10%, at least one, seeded). The loss
is smooth L1 on the normalised continuous action fields plus binary cross-entropy on the
gripper. Every epoch reseeds from (seed, epoch), so a resumed run reproduces an uninterrupted
one exactly.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional
from torch.utils.data import DataLoader, RandomSampler, Sampler, Subset, WeightedRandomSampler

from craft_ros.mixing.cache import CacheConfig, open_cache
from craft_ros.types import Stage
from policies import training
from policies.dataset import MixDataset, stage_sample_weights
from policies.model import CONTINUOUS, BCPolicy, PolicyConfig, parameter_count
from policies.runtime import CHECKPOINT_FORMAT, read_checkpoint
from policies.tokenizer import Tokenizer
from policies.training import TrainError, TrainProgress

DEFAULTS: dict[str, Any] = {"seed": 0, "batch_size": 64, "lr": 1e-3}
VAL_FRACTION = 0.1
WEIGHT_DECAY = 1e-4
ACTION_STD_FLOOR = 1e-4
PROPRIO_STD_FLOOR = 1e-2


@dataclass(frozen=True)
class TrainResult:
    """Outcome of train()."""

    out_dir: Path
    epochs: int
    train_loss: tuple[float, ...]
    val_loss: tuple[float, ...]
    best_epoch: int
    best_val_loss: float
    wall_seconds: float
    parameters: int
    train_frames: int
    val_frames: int


def random_shift(images: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """Shift each (3, H, W) image by up to pad pixels (edges replicated)."""
    if pad <= 0:
        return images
    b, _, h, w = images.shape
    dy = torch.randint(-pad, pad + 1, (b, 1), generator=generator)
    dx = torch.randint(-pad, pad + 1, (b, 1), generator=generator)
    rows = (torch.arange(h)[None] + dy).clamp(0, h - 1)
    cols = (torch.arange(w)[None] + dx).clamp(0, w - 1)
    idx = torch.arange(b)[:, None, None]
    return images.permute(0, 2, 3, 1)[idx, rows[:, :, None], cols[:, None, :]] \
        .permute(0, 3, 1, 2).contiguous()


def _settle(name: str, given: Any, stored: Any) -> Any:
    if given is not None and stored is not None and given != stored:
        raise TrainError(f"--{name.replace('_', '-')} {given} differs from the resumed run's "
                         f"{stored}")
    return stored if stored is not None else (given if given is not None else DEFAULTS[name])


def _batch_loss(model: BCPolicy, batch: dict[str, Any], tokens: torch.Tensor,
                table: torch.Tensor, wrist: torch.Tensor) -> torch.Tensor:
    out = model(table, wrist, batch["proprio"], tokens)
    target = batch["actions"]
    cont = (target[..., :CONTINUOUS] - model.action_mean) / model.action_std
    return functional.smooth_l1_loss(out[..., :CONTINUOUS], cont) + \
        functional.binary_cross_entropy_with_logits(out[..., CONTINUOUS], target[..., CONTINUOUS])


def train(mix_dir: Path, out_dir: Path, epochs: int = 10, resume: bool = False,
          seed: int | None = None, batch_size: int | None = None, lr: float | None = None,
          stage_weights: Mapping[Stage, float] | None = None,
          progress: TrainProgress | Callable[[str], None] | None = None,
          config: PolicyConfig | None = None, shift_px: int = 4) -> TrainResult:
    """Train (or with resume, continue from out_dir/last.pt) up to `epochs` epochs in total.

    A new run needs out_dir absent or empty (TrainError otherwise); resume needs last.pt, or a
    directory without any checkpoint yet (then the run starts afresh).

    seed, batch_size and lr default to 0, 64 and 1e-3 (on resume: the run's; a differing
    explicit value is an error). stage_weights draws training stages in those proportions
    (with replacement); by default every training index is seen once per epoch. config sets
    the widths (image size, chunk and vocabulary come from the cache and tokenizer).
    """
    t_session = time.perf_counter()
    mix_dir, out_dir = Path(mix_dir), Path(out_dir)
    report = training.as_progress(progress)
    if epochs < 1:
        raise TrainError(f"--epochs must be >= 1, got {epochs}")
    last = out_dir / training.LAST
    ckpt = read_checkpoint(last) if training.check_out_dir(out_dir, resume) else None
    stored = ckpt["train"] if ckpt is not None else {}
    seed = int(_settle("seed", seed, stored.get("seed")))
    batch_size = int(_settle("batch_size", batch_size, stored.get("batch_size")))
    lr = float(_settle("lr", lr, stored.get("lr")))
    if ckpt is not None:
        weights = stored.get("stage_weights")
        given = {s.value: float(w) for s, w in stage_weights.items()} if stage_weights else None
        if stage_weights is not None and given != weights:
            raise TrainError(f"stage weights {given} differ from the resumed run's {weights}")
        stage_weights = {Stage(k): v for k, v in weights.items()} if weights else None
        shift_px = int(stored.get("shift_px", shift_px))
    if batch_size < 1 or not lr > 0:
        raise TrainError(f"need batch size >= 1 and lr > 0, got {batch_size} and {lr}")

    train_ds = MixDataset(mix_dir, progress=report.line)
    val_ds = MixDataset(mix_dir, repeats=False, rebuild=False)
    cache = open_cache(mix_dir)
    index = cache.index
    cache_cfg = CacheConfig.from_dict(index["config"])
    if ckpt is not None and ckpt["cache_key"] != index["key"]:
        raise TrainError(f"{mix_dir}: the mix's cache differs from the one {out_dir} was trained "
                         "on; start a new run")
    n_episodes = len(index["episodes"])
    # On resume, the run's own split (it may predate the shared rule).
    val_eps = [int(i) for i in stored.get("val_episode_index", [])] or \
        training.split_episodes(n_episodes, seed, VAL_FRACTION)[1]
    if not val_eps:
        raise TrainError(f"need at least 2 episodes (one for validation), the mix has "
                         f"{n_episodes}")
    val_set = set(val_eps)
    train_eps = [i for i in range(n_episodes) if i not in val_set]
    frame_episode = np.asarray(cache["episode"])
    train_pos = [i for i, f in enumerate(train_ds.indices) if int(frame_episode[f]) not in val_set]
    val_pos = [i for i, f in enumerate(val_ds.indices) if int(frame_episode[f]) in val_set]
    train_frames = train_ds.indices[train_pos]
    tokenizer = Tokenizer(ckpt["vocab"]) if ckpt is not None else Tokenizer()

    w, h = cache_cfg.image_size
    base = PolicyConfig.from_dict(ckpt["config"]) if ckpt is not None \
        else (config or PolicyConfig())
    cfg = replace(base, image_size=(w, h), chunk=cache_cfg.actions.chunk,
                  vocab_size=len(tokenizer))
    if ckpt is not None and config is not None and \
            replace(config, image_size=cfg.image_size, chunk=cfg.chunk,
                    vocab_size=cfg.vocab_size) != cfg:
        raise TrainError(f"the policy config differs from the resumed run's ({last})")
    torch.manual_seed(seed)
    model = BCPolicy(cfg)
    if ckpt is None:
        pm, ps = training.normalisation(np.asarray(cache["proprio"])[train_frames],
                               PROPRIO_STD_FLOOR)
        acts = np.asarray(cache["actions"])[train_frames][..., :CONTINUOUS].reshape(-1, CONTINUOUS)
        am, as_ = training.normalisation(acts, ACTION_STD_FLOOR)
        model.set_normalisation(pm, ps, am, as_)
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=WEIGHT_DECAY)
    history: dict[str, list[float]] = {"train_loss": [], "val_loss": [], "epoch_seconds": []}
    start, wall_before, best_epoch, best_val = 0, 0.0, 0, float("inf")
    if ckpt is not None:
        try:
            model.load_state_dict(ckpt["model"])
            optimizer.load_state_dict(ckpt["optimizer"])
        except (RuntimeError, ValueError, KeyError) as e:
            raise TrainError(f"{last}: cannot restore the run: {e}") from None
        training.set_rng_state(ckpt["rng"])
        history = {k: [float(v) for v in ckpt["history"][k]] for k in history}
        start, wall_before = int(ckpt["epoch"]), float(ckpt["wall_seconds"])
        best_epoch, best_val = int(ckpt["best_epoch"]), float(ckpt["best_val_loss"])

    n_params = parameter_count(model)
    train_subset = Subset(train_ds, train_pos)
    val_subset = Subset(val_ds, val_pos)
    try:
        weights_np = stage_sample_weights(train_ds.stages[train_pos], stage_weights) \
            if stage_weights else None
    except ValueError as e:
        named = {st.value: v for st, v in (stage_weights or {}).items()}
        raise TrainError(f"stage weights {named}: {e}") from None
    episodes = index["episodes"]
    meta = {
        "mix_dir": str(mix_dir.resolve()), "seed": seed, "batch_size": batch_size, "lr": lr,
        "weight_decay": WEIGHT_DECAY, "shift_px": shift_px,
        "stage_weights": {s.value: float(v) for s, v in stage_weights.items()}
        if stage_weights else None,
        "train_episodes": [episodes[i]["episode_id"] for i in train_eps],
        "val_episodes": [episodes[i]["episode_id"] for i in val_eps],
        "val_episode_index": val_eps, "train_frames": len(train_pos), "val_frames": len(val_pos),
    }
    report.line(f"train: {len(train_pos)} training indices from {len(train_eps)} episodes, "
                f"{len(val_pos)} validation frames from {len(val_eps)} episode(s); "
                f"{n_params} parameters; {cfg.image_size[0]}x{cfg.image_size[1]} images, "
                f"chunk {cfg.chunk}")
    if start >= epochs:
        report.line(f"train: {out_dir} has {start} epoch(s) already (asked for {epochs})")
    out_dir.mkdir(parents=True, exist_ok=True)
    token_cache: dict[str, list[int]] = {}

    def tokens_of(texts: Sequence[str]) -> torch.Tensor:
        for t in texts:
            if t not in token_cache:
                token_cache[t] = tokenizer.encode(t)
        rows = [token_cache[t] for t in texts]
        out = torch.zeros((len(rows), max([1, *map(len, rows)])), dtype=torch.int64)
        for i, r in enumerate(rows):
            out[i, : len(r)] = torch.tensor(r, dtype=torch.int64)
        return out

    for epoch in range(start + 1, epochs + 1):
        t0 = time.perf_counter()
        s_sampler, s_torch, s_aug = training.stream_seeds(seed, epoch, 3)
        torch.manual_seed(s_torch)
        sampler: Sampler[int]
        if weights_np is not None:
            sampler = WeightedRandomSampler(weights_np.tolist(), len(train_pos), replacement=True,
                                            generator=torch.Generator().manual_seed(s_sampler))
        else:
            sampler = RandomSampler(train_subset,
                                    generator=torch.Generator().manual_seed(s_sampler))
        loader = DataLoader(train_subset, batch_size=batch_size, sampler=sampler)
        g_aug = torch.Generator().manual_seed(s_aug)
        model.train()
        total, count = 0.0, 0
        n_batches = len(loader)
        for k, batch in enumerate(loader):
            table = random_shift(batch["table"], shift_px, g_aug)
            wrist = random_shift(batch["wrist"], shift_px, g_aug)
            loss = _batch_loss(model, batch, tokens_of(batch["instruction"]), table, wrist)
            n = len(batch["instruction"])
            total += training.optimiser_step(model, optimizer, loss) * n
            count += n
            report.batch(f"epoch {epoch}/{epochs}", k + 1, n_batches, total / count)
        train_loss = total / max(count, 1)
        val_loss = evaluate(model, val_subset, max(batch_size, 128), tokens_of)
        dt = time.perf_counter() - t0
        history["train_loss"].append(train_loss)
        history["val_loss"].append(val_loss)
        history["epoch_seconds"].append(dt)
        if val_loss < best_val:
            best_epoch, best_val = epoch, val_loss
        wall = wall_before + time.perf_counter() - t_session
        payload = {
            "format": CHECKPOINT_FORMAT, "epoch": epoch, "model": model.state_dict(),
            "optimizer": optimizer.state_dict(), "rng": training.rng_state(),
            "config": cfg.to_dict(), "vocab": list(tokenizer.vocab), "normalisation": {
                "proprio_mean": model.proprio_mean.tolist(),
                "proprio_std": model.proprio_std.tolist(),
                "action_mean": model.action_mean.tolist(),
                "action_std": model.action_std.tolist()},
            "cache_config": index["config"], "cache_key": index["key"],
            "action_fields": list(index["action_fields"]),
            "proprio_fields": list(index["proprio_fields"]), "train": meta,
            "history": history, "train_loss": train_loss, "val_loss": val_loss,
            "best_epoch": best_epoch, "best_val_loss": best_val, "wall_seconds": wall,
        }
        training.save_progress(out_dir, f"epoch_{epoch:03d}.pt", payload)
        if best_epoch == epoch:
            training.save_checkpoint(out_dir / training.BEST, payload)
        _write_summary(out_dir, history, best_epoch, best_val, wall, n_params, cfg, meta,
                       index["config"])
        training.plot_losses(out_dir / training.LOSS_PNG, range(1, len(history["train_loss"]) + 1),
                    history["train_loss"], history["val_loss"], "epoch",
                    "loss (smooth L1 + BCE)", title=f"{mix_dir.name} -> {out_dir.name}",
                    mark_best=True)
        report.line(f"epoch {epoch}/{epochs}: train {train_loss:.4f} val {val_loss:.4f} "
                    f"({dt:.1f} s){' *best' if best_epoch == epoch else ''}")
    wall = wall_before + time.perf_counter() - t_session
    if start < epochs:
        _write_summary(out_dir, history, best_epoch, best_val, wall, n_params, cfg, meta,
                       index["config"])
    return TrainResult(out_dir, len(history["train_loss"]), tuple(history["train_loss"]),
                       tuple(history["val_loss"]), best_epoch, best_val, wall, n_params,
                       len(train_pos), len(val_pos))


@torch.no_grad()
def evaluate(model: BCPolicy, data: Subset[dict[str, Any]], batch_size: int,
             tokens_of: Callable[[Sequence[str]], torch.Tensor]) -> float:
    """Mean loss over a dataset (no augmentation), in evaluation mode."""
    model.eval()
    total, count = 0.0, 0
    for batch in DataLoader(data, batch_size=batch_size, shuffle=False):
        loss = _batch_loss(model, batch, tokens_of(batch["instruction"]), batch["table"],
                           batch["wrist"])
        n = len(batch["instruction"])
        total += float(loss.detach()) * n
        count += n
    model.train()
    return total / max(count, 1)


def _write_summary(out_dir: Path, history: dict[str, list[float]], best_epoch: int,
                   best_val: float, wall: float, n_params: int, cfg: PolicyConfig,
                   meta: dict[str, Any], cache_config: dict[str, Any]) -> None:
    training.write_summary(out_dir, {
        "epochs": len(history["train_loss"]), "train_loss": history["train_loss"],
        "val_loss": history["val_loss"], "epoch_seconds": history["epoch_seconds"],
        "best_epoch": best_epoch, "best_val_loss": best_val, "wall_seconds": wall,
        "parameters": n_params, "config": cfg.to_dict(), "cache_config": cache_config,
        "torch_threads": torch.get_num_threads(), **meta,
    })
