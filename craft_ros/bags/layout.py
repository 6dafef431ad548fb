"""Where things live inside an output directory of episode bags."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

from craft_ros.atomic import append_line, write_json_atomic
from craft_ros.bags.errors import BagError
from craft_ros.episode import BagStatus, EpisodeError, EpisodeSummary
from craft_ros.errors import ConfigError

SIDECAR = "craft_episode.json"  # inside each bag directory: status + summary
INDEX = "episodes.jsonl"  # in the output directory: one line per finished episode
CUSTOM_DATA_KEY = "craft.episode"  # rosbag2 custom_data key holding the summary JSON
SHUT_DOWN = "recorder shut down mid-episode"  # a bag's reason when its graph was stopped
WRITER_DIED = "recorder died while writing"  # ... when its recorder was killed


def write_sidecar(bag: Path, summary: EpisodeSummary) -> None:
    """The bag's sidecar: its status and summary."""
    write_json_atomic(bag / SIDECAR, summary.to_dict())


def read_sidecar(bag: Path) -> EpisodeSummary:
    """The sidecar summary of a bag; BagError naming the bag otherwise."""
    path = bag / SIDECAR
    try:
        return EpisodeSummary.from_json(path.read_text())
    except FileNotFoundError:
        raise BagError(f"{bag}: no {SIDECAR} (not a craft episode bag)") from None
    except EpisodeError as e:
        raise BagError(f"{path}: {e}") from None


def append_index(out_dir: Path, bag: Path, summary: EpisodeSummary) -> None:
    """Append one finished episode to the output directory's index."""
    append_line(out_dir / INDEX, json.dumps({"bag": bag.name, **summary.to_dict()},
                                            sort_keys=True, separators=(",", ":")))


def list_bags(root: Path) -> list[Path]:
    """Episode bag directories under root (root itself if it is one), sorted by name."""
    if (root / SIDECAR).exists() or (root / "metadata.yaml").exists():
        return [root]
    if not root.is_dir():
        raise BagError(f"{root}: no such bag or directory")
    return sorted(p for p in root.iterdir() if p.is_dir() and (p / SIDECAR).exists())


def _writer_alive(summary: EpisodeSummary, sole_writer: bool = False) -> bool:
    """Whether the process that writes this bag is still running.

    On this host the pid says; a writer on another host (a cluster node writing into a shared
    directory) is presumed alive, unless the caller is the only writer left (sole_writer: it
    holds the collection's lock and every other writer of it has stopped).
    """
    pid, host = summary.info.get("recorder_pid"), summary.info.get("host")
    if host != socket.gethostname():
        return not sole_writer and isinstance(pid, int) and isinstance(host, str)
    if not isinstance(pid, int):
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return pid != os.getpid()


def mark_interrupted(bag: Path, reason: str, sole_writer: bool = False) -> EpisodeSummary | None:
    """Mark a bag whose writer died as INCOMPLETE (data are kept); None if it was not recording
    (or its writer may still be alive: see _writer_alive)."""
    try:
        summary = read_sidecar(bag)
    except BagError:
        return None
    if summary.status is not BagStatus.RECORDING or _writer_alive(summary, sole_writer):
        return None
    marked = summary.with_outcome(summary.success, summary.score, summary.segments,
                                  summary.end_ns, BagStatus.INCOMPLETE, interrupted=reason)
    write_sidecar(bag, marked)
    return marked


def explain_interruption(bag: Path, writer_pid: int, reason: str) -> EpisodeSummary | None:
    """Give the reason a graph was stopped (a node that died or stalled) to the bag its
    recorder (writer_pid, on this host, now gone) left unfinished, recording or shut down
    mid-episode; the recorder's own words stay in brackets. None if it is no such bag."""
    try:
        summary = read_sidecar(bag)
    except BagError:
        return None
    info = summary.info
    if (summary.status not in (BagStatus.RECORDING, BagStatus.INCOMPLETE)
            or info.get("recorder_pid") != writer_pid or info.get("host") != socket.gethostname()
            or _writer_alive(summary) or info.get("interrupted", SHUT_DOWN) != SHUT_DOWN):
        return None
    old = info.get("interrupted")
    marked = summary.with_outcome(summary.success, summary.score, summary.segments,
                                  summary.end_ns, BagStatus.INCOMPLETE,
                                  interrupted=f"{reason} ({old})" if old else reason)
    write_sidecar(bag, marked)
    return marked


def open_out_dir(out_dir: str) -> tuple[Path, list[str]]:
    """A recorder's output directory, made if need be and checked writable (ConfigError if
    not), with every bag left RECORDING by a dead writer marked incomplete; the directory and
    one warning per bag marked (or that could not be)."""
    path = Path(out_dir).expanduser().resolve()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"cannot create out_dir {path}: {e.strerror}") from None
    if not os.access(path, os.W_OK):
        raise ConfigError(f"out_dir {path} is not writable")
    warnings = []
    for bag in list_bags(path):
        try:
            if mark_interrupted(bag, WRITER_DIED) is not None:
                warnings.append(f"{bag.name}: marked incomplete (writer died)")
        except OSError as e:  # a full disk: still RECORDING with no live writer = incomplete
            warnings.append(f"{bag.name}: cannot mark incomplete: {e.strerror}")
    return path, warnings
