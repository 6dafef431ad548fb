"""The SRP graph from perception alone: no ground truth below the sim, mixable bags, and the
detector running against a replayed bag with no simulator at all."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from craft_ros.bags.layout import read_sidecar
from craft_ros.bags.reader import bag_info, decoded, verify_bag
from craft_ros.catalog import get_object
from craft_ros.geometry import Pose
from craft_ros.perception import DetectionReport
from craft_ros.types import Stage
from launch_py.description import LaunchDescription, NodeSpec
from launch_py.domains import graph_environment
from launch_py.graphs import collect_srp_graph
from msgs_py import contract as c
from nodes.poses import pose_of
from tests.conftest import subscribed_topics_when_up

pytestmark = pytest.mark.graph


def test_no_node_but_the_sim_reads_ground_truth(launch, probe_factory, tmp_path):
    graph = launch(collect_srp_graph(str(tmp_path / "bags"), episodes=1, first_seed=3))
    probe = probe_factory(graph.domain_id)
    expected = {"sim", "recorder", "detector", "approach_sampler", "planner", "task_manager"}

    readers: dict[str, set[str]] = {}

    def all_seen() -> bool:
        """Every node constructed, and the probe has discovered all its subscriptions."""
        names = {n for n, _ in probe.node.get_node_names_and_namespaces()}
        for name in expected:
            n = subscribed_topics_when_up(graph, name)
            if n is None or name not in names:
                return False
            subs = probe.node.get_subscriber_names_and_types_by_node(name, "/")
            readers[name] = {topic for topic, _ in subs}
            if len(readers[name]) < n:
                return False
        return True

    assert probe.spin_until(all_seen, timeout=90), readers
    assert readers.keys() == expected
    assert any(t.startswith("/camera/table") for t in readers["detector"])
    for name, topics in readers.items():
        truth = {t for t in topics if t.startswith(c.GROUND_TRUTH_PREFIX)}
        if name == "recorder":
            continue  # records ground truth for reproduction; it reads nothing of it
        assert not truth, f"{name} subscribes to ground truth {truth}"


CRAFT = [sys.executable, "-c", "from craft_cli.main import main; main()"]


@pytest.fixture(scope="module")
def srp_bag(tmp_path_factory) -> Path:
    """One SRP-only episode of the yellow can; its approach pose comes from the can's labels."""
    root = tmp_path_factory.mktemp("srp")
    cache, out = root / "grasp_cache", root / "bags"
    annotated = subprocess.run([*CRAFT, "annotate", "yellow_can", "--cache", str(cache)],
                               capture_output=True, text=True, timeout=300)
    assert annotated.returncode == 0, annotated.stderr[-3000:]
    result = subprocess.run(
        [*CRAFT, "collect", "--mode", "srp", "--episodes", "1", "--seed", "5", "--out", str(out),
         "--objects", "yellow_can", "--grasp-cache", str(cache)],
        capture_output=True, text=True, timeout=400)
    assert result.returncode == 0, result.stderr[-3000:]
    # A scene may take more than one attempt (a discarded one keeps its bag); use the success.
    (bag,) = [p for p in out.iterdir() if (p / "craft_episode.json").exists()
              and read_sidecar(p).success]
    return bag


@pytest.mark.timeout(900)  # pays for the srp_bag collection
def test_srp_bag_holds_srp_only_and_the_full_stage_topics(srp_bag, recorded_bag):
    report = verify_bag(srp_bag)
    assert report.ok, report.problems
    s = read_sidecar(srp_bag)
    assert [seg.stage for seg in s.segments] == [Stage.SRP]
    assert s.success is True, s.info
    assert s.info["reach_error_m"] <= 0.01
    # g_app of a label: the grasp near the can, up to 15 cm back and 5 cm aside (paper's dT)
    assert 0.0 < s.info["approach_distance"] <= 0.25
    srp_topics = {t.name for t in bag_info(srp_bag).topics}
    full_topics = {t.name for t in bag_info(recorded_bag).topics}
    assert srp_topics == full_topics


def test_detector_finds_the_target_in_a_replay_without_sim(srp_bag, launch, probe_factory):
    detector_only = LaunchDescription("detect", (NodeSpec("nodes.detector_node", "detector"),))
    graph = launch(detector_only)
    probe = probe_factory(graph.domain_id)
    reports = probe.subscribe(c.DETECTION)
    names = probe.spin_until(lambda: ("detector", "/") in
                             probe.node.get_node_names_and_namespaces(), timeout=60)
    assert names
    result = subprocess.run(
        [sys.executable, "-c", "from craft_cli.main import main; main()", "replay",
         str(srp_bag), "--rate", "0"], env=graph_environment(graph.domain_id),
        capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr

    def found_reports() -> list[DetectionReport]:
        return [r for r in (DetectionReport.from_json(m.data) for m in reports) if r.found]

    assert probe.spin_until(lambda: len(found_reports()) >= 10, timeout=60), len(reports)
    found = found_reports()
    target = read_sidecar(srp_bag).target
    assert {r.target for r in found} == {target}
    # Ground truth from the bag (the test may read it; the detector never did).
    truth = None
    for _, _, msg in decoded(srp_bag, (c.SIM_OBJECTS.name,)):
        truth = {mk.text: pose_of(mk) for mk in msg.markers}
        break
    assert truth is not None
    lo, hi = get_object(target).bounds()
    centre = np.array((truth[target] * Pose(tuple((np.array(lo) + np.array(hi)) / 2))).position)
    first = np.array(found[0].position)
    assert np.linalg.norm(first - centre) < 0.03, (first, centre)
    assert json.loads(json.dumps(found[0].box))
