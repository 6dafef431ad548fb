"""Bag tools on a real recorded bag: info, verify (and its failure reasons), contact sheet."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import pytest

from craft_ros.bags.contact_sheet import contact_sheet
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import read_sidecar
from craft_ros.bags.reader import bag_info, cdr_stamp_ns, iter_raw, verify_bag
from craft_ros.bags.writer import EpisodeBagWriter
from craft_ros.episode import BagStatus
from craft_ros.types import EpisodeKind, Stage
from msgs_py import contract as c


def craft(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", "from craft_cli.main import main; main()", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.fixture
def bag_copy(recorded_bag: Path, tmp_path: Path) -> Path:
    dst = tmp_path / recorded_bag.name
    shutil.copytree(recorded_bag, dst)
    return dst


def mcap_of(bag: Path) -> Path:
    (mcap,) = bag.glob("*.mcap")
    return mcap


def test_info_reports_topics_rates_stages_and_summary(recorded_bag):
    info = bag_info(recorded_bag)
    topics = {t.name: t for t in info.topics}
    assert topics["/joint_states"].rate_hz == pytest.approx(120, rel=0.05)
    assert topics[c.color_topic("table")].rate_hz == pytest.approx(30, rel=0.05)
    assert info.summary is not None
    assert info.summary.kind is EpisodeKind.FULL
    assert [s.stage for s in info.summary.segments] == [Stage.SRP, Stage.PIP, Stage.SRP]
    assert info.duration_s == pytest.approx(1.5, abs=0.3)
    result = craft("bag", "info", str(recorded_bag), "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["episode"]["episode_id"] == "ep_fixture"
    assert [s[2] for s in data["stages"]] == ["SRP", "PIP", "SRP"]
    text = craft("bag", "info", str(recorded_bag))
    assert "stages:    SRP 0.00-" in text.stdout
    assert "/camera/wrist/depth/image_raw" in text.stdout


def test_verify_accepts_the_recorded_bag(recorded_bag):
    result = craft("bag", "verify", str(recorded_bag))
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.startswith("ok   ")


def test_truncated_mcap_is_reported_not_a_traceback(bag_copy):
    mcap = mcap_of(bag_copy)
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    report = verify_bag(bag_copy)
    assert not report.ok
    result = craft("bag", "verify", str(bag_copy))
    assert result.returncode == 1
    assert "Traceback" not in result.stdout + result.stderr
    assert result.stdout.startswith(f"FAIL {bag_copy}: ")
    assert result.stdout.count("\n") == 1


def test_garbage_mcap_is_reported(bag_copy):
    mcap_of(bag_copy).write_bytes(b"this is not an mcap file at all" * 100)
    report = verify_bag(bag_copy)
    assert not report.ok
    assert any("unreadable" in p or "not readable" in p for p in report.problems), report.problems


def test_broken_metadata_yaml_is_reported(bag_copy):
    (bag_copy / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    report = verify_bag(bag_copy)
    assert not report.ok
    result = craft("bag", "verify", str(bag_copy))
    assert result.returncode == 1
    assert "Traceback" not in result.stdout + result.stderr


def test_missing_metadata_means_incomplete(bag_copy):
    (bag_copy / "metadata.yaml").unlink()
    report = verify_bag(bag_copy)
    assert any("no metadata.yaml" in p for p in report.problems), report.problems


def test_stage_coverage_must_match_the_kind(bag_copy):
    sidecar = bag_copy / "craft_episode.json"
    meta = bag_copy / "metadata.yaml"
    summary = json.loads(sidecar.read_text())
    summary["kind"] = "srp"
    sidecar.write_text(json.dumps(summary))
    meta.write_text(meta.read_text().replace('\\"kind\\":\\"full\\"', '\\"kind\\":\\"srp\\"')
                    .replace('"kind":"full"', '"kind":"srp"'))
    report = verify_bag(bag_copy)
    assert any("do not match a srp episode" in p for p in report.problems), report.problems


def test_verify_of_a_directory_without_bags_fails(tmp_path):
    result = craft("bag", "verify", str(tmp_path))
    assert result.returncode == 1
    assert "no episode bags found" in result.stdout


def test_info_of_missing_bag_is_one_line(tmp_path):
    result = craft("bag", "info", str(tmp_path / "nope"))
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "no such bag directory" in result.stderr


def test_contact_sheet_marks_stages(recorded_bag, tmp_path):
    out = contact_sheet(recorded_bag, tmp_path / "sheet.png", frames=6)
    image = cv2.imread(str(out))
    assert image is not None
    assert image.shape[1] == 6 * (160 + 4)
    with pytest.raises(BagError, match="refusing to overwrite"):
        contact_sheet(recorded_bag, out)


def rewrite_without(src: Path, dst: Path, topic: str, from_s: float, to_s: float) -> int:
    """A copy of a real bag, closed as complete, without `topic`'s messages stamped in
    [from_s, to_s) after the episode began; how many were cut."""
    summary = read_sidecar(src)
    topics = [(t.name, t.type, c.TOPICS_BY_NAME[t.name].qos) for t in bag_info(src).topics]
    writer = EpisodeBagWriter(dst, replace(summary, status=BagStatus.RECORDING), topics)
    a, b = summary.start_ns + int(from_s * 1e9), summary.start_ns + int(to_s * 1e9)
    cut = 0
    for m in iter_raw(src):
        if m.topic == topic and a <= cdr_stamp_ns(m.data) < b:
            cut += 1
            continue
        writer.write(m.topic, m.log_ns, m.data)
    writer.close(summary)
    return cut


def test_verify_fails_a_bag_with_a_hole_naming_topic_and_span(recorded_bag, tmp_path):
    bag = tmp_path / "holed"
    cut = rewrite_without(recorded_bag, bag, c.JOINT_STATES.name, 0.3, 0.6)
    assert cut == pytest.approx(36, abs=1)  # 0.3 s at 120 Hz
    report = verify_bag(bag)
    (problem,) = report.problems
    assert problem.startswith("/joint_states: hole of 30")
    assert " ms from 0.29" in problem
    assert f"({cut} messages missing at 120 Hz)" in problem
    result = craft("bag", "verify", str(bag))
    assert result.returncode == 1
    assert result.stdout.startswith(f"FAIL {bag}: /joint_states: hole of ")
    # One camera frame less is no hole; the untouched original still verifies.
    assert verify_bag(recorded_bag).ok
    one = tmp_path / "one_frame"
    assert rewrite_without(recorded_bag, one, c.color_topic("table"), 0.5, 0.5 + 1 / 30) == 1
    assert verify_bag(one).ok, verify_bag(one).problems
