"""`craft bench ...`: benchmarks that print and write JSON."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand group."""
    p = sub.add_parser("bench", help="benchmarks (JSON out)")
    bsub = p.add_subparsers(dest="bench", metavar="BENCH", required=True)
    s = bsub.add_parser("sim", help="sim-seconds per wall-second, cameras off and on; render time")
    s.add_argument("--seconds", type=float, default=5.0, help="sim seconds per measurement")
    s.add_argument("--width", type=int, default=128)
    s.add_argument("--height", type=int, default=128)
    s.add_argument("--out", type=Path, default=Path("bags/bench"), help="directory for JSON")
    s.set_defaults(func=run_sim)


def write_result(out_dir: Path, name: str, result: dict[str, Any]) -> Path:
    """Print a benchmark result and write it to out_dir/name.json."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.json"
    text = json.dumps(result, indent=2, sort_keys=True)
    path.write_text(text + "\n")
    print(text)
    print(f"wrote {path}")
    return path


def run_sim(args: argparse.Namespace) -> int:
    """Run the sim benchmark."""
    from sim_bridge.bench import bench_sim

    write_result(args.out, "sim", bench_sim(args.seconds, args.width, args.height))
    return 0
