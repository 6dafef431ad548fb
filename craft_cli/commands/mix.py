"""`craft mix`: build the SRP/PIP data mixture and its training cache, or show its composition."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from craft_ros.errors import CraftError
from craft_ros.mixing.actions import ActionConfig, ActionMode, Rotation
from craft_ros.mixing.cache import CacheConfig, build_cache, cache_status
from craft_ros.mixing.manifest import MixError, read_manifest
from craft_ros.mixing.mix import (
    RepeatPolicy,
    check_out,
    format_stats,
    plan_mix,
    stage_composition,
    write_mix,
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser(
        "mix", help="mix full-stage and SRP episodes into a training set",
        description="D_mix = N1 full-stage episodes + N2 independent SRP episodes (seeded), "
        "with the PIP segments of the full-stage ones repeated floor(N2/N1) times; writes "
        "MIX/manifest.json and the training cache MIX/cache/. With --stats, show a mixture.")
    p.add_argument("--full", type=Path, nargs="+", default=[], metavar="DIR",
                   help="full-stage bags or directories of them")
    p.add_argument("--srp", type=Path, nargs="+", default=[], metavar="DIR",
                   help="SRP-only bags or directories of them")
    p.add_argument("--n1", type=int, help="full-stage episodes (per task with --per-task)")
    p.add_argument("--n2", type=int, help="SRP episodes (per task with --per-task)")
    p.add_argument("--out", type=Path, metavar="MIX", help="new mix directory")
    p.add_argument("--seed", type=int, default=0, help="selection seed (default 0)")
    p.add_argument("--per-task", action="store_true", help="N1 and N2 per target object")
    p.add_argument("--repeat-pip", choices=[r.value for r in RepeatPolicy], default="auto",
                   help="auto: PIP segments floor(N2/N1) times; full: whole full-stage "
                   "episodes; none")
    p.add_argument("--image-size", type=int, nargs=2, default=[64, 64], metavar=("W", "H"),
                   help="cache image size (default 64 64)")
    p.add_argument("--chunk", type=int, default=4, help="action chunk length (default 4)")
    p.add_argument("--actions", choices=[m.value for m in ActionMode], default="state",
                   help="state: next state minus current (default); target: commanded pose "
                   "minus current")
    p.add_argument("--rotation", choices=[r.value for r in Rotation], default="axis_angle")
    p.add_argument("--no-cache", action="store_true", help="write the manifest only")
    p.add_argument("--stats", type=Path, metavar="MIX", help="show the stage composition of MIX")
    p.add_argument("--plot", type=Path, metavar="FILE", help="with --stats: plot it to FILE")
    p.set_defaults(func=run)


def _err(line: str) -> None:
    print(line, file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    """Build a mixture, or show one with --stats."""
    if args.stats is not None:
        return run_stats(args.stats, args.plot)
    if args.plot is not None:
        raise MixError("--plot goes with --stats MIX")
    missing = [f"--{n}" for n in ("n1", "n2", "out") if getattr(args, n) is None]
    if not args.full:
        missing.insert(0, "--full")
    if missing:
        raise MixError(f"missing {', '.join(missing)} (or use --stats MIX)")
    check_out(args.out)
    try:
        cache_cfg = CacheConfig((args.image_size[0], args.image_size[1]),
                                ActionConfig(ActionMode(args.actions), args.chunk,
                                             Rotation(args.rotation)))
    except (CraftError, ValueError) as e:
        raise MixError(str(e)) from None
    plan = plan_mix(args.full, args.srp, args.n1, args.n2, seed=args.seed,
                    per_task=args.per_task, repeat=RepeatPolicy(args.repeat_pip),
                    cache=cache_cfg, report=_err)
    for w in plan.warnings:
        _err(f"warning: {w}")
    out = write_mix(plan, args.out)
    m = plan.manifest
    print(f"p_srp = {plan.p_srp:.3f} (N1={m['counts']['full']}, N2={m['counts']['srp']}), "
          f"repeat {m['arguments']['repeat_pip']} x{m['repeat_factor']}; "
          f"{len(plan.skipped)} bag(s) skipped")
    print(f"wrote {out / 'manifest.json'}")
    if not args.no_cache:
        build_cache(out, progress=print)
    return 0


def run_stats(mix_dir: Path, plot: Path | None) -> int:
    """Print (and optionally plot) the stage composition of a mixture."""
    manifest = read_manifest(mix_dir)
    print(format_stats(manifest))
    status = cache_status(mix_dir)
    print(f"cache: {'fresh' if status is None else status}")
    if plot is not None:
        plot_composition(manifest, plot, title=str(mix_dir))
        print(f"wrote {plot}")
    return 0


def plot_composition(manifest: dict, path: Path, title: str = "") -> None:
    """Bar chart of frames per stage, as recorded and with repeats."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = stage_composition(manifest)
    stages = [r["stage"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    width = 0.38
    xs = range(len(stages))
    axes[0].bar([x - width / 2 for x in xs], [r["frames"] for r in rows], width, label="frames")
    axes[0].bar([x + width / 2 for x in xs], [r["frames_repeated"] for r in rows], width,
                label="with repeats")
    axes[0].set_xticks(list(xs), stages)
    axes[0].set_ylabel("frames")
    axes[0].legend()
    axes[1].bar([x - width / 2 for x in xs], [r["segments"] for r in rows], width,
                label="segments")
    axes[1].bar([x + width / 2 for x in xs], [r["segments_repeated"] for r in rows], width,
                label="with repeats")
    axes[1].set_xticks(list(xs), stages)
    axes[1].set_ylabel("segments")
    axes[1].legend()
    c = manifest["counts"]
    fig.suptitle(f"{title}  N1={c['full']} N2={c['srp']} p_srp={manifest['p_srp']:.2f} "
                 f"repeat {manifest['arguments']['repeat_pip']} x{manifest['repeat_factor']}")
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=100)
    except OSError as e:
        raise MixError(f"{path}: cannot write plot: {e.strerror}") from None
    finally:
        plt.close(fig)
