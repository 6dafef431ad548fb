"""`craft demo`: what the tool does, step by step, on the embedded PyBullet sim
(configs/demo.yaml); OUT/report.md shows every figure."""

from __future__ import annotations

import argparse
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DEMO_CONFIG = REPO / "configs" / "demo.yaml"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser("demo", help="collect, inspect, mix, train, evaluate, replay, export and "
                                    "compare on the PyBullet sim, with a report")
    p.add_argument("--out", type=Path, default=Path("bags/demo"),
                   help="output directory (an existing one is resumed)")
    p.add_argument("--config", type=Path, default=DEMO_CONFIG)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run (or resume) the demo; one line per step, then where the report is."""
    from runs.demo import run_demo
    from runs.demo_config import DemoConfig
    from runs.pool import LocalPool

    config = DemoConfig.load(args.config)
    report = run_demo(config, args.out, LocalPool(config.workers), repo=REPO)
    print(f"[demo] report with every figure: {args.out / 'report.md'} "
          f"({report.total_wall_s / 60:.1f} min of steps)")
    return 0
