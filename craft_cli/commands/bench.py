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
    r.add_argument("--compression", default="none,lz4,zstd", metavar="LIST",
                   help="comma-separated chunk compressions to compare in one run "
                        "(default none,lz4,zstd)")
    r.add_argument("--out", type=Path, default=Path("bags/bench"), help="directory for JSON")
    r.set_defaults(func=run_record)
    col = bsub.add_parser("collect", help="episodes per wall-minute and the wall-time split")
    col.add_argument("--mode", choices=["full", "srp", "both"], default="full",
                     help="both: full-stage and SRP-only side by side in one run")
    col.add_argument("--episodes", type=int, default=5)
    col.add_argument("--seed", type=int, default=500)
    col.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                     help="the local process pool against a Ray cluster (a local one unless "
                          "ADDRESS), the same episodes, in one run")
    col.add_argument("--workers", type=int, default=2,
                     help="with --ray: local graphs, and graphs per Ray node (default 2)")
    col.add_argument("--view", nargs="?", type=int, const=8765, default=None, metavar="PORT",
                     help="the same episodes without the live view, with it and no client, "
                          "and with a client watching every channel, in one run (default "
                          "port 8765); the viewer's CPU share from /proc")
    col.add_argument("--rounds", type=int, default=1,
                     help="with --view: rounds of without / with a client, the order "
                          "alternating (default 1)")
    col.add_argument("--out", type=Path, default=Path("bags/bench"), help="directory for JSON")
    col.set_defaults(func=run_collect)
    det = bsub.add_parser("detect", help="detector 3-D error against ground truth")
    det.add_argument("--scenes", type=int, default=200)
    det.add_argument("--splits", default="test,zeroshot", help="comma-separated splits")
    det.add_argument("--out", type=Path, default=Path("bags/bench"), help="directory for JSON")
    det.set_defaults(func=run_detect)
    ev = bsub.add_parser("eval", help="closed-loop trials per wall-minute through the ROS graph")
    ev.add_argument("run", type=Path, help="training run directory (or a .pt checkpoint)")
    ev.add_argument("--trials", type=int, default=20)
    ev.add_argument("--workers", type=int, default=2)
    ev.add_argument("--objects", default="", metavar="LIST")
    ev.add_argument("--max-trial-s", type=float, default=15.0)
    ev.add_argument("--with-bags", action="store_true",
                    help="also run with a recorder (one bag per trial), side by side")
    ev.add_argument("--out", type=Path, default=Path("bags/bench"), help="directory for JSON")
    ev.set_defaults(func=run_eval)
    mix = bsub.add_parser("mix", help="MB/s from bags to the training cache vs raw .mcap reads")
    mix.add_argument("--full", type=Path, nargs="+", required=True, metavar="DIR")
    mix.add_argument("--srp", type=Path, nargs="*", default=[], metavar="DIR")
    mix.add_argument("--image-size", type=int, nargs=2, default=(64, 64), metavar=("W", "H"))
    mix.add_argument("--out", type=Path, default=Path("bags/bench"), help="directory for JSON")
    mix.set_defaults(func=run_mix)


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
    from craft_ros.bags.writer import Compression
    from craft_ros.errors import ConfigError
    from runs.benchmarks.record import bench_record_modes

    names = [m.strip() for m in args.compression.split(",") if m.strip()]
    allowed = [m.value for m in Compression]
    bad = [m for m in names if m not in allowed]
    if bad or not names:
        raise ConfigError(f"--compression: {', '.join(bad) or 'empty'}; choose from "
                          f"{', '.join(allowed)}")
    modes = tuple(Compression(m) for m in dict.fromkeys(names))
    name = "record_nocam" if args.no_cameras else "record"
    write_result(args.out, name, bench_record_modes(modes, args.seconds,
                                                    cameras=not args.no_cameras))
    return 0


def run_collect(args: argparse.Namespace) -> int:
    """Run the collection benchmark."""
    from craft_ros.types import EpisodeKind
    from runs.benchmarks.collect import bench_collect_modes, bench_collect_ray, bench_collect_view

    if args.view is not None:
        from craft_ros.errors import ConfigError

        if args.mode == "both" or args.ray is not None:
            raise ConfigError("--view compares one mode on the local pool: --mode full or "
                              "--mode srp, without --ray")
        write_result(args.out, f"collect_view_{args.mode}", bench_collect_view(
            EpisodeKind(args.mode), args.episodes, args.seed, args.view, args.rounds))
        return 0
    if args.ray is not None:
        from craft_ros.errors import ConfigError

        if args.mode == "both":
            raise ConfigError("--ray compares one mode: --mode full or --mode srp")
        write_result(args.out, f"collect_ray_{args.mode}", bench_collect_ray(
            EpisodeKind(args.mode), args.episodes, args.seed, args.workers, args.ray or None))
        return 0
    modes = (EpisodeKind.FULL, EpisodeKind.SRP) if args.mode == "both" \
        else (EpisodeKind(args.mode),)
    write_result(args.out, f"collect_{args.mode}",
                 bench_collect_modes(modes, args.episodes, args.seed))
    return 0


def run_eval(args: argparse.Namespace) -> int:
    """Run the closed-loop evaluation benchmark."""
    from runs.benchmarks.eval import bench_eval

    objects = tuple(o.strip() for o in args.objects.split(",") if o.strip())
    runs = {"no_bags": bench_eval(args.run, args.trials, args.workers, objects, False,
                                  max_trial_s=args.max_trial_s)}
    if args.with_bags:
        runs["bags"] = bench_eval(args.run, args.trials, args.workers, objects, True,
                                  max_trial_s=args.max_trial_s)
    result: dict[str, Any] = {"benchmark": "eval", "run": str(args.run), **runs,
                              "goal_trials_per_min": 20}
    if "bags" in runs:
        result["bags_cost_ratio"] = round(
            runs["no_bags"]["trials_per_min"] / runs["bags"]["trials_per_min"], 2)
    write_result(args.out, "eval", result)
    return 0


def run_detect(args: argparse.Namespace) -> int:
    """Run the detector benchmark on each split."""
    from craft_ros.types import Split
    from sim_bridge.detect_eval import evaluate_detector

    results = {s: evaluate_detector(args.scenes, Split(s.strip()))
               for s in args.splits.split(",") if s.strip()}
    write_result(args.out, "detect", {"benchmark": "detect", "splits": results})
    return 0


def run_mix(args: argparse.Namespace) -> int:
    """Run the mixing benchmark."""
    from craft_ros.mixing.bench import bench_mix

    write_result(args.out, "mix", bench_mix(args.full, args.srp,
                                            image_size=tuple(args.image_size), repeats=3))
    return 0
