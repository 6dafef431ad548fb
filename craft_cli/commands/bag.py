"""`craft bag info|verify|contact-sheet|view` and `craft replay`."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import list_bags
from craft_ros.bags.reader import bag_info, format_info, verify_bag
from craft_ros.viewing.records import View, ViewError


def register(sub: argparse._SubParsersAction) -> None:
    """Add `bag` and `replay`."""
    p = sub.add_parser("bag", help="inspect and check episode bags")
    bsub = p.add_subparsers(dest="bag_command", metavar="BAGCMD", required=True)
    info = bsub.add_parser("info", help="topics, counts, rates, duration, stages, summary")
    info.add_argument("path", type=Path)
    info.add_argument("--json", action="store_true", help="machine-readable output")
    info.set_defaults(func=run_info)
    verify = bsub.add_parser("verify", help="check bags end to end; non-zero exit on a problem")
    verify.add_argument("paths", type=Path, nargs="+", metavar="PATH",
                        help="bag directories or directories of bags")
    verify.set_defaults(func=run_verify)
    sheet = bsub.add_parser("contact-sheet", help="PNG of both cameras along the episode")
    sheet.add_argument("path", type=Path)
    sheet.add_argument("--out", type=Path, required=True, metavar="FILE.png")
    sheet.add_argument("--frames", type=int, default=8)
    sheet.set_defaults(func=run_sheet)
    view = bsub.add_parser("view", help="show bags in Rerun: cameras, joints, gripper, stages, "
                           "detections, 3D and the summary, on the bags' own time")
    view.add_argument("paths", type=Path, nargs="+", metavar="BAG",
                      help="bag directories or directories of bags (one recording each)")
    add_view_output(view)
    view.set_defaults(func=run_view)

    r = sub.add_parser("replay", help="publish a bag back onto its topics with /clock")
    r.add_argument("path", type=Path)
    r.add_argument("--rate", type=float, default=1.0, help="playback speed (0 = max)")
    r.add_argument("--loop", action="store_true", help="start over at the end (time restarts)")
    r.add_argument("--domain-id", type=int, default=None, metavar="N",
                   help="ROS_DOMAIN_ID to publish on, e.g. a `craft launch` graph's (default: "
                   "the environment's); discovery stays on this machine, as in craft launch")
    r.set_defaults(func=run_replay)


def add_view_output(p: argparse.ArgumentParser) -> None:
    """--save and --force of the `view` commands."""
    p.add_argument("--save", type=Path, metavar="FILE.rrd",
                   help="write a Rerun recording file instead of spawning the viewer")
    p.add_argument("--force", action="store_true", help="replace an existing --save file")


def check_save(args: argparse.Namespace) -> None:
    """Refuse a --save target before reading any input: not .rrd, or there without --force."""
    out = args.save
    if out is None:
        return
    if out.suffix != ".rrd":
        raise ViewError(f"{out}: the --save file must end in .rrd")
    if out.exists() and not args.force:
        raise ViewError(f"{out}: exists already, refusing to overwrite (--force replaces it)")


def show(views: list[View], args: argparse.Namespace) -> int:
    """Save the views to --save or stream them to a spawned viewer; one summary line."""
    import time

    from craft_cli.viewers import rerun_sink

    t0 = time.perf_counter()
    if args.save is None:
        counts = rerun_sink.spawn(views)
        where = "the Rerun viewer"
    else:
        counts = rerun_sink.save(views, args.save, force=args.force)
        where = str(args.save)
    print(f"{len(views)} recording{'s' * (len(views) != 1)} ({counts['Image']} images, "
          f"{counts['Scalar']} plotted points) -> {where} in {time.perf_counter() - t0:.1f} s")
    return 0


def run_view(args: argparse.Namespace) -> int:
    """View bags (all checked before anything is written)."""
    from craft_ros.viewing.bag import bag_view

    check_save(args)
    bags = []
    for path in args.paths:
        found = list_bags(path)
        if not found:
            raise BagError(f"{path}: no episode bags found")
        bags += found
    return show([bag_view(bag) for bag in bags], args)


def run_info(args: argparse.Namespace) -> int:
    """Print bag info."""
    info = bag_info(args.path)
    print(json.dumps(info.to_dict(), indent=2) if args.json else format_info(info))
    return 0


def run_verify(args: argparse.Namespace) -> int:
    """Verify bags; one line per bag, exit 1 if any path or bag has a problem."""
    failures = 0
    checked = 0
    for path in args.paths:
        try:
            bags = list_bags(path)
        except BagError as e:
            bags = []
            print(f"FAIL {path}: {str(e).split(': ', 1)[-1]}")
            failures += 1
            continue
        if not bags:
            print(f"FAIL {path}: no episode bags found")
            failures += 1
        for bag in bags:
            report = verify_bag(bag)
            checked += 1
            if report.ok:
                print(f"ok   {bag}")
            else:
                failures += 1
                print(f"FAIL {bag}: {'; '.join(report.problems)}")
    print(f"{checked} bags checked, {failures} problems", file=sys.stderr)
    return 1 if failures else 0


def run_sheet(args: argparse.Namespace) -> int:
    """Write a contact sheet."""
    from craft_ros.bags.contact_sheet import contact_sheet

    out = contact_sheet(args.path, args.out, frames=args.frames)
    print(f"wrote {out}")
    return 0


def run_replay(args: argparse.Namespace) -> int:
    """Replay a bag onto --domain-id (or the environment's domain), localhost discovery."""
    from launch_py.domains import ros_environment
    from nodes.common import main_for
    from nodes.replay_node import ReplayNode

    bag_info(args.path)  # fail early, in one line, on a bad bag
    os.environ.update(ros_environment(args.domain_id, os.environ))  # read by rclpy.init
    ros_args = ["--ros-args", "-p", f"bag:={args.path.resolve()}", "-p", f"rate:={args.rate}",
                "-p", f"loop:={'true' if args.loop else 'false'}"]
    return main_for(ReplayNode, "replay", ["craft-replay", *ros_args])
