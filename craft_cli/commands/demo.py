"""`craft demo`: the main job end to end on the embedded PyBullet sim (configs/demo.yaml)."""

from __future__ import annotations

import argparse
from pathlib import Path

DEMO_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "demo.yaml"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser("demo", help="collect, mix, train and evaluate on the PyBullet sim")
    p.add_argument("--out", type=Path, default=Path("bags/demo"),
                   help="output directory (an existing one is resumed)")
    p.add_argument("--config", type=Path, default=DEMO_CONFIG)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run (or resume) the demo experiment and print the success table."""
    from runs.experiment import run_experiment
    from runs.experiment_config import ExperimentConfig
    from runs.pool import LocalPool
    from runs.study import results_table

    config = ExperimentConfig.load(args.config)
    results = run_experiment(config, args.out, LocalPool(config.workers))
    print(results_table(results))
    print(f"bags, manifests, checkpoints and plots under {args.out}/ "
          f"(N1 sweep plot: {args.out / 'sweep.png'}); wall {results['wall_s']} s")
    return 0
