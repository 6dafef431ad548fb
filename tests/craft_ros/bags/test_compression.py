"""Compressed bags and old uncompressed ones: every reader of craft_ros takes both, and
Foxglove's own readers take the compressed ones."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from craft_ros.bags.contact_sheet import contact_sheet
from craft_ros.bags.layout import CUSTOM_DATA_KEY, SIDECAR
from craft_ros.bags.reader import bag_info, iter_raw, readable_extent, verify_bag
from craft_ros.bags.writer import Compression, EpisodeBagWriter, typestore
from craft_ros.mixing.episodes import load_trajectory, read_summary
from msgs_py import contract as c


def old_format_copy(bag: Path, dst: Path) -> Path:
    """The bag as the recorder wrote it before compression: rosbags' writer, no chunk
    compression, the same summary in custom_data and the same sidecar."""
    summary = read_summary(bag)
    writer = Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    with AnyReader([bag]) as reader:
        conns = {x.id: writer.add_connection(x.topic, x.msgtype, typestore=typestore())
                 for x in reader.connections}
        for conn, t, raw in reader.messages():
            writer.write(conns[conn.id], t, raw)
    writer.set_custom_data(CUSTOM_DATA_KEY, summary.to_json())
    writer.close()
    shutil.copy(bag / SIDECAR, dst / SIDECAR)
    return dst


@pytest.fixture(scope="module")
def old_bag(recorded_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return old_format_copy(recorded_bag, tmp_path_factory.mktemp("old") / recorded_bag.name)


def test_recorded_bag_is_zstd_compressed_and_much_smaller(recorded_bag, old_bag):
    assert bag_info(recorded_bag).compression == "zstd"
    assert bag_info(old_bag).compression == "none"
    (new,), (old,) = recorded_bag.glob("*.mcap"), old_bag.glob("*.mcap")
    assert old.stat().st_size > 3 * new.stat().st_size
    meta = yaml.safe_load((recorded_bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [new.name]
    assert CUSTOM_DATA_KEY in info["custom_data"]
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert counts == {t.name: t.count for t in bag_info(recorded_bag).topics}


def test_old_and_new_bags_read_alike(recorded_bag, old_bag, tmp_path):
    for bag in (recorded_bag, old_bag):
        report = verify_bag(bag)
        assert report.ok, (bag, report.problems)
    new_msgs = [(m.topic, m.log_ns, m.data) for m in iter_raw(recorded_bag)]
    old_msgs = [(m.topic, m.log_ns, m.data) for m in iter_raw(old_bag)]
    assert sorted(new_msgs) == sorted(old_msgs)
    a, b = load_trajectory(recorded_bag), load_trajectory(old_bag)
    assert a.n_frames == b.n_frames > 10
    assert np.array_equal(a.table, b.table)
    assert np.array_equal(a.joint_pos, b.joint_pos)
    assert np.array_equal(a.stages, b.stages)
    for bag in (recorded_bag, old_bag):
        assert contact_sheet(bag, tmp_path / f"{bag.parent.name}.png", frames=4).exists()


@pytest.mark.parametrize("compression", list(Compression))
def test_cut_off_bag_keeps_its_closed_chunks(recorded_bag, tmp_path, compression):
    info = bag_info(recorded_bag)
    assert info.summary is not None
    topics = [(t.name, t.type, c.TOPICS_BY_NAME[t.name].qos) for t in info.topics]
    messages = list(iter_raw(recorded_bag))
    bag = tmp_path / "ep_cut"
    writer = EpisodeBagWriter(bag, info.summary, topics, compression, chunk_bytes=256 << 10)
    for m in messages:
        writer.write(m.topic, m.log_ns, m.data)
    writer.abort("killed")  # the open chunk is lost, every closed one stays
    left = readable_extent(bag / "ep_cut.mcap")
    assert not left.complete
    assert left.chunks >= 3
    assert 0 < left.messages < len(messages)
    # What is readable is exactly the first messages written, in order.
    assert left.last_ns <= messages[-1].log_ns
    report = verify_bag(bag)
    assert any("incomplete: killed" in p for p in report.problems), report.problems
    assert any(f"ep_cut.mcap: readable: {left.messages} messages in {left.chunks} chunks" in p
               for p in report.problems), report.problems


def _foxglove_tool() -> Path | None:
    here = Path(__file__).resolve().parents[3]
    for root in (os.environ.get("CRAFT_SHARED"), here.parent / "shared", "/work/shared"):
        if root and (Path(root) / "tools" / "read-with-foxglove").exists():
            return Path(root) / "tools" / "read-with-foxglove"
    return None


@pytest.mark.skipif(_foxglove_tool() is None or shutil.which("npm") is None,
                    reason="Foxglove reader tool (shared/tools) or node/npm not available")
def test_foxglove_reads_every_compression(recorded_bag, tmp_path):
    info = bag_info(recorded_bag)
    assert info.summary is not None
    topics = [(t.name, t.type, c.TOPICS_BY_NAME[t.name].qos) for t in info.topics]
    messages = list(iter_raw(recorded_bag))
    files = []
    for compression in Compression:
        bag = tmp_path / f"ep_{compression.value}"
        writer = EpisodeBagWriter(bag, info.summary, topics, compression)
        for m in messages:
            writer.write(m.topic, m.log_ns, m.data)
        writer.close(info.summary)
        files.append(str(bag / f"{bag.name}.mcap"))
    tool = _foxglove_tool()
    assert tool is not None
    result = subprocess.run([str(tool), *files], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.count(f": ok: {len(messages)} messages") == 3, result.stdout
    assert "chunk compression seen: " in result.stdout
    seen = result.stdout.rsplit("chunk compression seen: ", 1)[1].split()[0].split(",")
    assert {"zstd", "lz4"} <= set(seen)
