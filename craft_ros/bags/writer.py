"""Write one episode as a rosbag2 bag (version 9, MCAP storage) from serialized CDR messages."""

from __future__ import annotations

import contextlib
from collections import Counter
from pathlib import Path

from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import CUSTOM_DATA_KEY, append_index, write_sidecar
from craft_ros.episode import BagStatus, EpisodeSummary
from msgs_py.contract import Durability, QoS, Reliability

_TYPESTORE: Typestore | None = None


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


class EpisodeBagWriter:
    """One episode's bag: opened at BEGIN, written message by message, closed at END.

    The directory gets a sidecar marked RECORDING at once, so a bag whose writer dies is never
    mistaken for a finished one; metadata.yaml (with the summary in custom_data) is written
    only by close().
    """

    def __init__(self, path: Path, summary: EpisodeSummary,
                 topics: list[tuple[str, str, QoS]], compress: bool = False) -> None:
        if path.exists():
            raise BagError(f"{path}: exists already, refusing to overwrite")
        if not path.parent.is_dir():
            raise BagError(f"{path.parent}: output directory does not exist")
        self.path = path
        self.summary = summary
        self.counts: Counter[str] = Counter()
        self.bytes = 0
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compress:  # zstd chunk compression inside the MCAP file
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
            write_sidecar(path, summary)
            self._connections: dict[str, Connection] = {
                name: self._writer.add_connection(name, msgtype, typestore=typestore(),
                                                  offered_qos_profiles=[rosbags_qos(qos)])
                for name, msgtype, qos in topics
            }
        except (WriterError, OSError) as e:
            self._abort_quietly()
            raise BagError(f"{path}: cannot create bag: {_reason(e)}") from None

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Store one serialized message at a sim-time stamp."""
        try:
            self._writer.write(self._connections[topic], timestamp_ns, data)
        except KeyError:
            raise BagError(f"{self.path}: topic {topic} was not declared") from None
        except (WriterError, OSError) as e:
            raise BagError(f"{self.path}: write failed: {_reason(e)}") from None
        self.counts[topic] += 1
        self.bytes += len(data)

    def close(self, summary: EpisodeSummary, out_dir: Path | None = None,
              status: BagStatus = BagStatus.COMPLETE) -> EpisodeSummary:
        """Finish the bag: summary into custom_data and the sidecar, metadata.yaml, index."""
        final = summary.with_outcome(summary.success, summary.score, summary.segments,
                                     summary.end_ns, status,
                                     message_counts=dict(self.counts))
        try:
            self._writer.set_custom_data(CUSTOM_DATA_KEY, final.to_json())
            self._writer.close()
        except (WriterError, OSError) as e:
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
        with contextlib.suppress(WriterError, OSError, AttributeError):
            self._writer.abort()


def _reason(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    return str(e) or type(e).__name__
