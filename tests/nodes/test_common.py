"""The stall line the sim exits with, read back by the collection's supervisor."""

from __future__ import annotations

from nodes.common import stall_message, stalled_node


def test_the_stalled_node_is_read_back_from_the_line_a_launcher_keeps():
    line = "error: sim: " + stall_message(["recorder"], "/craft/recorder/progress", 10.04,
                                          2_500_000_000)
    assert line.endswith("stalled: recorder (/craft/recorder/progress stuck at 2.500 s for "
                         "10.0 s while the sim held for it); treating it as dead")
    assert stalled_node(line) == "recorder"
    # Every motion node reports on one topic: the role is named, and the publishers.
    shared = stall_message(["_NODE_NAME_UNKNOWN_", "planner", "task_manager"],
                           "/craft/motion/progress", 10.0)
    assert stalled_node(shared) == "motion"
    assert "held for it; one of planner, task_manager, ?)" in shared
    assert stalled_node(stall_message([], "/craft/policy/progress", 1)) == "policy"
    assert stalled_node("error: sim: something else") is None
