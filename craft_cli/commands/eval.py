"""`craft eval RUN`: closed-loop trials of a trained policy, scored as in the paper."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from craft_cli.commands.collect import add_ray_arguments, worker_pool
from craft_ros.task import Init
from craft_ros.types import Split


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser("eval", help="closed-loop evaluation of a trained policy")
    p.add_argument("run", type=Path, help="training run directory (or a .pt checkpoint)")
    p.add_argument("--split", choices=[s.value for s in Split], default="test")
    p.add_argument("--init", choices=[i.value for i in Init], default=Init.RANDOM.value)
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--objects", default="", metavar="LIST")
    p.add_argument("--out", type=Path, default=None, help="default: RUN/eval_SPLIT_INIT")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=None,
                   help="parallel worker graphs on this machine (default 2)")
    p.add_argument("--max-trial-s", type=float, default=20.0, help="sim seconds per trial")
    p.add_argument("--max-restarts", type=int, default=3, metavar="K",
                   help="graph restarts in a row after a node dies before giving up "
                        "(default 3)")
    p.add_argument("--no-bags", dest="bags", action="store_false",
                   help="no recorder: results only (faster; bags are on by default)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted evaluation in --out (same arguments)")
    add_ray_arguments(p)
    p.set_defaults(func=run)


def format_report(report: dict[str, Any]) -> str:
    """The success table."""
    lines = [f"{'object':<16} {'trials':>6} {'success':>8} {'95% CI':>15} {'score':>6}"]
    for name, b in {**report["per_object"], "ALL": report["overall"]}.items():
        rate = "-" if b["success_rate"] is None else f"{b['success_rate']:.2f}"
        score = "-" if b["mean_score"] is None else f"{b['mean_score']:.2f}"
        lo, hi = b["ci95"]
        lines.append(f"{name:<16} {b['trials']:>6} {rate:>8} {f'[{lo:.2f}, {hi:.2f}]':>15} "
                     f"{score:>6}")
    lines.append("outcomes: " + ", ".join(f"{k} {v}" for k, v in report["outcomes"].items()))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Evaluate and print the table."""
    from runs.evaluation import PARTIAL_REPORT, EvalConfig, evaluate

    out = args.out or (args.run / f"eval_{args.split}_{args.init}")
    pool = worker_pool(args, 2, args.max_restarts)
    config = EvalConfig(run=args.run, split=Split(args.split), init=Init(args.init),
                        trials=args.trials, out=out, seed=args.seed,
                        objects=tuple(o.strip() for o in args.objects.split(",") if o.strip()),
                        max_trial_s=args.max_trial_s, bags=args.bags, resume=args.resume)
    report = evaluate(config, pool)
    print(format_report(report))
    if not report["complete"]:
        print(f"interrupted after {len(report['trials'])}/{config.trials} trials; "
              f"rerun with --resume to finish (partial report: {out / PARTIAL_REPORT})")
        return 1
    print(f"report: {out / 'eval_report.json'}")
    if report.get("stopped"):
        print(f"craft eval: stopped: {report['stopped']}")
        return 1
    return 0 if all(v == "CLEAN" for v in report["worker_exits"].values()) else 1
