"""A LeRobot v3.0 dataset (as `craft export lerobot` writes it) as a view: both cameras, the
state (joints, gripper) and action plots, the subtask bands, the TCP in 3D, one log line per
episode and a summary document.

Episodes follow one another on the dataset's global frame index (timeline `frame`, and
`dataset_time` = index / fps). Data comes from the parquet files (pyarrow), images from the
mp4 files (PyAV) or from the PNG frames inside the parquet files.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from craft_ros.viewing.records import (
    BANDED_STAGES,
    EVENTS,
    GRIPPER_WIDTH,
    SUMMARY,
    TCP,
    Document,
    Image,
    Level,
    Log,
    Points,
    Record,
    Scalar,
    Series,
    View,
    ViewError,
    camera_entity,
    joint_colour,
    joint_entity,
    plot_styles,
    stage_entity,
)
from msgs_py.contract import JOINT_NAMES

TIMELINE = "dataset_time"
FRAME_TIMELINE = "frame"
PLOTS = ("joints", "gripper", "action", "stage")
CODEBASE_VERSION = "v3.0"
IMAGE_PREFIX = "observation.images."
EPISODES_GLOB = "meta/episodes/*/*.parquet"
TCP_COLOUR = (250, 200, 30)
SUMMARY_EPISODES = 200  # rows of the episode table in the summary


@dataclass(frozen=True)
class DatasetMeta:
    """What meta/ says: info.json, the episode rows (stats left out), tasks and subtasks."""

    root: Path
    info: dict[str, Any]
    episodes: list[dict[str, Any]]
    subtasks: list[str]  # by subtask_index

    @property
    def fps(self) -> int:
        """Frames per second."""
        return int(self.info["fps"])

    @property
    def features(self) -> dict[str, Any]:
        """info.json features."""
        return dict(self.info["features"])

    @property
    def cameras(self) -> dict[str, str]:
        """Camera name -> image feature key."""
        return {k[len(IMAGE_PREFIX):]: k for k, f in self.features.items()
                if k.startswith(IMAGE_PREFIX) and f.get("dtype") in ("video", "image")}

    def names(self, feature: str) -> list[str]:
        """The element names of a vector feature (empty if absent)."""
        ft = self.features.get(feature)
        return list(ft.get("names") or []) if ft else []


def _table(path: Path, what: str, **kwargs: Any) -> pa.Table:
    try:
        return pq.read_table(path, **kwargs)
    except (OSError, pa.ArrowException) as e:
        raise ViewError(f"{path}: unreadable {what}: {str(e).splitlines()[0]}") from None


def read_meta(ds: Path) -> DatasetMeta:
    """meta/ of a v3.0 dataset; ViewError naming what is missing or wrong."""
    ds = Path(ds)
    if not ds.is_dir():
        raise ViewError(f"{ds}: no such dataset directory")
    info_path = ds / "meta" / "info.json"
    if not info_path.is_file():
        raise ViewError(f"{ds}: not a LeRobot dataset (no meta/info.json)")
    try:
        info = json.loads(info_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ViewError(f"{info_path}: unreadable: {e}") from None
    if not isinstance(info, dict) or info.get("codebase_version") != CODEBASE_VERSION:
        version = info.get("codebase_version") if isinstance(info, dict) else None
        raise ViewError(f"{ds}: codebase_version {version!r}, only {CODEBASE_VERSION} datasets "
                        f"can be viewed")
    for key in ("fps", "features", "data_path"):
        if key not in info:
            raise ViewError(f"{info_path}: no {key!r}")
    files = sorted(ds.glob(EPISODES_GLOB))
    if not files:
        raise ViewError(f"{ds}: no episodes ({EPISODES_GLOB})")
    rows: list[dict[str, Any]] = []
    for f in files:
        table = _table(f, "episodes file")
        keep = [n for n in table.column_names if not n.startswith("stats/")]
        rows += table.select(keep).to_pylist()
    rows.sort(key=lambda r: int(r["episode_index"]))
    subtasks: list[str] = []
    sub_path = ds / "meta" / "subtasks.parquet"
    if sub_path.is_file():
        sub = _table(sub_path, "subtasks file").to_pylist()
        subtasks = [str(r["subtask"]) for r in sorted(sub, key=lambda r: r["subtask_index"])]
    return DatasetMeta(ds, info, rows, subtasks)


def summary_markdown(meta: DatasetMeta) -> str:
    """The dataset's info and its episodes as a Markdown document."""
    info = meta.info
    craft = info.get("craft") or {}
    lines = [f"# {craft.get('repo_id', meta.root.name)}", "", "| | |", "|---|---|",
             f"| dataset | `{meta.root}` |", f"| format | LeRobot {info['codebase_version']} |",
             f"| episodes | {info.get('total_episodes', len(meta.episodes))} |",
             f"| frames | {info.get('total_frames', '?')} at {meta.fps} fps |",
             f"| tasks | {info.get('total_tasks', '?')} |",
             f"| subtasks | {', '.join(meta.subtasks) or '-'} |",
             f"| cameras | {', '.join(meta.cameras) or '-'} |", "",
             "| episode | id | kind | frames | outcome | task |", "|---:|---|---|---:|---|---|"]
    for r in meta.episodes[:SUMMARY_EPISODES]:
        success = r.get("craft/success")
        outcome = "-" if success is None else ("success" if success else "failure")
        task = "; ".join(r.get("tasks") or [])
        lines.append(f"| {r['episode_index']} | {r.get('craft/episode_id', '')} | "
                     f"{r.get('craft/kind', '')} | {r['length']} | {outcome} | {task} |")
    if len(meta.episodes) > SUMMARY_EPISODES:
        lines.append(f"| ... | {len(meta.episodes) - SUMMARY_EPISODES} more | | | | |")
    return "\n".join(lines) + "\n"


def state_entity(name: str) -> str:
    """Where one element of observation.state is plotted (joints and gripper as in bags)."""
    if name in JOINT_NAMES:
        return joint_entity(name)
    return GRIPPER_WIDTH if name == "gripper_width" else f"state/{name}"


def action_entity(name: str) -> str:
    """Where one element of the action is plotted."""
    return f"action/{name}"


def dataset_styles(meta: DatasetMeta) -> list[Series]:
    """The plotted series' names and colours."""
    actions = meta.names("action")
    return [*plot_styles(), *(Series(action_entity(a), a, joint_colour(i, len(actions)))
                              for i, a in enumerate(actions))]


def frame_time_ns(index: int, fps: int) -> int:
    """dataset_time of a global frame index."""
    return index * 1_000_000_000 // fps


def frame_records(meta: DatasetMeta, row: dict[str, Any],
                  images: dict[str, NDArray[np.uint8] | None],
                  subtask_before: int | None) -> list[Record]:
    """What the view shows of one dataset frame (a data row, its decoded images)."""
    g = int(row["index"])
    t = frame_time_ns(g, meta.fps)
    out: list[Record] = [Image(camera_entity(cam), t, img, g)
                         for cam, img in images.items() if img is not None]
    for name, v in zip(meta.names("observation.state"), row.get("observation.state") or (),
                       strict=False):
        out.append(Scalar(state_entity(name), t, float(v), g))
    for name, v in zip(meta.names("action"), row.get("action") or (), strict=False):
        out.append(Scalar(action_entity(name), t, float(v), g))
    ee = row.get("observation.ee_pose")
    if ee is not None and len(ee) >= 3:
        out.append(Points(TCP, t, ((float(ee[0]), float(ee[1]), float(ee[2])),), ("tcp",),
                          TCP_COLOUR, frame=g))
    sub = row.get("subtask_index")
    if sub is not None and sub != subtask_before:
        name = meta.subtasks[sub] if 0 <= sub < len(meta.subtasks) else ""
        out += [Scalar(stage_entity(s), t, 1.0 if name == s.value else 0.0, g)
                for s in BANDED_STAGES]
    return out


def episode_line(meta: DatasetMeta, ep: dict[str, Any]) -> str:
    """One log line introducing an episode."""
    success = ep.get("craft/success")
    outcome = "" if success is None else (", success" if success else ", failure")
    score = ep.get("craft/score")
    tag = ", ".join(str(x) for x in (ep.get("craft/episode_id"), ep.get("craft/kind")) if x)
    return (f"episode {ep['episode_index']}{f' ({tag})' if tag else ''}: "
            f"{'; '.join(ep.get('tasks') or [])}, {ep['length']} frames{outcome}"
            + (f", score {score}" if score is not None else ""))


def decode_video(path: Path, from_s: float, to_s: float, fps: int) -> list[NDArray[np.uint8]]:
    """The rgb frames of an mp4 whose time is in [from_s, to_s) (half a frame of slack)."""
    import av

    half = 0.5 / fps
    frames: list[NDArray[np.uint8]] = []
    try:
        with av.open(str(path)) as container:
            for frame in container.decode(video=0):
                t = float(frame.time or 0.0)
                if from_s - half <= t < to_s - half:
                    frames.append(np.asarray(frame.to_ndarray(format="rgb24"), np.uint8))
    except (OSError, av.FFmpegError) as e:
        raise ViewError(f"{path}: unreadable video: {e}") from None
    return frames


def png_rgb(cell: Any) -> NDArray[np.uint8] | None:
    """An rgb image from a LeRobot image cell ({bytes, path})."""
    data = cell.get("bytes") if isinstance(cell, dict) else None
    if not data:
        return None
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    return None if bgr is None else np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), np.uint8)


def _episode_frames(meta: DatasetMeta, ep: dict[str, Any]) -> Iterator[Record]:
    info, n = meta.info, int(ep["length"])
    data = meta.root / info["data_path"].format(chunk_index=ep["data/chunk_index"],
                                                file_index=ep["data/file_index"])
    if not data.is_file():
        raise ViewError(f"{meta.root}: episode {ep['episode_index']}'s data file {data} is "
                        f"missing")
    rows = _table(data, "data file", filters=[("episode_index", "=", ep["episode_index"])])
    rows = rows.sort_by("frame_index").to_pylist()
    videos: dict[str, list[NDArray[np.uint8]]] = {}
    for cam, key in meta.cameras.items():
        if meta.features[key]["dtype"] != "video":
            continue
        path = meta.root / str(info.get("video_path")).format(
            video_key=key, chunk_index=ep[f"videos/{key}/chunk_index"],
            file_index=ep[f"videos/{key}/file_index"])
        if not path.is_file():
            raise ViewError(f"{meta.root}: video {path} is missing")
        videos[cam] = decode_video(path, float(ep[f"videos/{key}/from_timestamp"]),
                                   float(ep[f"videos/{key}/to_timestamp"]), meta.fps)
    first = frame_time_ns(int(rows[0]["index"]), meta.fps) if rows else 0
    yield Log(EVENTS, first, episode_line(meta, ep),
              frame=int(rows[0]["index"]) if rows else None)
    if len(rows) != n:
        yield Log(EVENTS, first, f"episode {ep['episode_index']}: {len(rows)} data rows, "
                  f"{n} expected", Level.WARN)
    short = [cam for cam, frames in videos.items() if len(frames) < len(rows)]
    if short:
        yield Log(EVENTS, first, f"episode {ep['episode_index']}: fewer video frames than "
                  f"rows for {', '.join(short)}", Level.WARN)
    subtask: int | None = None
    for i, row in enumerate(rows):
        images: dict[str, NDArray[np.uint8] | None] = {}
        for cam, key in meta.cameras.items():
            if cam in videos:
                images[cam] = videos[cam][i] if i < len(videos[cam]) else None
            else:
                images[cam] = png_rgb(row.get(key))
        yield from frame_records(meta, row, images, subtask)
        subtask = row.get("subtask_index")


def _records(meta: DatasetMeta) -> Iterator[Record]:
    yield Document(SUMMARY, summary_markdown(meta))
    yield from dataset_styles(meta)
    for ep in meta.episodes:
        yield from _episode_frames(meta, ep)


def dataset_view(ds: Path) -> View:
    """The view of a LeRobot v3.0 dataset (ViewError if it is none)."""
    meta = read_meta(Path(ds))
    return View(Path(ds).name, TIMELINE, _records(meta), PLOTS, FRAME_TIMELINE)

