"""`craft`: collect, inspect, mix, train and evaluate stage-aware manipulation data on ROS 2.

Each subcommand lives in its own module of craft_cli.commands exposing
`register(subparsers)`; errors that a user can fix print one line and exit non-zero.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys

from craft_ros.errors import CraftError

COMMANDS = (
    "craft_cli.commands.launch",
    "craft_cli.commands.bench",
    "craft_cli.commands.bag",
    "craft_cli.commands.demo",
    "craft_cli.commands.annotate",
    "craft_cli.commands.mix",
    "craft_cli.commands.segment",
    "craft_cli.commands.collect",
    "craft_cli.commands.eval",
    "craft_cli.commands.experiment",
    "craft_cli.commands.train",
    "craft_cli.commands.export",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="craft", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> None:
    """Console entry point. A closed terminal (SIGHUP) or SIGTERM stops a command like Ctrl-C."""
    for sig in (signal.SIGHUP, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
    except CraftError as e:
        with contextlib.suppress(OSError):  # the terminal may be gone
            print(f"craft {args.command}: error: {e}", file=sys.stderr, flush=True)
        code = 2
    except KeyboardInterrupt:
        code = 130
    except BrokenPipeError:  # `craft bag info BAG | head`: the reader left, as with cat
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = 141
    sys.exit(code or 0)
