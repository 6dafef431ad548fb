"""The records a view is made of: images, plotted scalars, logs, points, boxes, documents and
transforms on entity paths, each at a time of the view's timeline (None = static).

A view's entity paths, series styles and stage colours are shared by the bag and the dataset
views, so both look alike in the viewer.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from craft_ros.errors import CraftError
from craft_ros.types import Stage
from msgs_py.contract import JOINT_NAMES

Colour = tuple[int, int, int]
Vec3 = tuple[float, float, float]

STAGE_COLOURS: dict[Stage, Colour] = {Stage.SRP: (40, 120, 230), Stage.PIP: (240, 140, 20),
                                      Stage.IDLE: (128, 128, 128)}
BANDED_STAGES = (Stage.SRP, Stage.PIP)


class ViewError(CraftError):
    """A bag or dataset cannot be viewed, or its view cannot be written."""


class Level(StrEnum):
    """Level of a text log line."""

    INFO = "INFO"
    WARN = "WARN"


# Entity paths.
SUMMARY = "summary"
EVENTS = "events/episode"
STAGE_LOG = "events/stage"
WORLD = "world"  # 3D, in the base frame


def camera_entity(camera: str) -> str:
    """The colour image of a camera."""
    return f"cameras/{camera}"


def detection_entity() -> str:
    """The detector's box, drawn over the table image."""
    return f"{camera_entity('table')}/detection"


def joint_entity(joint: str) -> str:
    """One joint's position plot."""
    return f"joints/{joint}"


def stage_entity(stage: Stage) -> str:
    """The band (1 inside the stage, 0 outside) of one stage."""
    return f"stage/{stage.value}"


GRIPPER_WIDTH = "gripper/width"
GRIPPER_COMMAND = "gripper/command"
DETECTION_CONFIDENCE = "detection/confidence"
TCP = f"{WORLD}/tcp"
TARGET = f"{WORLD}/target"
OBJECTS = f"{WORLD}/objects"
ROBOT = WORLD  # the URDF's geometry goes under WORLD/<robot name>
TF = f"{WORLD}/tf"  # one entity per child frame


@dataclass(frozen=True)
class Image:
    """An rgb8 image."""

    entity: str
    time_ns: int
    rgb: NDArray[np.uint8]  # (h, w, 3)
    frame: int | None = None


@dataclass(frozen=True)
class Scalar:
    """One point of a plotted series."""

    entity: str
    time_ns: int
    value: float
    frame: int | None = None


@dataclass(frozen=True)
class Series:
    """How a plotted series is drawn (static)."""

    entity: str
    name: str
    colour: Colour
    width: float = 1.5
    stepped: bool = False  # a staircase holding each value until the next


@dataclass(frozen=True)
class Log:
    """A line of a text log."""

    entity: str
    time_ns: int
    text: str
    level: Level = Level.INFO
    frame: int | None = None


@dataclass(frozen=True)
class Points:
    """Labelled 3D points in the base frame (an empty tuple clears the entity)."""

    entity: str
    time_ns: int
    positions: tuple[Vec3, ...]
    labels: tuple[str, ...]
    colour: Colour
    radius: float = 0.01
    frame: int | None = None


@dataclass(frozen=True)
class Boxes:
    """Labelled 2D pixel boxes (u0, v0, u1, v1), over an image (empty tuple: none)."""

    entity: str
    time_ns: int
    boxes: tuple[tuple[int, int, int, int], ...]
    labels: tuple[str, ...]
    colour: Colour
    frame: int | None = None


@dataclass(frozen=True)
class Document:
    """A Markdown document (static)."""

    entity: str
    markdown: str


@dataclass(frozen=True)
class Transform:
    """A child frame's pose in its parent frame, as /tf carries it (time None = static)."""

    entity: str
    time_ns: int | None
    parent: str
    child: str
    translation: Vec3
    rotation: tuple[float, float, float, float]  # x, y, z, w


@dataclass(frozen=True)
class RobotModel:
    """A URDF to show in 3D (static); its link frames move with the Transform records."""

    entity: str
    urdf: str


Record = Image | Scalar | Series | Log | Points | Boxes | Document | Transform | RobotModel


@dataclass(frozen=True)
class View:
    """One recording of the viewer: its name, its timeline, and its records in time order."""

    name: str
    timeline: str  # the time records' time_ns is on
    records: Iterator[Record]
    plots: tuple[str, ...]  # the entity roots plotted, one time-series panel each
    frame_timeline: str = ""  # the sequence records' frame is on ("" = none)


def joint_colour(i: int, n: int) -> Colour:
    """The i-th of n distinct colours along a hue wheel."""
    h = 6.0 * i / max(n, 1)
    x = 1 - abs(h % 2 - 1)
    r, g, b = [(1, x, 0), (x, 1, 0), (0, 1, x), (0, x, 1), (x, 0, 1), (1, 0, x)][int(h) % 6]
    return int(40 + 200 * r), int(40 + 200 * g), int(40 + 200 * b)


def plot_styles() -> list[Series]:
    """The joint, gripper and stage series' names and colours."""
    joints = [Series(joint_entity(j), j, joint_colour(i, len(JOINT_NAMES)))
              for i, j in enumerate(JOINT_NAMES)]
    gripper = [Series(GRIPPER_WIDTH, "width", (90, 200, 120)),
               Series(GRIPPER_COMMAND, "command", (200, 90, 160), stepped=True)]
    stages = [Series(stage_entity(s), s.value, STAGE_COLOURS[s], 4.0, stepped=True)
              for s in BANDED_STAGES]
    return [*joints, *gripper, *stages]


def stage_band_points(segments: list[tuple[int, int, Stage]]) -> Iterator[Scalar]:
    """Each banded stage's stepped series over (start, end, stage) segments: 1 from each of
    its segments' start, 0 from its end, so a plot draws the stage as a coloured band."""
    if not segments:
        return
    first = min(a for a, _, _ in segments)
    for stage in BANDED_STAGES:
        entity = stage_entity(stage)
        mine = [(a, b) for a, b, s in segments if s is stage and b > a]
        if not mine or mine[0][0] > first:
            yield Scalar(entity, first, 0.0)
        for a, b in mine:
            yield Scalar(entity, a, 1.0)
            yield Scalar(entity, b, 0.0)
