"""craft_ros.viewing records as Rerun calls: one recording per view, saved as an .rrd or
streamed to a spawned viewer. What to show lives in craft_ros.viewing; this only logs it."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from craft_ros.viewing.records import (
    EVENTS,
    SUMMARY,
    TF,
    WORLD,
    Boxes,
    Document,
    Image,
    Log,
    Points,
    Record,
    RobotModel,
    Scalar,
    Series,
    Transform,
    View,
    ViewError,
    camera_entity,
)
from msgs_py import contract as c

APPLICATION = "craft"


def blueprint(view: View) -> rrb.Blueprint:
    """Cameras left, plots in the middle, 3D, summary and events right."""
    cameras = [rrb.Spatial2DView(origin=camera_entity(cam), name=f"{cam} camera")
               for cam in c.CAMERAS]
    plots = [rrb.TimeSeriesView(origin=root, name=root) for root in view.plots]
    side = rrb.Vertical(
        rrb.Spatial3DView(origin=WORLD, name="3D (base frame)"),
        rrb.Tabs(rrb.TextDocumentView(origin=SUMMARY, name="summary"),
                 rrb.TextLogView(origin=EVENTS.split("/")[0], name="events")))
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(*cameras), rrb.Vertical(*plots), side,
                                        column_shares=[2, 3, 3]))


class _Logger:
    """Logs one view's records into one recording stream."""

    def __init__(self, rec: rr.RecordingStream, view: View) -> None:
        self.rec, self.view = rec, view
        self.counts: Counter[str] = Counter()
        self._framed: set[str] = set()
        # The named tf frames hang off the 3D view's entity: its frame is the base frame.
        rec.log(f"{TF}/{c.BASE_FRAME}", rr.Transform3D(
            parent_frame=f"tf#/{WORLD}", child_frame=c.BASE_FRAME), static=True)

    def _time(self, time_ns: int | None, frame: int | None = None) -> bool:
        """Set the record's time; whether it is static."""
        if time_ns is None:
            return True
        self.rec.set_time(self.view.timeline, duration=np.timedelta64(time_ns, "ns"))
        if self.view.frame_timeline and frame is not None:
            self.rec.set_time(self.view.frame_timeline, sequence=frame)
        return False

    def _in_base(self, entity: str) -> None:
        if entity not in self._framed:
            self.rec.log(entity, rr.CoordinateFrame(c.BASE_FRAME), static=True)
            self._framed.add(entity)

    def log(self, r: Record) -> None:
        rec = self.rec
        self.counts[type(r).__name__] += 1
        match r:
            case Image():
                self._time(r.time_ns, r.frame)
                rec.log(r.entity, rr.Image(r.rgb))
            case Scalar():
                self._time(r.time_ns, r.frame)
                rec.log(r.entity, rr.Scalars([r.value]))
            case Series():
                mode = rr.components.InterpolationMode.StepAfter if r.stepped else None
                rec.log(r.entity, rr.SeriesLines(colors=[r.colour], widths=[r.width],
                                                 names=[r.name], interpolation_mode=mode),
                        static=True)
            case Log():
                self._time(r.time_ns, r.frame)
                rec.log(r.entity, rr.TextLog(r.text, level=r.level.value))
            case Points():
                self._in_base(r.entity)
                self._time(r.time_ns, r.frame)
                if r.positions:
                    rec.log(r.entity, rr.Points3D(r.positions, labels=r.labels,
                                                  colors=[r.colour], radii=r.radius))
                else:
                    rec.log(r.entity, rr.Points3D.cleared())
            case Boxes():
                self._time(r.time_ns, r.frame)
                if r.boxes:
                    rec.log(r.entity, rr.Boxes2D(array=r.boxes,
                                                 array_format=rr.Box2DFormat.XYXY,
                                                 labels=r.labels, colors=[r.colour]))
                else:
                    rec.log(r.entity, rr.Boxes2D.cleared())
            case Document():
                rec.log(r.entity, rr.TextDocument(r.markdown, media_type=rr.MediaType.MARKDOWN),
                        static=True)
            case Transform():
                static = self._time(r.time_ns)
                rec.log(r.entity, rr.Transform3D(
                    translation=r.translation, quaternion=rr.Quaternion(xyzw=r.rotation),
                    parent_frame=r.parent, child_frame=r.child), static=static)
            case RobotModel():
                self._robot(r)

    def _robot(self, r: RobotModel) -> None:
        """The URDF's visual meshes, each in its link's frame (the bag's /tf moves them)."""
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "robot_description.urdf"
            path.write_text(r.urdf)
            try:
                tree = rr.urdf.UrdfTree.from_file_path(path, r.entity)
                chunks = [ch for ch in tree.stream(include_joint_transforms=False)
                          if "/collision_geometries/" not in ch.entity_path]
            except (RuntimeError, ValueError, OSError) as e:
                self.log(Log(EVENTS, 0, f"robot description not shown: {e}"))
                return
        self.rec.send_chunks(chunks)


def _record(view: View, rec: rr.RecordingStream) -> Counter[str]:
    rec.set_log_time_enabled(False)
    logger = _Logger(rec, view)
    for r in view.records:
        logger.log(r)
    return logger.counts


def _new_stream(view: View) -> rr.RecordingStream:
    rec = rr.RecordingStream(APPLICATION, recording_id=view.name)
    rec.send_recording_name(view.name)
    return rec


def save(views: Iterable[View], out: Path, force: bool = False) -> Counter[str]:
    """Write the views, one recording each, to one .rrd (never half-written)."""
    out = Path(out)
    if out.suffix != ".rrd":
        raise ViewError(f"{out}: the --save file must end in .rrd")
    if out.exists() and not force:
        raise ViewError(f"{out}: exists already, refusing to overwrite (--force replaces it)")
    if out.exists() and not out.is_file():
        raise ViewError(f"{out}: not a file")
    out.parent.mkdir(parents=True, exist_ok=True)
    parts: list[Path] = []
    counts: Counter[str] = Counter()
    try:
        for i, view in enumerate(views):
            part = out.parent / f".{out.name}.{os.getpid()}.{i}.part.rrd"
            parts.append(part)
            rec = _new_stream(view)
            rec.save(part, default_blueprint=blueprint(view))
            with rec:
                counts += _record(view, rec)
        if not parts:
            raise ViewError("nothing to view")
        final = out.parent / f".{out.name}.{os.getpid()}.rrd"
        parts.append(final)
        if len(parts) == 2:
            parts[0].rename(final)
        else:
            _merge(parts[:-1], final)
        final.replace(out)
    finally:
        for p in parts:
            p.unlink(missing_ok=True)
    return counts


def _merge(parts: list[Path], out: Path) -> None:
    """One .rrd holding every part's recordings (Rerun's own `rerun rrd merge`)."""
    cmd = [sys.executable, "-m", "rerun_cli", "rrd", "merge", *map(str, parts), "-o", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0 or not out.is_file():
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise ViewError(f"{out}: merging the recordings failed: {last}")


def display_available() -> bool:
    """Whether a spawned viewer has a screen to open on."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def spawn(views: Iterable[View]) -> Counter[str]:
    """Stream the views to a spawned Rerun viewer (started once, one recording each)."""
    if not display_available():
        raise ViewError("no display to open the Rerun viewer on (DISPLAY is unset): use "
                        "--save FILE.rrd and open it with `rerun FILE.rrd` where there is one")
    counts: Counter[str] = Counter()
    for view in views:
        rec = _new_stream(view)
        try:
            rec.spawn(default_blueprint=blueprint(view))
        except (RuntimeError, OSError) as e:
            raise ViewError(f"could not start the Rerun viewer: {e}") from None
        counts += _record(view, rec)
        rec.flush()
    return counts
