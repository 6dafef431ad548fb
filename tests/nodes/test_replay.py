"""Replay a recorded bag into a live recorder: the re-recorded bag has the same messages."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from craft_ros.bags.layout import read_sidecar
from craft_ros.bags.reader import verify_bag
from launch_py.graphs import recorder_graph
from msgs_py import contract as c

pytestmark = pytest.mark.graph


def payloads(bag: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = defaultdict(list)
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            out[conn.topic].append(bytes(raw))
    return dict(out)


def test_replay_then_rerecord_gives_identical_counts_and_payloads(
        recorded_bag, launch, probe_factory, tmp_path):
    graph = launch(recorder_graph(str(tmp_path / "again")))
    probe = probe_factory(graph.domain_id)
    status = probe.subscribe(c.RECORDER_STATUS)
    assert probe.spin_until(lambda: bool(status), timeout=60)
    # The graph's domain from --domain-id alone: the environment names another, no discovery.
    env = {k: v for k, v in os.environ.items() if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"}
    env["ROS_DOMAIN_ID"] = str(graph.domain_id + 1)
    result = subprocess.run(
        [sys.executable, "-c", "from craft_cli.main import main; main()", "replay",
         str(recorded_bag), "--rate", "0", "--domain-id", str(graph.domain_id)],
        env=env, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr
    again = tmp_path / "again" / recorded_bag.name
    assert probe.spin_until(lambda: (again / "metadata.yaml").exists(), timeout=30)
    report = verify_bag(again)
    assert report.ok, report.problems
    # The episode opens at its own time (the tick of BEGIN's instant is replayed before it)
    # and changes stage where it did. It ends at the last tick the bag holds: the live
    # recorder's clock may have been ahead of it at END by up to the sim's lead (0.25 s).
    first, second = read_sidecar(recorded_bag), read_sidecar(again)
    assert [(g.start_ns, g.stage) for g in second.segments] == [
        (g.start_ns, g.stage) for g in first.segments]
    assert second.start_ns == first.start_ns
    assert 0 <= first.end_ns - second.end_ns <= 0.25e9
    original, rerecorded = payloads(recorded_bag), payloads(again)
    assert {k: len(v) for k, v in rerecorded.items()} == {k: len(v) for k, v in original.items()}
    for topic, msgs in original.items():
        assert msgs, topic
        if topic in (c.CLOCK.name, c.JOINT_STATES.name, c.color_topic("wrist")):
            assert rerecorded[topic] == msgs, topic  # byte for byte, in order
        else:
            assert sorted(rerecorded[topic]) == sorted(msgs), topic
    assert os.path.getsize(next(again.glob("*.mcap"))) > 0


def test_replay_of_a_broken_bag_is_a_one_line_error(tmp_path):
    result = subprocess.run(
        [sys.executable, "-c", "from craft_cli.main import main; main()", "replay",
         str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0, result.stderr


def test_replay_onto_an_invalid_domain_is_a_one_line_error(recorded_bag):
    result = subprocess.run(
        [sys.executable, "-c", "from craft_cli.main import main; main()", "replay",
         str(recorded_bag), "--domain-id", "500"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0, result.stderr
    assert "domain id 500 out of range" in result.stderr
