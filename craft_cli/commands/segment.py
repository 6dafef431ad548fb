"""`craft segment PATH... --out DIR`: SRP/PIP stages of trajectories by the paper's rule."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from craft_ros.atomic import dump_json, write_text_atomic
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import list_bags
from craft_ros.errors import CraftError
from craft_ros.mixing.episodes import CODE_STAGES, load_trajectory
from craft_ros.mixing.segment import (
    Agreement,
    SegmentRule,
    agreement,
    codes_to_segments,
    segment_trajectory,
)


class SegmentCommandError(CraftError):
    """Nothing could be segmented."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser(
        "segment", help="split trajectories into SRP and PIP by gripper-target geometry",
        description="Frames before the manipulation are PIP when the target is within "
        "--radius of the gripper and within --max-angle of its approach direction, SRP before "
        "that; the manipulation (gripper closing or target moving) is PIP until the target is "
        "lifted or released; SRP after. Recorded stage tags are not used, only compared.")
    p.add_argument("paths", type=Path, nargs="+", metavar="PATH",
                   help="episode bags or directories of them")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="directory for one <bag>.json per bag")
    p.add_argument("--radius", type=float, default=0.2, help="metres (default 0.2)")
    p.add_argument("--max-angle", type=float, default=60.0, help="degrees (default 60)")
    p.add_argument("--lift", type=float, default=0.05,
                   help="target rise that ends the interaction, metres (default 0.05)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Segment every bag; 0 if all worked, 1 if some failed, error if none did."""
    try:
        rule = SegmentRule(radius_m=args.radius, max_angle_rad=math.radians(args.max_angle),
                           lift_m=args.lift)
    except CraftError as e:
        raise SegmentCommandError(str(e)) from None
    bags: list[Path] = []
    failed = 0
    for path in args.paths:
        try:
            found = list_bags(path)
        except BagError as e:
            print(f"skipped {path}: {str(e).split(': ', 1)[-1]}", file=sys.stderr)
            failed += 1
            continue
        if not found:
            print(f"skipped {path}: no episode bags", file=sys.stderr)
            failed += 1
        bags += found
    args.out.mkdir(parents=True, exist_ok=True)
    total: Agreement | None = None
    done = 0
    for bag in bags:
        try:
            traj = load_trajectory(bag, images=False)
            codes = segment_trajectory(traj, rule)
        except CraftError as e:
            print(f"skipped {bag}: {str(e).removeprefix(f'{bag}: ')}", file=sys.stderr)
            failed += 1
            continue
        segs = codes_to_segments(traj.stamps_ns, codes, traj.summary.end_ns or None)
        agree = agreement(codes, traj.stages) if traj.stages is not None else None
        payload = {
            "bag": str(bag), "episode_id": traj.episode_id, "kind": traj.summary.kind.value,
            "target": traj.summary.target, "frames": traj.n_frames, "rule": rule.to_dict(),
            "segments": [s.to_list() for s in segs],
            "stages": [CODE_STAGES[int(x)].value for x in codes],
            "stamps_ns": [int(t) for t in traj.stamps_ns],
            "recorded": None if traj.stages is None else
            [CODE_STAGES[int(x)].value if int(x) in CODE_STAGES else None for x in traj.stages],
            "agreement": agree.to_dict() if agree is not None else None,
        }
        write_text_atomic(args.out / f"{bag.name}.json", dump_json(payload))
        seq = "/".join(s.stage.value for s in segs) or "-"
        line = f"{bag.name}: {traj.n_frames} frames, predicted {seq}"
        if agree is not None:
            line += f", agreement {agree.fraction:.1%} of {agree.frames} tagged frames"
            total = agree if total is None else total + agree
        print(line)
        done += 1
    if not done:
        raise SegmentCommandError("no bag could be segmented")
    if total is not None:
        print(f"agreement with recorded tags: {total.fraction:.1%} of {total.frames} frames "
              f"({total.matching} match)")
    print(f"wrote {done} file(s) to {args.out}")
    return 1 if failed else 0
