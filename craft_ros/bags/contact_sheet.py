"""Contact sheets: frames of both cameras along an episode, each marked with its stage."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from craft_ros.bags.errors import BagError
from craft_ros.bags.reader import bag_info, decoded
from craft_ros.episode import Segment
from craft_ros.types import Stage
from msgs_py import contract as c

STAGE_COLOURS = {Stage.SRP: (40, 120, 230), Stage.PIP: (240, 140, 20), Stage.IDLE: (128, 128, 128)}


def stage_at(segments: tuple[Segment, ...], t: int) -> Stage:
    """Stage of the segment containing t (IDLE outside all segments)."""
    for s in segments:
        if s.start_ns <= t < s.end_ns:
            return s.stage
    return Stage.IDLE


def _rgb(msg: object) -> NDArray[np.uint8]:
    h, w = int(msg.height), int(msg.width)  # type: ignore[attr-defined]
    return np.frombuffer(bytes(msg.data), np.uint8).reshape(h, w, 3)  # type: ignore[attr-defined]


def contact_sheet(bag: Path, out: Path, frames: int = 8, tile: int = 160) -> Path:
    """Write a PNG: `frames` moments, table camera above wrist camera, stage bar and time."""
    if out.exists():
        raise BagError(f"{out}: exists already, refusing to overwrite")
    info = bag_info(bag)
    segments = info.summary.segments if info.summary else ()
    streams: dict[str, list[tuple[int, NDArray[np.uint8]]]] = {"table": [], "wrist": []}
    topics = (c.color_topic("table"), c.color_topic("wrist"))
    for topic, t, msg in decoded(bag, topics):
        streams["table" if topic == topics[0] else "wrist"].append((t, _rgb(msg)))
    if not streams["table"] or not streams["wrist"]:
        raise BagError(f"{bag}: needs both {topics[0]} and {topics[1]} for a contact sheet")
    t0 = streams["table"][0][0]
    times = [streams["table"][int(i)][0]
             for i in np.linspace(0, len(streams["table"]) - 1, min(frames, len(streams["table"])))]
    columns = []
    for t in times:
        cells = []
        for cam in ("table", "wrist"):
            stamps = np.array([s for s, _ in streams[cam]])
            _, img = streams[cam][int(np.argmin(np.abs(stamps - t)))]
            cells.append(cv2.resize(img, (tile, tile), interpolation=cv2.INTER_NEAREST))
        stage = stage_at(segments, t)
        bar = np.full((22, tile, 3), STAGE_COLOURS[stage], np.uint8)
        cv2.putText(bar, f"{(t - t0) / 1e9:5.2f}s {stage.value}", (4, 16),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        columns.append(np.vstack([bar, *cells]))
    sheet = np.hstack([np.pad(col, ((0, 0), (2, 2), (0, 0)), constant_values=255)
                       for col in columns])
    title = np.full((26, sheet.shape[1], 3), 255, np.uint8)
    label = bag.name
    if info.summary:
        label += f"  [{info.summary.kind.value}] {info.summary.instruction}"
    cv2.putText(title, label, (4, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    image = np.vstack([title, sheet])
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise BagError(f"{out}: could not write PNG")
    return out
