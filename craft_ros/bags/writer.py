"""Write one episode as a rosbag2 bag (version 9, MCAP storage) from serialized CDR messages.

The MCAP file is written by the `mcap` package: chunked (zstd, lz4 or no chunk compression),
with message indexes, chunk and data-section CRCs, the `ros2` profile, `ros2msg` schemas and
rosbag2's channel metadata, so rosbag2, rosbags and Foxglove read it. rosbags' own writer is not
used: it writes no CRCs and knows no lz4. Every closed chunk goes straight to the file (no
user-space buffer), so a writer killed mid-episode leaves every chunk it closed readable.
metadata.yaml follows rosbag2 version 9 and is written only by close().
"""

from __future__ import annotations

import contextlib
import os
from collections import Counter
from enum import StrEnum
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from craft_ros.atomic import write_text_atomic
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import CUSTOM_DATA_KEY, append_index, write_sidecar
from craft_ros.episode import BagStatus, EpisodeSummary
from msgs_py.contract import Durability, QoS, Reliability

_TYPESTORE: Typestore | None = None
CHUNK_BYTES = 1 << 20  # uncompressed chunk size: what a crash can lose at most
ROSBAG2_VERSION = 9


MAX_STAMP_LEAD_NS = 500_000_000  # a sensor stamp up to this far ahead of the clock is believed
MAX_STAMP_LAG_NS = 10_000_000_000  # and up to this far behind it


def log_time_ns(now_ns: int, stamp_ns: int) -> int:
    """Log time of a sensor message with header stamp `stamp_ns`, taken at clock `now_ns`.

    Each sensor message is published at its own stamp; a recorder whose executor stalls takes
    it late (and, serving one message per subscription per round, can even take it before the
    /clock tick it was stamped at). Its stamp is then the better arrival time, so a bag's log
    times do not depend on how loaded the machine was. A stamp far from the clock (a driver on
    another clock, a wild stamp) is not believed: the clock is used.
    """
    if stamp_ns > 0 and -MAX_STAMP_LAG_NS <= stamp_ns - now_ns <= MAX_STAMP_LEAD_NS:
        return stamp_ns
    return now_ns

def arrival_ns(now_ns: int, stamp_ns: int, is_clock: bool) -> int:
    """Log time of a stamped message served at clock now_ns: a /clock message is its own time
    (one served before the recorder's clock took a reset's jump of up to 1 s must not be
    clamped to the old time, or the recorder's progress stays behind a sim holding for it);
    a sensor message's as log_time_ns says."""
    return stamp_ns if is_clock else log_time_ns(now_ns, stamp_ns)


class Compression(StrEnum):
    """MCAP chunk compression of a bag."""

    NONE = "none"
    ZSTD = "zstd"
    LZ4 = "lz4"


_MCAP_COMPRESSION = {Compression.NONE: CompressionType.NONE, Compression.ZSTD: CompressionType.ZSTD,
                     Compression.LZ4: CompressionType.LZ4}


def typestore() -> Typestore:
    """The ROS 2 Jazzy typestore (message definitions and RIHS01 hashes)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def rosbags_qos(qos: QoS) -> Qos:
    """rosbag2's offered QoS record of a contract QoS (what `ros2 bag play` will offer)."""
    zero = QosTime(sec=0, nsec=0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=qos.depth,
        reliability=QosReliability.RELIABLE if qos.reliability is Reliability.RELIABLE
        else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if qos.durability is Durability.TRANSIENT_LOCAL
        else QosDurability.VOLATILE,
        deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False,
    )


class _Direct:
    """A file that hands every write to the OS at once (mcap buffers whole records itself)."""

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self, sync: bool = False) -> None:
        if self._fd < 0:
            return
        fd, self._fd = self._fd, -1
        try:
            if sync:
                os.fsync(fd)
        finally:
            os.close(fd)


class _Topic:
    """One declared topic: its mcap channel and what metadata.yaml says of it."""

    def __init__(self, channel: int, name: str, msgtype: str, qos: Qos, rihs01: str) -> None:
        self.channel, self.name, self.msgtype = channel, name, msgtype
        self.qos, self.rihs01 = qos, rihs01


class EpisodeBagWriter:
    """One episode's bag: opened at BEGIN, written message by message, closed at END.

    The directory gets a sidecar marked RECORDING at once, so a bag whose writer dies is never
    mistaken for a finished one; metadata.yaml (with the summary in custom_data) is written
    only by close().
    """

    def __init__(self, path: Path, summary: EpisodeSummary,
                 topics: list[tuple[str, str, QoS]],
                 compression: Compression = Compression.ZSTD,
                 chunk_bytes: int = CHUNK_BYTES) -> None:
        if path.exists():
            raise BagError(f"{path}: exists already, refusing to overwrite")
        if not path.parent.is_dir():
            raise BagError(f"{path.parent}: output directory does not exist")
        self.path = path
        self.summary = summary
        self.compression = Compression(compression)
        self.mcap_path = path / f"{path.name}.mcap"
        self.counts: Counter[str] = Counter()
        self.bytes = 0
        self._first_ns: int | None = None
        self._last_ns = 0
        self._file: _Direct | None = None
        self._mcap: McapWriter | None = None
        try:
            path.mkdir()
        except FileExistsError:
            raise BagError(f"{path}: exists already, refusing to overwrite") from None
        except OSError as e:
            raise BagError(f"{path}: cannot create bag: {_reason(e)}") from None
        try:
            self._file = _Direct(self.mcap_path)
            self._mcap = McapWriter(self._file, chunk_size=chunk_bytes,  # type: ignore[arg-type]
                                    compression=_MCAP_COMPRESSION[self.compression],
                                    index_types=IndexType.ALL, enable_crcs=True,
                                    enable_data_crcs=True)
            self._mcap.start(profile="ros2", library="craft-ros (mcap-python)")
            write_sidecar(path, summary)
            self._topics = self._declare(topics)
        except OSError as e:
            self._abort_quietly()
            raise BagError(f"{path}: cannot create bag: {_reason(e)}") from None

    def _declare(self, topics: list[tuple[str, str, QoS]]) -> dict[str, _Topic]:
        assert self._mcap is not None
        store = typestore()
        schemas: dict[str, int] = {}
        out: dict[str, _Topic] = {}
        for name, msgtype, qos in topics:
            if msgtype not in schemas:
                msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = self._mcap.register_schema(msgtype, "ros2msg", msgdef.encode())
            rq, rihs01 = rosbags_qos(qos), store.hash_rihs01(msgtype)
            channel = self._mcap.register_channel(
                name, "cdr", schemas[msgtype],
                {"offered_qos_profiles": yaml.safe_dump(dump_qos_v9([rq]), sort_keys=False),
                 "topic_type_hash": rihs01})
            out[name] = _Topic(channel, name, msgtype, rq, rihs01)
        return out

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Store one serialized message at a sim-time stamp."""
        if self._mcap is None:
            raise BagError(f"{self.path}: write after close or abort")
        try:
            t = self._topics[topic]
        except KeyError:
            raise BagError(f"{self.path}: topic {topic} was not declared") from None
        try:
            self._mcap.add_message(t.channel, timestamp_ns, bytes(data), timestamp_ns,
                                   sequence=self.counts[topic])
        except OSError as e:
            raise BagError(f"{self.path}: write failed: {_reason(e)}") from None
        if self._first_ns is None:
            self._first_ns = timestamp_ns
        self._first_ns = min(self._first_ns, timestamp_ns)
        self._last_ns = max(self._last_ns, timestamp_ns)
        self.counts[topic] += 1
        self.bytes += len(data)

    def close(self, summary: EpisodeSummary, out_dir: Path | None = None,
              status: BagStatus = BagStatus.COMPLETE) -> EpisodeSummary:
        """Finish the bag: summary into custom_data and the sidecar, metadata.yaml, index."""
        final = summary.with_outcome(summary.success, summary.score, summary.segments,
                                     summary.end_ns, status,
                                     message_counts=dict(self.counts))
        if self._mcap is None or self._file is None:
            raise BagError(f"{self.path}: close after close or abort")
        info = self._metadata(final)
        try:
            self._mcap.add_metadata(
                "rosbag2", {"serialized_metadata": yaml.safe_dump(info, sort_keys=False)})
            self._mcap.finish()
            self._file.close(sync=True)
            self._mcap = self._file = None
            write_text_atomic(self.path / "metadata.yaml", yaml.safe_dump(
                {"rosbag2_bagfile_information": info}, sort_keys=False))
        except OSError as e:
            self.abort(f"close failed: {_reason(e)}")
            raise BagError(f"{self.path}: close failed: {_reason(e)}") from None
        try:
            write_sidecar(self.path, final)
            if out_dir is not None:
                append_index(out_dir, self.path, final)
        except OSError as e:  # a full disk: the old RECORDING sidecar stays, marked on restart
            raise BagError(f"{e.filename or self.path}: close failed: {_reason(e)}") from None
        self.summary = final
        return final

    def _metadata(self, summary: EpisodeSummary) -> dict[str, Any]:
        """rosbag2 v9 bagfile information (chunk compression is the storage's business, so
        compression_mode and compression_format stay empty, as rosbag2 writes them)."""
        start = self._first_ns or 0
        duration = max(0, self._last_ns - start)
        count = sum(self.counts.values())
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [self.mcap_path.name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.msgtype,
                                    "serialization_format": "cdr",
                                    "offered_qos_profiles": dump_qos_v9([t.qos]),
                                    "type_description_hash": t.rihs01},
                 "message_count": self.counts[t.name]}
                for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "files": [{"path": self.mcap_path.name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": {CUSTOM_DATA_KEY: summary.to_json()},
            "ros_distro": "jazzy",
        }

    def abort(self, reason: str) -> EpisodeSummary:
        """Stop writing, keep what is on disk, and mark the bag INCOMPLETE with the reason."""
        self._abort_quietly()
        marked = self.summary.with_outcome(self.summary.success, self.summary.score,
                                           self.summary.segments, self.summary.end_ns,
                                           BagStatus.INCOMPLETE, interrupted=reason)
        # On a full disk the sidecar may not update; the missing metadata.yaml still marks it.
        with contextlib.suppress(OSError):
            write_sidecar(self.path, marked)
        self.summary = marked
        return marked

    def _abort_quietly(self) -> None:
        """Close the file as it is: every closed chunk stays; the open one is dropped."""
        self._mcap = None
        if self._file is not None:
            with contextlib.suppress(OSError):
                self._file.close()
            self._file = None


def _reason(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    return str(e) or type(e).__name__
