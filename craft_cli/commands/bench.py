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
    r = bsub.add_parser("record", help="recorder throughput and loss vs the raw-writer bound")
    r.add_argument("--seconds", type=float, default=10.0, help="sim seconds of the episode")
    r.add_argument("--no-cameras", action="store_true",
                   help="cameras off: the sim runs ~15x real time, stressing message rate")
    r.add_argument("--out", type=Path, default=Path("bags/bench"), help="directory for JSON")
    r.set_defaults(func=run_record)
    col = bsub.add_parser("collect", help="episodes per wall-minute and the wall-time split")
    col.add_argument("--mode", choices=["full"], default="full")
    col.add_argument("--episodes", type=int, default=5)
    col.add_argument("--seed", type=int, default=500)
    col.add_argument("--out", type=Path, default=Path("bags/bench"), help="directory for JSON")
    col.set_defaults(func=run_collect)
    det = bsub.add_parser("detect", help="detector 3-D error against ground truth")
    det.add_argument("--scenes", type=int, default=200)
    det.add_argument("--splits", default="test,zeroshot", help="comma-separated splits")
    det.add_argument("--out", type=Path, default=Path("bags/bench"), help="directory for JSON")
    det.set_defaults(func=run_detect)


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


def run_record(args: argparse.Namespace) -> int:
    """Run the recorder benchmark."""
    from craft_cli.benchmarks.record import bench_record

    name = "record_nocam" if args.no_cameras else "record"
    write_result(args.out, name, bench_record(args.seconds, cameras=not args.no_cameras))
    return 0


def run_collect(args: argparse.Namespace) -> int:
    """Run the collection benchmark."""
    from craft_cli.benchmarks.collect import bench_collect
    from craft_ros.types import EpisodeKind

    result = bench_collect(EpisodeKind(args.mode), args.episodes, args.seed)
    write_result(args.out, f"collect_{args.mode}", result)
    return 0


def run_detect(args: argparse.Namespace) -> int:
    """Run the detector benchmark on each split."""
    from craft_ros.types import Split
    from sim_bridge.detect_eval import evaluate_detector

    results = {s: evaluate_detector(args.scenes, Split(s.strip()))
               for s in args.splits.split(",") if s.strip()}
    write_result(args.out, "detect", {"benchmark": "detect", "splits": results})
    return 0
