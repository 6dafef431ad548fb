"""The fixed workspace: table and tray geometry, robot base frame (metres).

The simulator builds these; on a real set-up they describe the real table and tray, and every
planner uses them as static obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass

from craft_ros.geometry import Pose


@dataclass(frozen=True)
class Tray:
    """An open box to place objects into: a floor plate and four walls."""

    centre: tuple[float, float] = (0.30, -0.45)
    inner: float = 0.20  # square inner side
    wall_thickness: float = 0.01
    wall_height: float = 0.05
    floor_thickness: float = 0.006

    def walls(self) -> tuple[tuple[str, tuple[float, float, float], Pose], ...]:
        """(name, half extents, pose) of the floor and the four walls in the base frame."""
        cx, cy = self.centre
        w, h, half = self.wall_thickness, self.wall_height, self.inner / 2
        f = self.floor_thickness
        parts = [("tray_floor", (half + w, half + w, f / 2), Pose((cx, cy, f / 2)))]
        for name, dx, dy, ex, ey in (
                ("tray_wall_px", half + w / 2, 0.0, w / 2, half + w),
                ("tray_wall_nx", -half - w / 2, 0.0, w / 2, half + w),
                ("tray_wall_py", 0.0, half + w / 2, half, w / 2),
                ("tray_wall_ny", 0.0, -half - w / 2, half, w / 2)):
            parts.append((name, (ex, ey, h / 2), Pose((cx + dx, cy + dy, h / 2))))
        return tuple(parts)

    def contains(self, x: float, y: float, z: float, margin: float = 0.0) -> bool:
        """Whether a point lies inside the tray's walls (and below their top + 5 cm)."""
        cx, cy = self.centre
        half = self.inner / 2 - margin
        return abs(x - cx) <= half and abs(y - cy) <= half and z <= self.wall_height + 0.05


TABLE_SIZE = (1.1, 1.3, 0.05)  # x, y, thickness; the top is at z = 0
TABLE_CENTRE = (0.45, 0.0)
TRAY = Tray()
