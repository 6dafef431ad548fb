"""`craft bag view` and `craft export view` with --save: the .rrd read back with Rerun's own
reader (rerun.chunk.RrdReader) holds one recording per bag (or dataset) with the expected
entities, each with one row per message (or frame), on the bag's own time; bad input is one
line and a non-zero exit."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from craft_ros.bags.reader import bag_info, cdr_stamp_ns, iter_raw
from craft_ros.bags.writer import EpisodeBagWriter, typestore
from craft_ros.export.lerobot import ExportConfig, Media, export_lerobot
from craft_ros.perception import DetectionReport
from craft_ros.types import Stage
from msgs_py import contract as c
from tests.conftest import craft_inprocess

Rows = dict[str, Counter[str]]  # recording id -> entity path -> temporal rows


Times = dict[str, dict[str, dict[str, list[int]]]]  # recording -> entity -> timeline -> values


def read_rrd(path: Path) -> tuple[Rows, dict[str, set[str]], Times]:
    """Per recording: temporal rows by entity, the static entities, and each entity's times
    on each timeline (ns, or sequence numbers)."""
    reader = RrdReader(path)
    rows: Rows = {}
    static: dict[str, set[str]] = {}
    times: Times = {}
    for store in reader.recordings():
        n: Counter[str] = Counter()
        s: set[str] = set()
        t: dict[str, dict[str, list[int]]] = {}
        for chunk in reader.stream(store=store):
            if chunk.is_static:
                s.add(chunk.entity_path)
                continue
            n[chunk.entity_path] += chunk.num_rows
            batch = chunk.to_record_batch()
            for timeline in chunk.timeline_names:
                col = batch.column(timeline).cast(pa.int64())
                t.setdefault(chunk.entity_path, {}).setdefault(timeline, []).extend(
                    col.to_pylist())
        rows[store.recording_id], static[store.recording_id] = n, s
        times[store.recording_id] = t
    return rows, static, times


def with_detections(src: Path, dst_dir: Path, name: str) -> tuple[Path, int, int]:
    """A copy of a recorded bag (episode `name`) with a detector report per table image,
    found on every other one; (bag, reports, found)."""
    info = bag_info(src)
    assert info.summary is not None
    summary = type(info.summary).from_dict({**info.summary.to_dict(), "episode_id": name})
    topics = [(t.name, t.type, c.TOPICS_BY_NAME[t.name].qos) for t in info.topics]
    topics.append((c.DETECTION.name, c.DETECTION.type, c.DETECTION.qos))
    writer = EpisodeBagWriter(dst_dir / name, summary, topics)
    string = typestore().types["std_msgs/msg/String"]
    reports = found = 0
    for m in iter_raw(src):
        data = m.data
        if m.topic == c.EPISODE.name:
            body = json.loads(typestore().deserialize_cdr(data, m.msgtype).data)
            data = bytes(typestore().serialize_cdr(
                string(data=json.dumps({**body, "episode_id": name})), m.msgtype))
        writer.write(m.topic, m.log_ns, data)
        if m.topic == c.color_topic("table"):
            hit = reports % 2 == 0
            report = DetectionReport(cdr_stamp_ns(m.data), "red_cube", hit, (0.4, 0.0, 0.02),
                                     0.9 if hit else 0.1, (10, 20, 40, 50) if hit else (0, 0, 0, 0))
            writer.write(c.DETECTION.name, m.log_ns, bytes(typestore().serialize_cdr(
                string(data=report.to_json()), "std_msgs/msg/String")))
            reports += 1
            found += hit
    writer.close(summary, dst_dir)
    return dst_dir / name, reports, found


def stamps(bag: Path, topic: str) -> list[int]:
    return [cdr_stamp_ns(m.data) for m in iter_raw(bag, (topic,))]


def test_bag_view_saves_one_recording_per_bag_with_every_message(recorded_bag, tmp_path,
                                                                 capsys):
    copy, reports, found = with_detections(recorded_bag, tmp_path, "ep_view_det")
    out = tmp_path / "view.rrd"
    code, stdout, err = craft_inprocess(capsys, "bag", "view", recorded_bag, copy, "--save", out)
    assert code == 0, err
    assert len(stdout.strip().splitlines()) == 1
    assert "2 recordings" in stdout
    rows, static, times = read_rrd(out)
    assert set(rows) == {recorded_bag.name, "ep_view_det"}
    counts = {t.name: t.count for t in bag_info(recorded_bag).topics}
    for rec in rows:
        n = rows[rec]
        for cam in c.CAMERAS:
            assert n[f"/cameras/{cam}"] == counts[c.color_topic(cam)], (rec, cam)
        for joint in c.JOINT_NAMES:
            assert n[f"/joints/{joint}"] == counts[c.JOINT_STATES.name], (rec, joint)
        assert n["/gripper/width"] == counts[c.JOINT_STATES.name]
        assert n["/world/tcp"] == counts[c.EE_POSE.name]
        assert n["/world/objects"] == counts[c.SIM_OBJECTS.name]
        assert n["/events/stage"] == counts[c.STAGE.name]
        # SRP, PIP, SRP: SRP rises twice and falls twice, PIP starts at 0, rises, falls.
        assert (n["/stage/SRP"], n["/stage/PIP"]) == (4, 3)
        assert n["/world/tf/panda_link1"] == counts[c.TF.name]
        assert {"/summary", f"/world/tf/{c.EE_FRAME}"} <= static[rec]
        # The arm's meshes from /robot_description, one per link with a visual.
        meshes = {e.split("/")[-2] for e in static[rec] if "/visual_geometries/" in e}
        assert {f"panda_link{i}" for i in range(8)} | {"panda_hand"} <= meshes, meshes
        # On the bag's own time: the images at their header stamps.
        assert set(times[rec]["/cameras/table"]) == {"sim_time"}
        assert sorted(times[rec]["/cameras/table"]["sim_time"]) == stamps(
            recorded_bag, c.color_topic("table"))
    det = rows["ep_view_det"]
    assert det["/detection/confidence"] == reports
    assert det["/cameras/table/detection"] == reports  # a box, or a clear when none is found
    assert "/detection/confidence" not in rows[recorded_bag.name]
    assert found == (reports + 1) // 2


def test_export_view_saves_the_dataset_frames(recorded_bag, tmp_path, capsys):
    src = tmp_path / "src"
    src.mkdir()
    shutil.copytree(recorded_bag, src / recorded_bag.name)
    for media in (Media.VIDEO, Media.IMAGES):
        ds = tmp_path / f"ds_{media.value}"
        export_lerobot(ExportConfig((src,), ds, "craft-ros/view", 30, media))
        info = json.loads((ds / "meta" / "info.json").read_text())
        frames = info["total_frames"]
        out = tmp_path / f"{media.value}.rrd"
        code, stdout, err = craft_inprocess(capsys, "export", "view", ds, "--save", out)
        assert code == 0, err
        assert len(stdout.strip().splitlines()) == 1
        rows, static, times = read_rrd(out)
        (n,) = rows.values()
        for cam in c.CAMERAS:
            assert n[f"/cameras/{cam}"] == frames, (media, cam)
        for joint in c.JOINT_NAMES:
            assert n[f"/joints/{joint}"] == frames
        assert n["/gripper/width"] == frames
        for name in info["features"]["action"]["names"]:
            assert n[f"/action/{name}"] == frames
        assert n["/world/tcp"] == frames
        assert n["/events/episode"] == info["total_episodes"]
        # SRP, PIP, SRP: both bands are set at the first frame and at each change.
        assert (n[f"/stage/{Stage.SRP.value}"], n[f"/stage/{Stage.PIP.value}"]) == (3, 3)
        assert "/summary" in static[next(iter(static))]
        # Frame i of the dataset at frame i and dataset_time i / fps.
        t = times[next(iter(times))]["/cameras/table"]
        assert sorted(t["frame"]) == list(range(frames))
        assert np.array_equal(sorted(t["dataset_time"]), np.arange(frames) * 1_000_000_000 // 30)


def one_error(capsys, *argv: object) -> str:
    code, _, err = craft_inprocess(capsys, *argv)
    lines = err.strip().splitlines()
    assert code != 0
    assert len(lines) == 1, lines
    assert lines[0].startswith("craft "), lines
    return lines[0]


def test_bad_input_is_one_line_and_nothing_is_written(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out.rrd"
    assert "no such bag" in one_error(capsys, "bag", "view", tmp_path / "nope", "--save", out)
    plain = tmp_path / "plain"
    plain.mkdir()
    assert "no episode bags" in one_error(capsys, "bag", "view", plain, "--save", out)
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "metadata.yaml").write_text("not: a bag\n")
    assert str(fake) in one_error(capsys, "bag", "view", fake, "--save", out)
    assert not out.exists()
    assert not list(tmp_path.glob(".out.rrd*"))
    out.write_text("keep")
    assert "refusing to overwrite" in one_error(capsys, "bag", "view", plain, "--save", out)
    assert "refusing to overwrite" in one_error(capsys, "export", "view", plain, "--save", out)
    assert out.read_text() == "keep"
    assert "no such dataset" in one_error(capsys, "export", "view", tmp_path / "nope",
                                          "--save", tmp_path / "x.rrd")
    assert "not a LeRobot dataset" in one_error(capsys, "export", "view", plain,
                                                "--save", tmp_path / "x.rrd")
    (plain / "meta").mkdir()
    (plain / "meta" / "info.json").write_text(json.dumps({"codebase_version": "v2.1"}))
    assert "v3.0" in one_error(capsys, "export", "view", plain, "--save", tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()
    assert ".rrd" in one_error(capsys, "bag", "view", tmp_path / "nope", "--save",
                               tmp_path / "x.png")


def test_without_a_display_view_suggests_save(recorded_bag, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert "--save" in one_error(capsys, "bag", "view", recorded_bag)


def test_force_replaces_an_existing_save_file(recorded_bag, tmp_path, capsys):
    out = tmp_path / "v.rrd"
    out.write_text("old")
    code, _, err = craft_inprocess(capsys, "bag", "view", recorded_bag, "--save", out, "--force")
    assert code == 0, err
    rows, _, _ = read_rrd(out)
    assert set(rows) == {recorded_bag.name}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
