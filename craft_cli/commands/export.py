"""`craft export lerobot`: episode bags as a LeRobot v3.0 dataset; `craft export view`: a
dataset in Rerun."""

from __future__ import annotations

import argparse
from pathlib import Path

from craft_cli.commands.bag import add_view_output, check_save, show


def register(sub: argparse._SubParsersAction) -> None:
    """Add `export lerobot` and `export view`."""
    p = sub.add_parser("export", help="episode bags into training-stack dataset formats")
    esub = p.add_subparsers(dest="export_format", metavar="FORMAT", required=True)
    le = esub.add_parser("lerobot", help="LeRobot v3.0 dataset with SRP/PIP subtasks")
    le.add_argument("sources", type=Path, nargs="+", metavar="SRC",
                    help="bag directories or directories of bags (full-stage and SRP-only)")
    le.add_argument("--out", type=Path, required=True, metavar="DS",
                    help="dataset directory to create (never overwritten)")
    le.add_argument("--repo-id", default="craft-ros/episodes", metavar="NAME")
    le.add_argument("--fps", type=int, default=30, help="frame rate of the dataset (default 30)")
    media = le.add_mutually_exclusive_group()
    media.add_argument("--video", dest="media", action="store_const", const="video",
                       help="one mp4 per episode and camera (default)")
    media.add_argument("--images", dest="media", action="store_const", const="images",
                       help="PNG frames inside the data parquet files")
    le.set_defaults(func=run_lerobot, media="video")
    view = esub.add_parser("view", help="show a LeRobot v3.0 dataset in Rerun: cameras, state "
                           "and action plots, subtasks, episodes and a summary")
    view.add_argument("dataset", type=Path, metavar="DS", help="dataset directory")
    add_view_output(view)
    view.set_defaults(func=run_view)


def run_lerobot(args: argparse.Namespace) -> int:
    """Export; one summary line."""
    from craft_ros.export.lerobot import ExportConfig, Media, export_lerobot

    config = ExportConfig(tuple(args.sources), args.out, args.repo_id, args.fps,
                          Media(args.media))
    r = export_lerobot(config, progress=True)
    subtasks = ", ".join(f"{k} {v}" for k, v in r.subtask_frames.items())
    kinds = ", ".join(f"{v} {k}" for k, v in sorted(r.kinds.items()))
    skipped = f", {len(r.skipped)} discarded bags skipped" if r.skipped else ""
    print(f"{r.episodes} episodes ({kinds}), {r.frames} frames at {args.fps} fps "
          f"(subtask frames: {subtasks}), {r.tasks} tasks{skipped} in {r.seconds:.1f} s "
          f"({r.frames_per_s:.0f} frames/s) -> {r.out}")
    return 0


def run_view(args: argparse.Namespace) -> int:
    """View a dataset (checked before anything is written)."""
    from craft_ros.viewing.dataset import dataset_view

    check_save(args)
    return show([dataset_view(args.dataset)], args)
