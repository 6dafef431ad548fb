"""The recorder as a real process next to the sim: lossless bags, crash safety, no overwrite."""

from __future__ import annotations

import hashlib
import json
import os
import signal
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from craft_ros.bags.reader import bag_info, cdr_stamp_ns, readable_extent, verify_bag
from craft_ros.episode import EpisodeSummary, begin_event
from craft_ros.types import EpisodeKind, Split, Stage
from launch_py.description import OnExit
from launch_py.graphs import record_graph
from msgs_py import contract as c
from msgs_py.messages import json_string
from tests.conftest import TaskSide

pytestmark = pytest.mark.graph

STEP_NS = 1e9 / 240  # sim time is exact: steps * 1e9 // 240 ns


def read_all(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([bag]) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, bytes(raw)))
    return out


def assert_contiguous(stamps: list[int], every_steps: int, topic: str) -> None:
    assert len(stamps) > 5, topic
    diffs = np.diff(np.array(stamps))
    expected = every_steps * STEP_NS
    # Every message of the stream arrived, in order: consecutive stamps differ by one period.
    assert np.all(np.abs(diffs - expected) <= 1), (topic, np.unique(diffs))


def test_bag_holds_every_message_of_every_stream_in_order(launch, probe_factory, tmp_path):
    graph = launch(record_graph(str(tmp_path / "bags")))
    task = TaskSide(probe_factory(graph.domain_id))
    task.full_episode("ep_lossless", srp=1.5, pip=1.5, after=1.5)
    bag = tmp_path / "bags" / "ep_lossless"
    report = verify_bag(bag)
    assert report.ok, report.problems
    msgs = read_all(bag)
    # Everything the sim and the task side publish is in the bag (commands only when sent).
    task_side = {c.STAGE.name, c.INSTRUCTION.name, c.EPISODE.name}
    commands = {t.name for t in c.TOPICS if t.provider is c.Provider.CRAFT} - task_side
    expected = {t.name for t in c.RECORDED_TOPICS} - commands
    assert expected <= set(msgs), expected - set(msgs)
    assert_contiguous([cdr_stamp_ns(d) for _, d in msgs["/clock"]], 1, "/clock")
    assert_contiguous([cdr_stamp_ns(d) for _, d in msgs["/joint_states"]], 2, "/joint_states")
    assert_contiguous([cdr_stamp_ns(d) for _, d in msgs["/ee_pose"]], 2, "/ee_pose")
    for cam in c.CAMERAS:
        for name in (c.color_topic(cam), c.depth_topic(cam), c.info_topic(cam)):
            assert_contiguous([cdr_stamp_ns(d) for _, d in msgs[name]], 8, name)
    # Bag time is sim time, and within a few sim ms of the message's own stamp.
    log, stamp = zip(*[(t, cdr_stamp_ns(d)) for t, d in msgs["/joint_states"]], strict=True)
    lag = np.array(log) - np.array(stamp)
    assert lag.min() >= 0
    assert lag.max() < 0.3e9
    summary = report.info.summary
    # What was stamped before BEGIN is not in the bag, whenever the recorder served it.
    assert min(t for m in msgs.values() for t, _ in m) == summary.start_ns
    assert min(stamp) >= summary.start_ns
    assert [s.stage for s in summary.segments] == [Stage.SRP, Stage.PIP, Stage.SRP]
    assert summary.segments[0].start_ns == summary.start_ns  # the stage was taken before BEGIN
    assert summary.success is True
    assert summary.score == 1.0
    assert summary.info["message_counts"]["/clock"] == len(msgs["/clock"])
    assert len(msgs[c.EPISODE.name]) == 2  # BEGIN and END
    assert len(msgs[c.INSTRUCTION.name]) == 1  # latched, written at the start
    index = (tmp_path / "bags" / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(ln)["bag"] for ln in index] == ["ep_lossless"]


def test_sigkill_mid_episode_keeps_earlier_bags_and_marks_the_interrupted_one(
        launch, probe_factory, tmp_path):
    desc = record_graph(str(tmp_path / "bags"))
    desc = replace(desc, nodes=tuple(
        replace(n, on_exit=OnExit.RESTART) if n.name == "recorder" else n for n in desc.nodes))
    graph = launch(desc)
    task = TaskSide(probe_factory(graph.domain_id))
    task.full_episode("ep_1", srp=0.5, pip=0.5, after=0.5)
    task.begin("ep_2")
    task.spin_sim(1.0)
    recorder = graph.processes["recorder"]
    os.kill(recorder.popen.pid, signal.SIGKILL)
    recorder.popen.wait(timeout=10)
    assert graph.wait(timeout=1.0) is None  # still running: the policy restarted it
    assert graph.processes["recorder"].restarts == 1
    bags = tmp_path / "bags"
    assert task.probe.spin_until(
        lambda: json.loads((bags / "ep_2" / "craft_episode.json").read_text())["status"]
        == "incomplete", timeout=60)
    first = verify_bag(bags / "ep_1")
    assert first.ok, first.problems
    second = verify_bag(bags / "ep_2")
    assert not second.ok
    assert any("incomplete" in p for p in second.problems), second.problems
    # Every zstd chunk closed before the kill is still there and intact (CRC-checked), and
    # verify says how much: about 1 s of sim was recorded, less one open chunk (~0.15 s).
    assert any("ep_2.mcap: readable: " in p for p in second.problems), second.problems
    left = readable_extent(bags / "ep_2" / "ep_2.mcap")
    assert not left.complete
    assert left.chunks >= 2
    assert left.span_s >= 0.4, left
    # The restarted recorder records the next episode normally.
    task.full_episode("ep_3", srp=0.5, pip=0.5, after=0.5)
    third = verify_bag(bags / "ep_3")
    assert third.ok, third.problems


def test_refuses_to_overwrite_an_existing_bag(launch, probe_factory, tmp_path):
    graph = launch(record_graph(str(tmp_path / "bags")))
    task = TaskSide(probe_factory(graph.domain_id))
    task.full_episode("ep_same", srp=0.3, pip=0.3, after=0.3)
    mcap = tmp_path / "bags" / "ep_same" / "ep_same.mcap"
    digest = hashlib.sha256(mcap.read_bytes()).hexdigest()
    summary = EpisodeSummary("ep_same", EpisodeKind.FULL, 1, Split.TRAIN, "red_cube", "again")
    task.pub[c.EPISODE.name].publish(json_string(begin_event(summary)))
    state = task.wait_state("error", "ep_same")
    assert "refusing to overwrite" in state["reason"]
    assert hashlib.sha256(mcap.read_bytes()).hexdigest() == digest
    report = verify_bag(tmp_path / "bags" / "ep_same")
    assert report.ok, report.problems


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_compression_parameter_selects_the_chunk_compression(launch, probe_factory, tmp_path,
                                                             compression):
    desc = record_graph(str(tmp_path / "bags")).with_overrides("recorder",
                                                               compression=compression)
    graph = launch(desc)
    task = TaskSide(probe_factory(graph.domain_id))
    task.full_episode("ep_c", srp=0.3, pip=0.3, after=0.3)
    report = verify_bag(tmp_path / "bags" / "ep_c")
    assert report.ok, report.problems
    assert bag_info(tmp_path / "bags" / "ep_c").compression == compression


def test_a_frozen_recorder_of_an_unpaced_sim_closes_its_bag_as_incomplete_naming_the_hole(
        launch, probe_factory, tmp_path):
    # Nothing holds the sim for the recorder here (as on a robot): SIGSTOP overflows its
    # queues, and the recorder must notice what it did not receive.
    desc = record_graph(str(tmp_path / "bags")).with_overrides("sim", recorder_lead_s=0.0)
    graph = launch(desc)
    task = TaskSide(probe_factory(graph.domain_id))
    task.begin("ep_holed")
    task.spin_sim(0.5)
    pid = graph.processes["recorder"].popen.pid
    os.kill(pid, signal.SIGSTOP)
    try:
        task.spin_sim(3.0)  # 720 /clock and 360 /joint_states messages: over a queue's 200
    finally:
        os.kill(pid, signal.SIGCONT)
    task.spin_sim(0.5)
    closed = task.end("ep_holed")
    assert closed["holes"] >= 2, closed
    assert closed["reason"].startswith("data missing: /clock: hole of "), closed
    bag = tmp_path / "bags" / "ep_holed"
    summary = json.loads((bag / "craft_episode.json").read_text())
    assert summary["status"] == "incomplete"
    holed = {h["topic"] for h in summary["info"]["holes"]}
    assert {c.CLOCK.name, c.JOINT_STATES.name} <= holed, holed
    assert all(h["missing"] > 100 for h in summary["info"]["holes"]
               if h["topic"] == c.JOINT_STATES.name)
    report = verify_bag(bag)
    assert any(p.startswith("incomplete: data missing: /clock") for p in report.problems)
    assert any(p.startswith("/joint_states: hole of ") for p in report.problems), report.problems
    # With the recorder awake it records whole episodes again. DDS re-matches a reader that
    # was frozen on its own schedule: in about 1 of 8 runs one of the next episodes (1.5 sim s,
    # about 1 s of wall now that the sim renders faster) still lacks a best-effort stream or
    # two, so the recovery may take up to three episodes.
    problems = []
    for k in range(3):
        task.spin_sim(1.0)
        task.full_episode(f"ep_whole{k}", srp=0.5, pip=0.5, after=0.5)
        whole = verify_bag(tmp_path / "bags" / f"ep_whole{k}")
        if whole.ok:
            break
        problems.append(whole.problems)
    assert whole.ok, problems
