"""Episode bags as a LeRobot v3.0 dataset (what `LeRobotDataset(repo_id, root=DS)` loads).

Layout written (one episode per bag, full-stage and SRP-only alike):

    meta/info.json            features (dtype, shape, names), fps, codebase_version, paths
    meta/tasks.parquet        instructions, indexed by task string -> task_index
    meta/subtasks.parquet     the stage tags SRP, PIP, indexed by name -> subtask_index
    meta/episodes/chunk-000/file-000.parquet   one row per episode: length, offsets, file
                              indices, per-episode stats (stats/<feature>/<stat>), and the craft
                              summary (craft/kind, craft/success, craft/score, craft/seed, ...)
    meta/stats.json           the stats over all episodes
    data/chunk-CCC/file-FFF.parquet   frames: observation.state, observation.ee_pose, action,
                              timestamp, frame_index, episode_index, index, task_index,
                              subtask_index (and PNG images with Media.IMAGES)
    videos/<camera key>/chunk-CCC/file-FFF.mp4   one H.264 file per episode and camera

Frames are the table camera's, resampled to the export fps (nearest frame); actions are the
labels `craft mix` trains on (craft_ros.mixing.actions.action_labels, one step, no chunking)
computed at the export rate; subtask_index per frame is the stage code of the recorded tags.
Episodes stream through one at a time, into a temporary directory renamed into place at the
end, so memory stays flat and nothing is ever half-written.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from enum import StrEnum
from fractions import Fraction
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from craft_ros.atomic import TMP_MARK, stale_temporaries, temporary_for, write_json_atomic
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import list_bags, read_sidecar
from craft_ros.bags.reader import verify_bag
from craft_ros.episode import BagStatus, EpisodeSummary
from craft_ros.errors import CraftError
from craft_ros.mixing.actions import ACTION_FIELDS, ActionConfig, action_labels
from craft_ros.mixing.episodes import (
    CODE_STAGES,
    EpisodeLoadError,
    Trajectory,
    load_trajectory,
    nearest,
)
from craft_ros.types import EpisodeKind
from msgs_py import contract as c

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk directory
DATA_FILE_MB = 100  # a data parquet file is closed past this much (uncompressed)
VIDEO_FILE_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)
STAT_KEYS = ("min", "max", "mean", "std", *QUANTILE_KEYS)
VIDEO_CODEC = "libx264"
VIDEO_OPTIONS = {"crf": "18", "g": "2", "preset": "fast"}  # g=2: cheap random access
RATE_TOLERANCE = 0.02
STATE_NAMES = (*c.JOINT_NAMES, "gripper_width")
EE_POSE_NAMES = ("x", "y", "z", "qx", "qy", "qz", "qw")
CAMERA_KEYS = {cam: f"observation.images.{cam}" for cam in c.CAMERAS}
_REPO_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*(/[A-Za-z0-9][A-Za-z0-9._-]*)?$")


class ExportError(CraftError):
    """The export cannot be done as asked; the message names the bag or path."""


class Media(StrEnum):
    """How camera frames are stored."""

    VIDEO = "video"  # one mp4 per episode and camera (PyAV, H.264)
    IMAGES = "images"  # PNG bytes inside the data parquet files


@dataclass(frozen=True)
class ExportConfig:
    """What `craft export lerobot` was asked for."""

    sources: tuple[Path, ...]
    out: Path
    repo_id: str = "craft-ros/episodes"
    fps: int = 30
    media: Media = Media.VIDEO

    def __post_init__(self) -> None:
        if not self.sources:
            raise ExportError("no source directories given")
        if not 1 <= self.fps <= 240:
            raise ExportError(f"--fps must be in 1..240, got {self.fps}")
        if not _REPO_ID.match(self.repo_id):
            raise ExportError(f"--repo-id {self.repo_id!r} is not of the form NAME or USER/NAME")


@dataclass(frozen=True)
class ExportResult:
    """What was written."""

    out: Path
    episodes: int
    frames: int
    seconds: float
    tasks: int
    subtask_frames: dict[str, int]
    kinds: dict[str, int]
    skipped: tuple[tuple[str, str], ...] = ()

    @property
    def frames_per_s(self) -> float:
        """Exported frames per wall second, everything included."""
        return self.frames / self.seconds if self.seconds > 0 else 0.0


@dataclass(frozen=True)
class Source:
    """A bag that will become one episode."""

    bag: Path
    summary: EpisodeSummary
    rate_hz: float  # table camera frame rate


def find_sources(config: ExportConfig, progress: bool = False) -> tuple[list[Source],
                                                                        list[tuple[str, str]]]:
    """Every episode bag under the sources, each verified; discarded bags are skipped (with
    the reason), anything else that does not verify is an ExportError naming the bag."""
    from tqdm import tqdm

    bags: list[Path] = []
    for src in config.sources:
        try:
            found = list_bags(Path(src))
        except BagError as e:
            raise ExportError(str(e)) from None
        if not found:
            raise ExportError(f"{src}: no episode bags found")
        bags += [b.resolve() for b in found]
    bags = list(dict.fromkeys(bags))
    sources: list[Source] = []
    skipped: list[tuple[str, str]] = []
    for bag in tqdm(bags, desc="verify", unit="bag", disable=not progress):
        try:
            status = read_sidecar(bag).status
        except BagError:
            status = None
        if status is BagStatus.DISCARDED:
            skipped.append((str(bag), "discarded by the task side"))
            continue
        report = verify_bag(bag)
        if not report.ok or report.info is None or report.info.summary is None:
            raise ExportError(f"{bag}: does not verify: {'; '.join(report.problems)}")
        summary = report.info.summary
        if summary.kind is EpisodeKind.EVAL or not summary.segments:
            raise ExportError(f"{bag}: a {summary.kind.value} episode without stage tags; "
                              "export takes full-stage and SRP-only episodes")
        rates = {t.name: t.rate_hz for t in report.info.topics}
        sources.append(Source(bag, summary, rates.get(c.color_topic("table"), 0.0)))
    if not sources:
        raise ExportError("no exportable episode bags (all were discarded)")
    _check_rates(sources, config.fps)
    return sources, skipped


def _check_rates(sources: list[Source], fps: int) -> None:
    rates = sorted({round(s.rate_hz, 1) for s in sources})
    lo, hi = rates[0], rates[-1]
    if lo <= 0:
        bad = next(s.bag for s in sources if s.rate_hz <= 0)
        raise ExportError(f"{bad}: table camera has fewer than two frames")
    if (hi - lo) / lo > RATE_TOLERANCE:
        slow = next(s.bag for s in sources if round(s.rate_hz, 1) == lo)
        fast = next(s.bag for s in sources if round(s.rate_hz, 1) == hi)
        raise ExportError(f"mixed camera frame rates: {lo} Hz ({slow}) and {hi} Hz ({fast}); "
                          "export bags of one rate together")
    if fps > lo * (1 + RATE_TOLERANCE):
        raise ExportError(f"--fps {fps} is above the bags' camera rate of {lo} Hz")


def export_indices(stamps_ns: NDArray[np.int64], fps: int) -> NDArray[np.intp]:
    """Frame indices sampled at the export fps (nearest frame to t0 + k / fps)."""
    if len(stamps_ns) == 0:
        return np.zeros(0, np.intp)
    span = float(stamps_ns[-1] - stamps_ns[0]) / 1e9
    n = int(np.floor(span * fps + 0.01)) + 1
    targets = stamps_ns[0] + np.round(np.arange(n) * (1e9 / fps)).astype(np.int64)
    idx = nearest(stamps_ns, targets)
    return np.asarray(idx[np.concatenate([[True], np.diff(idx) > 0])], np.intp)


def take_frames(traj: Trajectory, idx: NDArray[np.intp]) -> Trajectory:
    """The trajectory at the given frames only (every per-frame array sliced)."""
    n = traj.n_frames
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(traj):
        value = getattr(traj, f.name)
        if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n:
            changes[f.name] = value[idx]
    return dataclasses.replace(traj, **changes)


# --- features and schema ---------------------------------------------------------------

def _scalar(dtype: str) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [1], "names": None}


def features(media: Media, sizes: dict[str, tuple[int, int]], fps: int) -> dict[str, Any]:
    """info.json features; sizes are (width, height) per camera."""
    out: dict[str, Any] = {
        "observation.state": {"dtype": "float32", "shape": [len(STATE_NAMES)],
                              "names": list(STATE_NAMES)},
        "observation.ee_pose": {"dtype": "float32", "shape": [len(EE_POSE_NAMES)],
                                "names": list(EE_POSE_NAMES)},
        "action": {"dtype": "float32", "shape": [len(ACTION_FIELDS)],
                   "names": list(ACTION_FIELDS)},
    }
    for cam, key in CAMERA_KEYS.items():
        w, h = sizes[cam]
        ft: dict[str, Any] = {"dtype": "video" if media is Media.VIDEO else "image",
                              "shape": [h, w, 3],
                              "names": ["height", "width", "channels"]}
        if media is Media.VIDEO:
            ft["info"] = {"video.height": h, "video.width": w, "video.codec": "h264",
                          "video.pix_fmt": "yuv420p", "video.is_depth_map": False,
                          "video.fps": fps, "video.channels": 3, "has_audio": False}
        out[key] = ft
    for name in ("timestamp",):
        out[name] = _scalar("float32")
    for name in ("frame_index", "episode_index", "index", "task_index", "subtask_index"):
        out[name] = _scalar("int64")
    return out


def data_schema(feats: dict[str, Any]) -> pa.Schema:
    """Arrow schema of the data files: every feature but the videos."""
    fields = []
    for name, ft in feats.items():
        if ft["dtype"] == "video":
            continue
        if ft["dtype"] == "image":
            fields.append(pa.field(name, pa.struct([("bytes", pa.binary()),
                                                    ("path", pa.string())])))
        elif ft["shape"] == [1]:
            fields.append(pa.field(name, pa.from_numpy_dtype(np.dtype(ft["dtype"]))))
        else:
            fields.append(pa.field(name, pa.list_(pa.from_numpy_dtype(np.dtype(ft["dtype"])),
                                                  ft["shape"][0])))
    return pa.schema(fields)


def _pandas_indexed(values: list[str], index_name: str, column: str) -> pa.Table:
    """A two-column table that pandas reads back indexed by `index_name` (what LeRobot's
    tasks.parquet and subtasks.parquet are: DataFrame[str index -> int column])."""
    table = pa.table({column: pa.array(range(len(values)), pa.int64()),
                      index_name: pa.array(values, pa.string())})
    meta = {"index_columns": [index_name], "column_indexes": [],
            "columns": [{"name": column, "field_name": column, "pandas_type": "int64",
                         "numpy_type": "int64", "metadata": None},
                        {"name": index_name, "field_name": index_name, "pandas_type": "unicode",
                         "numpy_type": "object", "metadata": None}],
            "creator": {"library": "pyarrow", "version": pa.__version__},
            "pandas_version": "2.2.3"}
    return table.replace_schema_metadata({b"pandas": json.dumps(meta).encode()})


# --- statistics ------------------------------------------------------------------------

def feature_stats(values: NDArray[Any], image: bool = False) -> dict[str, NDArray[np.float64]]:
    """LeRobot's per-episode stats of one feature: min, max, mean, std, quantiles, count.

    Vectors (T, D) reduce over frames to (D,), scalars (T,) to (1,); images (T, H, W, 3)
    reduce per channel to (3, 1, 1), scaled to [0, 1].
    """
    if image:
        flat = values.reshape(-1, values.shape[-1]).astype(np.float64) / 255.0
        shape: tuple[int, ...] = (values.shape[-1], 1, 1)
    else:
        flat = values.reshape(len(values), -1).astype(np.float64)
        shape = (flat.shape[1],)
    qs = np.quantile(flat, QUANTILES, axis=0)
    out = {"min": flat.min(axis=0), "max": flat.max(axis=0), "mean": flat.mean(axis=0),
           "std": flat.std(axis=0)}
    out |= {k: qs[i] for i, k in enumerate(QUANTILE_KEYS)}
    stats = {k: np.asarray(v).reshape(shape) for k, v in out.items()}
    stats["count"] = np.array([len(values)], np.float64)
    return stats


def _image_sample(frames: NDArray[np.uint8], max_frames: int = 100) -> NDArray[np.uint8]:
    """Frames for image stats: at most max_frames, evenly spaced, every second pixel."""
    step = max(1, len(frames) // max_frames)
    return frames[::step, ::2, ::2]


@dataclass
class StatsAggregate:
    """Dataset stats from per-episode stats, one episode at a time (LeRobot's weighting:
    pooled mean and variance, count-weighted quantiles)."""

    acc: dict[str, dict[str, NDArray[np.float64]]] = field(default_factory=dict)

    def add(self, episode: dict[str, dict[str, NDArray[np.float64]]]) -> None:
        """Fold in one episode's stats."""
        for key, s in episode.items():
            n = float(s["count"][0])
            a = self.acc.get(key)
            if a is None:
                self.acc[key] = {"n": np.array([n]), "sum": s["mean"] * n,
                                 "sq": (s["std"] ** 2 + s["mean"] ** 2) * n,
                                 "min": s["min"].copy(), "max": s["max"].copy(),
                                 **{q: s[q] * n for q in QUANTILE_KEYS}}
                continue
            a["n"] = a["n"] + n
            a["sum"] = a["sum"] + s["mean"] * n
            a["sq"] = a["sq"] + (s["std"] ** 2 + s["mean"] ** 2) * n
            a["min"] = np.minimum(a["min"], s["min"])
            a["max"] = np.maximum(a["max"], s["max"])
            for q in QUANTILE_KEYS:
                a[q] = a[q] + s[q] * n

    def result(self) -> dict[str, dict[str, list[Any]]]:
        """JSON-ready stats.json content."""
        out = {}
        for key, a in self.acc.items():
            n = float(a["n"][0])
            mean = a["sum"] / n
            var = np.maximum(a["sq"] / n - mean**2, 0.0)
            out[key] = {"min": a["min"].tolist(), "max": a["max"].tolist(),
                        "mean": mean.tolist(), "std": np.sqrt(var).tolist(),
                        "count": [int(n)], **{q: (a[q] / n).tolist() for q in QUANTILE_KEYS}}
        return out


# --- writers ---------------------------------------------------------------------------

def encode_video(path: Path, frames: NDArray[np.uint8], fps: int) -> None:
    """One H.264 mp4 of rgb frames (T, H, W, 3), frame i at i / fps seconds."""
    import av

    h, w = frames.shape[1:3]
    if h % 2 or w % 2:
        raise ExportError(f"{path}: H.264 needs even image sizes, got {w}x{h} (use --images)")
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as container:
        stream = container.add_stream(VIDEO_CODEC, rate=fps, options=dict(VIDEO_OPTIONS))
        assert isinstance(stream, av.VideoStream)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.codec_context.time_base = Fraction(1, fps)
        for i, img in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
            frame.pts = i
            frame.time_base = Fraction(1, fps)
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))


def _png_column(frames: NDArray[np.uint8]) -> pa.Array:
    out = []
    for img in frames:
        ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        if not ok:
            raise ExportError("PNG encoding failed")
        out.append({"bytes": buf.tobytes(), "path": None})
    return pa.array(out, pa.struct([("bytes", pa.binary()), ("path", pa.string())]))


class _DataFiles:
    """data/chunk-*/file-*.parquet, one row group per episode, a new file past DATA_FILE_MB."""

    def __init__(self, root: Path, schema: pa.Schema) -> None:
        self.root, self.schema = root, schema
        self.file = 0
        self._writer: pq.ParquetWriter | None = None
        self._bytes = 0

    def location(self) -> tuple[int, int]:
        return divmod(self.file, CHUNKS_SIZE)

    def write(self, table: pa.Table) -> tuple[int, int]:
        if self._writer is not None and self._bytes + table.nbytes > DATA_FILE_MB * 2**20:
            self.close()
            self.file += 1
        chunk, file = self.location()
        if self._writer is None:
            path = self.root / DATA_PATH.format(chunk_index=chunk, file_index=file)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(path, self.schema, compression="snappy")
            self._bytes = 0
        self._writer.write_table(table)
        self._bytes += table.nbytes
        return chunk, file

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def _episode_table(traj: Trajectory, actions: NDArray[np.float32], fps: int, episode: int,
                   first_index: int, task: int, media: Media, schema: pa.Schema) -> pa.Table:
    n = traj.n_frames
    assert traj.stages is not None
    state = np.concatenate([traj.joint_pos, traj.gripper_width[:, None]], axis=1)
    ee = np.concatenate([traj.ee_pos, traj.ee_quat], axis=1)
    cols: dict[str, pa.Array] = {
        "observation.state": _fixed(state.astype(np.float32)),
        "observation.ee_pose": _fixed(ee.astype(np.float32)),
        "action": _fixed(actions.astype(np.float32)),
        "timestamp": pa.array((np.arange(n) / fps).astype(np.float32)),
        "frame_index": pa.array(np.arange(n, dtype=np.int64)),
        "episode_index": pa.array(np.full(n, episode, np.int64)),
        "index": pa.array(np.arange(first_index, first_index + n, dtype=np.int64)),
        "task_index": pa.array(np.full(n, task, np.int64)),
        "subtask_index": pa.array(traj.stages.astype(np.int64)),
    }
    if media is Media.IMAGES:
        assert traj.table is not None
        assert traj.wrist is not None
        cols[CAMERA_KEYS["table"]] = _png_column(traj.table)
        cols[CAMERA_KEYS["wrist"]] = _png_column(traj.wrist)
    return pa.table([cols[f.name] for f in schema], schema=schema)


def _fixed(values: NDArray[np.float32]) -> pa.Array:
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def _episode_stats(traj: Trajectory, table: pa.Table) -> dict[str, dict[str, NDArray[np.float64]]]:
    assert traj.table is not None
    assert traj.wrist is not None
    stats: dict[str, dict[str, NDArray[np.float64]]] = {}
    for name in table.column_names:
        if name in CAMERA_KEYS.values():
            continue
        col = table.column(name).combine_chunks()
        if isinstance(col.type, pa.FixedSizeListType):
            values = col.flatten().to_numpy().reshape(len(col), col.type.list_size)
        else:
            values = col.to_numpy()
        stats[name] = feature_stats(values)
    stats[CAMERA_KEYS["table"]] = feature_stats(_image_sample(traj.table), image=True)
    stats[CAMERA_KEYS["wrist"]] = feature_stats(_image_sample(traj.wrist), image=True)
    return stats


def _stats_columns(stats: dict[str, dict[str, NDArray[np.float64]]]) -> dict[str, Any]:
    return {f"stats/{key}/{k}": v.tolist() for key, s in stats.items() for k, v in s.items()}


def _craft_columns(summary: EpisodeSummary, bag: Path) -> dict[str, Any]:
    return {"craft/episode_id": summary.episode_id, "craft/kind": summary.kind.value,
            "craft/success": summary.success, "craft/score": summary.score,
            "craft/seed": summary.seed, "craft/split": summary.split.value,
            "craft/target": summary.target, "craft/bag": str(bag)}


_CRAFT_TYPES = {"craft/episode_id": pa.string(), "craft/kind": pa.string(),
                "craft/success": pa.bool_(), "craft/score": pa.float64(),
                "craft/seed": pa.int64(), "craft/split": pa.string(),
                "craft/target": pa.string(), "craft/bag": pa.string()}


def _episodes_schema(stats: dict[str, dict[str, NDArray[np.float64]]],
                     media: Media) -> pa.Schema:
    fields = [pa.field("episode_index", pa.int64()), pa.field("tasks", pa.list_(pa.string())),
              pa.field("length", pa.int64()), pa.field("data/chunk_index", pa.int64()),
              pa.field("data/file_index", pa.int64()),
              pa.field("dataset_from_index", pa.int64()),
              pa.field("dataset_to_index", pa.int64())]
    if media is Media.VIDEO:
        for key in CAMERA_KEYS.values():
            fields += [pa.field(f"videos/{key}/chunk_index", pa.int64()),
                       pa.field(f"videos/{key}/file_index", pa.int64()),
                       pa.field(f"videos/{key}/from_timestamp", pa.float64()),
                       pa.field(f"videos/{key}/to_timestamp", pa.float64())]
    fields += [pa.field("meta/episodes/chunk_index", pa.int64()),
               pa.field("meta/episodes/file_index", pa.int64())]
    fields += [pa.field(name, typ) for name, typ in _CRAFT_TYPES.items()]
    for key, s in stats.items():
        for k, v in s.items():
            nested: pa.DataType = pa.float64()
            for _ in range(v.ndim):
                nested = pa.list_(nested)
            fields.append(pa.field(f"stats/{key}/{k}", nested))
    return pa.schema(fields)


class _EpisodeRows:
    """meta/episodes parquet rows, written in batches (memory flat in episodes)."""

    def __init__(self, path: Path, media: Media, batch: int = 64) -> None:
        self.path, self.media, self.batch = path, media, batch
        self.rows: list[dict[str, Any]] = []
        self._writer: pq.ParquetWriter | None = None
        self._schema: pa.Schema | None = None

    def add(self, row: dict[str, Any], stats: dict[str, dict[str, NDArray[np.float64]]]) -> None:
        if self._schema is None:
            self._schema = _episodes_schema(stats, self.media)
        self.rows.append(row | _stats_columns(stats))
        if len(self.rows) >= self.batch:
            self.flush()

    def flush(self) -> None:
        if not self.rows or self._schema is None:
            return
        if self._writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(self.path, self._schema)
        self._writer.write_table(pa.Table.from_pylist(self.rows, schema=self._schema))
        self.rows = []

    def close(self) -> None:
        self.flush()
        if self._writer is not None:
            self._writer.close()
            self._writer = None


# --- the export ------------------------------------------------------------------------

def _remove_stale(out: Path) -> None:
    """Temporaries of earlier exports to the same DS whose process is gone."""
    prefix = f".{out.name}{TMP_MARK}"
    for p in stale_temporaries(out.parent):
        pid = p.name[len(prefix):]
        if not (p.name.startswith(prefix) and pid.isdigit() and p.is_dir()):
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(p, ignore_errors=True)
        except PermissionError:
            continue


def _episodes(sources: list[Source], fps: int) -> Iterator[tuple[Source, Trajectory]]:
    for src in sources:
        try:
            traj = load_trajectory(src.bag, summary=src.summary)
        except EpisodeLoadError as e:
            raise ExportError(str(e)) from None
        yield src, take_frames(traj, export_indices(traj.stamps_ns, fps))


def export_lerobot(config: ExportConfig, progress: bool = False) -> ExportResult:
    """Write the LeRobot v3.0 dataset of every episode bag under config.sources."""
    from tqdm import tqdm

    out = Path(config.out)
    if out.exists():
        raise ExportError(f"{out}: exists already, refusing to overwrite")
    if out.parent.exists() and not out.parent.is_dir():
        raise ExportError(f"{out.parent}: not a directory")
    t0 = time.perf_counter()
    sources, skipped = find_sources(config, progress)
    out.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(out)
    tmp = temporary_for(out)
    tmp.mkdir()
    try:
        result = _write(config, sources, skipped, tmp, tqdm(
            total=len(sources), desc="export", unit="ep", disable=not progress))
        if out.exists():
            raise ExportError(f"{out}: appeared while exporting, refusing to overwrite")
        os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dataclasses.replace(result, out=out, seconds=time.perf_counter() - t0)


def _write(config: ExportConfig, sources: list[Source], skipped: list[tuple[str, str]],
           root: Path, bar: Any) -> ExportResult:
    fps, media = config.fps, config.media
    tasks: dict[str, int] = {}
    stage_names = [CODE_STAGES[i].value for i in sorted(CODE_STAGES)]
    subtask_frames = dict.fromkeys(stage_names, 0)
    kinds: dict[str, int] = {}
    aggregate = StatsAggregate()
    episodes = _EpisodeRows(root / EPISODES_PATH, media)
    data: _DataFiles | None = None
    feats: dict[str, Any] = {}
    sizes: dict[str, tuple[int, int]] = {}
    frames = 0
    try:
        for ep, (src, traj) in enumerate(_episodes(sources, fps)):
            here = {cam: (traj.cameras[cam].width, traj.cameras[cam].height) for cam in c.CAMERAS}
            if not sizes:
                sizes = here
                feats = features(media, sizes, fps)
                data = _DataFiles(root, data_schema(feats))
            elif here != sizes:
                raise ExportError(f"{src.bag}: camera image sizes {here} differ from the first "
                                  f"episode's {sizes}")
            assert data is not None
            assert traj.stages is not None
            if np.any(traj.stages < 0):
                raise ExportError(f"{src.bag}: frames without a stage tag")
            actions = action_labels(traj, ActionConfig(chunk=1))[:, 0, :]
            task = tasks.setdefault(traj.instruction, len(tasks))
            table = _episode_table(traj, actions, fps, ep, frames, task, media, data.schema)
            chunk, file = data.write(table)
            n = traj.n_frames
            row: dict[str, Any] = {
                "episode_index": ep, "tasks": [traj.instruction], "length": n,
                "data/chunk_index": chunk, "data/file_index": file,
                "dataset_from_index": frames, "dataset_to_index": frames + n,
                "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                **_craft_columns(src.summary, src.bag)}
            if media is Media.VIDEO:
                vchunk, vfile = divmod(ep, CHUNKS_SIZE)
                for cam, key in CAMERA_KEYS.items():
                    imgs = traj.table if cam == "table" else traj.wrist
                    assert imgs is not None
                    encode_video(root / VIDEO_PATH.format(video_key=key, chunk_index=vchunk,
                                                          file_index=vfile), imgs, fps)
                    row |= {f"videos/{key}/chunk_index": vchunk,
                            f"videos/{key}/file_index": vfile,
                            f"videos/{key}/from_timestamp": 0.0,
                            f"videos/{key}/to_timestamp": n / fps}
            stats = _episode_stats(traj, table)
            episodes.add(row, stats)
            aggregate.add(stats)
            for code, count in zip(*np.unique(traj.stages, return_counts=True), strict=True):
                subtask_frames[CODE_STAGES[int(code)].value] += int(count)
            kinds[src.summary.kind.value] = kinds.get(src.summary.kind.value, 0) + 1
            frames += n
            bar.update(1)
            bar.set_postfix(frames=frames)
    finally:
        bar.close()
        episodes.close()
        if data is not None:
            data.close()
    meta = root / "meta"
    pq.write_table(_pandas_indexed(list(tasks), "task", "task_index"), meta / "tasks.parquet")
    pq.write_table(_pandas_indexed(stage_names, "subtask", "subtask_index"),
                   meta / "subtasks.parquet")
    write_json_atomic(meta / "stats.json", aggregate.result())
    n_ep = len(sources)
    write_json_atomic(meta / "info.json", {
        "codebase_version": CODEBASE_VERSION, "robot_type": "franka_panda",
        "total_episodes": n_ep, "total_frames": frames, "total_tasks": len(tasks),
        "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": VIDEO_FILE_MB, "fps": fps,
        "splits": {"train": f"0:{n_ep}"}, "data_path": DATA_PATH,
        "video_path": VIDEO_PATH if media is Media.VIDEO else None, "features": feats,
        "craft": {"repo_id": config.repo_id, "subtasks": stage_names,
                  "action_labels": ActionConfig(chunk=1).to_dict(),
                  "sources": [str(s) for s in config.sources],
                  "skipped": [list(s) for s in skipped]},
    })
    return ExportResult(root, n_ep, frames, 0.0, len(tasks), subtask_frames, kinds,
                        tuple(skipped))
