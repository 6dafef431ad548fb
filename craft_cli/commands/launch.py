"""`craft launch GRAPH`: run a named node graph until Ctrl-C."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from launch_py.graphs import GRAPHS, get_graph, with_viewer
from launch_py.launcher import Launcher, run_until_signal


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser("launch", help="run a node graph until Ctrl-C",
                       description="Run a named graph, each node its own process, on its own "
                       "ROS domain with localhost-only discovery.")
    p.add_argument("graph", choices=sorted(GRAPHS), help="graph to run")
    p.add_argument("--params", type=Path, action="append", default=[], metavar="FILE",
                   help="ROS 2 parameter YAML applied on top of the defaults (repeatable)")
    p.add_argument("--domain-id", type=int, default=None, metavar="N",
                   help="ROS_DOMAIN_ID (default: a free one)")
    p.add_argument("--log-dir", type=Path, default=None, help="where node logs go")
    add_view_argument(p)
    p.set_defaults(func=run)


def add_view_argument(p: argparse.ArgumentParser, what: str = "the graph") -> None:
    """--view [PORT] (launch, collect)."""
    from craft_ros.view import DEFAULT_PORT, HOST

    p.add_argument("--view", nargs="?", type=int, const=DEFAULT_PORT, default=None,
                   metavar="PORT", help=f"serve {what} live to Foxglove on ws://{HOST}:PORT "
                   f"(default {DEFAULT_PORT}; worker graph k of a collection on PORT+k); "
                   "layout: configs/foxglove/craft_layout.json")


def run(args: argparse.Namespace) -> int:
    """Run the graph; the exit status says how it ended."""
    from craft_ros.view import check_ports, url

    desc = get_graph(args.graph)
    if args.view is not None:
        check_ports(args.view)
        desc = with_viewer(desc, args.view)
    for path in args.params:
        desc = desc.with_parameter_file(path)
    if args.view is not None:
        print(f"live view: {url(args.view)} (Foxglove: open a connection to it, then import "
              "the layout configs/foxglove/craft_layout.json)", flush=True)
    launcher = Launcher(desc, domain_id=args.domain_id, log_dir=args.log_dir, echo=sys.stderr)
    return int(run_until_signal(launcher))
