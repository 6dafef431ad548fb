"""`craft train`: behaviour-cloning training on a mixture, checkpointed per epoch, resumable."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser(
        "train", help="train a policy on a mixture",
        description="Behaviour cloning on MIX's cache (built first if missing or stale): "
        "table and wrist images, proprioception and instruction -> action chunk. Writes "
        "RUN/checkpoints/epoch_XXX.pt, RUN/last.pt, RUN/best.pt (lowest validation loss), "
        "RUN/train.json and RUN/loss.png; --resume continues RUN exactly.")
    p.add_argument("mix", type=Path, metavar="MIX", help="mix directory (craft mix --out)")
    p.add_argument("--out", type=Path, required=True, metavar="RUN", help="run directory")
    p.add_argument("--epochs", type=int, default=10,
                   help="total epochs (default 10; with --resume, the new total)")
    p.add_argument("--resume", action="store_true", help="continue RUN from RUN/last.pt")
    p.add_argument("--seed", type=int, help="seed (default 0; on resume the run's)")
    p.add_argument("--batch-size", type=int, help="batch size (default 64; on resume the run's)")
    p.add_argument("--lr", type=float, help="learning rate (default 1e-3; on resume the run's)")
    p.add_argument("--threads", type=int,
                   help="torch threads (default: torch's choice, one per core)")
    p.add_argument("--policy", choices=["state", "vision"], default="state",
                   help="state: TCP pose + last gripper command + detected target + "
                        "instruction, an MLP (the CPU default); vision: both cameras + "
                        "proprioception, CNNs")
    p.add_argument("--steps", type=int, default=6000,
                   help="state policy: optimiser steps (the same for every arm; default 6000)")
    p.add_argument("--srp-tail-min", type=int, default=0, metavar="K",
                   help="state policy: leave out the SRP-only episodes' steps with fewer than K "
                        "of their chunk labels inside the episode (their arrival at g_app); "
                        "default 0 keeps them")
    p.add_argument("--shift-m", type=float, default=0.12, metavar="M",
                   help="state policy: pre-grasp translation augmentation, hand and target "
                        "shifted together by up to M metres (default 0.12; 0 turns it off)")
    p.add_argument("--yaw-deg", type=float, default=180.0, metavar="D",
                   help="state policy: pre-grasp rotation augmentation, hand and target turned "
                        "together about the target by up to D degrees (0..180; default 180; "
                        "0 turns it off)")
    p.add_argument("--val-fraction", type=float, default=0.1, metavar="F",
                   help="state policy: episodes held out for the validation loss (default 0.1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train and print the final losses."""
    # torch is imported here, not when the parser is built: every other command starts
    # without it (seconds per `craft` run).
    from policies.train import train
    from policies.training import BEST, LOSS_PNG, TRAIN_JSON, StderrProgress, TrainError

    if args.threads is not None:
        if args.threads < 1:
            raise TrainError(f"--threads must be >= 1, got {args.threads}")
        import torch

        torch.set_num_threads(args.threads)
    if args.policy == "state":
        return run_state(args)
    result = train(args.mix, args.out, epochs=args.epochs, resume=args.resume, seed=args.seed,
                   batch_size=args.batch_size, lr=args.lr, progress=StderrProgress())
    if not result.train_loss:
        print(f"{args.out}: no epochs trained")
        return 0
    print(f"trained {result.epochs} epoch(s) in {result.wall_seconds:.1f} s: "
          f"train loss {result.train_loss[-1]:.4f}, val loss {result.val_loss[-1]:.4f}; "
          f"best epoch {result.best_epoch} (val {result.best_val_loss:.4f})")
    print(f"wrote {args.out / BEST}, {args.out / TRAIN_JSON}, {args.out / LOSS_PNG}")
    return 0


def run_state(args: argparse.Namespace) -> int:
    """Train the state + detection policy."""
    from craft_ros.mixing.states import StepConfig
    from policies.state_train import StateTrainConfig, train_state
    from policies.training import BEST, LOSS_PNG, TRAIN_JSON, StderrProgress

    cfg = StateTrainConfig(steps=args.steps, seed=args.seed or 0,
                           batch_size=args.batch_size or 256, lr=args.lr or 1e-3,
                           shift_m=args.shift_m, yaw_deg=args.yaw_deg,
                           val_fraction=args.val_fraction)
    result = train_state(args.mix, args.out, cfg, StepConfig(srp_tail_min=args.srp_tail_min),
                         resume=args.resume, progress=StderrProgress())
    val = "-" if result.val_loss is None else f"{result.val_loss:.4f}"
    print(f"trained {result.steps} steps in {result.wall_seconds:.1f} s on {result.train_steps} "
          f"policy steps: train loss {result.train_loss:.4f}, val loss {val}")
    print(f"wrote {args.out / BEST} (the final step), {args.out / TRAIN_JSON}, "
          f"{args.out / LOSS_PNG}")
    return 0
