"""Episodes as values: the summary every bag carries, its stage segments, and the wire events.

The task side announces episodes on /craft/episode as JSON events (BEGIN with the episode's
identity, END with its outcome); the recorder turns them into one bag each and stores the
EpisodeSummary in the bag's metadata (rosbag2 custom_data) and in a sidecar file.
"""

from __future__ import annotations

import json
import os
import re
import socket
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, replace
from enum import StrEnum
from typing import Any

from craft_ros.codec import CodecError, Message
from craft_ros.errors import CraftError
from craft_ros.types import EpisodeKind, Split, Stage

_EPISODE_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")


class EpisodeError(CraftError, ValueError):
    """An episode event or summary is malformed."""


class EpisodeEvent(StrEnum):
    """Kinds of /craft/episode events."""

    BEGIN = "begin"
    END = "end"


class BagStatus(StrEnum):
    """Lifecycle of a recorded bag."""

    RECORDING = "recording"  # being written (or the writer died: see verify)
    COMPLETE = "complete"  # closed normally, metadata.yaml written
    INCOMPLETE = "incomplete"  # the writer was interrupted; never use for training
    DISCARDED = "discarded"  # finished, but the task side gave up on it (e.g. failed to plan)


@dataclass(frozen=True)
class Segment:
    """A stage interval [start_ns, end_ns) in sim time."""

    start_ns: int
    end_ns: int
    stage: Stage

    def to_list(self) -> list[Any]:
        """[start, end, stage] as stored in summaries."""
        return [self.start_ns, self.end_ns, self.stage.value]


def check_episode_id(episode_id: str) -> str:
    """The id if it is safe as a directory name, else EpisodeError."""
    if not _EPISODE_ID.match(episode_id):
        raise EpisodeError(
            f"episode id {episode_id!r} must be 1-128 characters of [A-Za-z0-9_.-]")
    return episode_id


@dataclass(frozen=True)
class EpisodeSummary:
    """What identifies an episode and how it went."""

    episode_id: str
    kind: EpisodeKind
    seed: int
    split: Split
    target: str
    instruction: str
    success: bool | None = None
    score: float | None = None
    segments: tuple[Segment, ...] = ()
    start_ns: int = 0
    end_ns: int = 0
    status: BagStatus = BagStatus.RECORDING
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        check_episode_id(self.episode_id)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        d = asdict(self)
        d["kind"], d["split"], d["status"] = self.kind.value, self.split.value, self.status.value
        d["segments"] = [s.to_list() for s in self.segments]
        return d

    def to_json(self) -> str:
        """Compact, key-sorted JSON."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @staticmethod
    def from_dict(d: dict[str, Any]) -> EpisodeSummary:
        """Inverse of to_dict; EpisodeError naming the bad field."""
        try:
            return EpisodeSummary(
                episode_id=str(d["episode_id"]),
                kind=EpisodeKind(d["kind"]),
                seed=int(d["seed"]),
                split=Split(d["split"]),
                target=str(d["target"]),
                instruction=str(d["instruction"]),
                success=None if d.get("success") is None else bool(d["success"]),
                score=None if d.get("score") is None else float(d["score"]),
                segments=tuple(Segment(int(a), int(b), Stage(s))
                               for a, b, s in d.get("segments", ())),
                start_ns=int(d.get("start_ns", 0)),
                end_ns=int(d.get("end_ns", 0)),
                status=BagStatus(d.get("status", BagStatus.RECORDING.value)),
                info=dict(d.get("info") or {}),
            )
        except KeyError as e:
            raise EpisodeError(f"episode summary lacks {e.args[0]!r}") from None
        except (TypeError, ValueError) as e:
            raise EpisodeError(f"bad episode summary: {e}") from None

    @staticmethod
    def from_json(text: str) -> EpisodeSummary:
        """Parse to_json output."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise EpisodeError(f"episode summary is not JSON: {e.msg}") from None
        if not isinstance(data, dict):
            raise EpisodeError("episode summary is not a JSON object")
        return EpisodeSummary.from_dict(data)

    def with_outcome(self, success: bool | None, score: float | None,
                     segments: tuple[Segment, ...], end_ns: int,
                     status: BagStatus, **info: Any) -> EpisodeSummary:
        """The summary at the end of the episode."""
        return replace(self, success=success, score=score, segments=segments, end_ns=end_ns,
                       status=status, info={**self.info, **info})


def episode_id(prefix: str, split: Split, seed: int, attempt: int = 0, retry: int = 0) -> str:
    """Bag name of an episode: ep_train_000082, a retry ep_train_000082_r1, and a new attempt
    after an interruption ep_train_000082.a1 (ep_train_000082.a1_r1, ...)."""
    return (f"{prefix}_{split.value}_{seed:06d}" + (f".a{attempt}" if attempt else "")
            + (f"_r{retry}" if retry else ""))


def next_attempt(prefix: str, split: Split, seed: int, taken: Iterable[str]) -> int:
    """The first attempt at a seed none of whose ids (any retry) is taken."""
    taken = set(taken)
    attempt = 0
    while True:
        stem = episode_id(prefix, split, seed, attempt)
        if stem not in taken and not any(t.startswith(stem + "_r") for t in taken):
            return attempt
        attempt += 1


def begin_event(summary: EpisodeSummary) -> dict[str, Any]:
    """Payload of a BEGIN event."""
    return {"event": EpisodeEvent.BEGIN.value, **summary.to_dict()}


def end_event(episode_id: str, success: bool | None, score: float | None,
              **info: Any) -> dict[str, Any]:
    """Payload of an END event."""
    return {"event": EpisodeEvent.END.value, "episode_id": episode_id, "success": success,
            "score": score, "info": info}


@dataclass(frozen=True)
class EpisodeMessage(Message):
    """/craft/episode: BEGIN carries the episode's summary fields, END its outcome."""

    event: EpisodeEvent
    episode_id: str
    kind: EpisodeKind | None = None
    seed: int | None = None
    split: Split | None = None
    target: str = ""
    instruction: str = ""
    success: bool | None = None
    score: float | None = None
    segments: tuple[tuple[int, int, Stage], ...] = ()
    start_ns: int = 0
    end_ns: int = 0
    status: BagStatus = BagStatus.RECORDING
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        try:
            check_episode_id(self.episode_id)
        except EpisodeError as e:
            raise CodecError(str(e)) from None
        if self.event is EpisodeEvent.BEGIN and None in (self.kind, self.seed, self.split):
            raise CodecError("a begin event needs kind, seed and split")


class RecorderState(StrEnum):
    """What the recorder is doing (/craft/recorder/status)."""

    IDLE = "idle"
    RECORDING = "recording"
    ERROR = "error"  # a bag could not be opened or written; reason says why


@dataclass(frozen=True)
class RecorderStatus(Message):
    """/craft/recorder/status (latched)."""

    state: RecorderState
    episode_id: str = ""
    bag: str = ""
    reason: str = ""
    messages: int = 0
    stage: Stage = Stage.IDLE  # the last stage transition the recorder has taken
    holes: int = 0  # data missing in the bag just closed: it is kept as incomplete


def segments_from_transitions(transitions: list[tuple[int, Stage]], start_ns: int,
                              end_ns: int) -> tuple[Segment, ...]:
    """Stage segments of an episode from its (time, stage) transitions; IDLE is left out."""
    out: list[Segment] = []
    ordered = sorted(transitions, key=lambda t: t[0])
    for i, (t, stage) in enumerate(ordered):
        t_next = ordered[i + 1][0] if i + 1 < len(ordered) else end_ns
        a, b = max(t, start_ns), min(t_next, end_ns)
        if stage is Stage.IDLE or b <= a:
            continue
        if out and out[-1].stage is stage and out[-1].end_ns == a:
            out[-1] = Segment(out[-1].start_ns, b, stage)
        else:
            out.append(Segment(a, b, stage))
    return tuple(out)


def opening_summary(body: dict[str, Any], start_ns: int) -> EpisodeSummary:
    """The RECORDING summary a recorder opens a bag with, from the BEGIN event's body, its
    writer named (pid and host: a later scan tells a dead writer's bag); EpisodeError if the
    body is not an episode."""
    info = {**dict(body.get("info") or {}), "recorder_pid": os.getpid(),
            "host": socket.gethostname()}
    return EpisodeSummary.from_dict({**body, "start_ns": start_ns,
                                     "status": BagStatus.RECORDING.value,
                                     "info": info})


def closing_outcome(summary: EpisodeSummary, body: dict[str, Any],
                    segments: tuple[Segment, ...], end_ns: int,
                    holes: list[dict[str, Any]], reason: str
                    ) -> tuple[EpisodeSummary, BagStatus]:
    """The summary and status a recorder closes a bag with, from the END event's body: the
    task side's outcome, DISCARDED if it gave up, INCOMPLETE (with the reason and every hole)
    if data went missing."""
    info = dict(body.get("info") or {})
    score = body.get("score")
    final = summary.with_outcome(None if body.get("success") is None else bool(body["success"]),
                                 None if score is None else float(score), segments, end_ns,
                                 summary.status, **info)
    if holes:
        return (final.with_outcome(final.success, final.score, segments, end_ns, final.status,
                                   interrupted=reason, holes=holes), BagStatus.INCOMPLETE)
    return final, BagStatus.DISCARDED if info.get("discarded") else BagStatus.COMPLETE


def expected_stages(kind: EpisodeKind) -> tuple[Stage, ...]:
    """Stage sequence an episode of this kind must show."""
    if kind is EpisodeKind.EVAL:
        return ()
    return (Stage.SRP, Stage.PIP, Stage.SRP) if kind is EpisodeKind.FULL else (Stage.SRP,)
