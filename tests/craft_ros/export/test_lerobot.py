"""`craft export lerobot` on real recorded bags (a full-stage one and an SRP-only one cut from
it), read back independently with pyarrow and PyAV, and with LeRobot's own reader when its
throwaway venv is there (README: "LeRobot export")."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import av
import numpy as np
import pyarrow.parquet as pq
import pytest

from craft_ros.bags.reader import bag_info, iter_raw
from craft_ros.bags.writer import EpisodeBagWriter, typestore
from craft_ros.episode import BagStatus, Segment
from craft_ros.export.lerobot import (
    CODEBASE_VERSION,
    ExportConfig,
    ExportError,
    Media,
    export_indices,
    export_lerobot,
    take_frames,
)
from craft_ros.mixing.actions import ActionConfig, action_labels
from craft_ros.mixing.episodes import load_trajectory
from craft_ros.types import EpisodeKind, Stage
from msgs_py import contract as c
from tests.conftest import craft_inprocess

HERE = Path(__file__).resolve().parent
LEROBOT_PYTHON = Path(os.environ.get("CRAFT_LEROBOT_PYTHON", "/tmp/lerobot-venv/bin/python"))


def rewrite(src: Path, dst_dir: Path, name: str, kind: EpisodeKind | None = None,
            until_ns: int | None = None, drop_every_other_table: bool = False,
            small_wrist: bool = False) -> Path:
    """A copy of a recorded bag through the recorder's writer: optionally an SRP-only episode
    (the first SRP segment), with half of the table images gone (a 15 Hz camera), or with
    64x64 wrist images."""
    info = bag_info(src)
    assert info.summary is not None
    summary = info.summary
    if kind is EpisodeKind.SRP:
        first = summary.segments[0]
        until_ns = first.end_ns
        summary = summary.with_outcome(True, 1.0, (Segment(first.start_ns, first.end_ns,
                                                           Stage.SRP),), first.end_ns,
                                       BagStatus.RECORDING)
        summary = type(summary).from_dict({**summary.to_dict(), "kind": "srp",
                                           "episode_id": name})
    else:
        summary = type(summary).from_dict({**summary.to_dict(), "episode_id": name})
    topics = [(t.name, t.type, c.TOPICS_BY_NAME[t.name].qos) for t in info.topics]
    writer = EpisodeBagWriter(dst_dir / name, summary, topics)
    table_seen = 0
    for m in iter_raw(src):
        if until_ns is not None and m.log_ns > until_ns and m.topic != c.EPISODE.name:
            continue
        if drop_every_other_table and m.topic == c.color_topic("table"):
            table_seen += 1
            if table_seen % 2 == 0:
                continue
        data = m.data
        if small_wrist and m.topic == c.color_topic("wrist"):
            msg = typestore().deserialize_cdr(data, m.msgtype)
            img = np.asarray(msg.data, np.uint8).reshape(msg.height, msg.width, 3)[::2, ::2]
            msg.height, msg.width, msg.step = img.shape[0], img.shape[1], img.shape[1] * 3
            msg.data = np.ascontiguousarray(img).reshape(-1)
            data = bytes(typestore().serialize_cdr(msg, m.msgtype))
        writer.write(m.topic, m.log_ns, data)
    writer.close(summary, dst_dir)
    return dst_dir / name


@pytest.fixture(scope="module")
def sources(recorded_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("export_src")
    full, srp = root / "full", root / "srp"
    full.mkdir()
    srp.mkdir()
    rewrite(recorded_bag, full, "ep_full_0")
    rewrite(recorded_bag, full, "ep_full_1")
    rewrite(recorded_bag, srp, "ep_srp_0", kind=EpisodeKind.SRP)
    return full, srp


@pytest.fixture(scope="module")
def exported(sources: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("export") / "ds"
    export_lerobot(ExportConfig(sources, out, "craft-ros/test", 30, Media.VIDEO))
    return out


def expected(sources: tuple[Path, Path]) -> list[dict[str, object]]:
    """What each episode should hold, straight from the bags."""
    out = []
    for d in sources:
        for bag in sorted(p for p in d.iterdir() if p.is_dir()):
            traj = load_trajectory(bag)
            sub = take_frames(traj, export_indices(traj.stamps_ns, 30))
            out.append({"bag": bag, "traj": sub,
                        "actions": action_labels(sub, ActionConfig(chunk=1))[:, 0, :]})
    return out


def test_dataset_has_the_v3_layout_schema_and_the_bags_frames(exported, sources):
    info = json.loads((exported / "meta" / "info.json").read_text())
    eps = expected(sources)
    assert info["codebase_version"] == CODEBASE_VERSION == "v3.0"
    assert info["fps"] == 30
    assert info["total_episodes"] == 3
    assert info["total_frames"] == sum(e["traj"].n_frames for e in eps)
    feats = info["features"]
    assert feats["observation.state"]["shape"] == [10]
    assert feats["observation.state"]["names"][-1] == "gripper_width"
    assert feats["observation.ee_pose"]["shape"] == [7]
    assert feats["action"]["names"] == ["dx", "dy", "dz", "r1", "r2", "r3", "gripper"]
    for cam in ("table", "wrist"):
        ft = feats[f"observation.images.{cam}"]
        assert ft["dtype"] == "video"
        assert ft["shape"] == [128, 128, 3]
    for name in ("timestamp", "frame_index", "episode_index", "index", "task_index",
                 "subtask_index"):
        assert feats[name]["shape"] == [1]
    data = pq.read_table(exported / "data" / "chunk-000" / "file-000.parquet")
    non_video = {k for k, v in feats.items() if v["dtype"] != "video"}
    assert set(data.column_names) == non_video
    assert data.num_rows == info["total_frames"]
    assert data.column("index").to_pylist() == list(range(data.num_rows))
    episodes = pq.read_table(exported / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    rows = episodes.to_pylist()
    assert [r["craft/kind"] for r in rows] == ["full", "full", "srp"]
    start = 0
    for ep, (row, want) in enumerate(zip(rows, eps, strict=True)):
        traj = want["traj"]
        n = traj.n_frames
        assert row["episode_index"] == ep
        assert row["length"] == n
        assert (row["dataset_from_index"], row["dataset_to_index"]) == (start, start + n)
        assert row["tasks"] == [traj.instruction]
        assert row["craft/seed"] == traj.summary.seed
        assert row["craft/split"] == traj.summary.split.value
        assert row["craft/success"] is True
        assert row["stats/action/count"] == [n]
        frames = data.slice(start, n)
        assert frames.column("episode_index").to_pylist() == [ep] * n
        assert frames.column("frame_index").to_pylist() == list(range(n))
        assert np.allclose(frames.column("timestamp").to_numpy(), np.arange(n) / 30)
        # Per-frame subtask = the recorded stage of that frame.
        assert frames.column("subtask_index").to_pylist() == traj.stages.astype(int).tolist()
        state = np.array(frames.column("observation.state").to_pylist(), np.float32)
        assert np.allclose(state[:, :9], traj.joint_pos)
        actions = np.array(frames.column("action").to_pylist(), np.float32)
        assert np.allclose(actions, want["actions"], atol=1e-6)
        for cam in ("table", "wrist"):
            key = f"observation.images.{cam}"
            assert row[f"videos/{key}/to_timestamp"] == pytest.approx(n / 30)
            path = exported / "videos" / key / "chunk-000" / f"file-{ep:03d}.mp4"
            with av.open(str(path)) as container:
                decoded = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
            assert len(decoded) == n
            want_img = traj.table if cam == "table" else traj.wrist
            assert np.abs(decoded[n // 2].astype(int) - want_img[n // 2]).mean() < 8
        start += n
    assert rows[2]["length"] < rows[0]["length"]  # the SRP episode stops at the approach
    assert set(data.slice(rows[2]["dataset_from_index"], rows[2]["length"])
               .column("subtask_index").to_pylist()) == {0}


def test_tasks_subtasks_and_stats_files(exported):
    subtasks = pq.read_table(exported / "meta" / "subtasks.parquet")
    assert subtasks.column("subtask").to_pylist() == ["SRP", "PIP"]
    assert subtasks.column("subtask_index").to_pylist() == [0, 1]
    pandas_meta = json.loads(subtasks.schema.metadata[b"pandas"])
    assert pandas_meta["index_columns"] == ["subtask"]  # LeRobot: subtasks.iloc[i].name
    tasks = pq.read_table(exported / "meta" / "tasks.parquet")
    assert tasks.column("task").to_pylist() == ["pick up the red cube"]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    stats = json.loads((exported / "meta" / "stats.json").read_text())
    info = json.loads((exported / "meta" / "info.json").read_text())
    assert stats["action"]["count"] == [info["total_frames"]]
    assert np.array(stats["observation.images.table"]["mean"]).shape == (3, 1, 1)
    for key in ("min", "max", "mean", "std", "q01", "q50", "q99"):
        assert len(stats["observation.state"][key]) == 10
    assert stats["subtask_index"]["min"] == [0]
    assert stats["subtask_index"]["max"] == [1]


def test_images_mode_embeds_pngs(sources, tmp_path):
    out = tmp_path / "ds_img"
    gone = subprocess.Popen(["true"])  # a finished process: its pid is free
    gone.wait()
    stale = tmp_path / f".ds_img.tmp-{gone.pid}"  # left by an export that was killed
    (stale / "meta").mkdir(parents=True)
    result = export_lerobot(ExportConfig(sources, out, fps=15, media=Media.IMAGES))
    assert not stale.exists()
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["video_path"] is None
    assert info["features"]["observation.images.wrist"]["dtype"] == "image"
    assert not (out / "videos").exists()
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    png = data.column("observation.images.table")[0].as_py()["bytes"]
    assert png.startswith(b"\x89PNG")
    assert result.frames == data.num_rows
    at_15 = at_30 = 0
    for d in sources:
        for bag in (p for p in d.iterdir() if p.is_dir()):
            stamps = load_trajectory(bag, images=False).stamps_ns
            at_15 += len(export_indices(stamps, 15))
            at_30 += len(stamps)
    assert result.frames == at_15
    assert at_30 / 2 - 3 <= at_15 <= at_30 / 2 + 3


def test_bad_input_is_one_error_and_nothing_is_written(sources, exported, recorded_bag,
                                                       tmp_path):
    with pytest.raises(ExportError, match="exists already, refusing to overwrite"):
        export_lerobot(ExportConfig(sources, exported))
    broken = tmp_path / "broken"
    broken.mkdir()
    bag = rewrite(recorded_bag, broken, "ep_cut")
    mcap = bag / "ep_cut.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    with pytest.raises(ExportError, match=r"ep_cut: does not verify: .*readable"):
        export_lerobot(ExportConfig((sources[0], broken), tmp_path / "ds"))
    slow = tmp_path / "slow"
    slow.mkdir()
    rewrite(recorded_bag, slow, "ep_15hz", drop_every_other_table=True)
    with pytest.raises(ExportError, match=r"mixed camera frame rates: 15\.0 Hz .* and 30\.0 Hz"):
        export_lerobot(ExportConfig((sources[0], slow), tmp_path / "ds"))
    with pytest.raises(ExportError, match="--fps 60 is above the bags' camera rate"):
        export_lerobot(ExportConfig(sources, tmp_path / "ds", fps=60))
    # Found only while writing (after the first episodes are out): still nothing left behind.
    small = tmp_path / "small"
    small.mkdir()
    rewrite(recorded_bag, small, "ep_small", small_wrist=True)
    with pytest.raises(ExportError, match=r"ep_small: camera image sizes .* differ"):
        export_lerobot(ExportConfig((sources[0], small), tmp_path / "ds"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken", "slow", "small"]


def test_cli_reports_frames_per_second_and_refuses_to_overwrite(sources, tmp_path, capsys):
    out = tmp_path / "ds"
    code, stdout, _ = craft_inprocess(capsys, "export", "lerobot", *sources, "--out", out,
                                      "--images")
    assert code == 0
    assert stdout.count("\n") == 1
    assert "3 episodes (2 full, 1 srp)" in stdout
    assert "frames/s" in stdout
    code, stdout, stderr = craft_inprocess(capsys, "export", "lerobot", *sources, "--out", out)
    assert code == 2
    assert stderr.strip().count("\n") == 0
    assert "refusing to overwrite" in stderr


@pytest.mark.skipif(not LEROBOT_PYTHON.exists(),
                    reason=f"no LeRobot venv at {LEROBOT_PYTHON} (README: LeRobot export)")
def test_lerobot_loads_the_export(exported, sources):
    result = subprocess.run([str(LEROBOT_PYTHON), str(HERE / "lerobot_load.py"), str(exported),
                             "craft-ros/test"], capture_output=True, text=True, timeout=600,
                            cwd=exported.parent, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    seen = json.loads(result.stdout.strip().splitlines()[-1])
    eps = expected(sources)
    assert seen["episodes"] == 3
    assert seen["frames"] == sum(e["traj"].n_frames for e in eps)
    assert seen["fps"] == 30
    assert seen["subtasks"] == ["SRP", "PIP"]
    assert seen["video_keys"] == ["observation.images.table", "observation.images.wrist"]
    assert seen["shapes"]["observation.images.table"] == [3, 128, 128]
    for ep, want in enumerate(eps):
        codes, counts = np.unique(want["traj"].stages, return_counts=True)
        assert seen["subtask_counts"][str(ep)] == {str(int(k)): int(v)
                                                   for k, v in zip(codes, counts, strict=True)}
    assert seen["first"]["subtask"] == "SRP"
    assert seen["first"]["task"] == "pick up the red cube"
