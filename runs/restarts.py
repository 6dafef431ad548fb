"""The one restart policy of every pool: a graph whose node died (or stalled) is restarted,
until it fails `max_in_a_row` times without finishing an item in between."""

from __future__ import annotations

from dataclasses import dataclass, field

from craft_ros.errors import ConfigError, NodeExit
from launch_py.launcher import NodeFailure
from nodes.common import stalled_node
from runs.errors import RunError

MAX_RESTARTS = 3  # graph restarts in a row (no item finished between them) before stopping


@dataclass(frozen=True)
class Restart:
    """One graph restart after a node died."""

    worker: int
    node: str
    code: int
    last_line: str


@dataclass(frozen=True)
class Cause:
    """What ended a graph, in words: the node to blame and what it did."""

    node: str
    what: str  # "died (exit 1)" or "stalled (...)"

    @property
    def why(self) -> str:
        """The reason given to the bags the graph left unfinished."""
        return f"graph restarted: node {self.node} {self.what}"

    @staticmethod
    def of(failure: NodeFailure) -> Cause:
        """The cause of a failure: a node that stalled another is blamed like a dead one."""
        stalled = stalled_node(failure.last_line) if failure.code == NodeExit.STALLED else None
        if stalled:
            detail = failure.last_line.split("(", 1)[-1].split(")")[0]
            return Cause(stalled, f"stalled ({detail})")
        return Cause(failure.node, f"died (exit {failure.code})")


@dataclass
class RestartPolicy:
    """Decides, per worker, whether a failed graph may start again (pure bookkeeping)."""

    max_in_a_row: int = MAX_RESTARTS
    restarts: list[Restart] = field(default_factory=list)
    _in_a_row: dict[int, int] = field(default_factory=dict)
    _done_before: dict[int, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.max_in_a_row < 0:
            raise ConfigError(f"--max-restarts must be >= 0, got {self.max_in_a_row}")

    def failed(self, worker: int, name: str, failure: NodeFailure, finished: int) -> int:
        """Record a failure of worker (`name` in messages) that has finished `finished` items
        so far; how many failures in a row it has now. RunError if it may not restart: a
        fatal exit (no restart can fix it), or more than max_in_a_row failures in a row."""
        if failure.code == NodeExit.FATAL:
            raise RunError(failure.last_line.removeprefix("error: "))
        cause = Cause.of(failure)
        if finished > self._done_before.get(worker, 0):
            self._in_a_row[worker], self._done_before[worker] = 0, finished
        n = self._in_a_row[worker] = self._in_a_row.get(worker, 0) + 1
        self.restarts.append(Restart(worker, cause.node, failure.code, failure.last_line))
        if n > self.max_in_a_row:
            last = f": {failure.last_line}" if failure.last_line else ""
            raise RunError(f"node {cause.node} of {name} {cause.what.split(' (')[0]} {n} "
                           f"time(s) in a row without a finished episode (last exit "
                           f"{failure.code}{last})")
        return n
