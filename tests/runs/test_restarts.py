"""The one restart policy: pure bookkeeping of failures per worker."""

from __future__ import annotations

import pytest

from craft_ros.errors import ConfigError, NodeExit
from launch_py.launcher import NodeFailure
from nodes.common import stall_message
from runs.errors import RunError
from runs.restarts import Cause, RestartPolicy

DIED = NodeFailure("planner", 1, "Traceback ...")


def test_failures_in_a_row_without_progress_stop_the_worker_naming_the_node():
    policy = RestartPolicy(max_in_a_row=2)
    assert policy.failed(0, "worker 0", DIED, finished=0) == 1
    assert policy.failed(0, "worker 0", DIED, finished=0) == 2
    with pytest.raises(RunError, match=r"node planner of worker 0 died 3 time\(s\) in a row "
                                       r"without a finished episode \(last exit 1: Trace"):
        policy.failed(0, "worker 0", DIED, finished=0)
    assert [r.node for r in policy.restarts] == ["planner"] * 3


def test_a_finished_item_between_failures_resets_the_count_per_worker():
    policy = RestartPolicy(max_in_a_row=1)
    policy.failed(0, "worker 0", DIED, finished=0)
    policy.failed(1, "worker 1", DIED, finished=0)  # another worker's count is its own
    assert policy.failed(0, "worker 0", DIED, finished=1) == 1
    with pytest.raises(RunError, match="worker 1"):
        policy.failed(1, "worker 1", DIED, finished=0)


def test_a_fatal_exit_stops_at_once_with_the_nodes_own_line():
    policy = RestartPolicy(max_in_a_row=3)
    with pytest.raises(RunError, match=r"^/bags: No space left on device$"):
        policy.failed(0, "worker 0", NodeFailure("recorder", NodeExit.FATAL,
                                                 "error: /bags: No space left on device"),
                      finished=0)
    assert policy.restarts == []


def test_a_stalled_node_is_blamed_not_the_one_that_noticed():
    line = stall_message(["sim"], "/clock", 12.0)
    cause = Cause.of(NodeFailure("recorder", NodeExit.STALLED, f"error: {line}"))
    assert cause.node == "sim"
    assert cause.what.startswith("stalled (")
    assert cause.why.startswith("graph restarted: node sim stalled")
    assert Cause.of(DIED) == Cause("planner", "died (exit 1)")


def test_a_negative_limit_is_refused():
    with pytest.raises(ConfigError, match="--max-restarts must be >= 0, got -1"):
        RestartPolicy(-1)
