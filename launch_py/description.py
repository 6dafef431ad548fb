"""Launch descriptions: which nodes a graph runs, with what parameters and remappings."""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import Any

from launch_py.errors import LaunchError

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class OnExit(StrEnum):
    """What the launcher does when a node exits on its own."""

    SHUTDOWN = "shutdown"  # stop the whole graph (exit status 1 unless the node exited 0)
    RESTART = "restart"  # start it again, up to max_restarts times, then shut down
    IGNORE = "ignore"  # let it go, keep the rest running


@dataclass(frozen=True)
class NodeSpec:
    """One node: a Python module with a main(), run as `python -m module`."""

    module: str
    name: str
    namespace: str = ""
    parameter_files: tuple[Path, ...] = ()  # the graph's own files, applied first
    parameters: Mapping[str, Any] = field(default_factory=dict)  # the graph's code, then these
    user_files: tuple[Path, ...] = ()  # the user's files (`--params`), applied last: they win
    remappings: tuple[tuple[str, str], ...] = ()
    on_exit: OnExit = OnExit.SHUTDOWN
    max_restarts: int = 3
    use_sim_time: bool = True

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise LaunchError(f"invalid node name {self.name!r}")
        if self.namespace and not all(_NAME.match(p) for p in self.namespace.strip("/").split("/")):
            raise LaunchError(f"invalid namespace {self.namespace!r} for node {self.name}")
        if self.max_restarts < 0:
            raise LaunchError(f"max_restarts of {self.name} must be >= 0")

    @property
    def fqn(self) -> str:
        """Fully qualified node name, e.g. /sim or /robot1/sim."""
        ns = "/" + self.namespace.strip("/") if self.namespace.strip("/") else ""
        return f"{ns}/{self.name}"


@dataclass(frozen=True)
class LaunchDescription:
    """A named graph of nodes."""

    name: str
    nodes: tuple[NodeSpec, ...]

    def __post_init__(self) -> None:
        seen = [n.fqn for n in self.nodes]
        dupes = sorted({n for n in seen if seen.count(n) > 1})
        if dupes:
            raise LaunchError(f"graph {self.name!r} has duplicate nodes {dupes}")

    def node(self, name: str) -> NodeSpec:
        """Node by name."""
        for n in self.nodes:
            if n.name == name:
                return n
        raise LaunchError(f"graph {self.name!r} has no node {name!r}")

    def with_parameter_file(self, path: Path) -> LaunchDescription:
        """The same graph with a user's YAML parameter file applied to every node.

        As in ROS 2 launch, the user's file wins over what the graph sets, in files or in code.
        """
        return replace(self, nodes=tuple(
            replace(n, user_files=(*n.user_files, path)) for n in self.nodes))

    def with_overrides(self, node: str, **params: Any) -> LaunchDescription:
        """The same graph with parameters set in code for one node (over the graph's own)."""
        spec = self.node(node)
        merged = {**spec.parameters, **params}
        return replace(self, nodes=tuple(
            replace(n, parameters=merged) if n is spec else n for n in self.nodes))
