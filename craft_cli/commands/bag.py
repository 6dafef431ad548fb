"""`craft bag info|verify|contact-sheet` and `craft replay`."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import list_bags
from craft_ros.bags.reader import bag_info, format_info, verify_bag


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

    r = sub.add_parser("replay", help="publish a bag back onto its topics with /clock")
    r.add_argument("path", type=Path)
    r.add_argument("--rate", type=float, default=1.0, help="playback speed (0 = max)")
    r.add_argument("--loop", action="store_true", help="start over at the end (time restarts)")
    r.add_argument("--domain-id", type=int, default=None, metavar="N",
                   help="ROS_DOMAIN_ID to publish on, e.g. a `craft launch` graph's (default: "
                   "the environment's); discovery stays on this machine, as in craft launch")
    r.set_defaults(func=run_replay)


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
