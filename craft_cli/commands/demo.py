"""`craft demo`: the main job end to end on the embedded PyBullet sim."""

from __future__ import annotations

import argparse
from pathlib import Path

from craft_ros.bags.errors import BagError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser("demo", help="run the main job end to end on the PyBullet sim")
    p.add_argument("--out", type=Path, default=Path("bags/demo"), help="output directory")
    p.add_argument("--seconds", type=float, default=3.0, help="sim seconds per episode")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Record a scripted episode through the real graph, verify it, draw its contact sheet."""
    from craft_cli.benchmarks.record import record_episode
    from craft_cli.commands.bag import format_info
    from craft_ros.bags.contact_sheet import contact_sheet
    from craft_ros.bags.reader import bag_info, verify_bag

    out: Path = args.out
    if out.exists() and any(out.iterdir()):
        raise BagError(f"{out}: exists and is not empty, refusing to overwrite (use --out)")
    out.mkdir(parents=True, exist_ok=True)
    bag = record_episode(out, "demo_000", args.seconds)
    report = verify_bag(bag)
    print(format_info(bag_info(bag)))
    sheet = contact_sheet(bag, out / "demo_000.png")
    print(f"verify: {'ok' if report.ok else '; '.join(report.problems)}")
    print(f"contact sheet: {sheet}")
    return 0 if report.ok else 1
