"""`craft collect`: record full-stage (or SRP) episodes with parallel graphs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from craft_cli.commands.launch import add_view_argument
from craft_ros.bags.writer import Compression
from craft_ros.grasp_planning import Approach, GraspSelection
from craft_ros.types import EpisodeKind, Split
from runs.collection import COLLECT_MODES

if TYPE_CHECKING:
    from runs.pool import WorkerPool


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser("collect", help="record episodes (one bag each) with W parallel graphs")
    p.add_argument("--mode", choices=[k.value for k in COLLECT_MODES], default="full")
    p.add_argument("--episodes", type=int, required=True, metavar="N")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--seed", type=int, default=0, help="first scene seed (default 0)")
    p.add_argument("--split", choices=[s.value for s in Split], default="train")
    p.add_argument("--objects", default="", metavar="LIST",
                   help="comma-separated target objects (default: every seen object)")
    p.add_argument("--workers", type=int, default=None, metavar="W",
                   help="parallel graphs on this machine, each on its own ROS domain (default 1)")
    p.add_argument("--approach", choices=[a.value for a in Approach],
                   default=Approach.RELAXED_LINEAR.value)
    p.add_argument("--grasps", choices=[g.value for g in GraspSelection],
                   default=GraspSelection.ANY.value,
                   help="which feasible grasp label a demo uses: any (random), top_down "
                        "(nearest the top-down grasp: unimodal demos of objects symmetric "
                        "about the vertical) or canonical (nearest each object's own "
                        "canonical grasp, craft_ros.canonical_grasps: unimodal demos of "
                        "every seen object)")
    p.add_argument("--grasp-cache", type=Path, default=Path("bags/grasp_cache"), metavar="DIR")
    p.add_argument("--resume", action="store_true",
                   help="continue in an existing DIR until N episodes are complete")
    p.add_argument("--max-restarts", type=int, default=3, metavar="K",
                   help="graph restarts in a row after a node dies before giving up "
                        "(default 3)")
    p.add_argument("--compression", choices=[m.value for m in Compression], default="zstd",
                   help="MCAP chunk compression of the bags (default zstd)")
    add_view_argument(p, "each worker graph")
    add_ray_arguments(p)
    p.set_defaults(func=run)


def add_ray_arguments(p: argparse.ArgumentParser) -> None:
    """--ray [ADDRESS] and --workers-per-node (collect and eval)."""
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run the worker graphs on a Ray cluster: ADDRESS (host:port), auto "
                        "(the cluster the environment names), or nothing (start a local one)")
    p.add_argument("--workers-per-node", type=int, default=None, metavar="N",
                   help="with --ray: worker graphs per node (default: the node's CPUs)")


def worker_pool(args: argparse.Namespace, workers: int, max_restarts: int) -> WorkerPool:
    """The pool asked for: `workers` local graphs (--workers), or a Ray cluster (--ray;
    ConfigError saying how to install Ray if it is missing)."""
    from craft_ros.errors import ConfigError
    from runs.pool import LocalPool
    from runs.ray_pool import RayPool, RayTarget, require_ray

    if args.ray is None:
        if args.workers_per_node is not None:
            raise ConfigError("--workers-per-node needs --ray (locally: --workers)")
        return LocalPool(args.workers or workers, max_restarts)
    if args.workers is not None:
        raise ConfigError("--workers is the local pool's; on a Ray cluster use "
                          "--workers-per-node")
    require_ray(local_only=not args.ray)
    return RayPool(RayTarget(args.ray or None, args.workers_per_node), max_restarts)


def announce_views(port: int, ray: str | None, workers: int) -> None:
    """Check the view ports (one per worker graph) and print each graph's URL."""
    from craft_ros.errors import ConfigError
    from craft_ros.view import check_ports, url

    if ray is not None:
        raise ConfigError("--view serves local worker graphs; it does not go with --ray")
    for k, p in enumerate(check_ports(port, workers)):
        print(f"live view of worker {k}: {url(p)}", flush=True)


def run(args: argparse.Namespace) -> int:
    """Collect; exit 0 when every worker finished, 1 otherwise."""
    from craft_ros.skips import commonest
    from runs.collection import CollectConfig, collect
    from runs.progress import say

    if args.view is not None:
        announce_views(args.view, args.ray, args.workers or 1)
    pool = worker_pool(args, 1, args.max_restarts)
    config = CollectConfig(
        mode=EpisodeKind(args.mode), episodes=args.episodes, out=args.out, seed=args.seed,
        split=Split(args.split),
        objects=tuple(o.strip() for o in args.objects.split(",") if o.strip()),
        approach=Approach(args.approach),
        grasps=GraspSelection(args.grasps), grasp_cache=args.grasp_cache,
        resume=args.resume, compression=Compression(args.compression), view_port=args.view)
    summary = collect(config, pool)
    t = summary["totals"]
    rate = "-" if t["success_rate"] is None else f"{100 * t['success_rate']:.0f}%"
    restarts = (f", {t['restarts']} graph restart(s) ("
                + ", ".join(f"{n} x{k}" for n, k in t["restarted_nodes"].items()) + ")"
                if t["restarts"] else "")
    say(sys.stdout, f"{t['episodes']}/{t['requested']} episodes, {t['succeeded']} succeeded "
                    f"({rate}), mean score {t['mean_score']}, {t['discarded']} discarded, "
                    f"{t['incomplete']} incomplete{restarts}, {t['wall_s']} s "
                    f"-> {args.out / 'summary.json'}")
    ok = all(v == "CLEAN" for v in t["worker_exits"].values())
    if ok and t["episodes"] < t["requested"]:
        common = commonest(summary["skipped"])
        print(f"craft collect: error: the scene budget ran out: {t['episodes']} of "
              f"{t['requested']} episodes, {t['skipped_scenes']} scenes skipped"
              f"{f', most often: {common}' if common else ''} (all reasons in "
              f"{args.out / 'summary.json'}); rerun with --resume to try further scenes",
              file=sys.stderr, flush=True)
    return 0 if ok and t["episodes"] >= t["requested"] else 1
