"""Read episode bags back with rosbags (an independent reader): info and verification.

Bags may be uncompressed or chunk-compressed (zstd, lz4) MCAP; rosbags reads all of them. The
`mcap` package's sequential reader measures what is left of an interrupted bag, whose file
has no footer or index (`readable_extent`).
"""

from __future__ import annotations

import itertools
import struct
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
import zstandard
from mcap.exceptions import McapError
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError

from craft_ros.bags.continuity import Hole, find_holes
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import CUSTOM_DATA_KEY, read_sidecar
from craft_ros.bags.memo import remembered
from craft_ros.episode import (
    BagStatus,
    EpisodeError,
    EpisodeSummary,
    Segment,
    expected_stages,
)
from craft_ros.types import EpisodeKind
from msgs_py import contract as c

# Topics whose messages start with a std_msgs/Header or a Time (stamp at CDR offset 4).
STAMPED_TYPES = {
    "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/JointState",
    "geometry_msgs/msg/PoseStamped", "rosgraph_msgs/msg/Clock",
}
REQUIRED_TOPICS: tuple[str, ...] = (
    c.CLOCK.name, c.JOINT_STATES.name, c.EE_POSE.name,
    *(t.name for cam in c.CAMERAS for t in c.camera_topics(cam)),
    c.INSTRUCTION.name, c.STAGE.name, c.EPISODE.name,
)


def cdr_stamp_ns(data: bytes | memoryview) -> int:
    """Header stamp (or Clock time) of a little- or big-endian CDR message, in ns."""
    big = bytes(data[1:2]) == b"\x00"
    sec, nsec = struct.unpack_from(">iI" if big else "<iI", data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    type: str
    count: int
    first_ns: int
    last_ns: int

    @property
    def rate_hz(self) -> float:
        """Mean rate in sim time (0 for fewer than two messages)."""
        span = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass(frozen=True)
class BagInfo:
    """What `craft bag info` shows."""

    path: Path
    topics: tuple[TopicInfo, ...]
    start_ns: int
    end_ns: int
    size_bytes: int
    summary: EpisodeSummary | None
    storage: str = "mcap"
    compression: str = "none"  # MCAP chunk compression(s), e.g. "zstd"

    @property
    def duration_s(self) -> float:
        """Sim-time span of the bag."""
        return max(0, self.end_ns - self.start_ns) / 1e9

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "path": str(self.path),
            "storage": self.storage,
            "compression": self.compression,
            "size_bytes": self.size_bytes,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_s": self.duration_s,
            "message_count": sum(t.count for t in self.topics),
            "topics": [{"name": t.name, "type": t.type, "count": t.count,
                        "rate_hz": round(t.rate_hz, 3)} for t in self.topics],
            "stages": [s.to_list() for s in self.summary.segments] if self.summary else [],
            "episode": self.summary.to_dict() if self.summary else None,
        }


def _open_error(bag: Path, e: Exception) -> BagError:
    text = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    if not (bag / "metadata.yaml").exists():
        return BagError(f"{bag}: no metadata.yaml (recording never finished)")
    if "end magic" in text:
        text = "MCAP file is truncated (no footer or index)"
    return BagError(f"{bag}: unreadable: {text}")


def bag_info(bag: Path) -> BagInfo:
    """Topics, counts, rates, span and episode summary of a bag."""
    return remembered("info", bag, (), lambda: _bag_info(Path(bag)))


def _bag_info(bag: Path) -> BagInfo:
    if not bag.is_dir():
        raise BagError(f"{bag}: no such bag directory")
    try:
        with AnyReader([bag]) as reader:
            topics = []
            for conn in sorted(reader.connections, key=lambda x: x.topic):
                n = conn.msgcount
                topics.append(TopicInfo(conn.topic, conn.msgtype, n, 0, 0))
            firsts: dict[str, int] = {}
            lasts: dict[str, int] = {}
            for conn, t, raw in reader.messages():
                # Rates by the messages' own stamps where they have one (bag time jitters).
                t = cdr_stamp_ns(raw) if conn.msgtype in STAMPED_TYPES else t
                firsts.setdefault(conn.topic, t)
                lasts[conn.topic] = t
            start, end = reader.start_time, reader.end_time
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError, struct.error) as e:
        raise _open_error(bag, e) from None
    topics = [TopicInfo(t.name, t.type, t.count, firsts.get(t.name, 0), lasts.get(t.name, 0))
              for t in topics]
    summary = None
    custom = _custom_data(bag)
    if custom is not None:
        try:
            summary = EpisodeSummary.from_json(custom)
        except EpisodeError as e:
            raise BagError(f"{bag}: custom_data {CUSTOM_DATA_KEY}: {e}") from None
    size = sum(p.stat().st_size for p in bag.iterdir() if p.is_file())
    return BagInfo(bag, tuple(topics), start, end, size, summary,
                   compression=chunk_compression(bag))


def mcap_files(bag: Path) -> list[Path]:
    """The MCAP files of a bag directory."""
    return sorted(Path(bag).glob("*.mcap"))


def chunk_compression(bag: Path) -> str:
    """The chunk compression of a finished bag's MCAP files, from their chunk indexes
    ("none", "zstd", "lz4", or several joined by "+")."""
    from mcap.reader import make_reader

    seen: set[str] = set()
    for path in mcap_files(bag):
        try:
            with open(path, "rb") as f:
                summary = make_reader(f).get_summary()
        except (McapError, OSError, struct.error, ValueError, EOFError):
            continue
        if summary is not None:
            seen |= {ci.compression or "none" for ci in summary.chunk_indexes}
    return "+".join(sorted(seen)) or "none"


# How a cut-off or corrupt MCAP fails to read: EOF, short records, CRC (ValueError), zstd, lz4.
_CUT_OFF = (McapError, OSError, EOFError, ValueError, struct.error, RuntimeError,
            zstandard.ZstdError)


@dataclass(frozen=True)
class Readable:
    """How much of a (possibly interrupted) MCAP file can be read from its start."""

    messages: int
    chunks: int
    first_ns: int
    last_ns: int
    complete: bool  # reached the footer
    stopped: str = ""  # why reading stopped early

    @property
    def span_s(self) -> float:
        """Log-time span of the readable messages."""
        return max(0, self.last_ns - self.first_ns) / 1e9 if self.messages else 0.0

    def describe(self) -> str:
        """One line for `craft bag verify`."""
        return (f"readable: {self.messages} messages in {self.chunks} chunks, "
                f"{self.span_s:.2f} s of bag time")


def readable_extent(mcap: Path) -> Readable:
    """Read an MCAP file sequentially, chunk by chunk (CRCs checked), until its end or the
    first record that is cut off or corrupt; interrupted recordings end that way."""
    messages = chunks = 0
    first, last = None, 0
    complete, stopped = False, ""
    try:
        with open(mcap, "rb") as f:
            for record in StreamReader(f, emit_chunks=True).records:
                found: list[Message] = []
                if isinstance(record, Chunk):
                    found = [r for r in breakup_chunk(record, validate_crc=True)
                             if isinstance(r, Message)]
                    chunks += 1
                elif isinstance(record, Message):
                    found = [record]
                for m in found:
                    first = m.log_time if first is None else min(first, m.log_time)
                    last = max(last, m.log_time)
                messages += len(found)
            complete = True
    except _CUT_OFF as e:
        stopped = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    return Readable(messages, chunks, first or 0, last, complete, stopped)


def _custom_data(bag: Path) -> str | None:
    """The episode summary stored in metadata.yaml's custom_data."""
    try:
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())
        custom = meta["rosbag2_bagfile_information"].get("custom_data") or {}
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return None
    value = custom.get(CUSTOM_DATA_KEY) if isinstance(custom, dict) else None
    return None if value is None else str(value)


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of `craft bag verify` for one bag."""

    path: Path
    problems: tuple[str, ...] = ()
    info: BagInfo | None = field(default=None, compare=False)

    @property
    def ok(self) -> bool:
        """No problem found."""
        return not self.problems


def verify_bag(bag: Path, required: tuple[str, ...] = REQUIRED_TOPICS) -> VerifyReport:
    """Check a bag end to end; every problem is one line naming what is wrong."""
    return remembered("verify", bag, tuple(required), lambda: _verify_bag(Path(bag), required))


def _verify_bag(bag: Path, required: tuple[str, ...]) -> VerifyReport:
    problems: list[str] = []
    try:
        sidecar = read_sidecar(bag)
    except BagError as e:
        sidecar = None
        problems.append(str(e).split(": ", 1)[-1])
    if sidecar is not None and sidecar.status is BagStatus.DISCARDED:
        problems.append(f"discarded: {sidecar.info.get('discarded', 'by the task side')}")
    elif sidecar is not None and sidecar.status is not BagStatus.COMPLETE:
        reason = sidecar.info.get("interrupted", "writer did not finish")
        problems.append(f"incomplete: {reason}")
    try:
        info = bag_info(bag)
    except BagError as e:
        problems.append(str(e).split(": ", 1)[-1])
        problems += [f"{m.name}: {readable_extent(m).describe()}" for m in mcap_files(bag)]
        return VerifyReport(bag, tuple(problems))
    found, stamps = _check_messages(bag)
    problems += found
    counts = {t.name: t.count for t in info.topics}
    missing = [t for t in required if counts.get(t, 0) == 0]
    if missing:
        problems.append(f"required topics missing: {', '.join(missing)}")
    summary = info.summary
    if summary is None:
        problems.append(f"metadata.yaml has no {CUSTOM_DATA_KEY} episode summary")
    else:
        finished = (BagStatus.COMPLETE, BagStatus.DISCARDED)
        if sidecar is not None and sidecar.status in finished and sidecar != summary:
            problems.append("sidecar and metadata.yaml summaries differ")
        if summary.status is not BagStatus.DISCARDED and summary.kind is not EpisodeKind.EVAL:
            problems += _check_stages(summary)
    start = summary.start_ns if summary is not None else None
    problems += [h.describe(start or info.start_ns) for h in stream_holes(stamps, start)]
    return VerifyReport(bag, tuple(problems), info)


def stream_holes(stamps: dict[str, list[int]], start_ns: int | None = None) -> list[Hole]:
    """Holes of every periodic stamped topic of a bag (rate grid from the bag itself), the
    gap from the episode's start (when known) to each topic's first message included. The
    end is not checked: messages stamped just before END may still be on their way when a
    recorder closes the bag."""
    out: list[Hole] = []
    for topic in sorted(stamps):
        out += find_holes(topic, stamps[topic], start_ns=start_ns)
    return out


def _check_messages(bag: Path) -> tuple[list[str], dict[str, list[int]]]:
    """Problems with time order, and the header stamps of each stamped topic."""
    problems: list[str] = []
    stamps: dict[str, list[int]] = defaultdict(list)
    last_log: dict[str, int] = {}
    last_stamp: dict[str, int] = {}
    bad_log: dict[str, int] = defaultdict(int)
    bad_stamp: dict[str, int] = defaultdict(int)
    try:
        with AnyReader([bag]) as reader:
            for conn, t, raw in reader.messages():
                if t < last_log.get(conn.topic, -1):
                    bad_log[conn.topic] += 1
                last_log[conn.topic] = t
                if conn.msgtype in STAMPED_TYPES:
                    s = cdr_stamp_ns(raw)
                    if s < last_stamp.get(conn.topic, -1):
                        bad_stamp[conn.topic] += 1
                    last_stamp[conn.topic] = s
                    stamps[conn.topic].append(s)
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError, struct.error) as e:
        problems.append(f"not readable to the end: {str(e).strip() or type(e).__name__}")
    for topic, n in sorted(bad_log.items()):
        problems.append(f"{topic}: {n} log timestamps go backwards")
    for topic, n in sorted(bad_stamp.items()):
        problems.append(f"{topic}: {n} header stamps go backwards")
    return problems, stamps


def _check_stages(summary: EpisodeSummary) -> list[str]:
    seq = tuple(s.stage for s in summary.segments)
    want = expected_stages(summary.kind)
    problems = []
    if seq != want:
        problems.append(
            f"stages {'/'.join(s.value for s in seq) or 'none'} do not match a "
            f"{summary.kind.value} episode ({'/'.join(s.value for s in want)})")
    problems += [f"segment {s.to_list()} is empty" for s in summary.segments
                 if s.end_ns <= s.start_ns]
    if not _contiguous(summary.segments):
        problems.append("stage segments overlap or leave gaps")
    return problems


def _contiguous(segments: tuple[Segment, ...]) -> bool:
    return all(a.end_ns == b.start_ns for a, b in itertools.pairwise(segments))


@dataclass(frozen=True)
class RawMessage:
    """A message as stored: topic, type, bag time and CDR bytes."""

    topic: str
    msgtype: str
    log_ns: int
    data: bytes


def iter_raw(bag: Path, topics: tuple[str, ...] | None = None) -> Iterator[RawMessage]:
    """Every message of a bag in time order (file order for equal times)."""
    bag = Path(bag)
    try:
        with AnyReader([bag]) as reader:
            conns = [x for x in reader.connections if topics is None or x.topic in topics]
            for conn, t, raw in reader.messages(connections=conns):
                yield RawMessage(conn.topic, conn.msgtype, t, bytes(raw))
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError, struct.error) as e:
        raise _open_error(bag, e) from None


def decoded(bag: Path, topics: tuple[str, ...]) -> Iterator[tuple[str, int, Any]]:
    """(topic, bag time, deserialized message) for the given topics, in time order."""
    bag = Path(bag)
    try:
        with AnyReader([bag]) as reader:
            conns = [x for x in reader.connections if x.topic in topics]
            for conn, t, raw in reader.messages(connections=conns):
                yield conn.topic, t, reader.deserialize(raw, conn.msgtype)
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError, struct.error) as e:
        raise _open_error(bag, e) from None


def format_info(info: BagInfo) -> str:
    """Human-readable `bag info`."""
    lines = [f"bag:       {info.path}",
             f"size:      {info.size_bytes / 1e6:.1f} MB ({info.storage}, "
             f"{info.compression} chunks)",
             f"duration:  {info.duration_s:.3f} s sim time",
             f"messages:  {sum(t.count for t in info.topics)}"]
    s = info.summary
    if s is not None:
        outcome = "-" if s.success is None else ("success" if s.success else "failure")
        lines += [f"episode:   {s.episode_id} [{s.kind.value}] seed={s.seed} "
                  f"split={s.split.value} status={s.status.value}",
                  f"target:    {s.target}", f"task:      {s.instruction}",
                  f"outcome:   {outcome} score={s.score}"]
        t0 = s.start_ns
        stages = "  ".join(f"{seg.stage.value} {(seg.start_ns - t0) / 1e9:.2f}-"
                           f"{(seg.end_ns - t0) / 1e9:.2f}s" for seg in s.segments)
        lines.append(f"stages:    {stages or '-'}")
    width = max(len(t.name) for t in info.topics) if info.topics else 10
    lines.append("topics:")
    for t in info.topics:
        lines.append(f"  {t.name:<{width}}  {t.count:>7}  {t.rate_hz:8.2f} Hz  {t.type}")
    return "\n".join(lines)
