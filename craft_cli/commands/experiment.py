"""`craft experiment CONFIG`: w/o SRP vs w/ SRP vs upper bound, end to end."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser("experiment",
                       help="the paper's SRP study: N1 sweep, mixture curve, novel target")
    p.add_argument("config", type=Path, help="experiment YAML (see configs/)")
    p.add_argument("--out", type=Path, default=None, help="default: bags/experiments/NAME")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run or resume the experiment and print its table."""
    from runs.experiment import run_experiment
    from runs.experiment_config import ExperimentConfig
    from runs.pool import LocalPool
    from runs.study import results_table

    config = ExperimentConfig.load(args.config)
    out = args.out or Path("bags/experiments") / config.name
    results = run_experiment(config, out, LocalPool(config.workers))
    print(results_table(results))
    plots = ", ".join(str(out / f) for f in ("sweep.png", "mixture.png", "novel.png")
                      if (out / f).exists())
    print(f"results: {out / 'results.json'}, plots: {plots}, wall {results['wall_s']} s")
    return 0
