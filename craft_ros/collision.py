"""A fast sphere model of the Panda checked against boxes, voxels, the table and itself.

Every link (and the hand and both fingers at a given opening) is covered by spheres fitted
offline (sim_bridge/sphere_fit.py, a greedy set cover; the generated table is
craft_ros/panda_spheres.py) to the convex hulls of pybullet_data's
``franka_panda`` collision meshes, which is what the simulator collides with: together they
cover every vertex and sampled surface point of it (tests/craft_ros/test_collision.py checks
coverage against the meshes), and each sticks out past its link's hull face planes by at most
1.9-2.7 cm (1.4 cm for the hand, 8 mm for the fingers).

A PlanningScene is a plain value: oriented boxes, optionally occupied voxel centres (from depth)
and the table plane. A CollisionChecker compiles a scene with a margin, a gripper opening, an
optional held object and allowed (link, box) contacts, and answers batched queries: everything
is vectorised over configurations, so checking a whole interpolated motion costs about as much
as checking one state. No pybullet or rclpy here.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from craft_ros.geometry import Pose, Vec3, quat_to_matrix
from craft_ros.kinematics import FINGER_OFFSET, HAND, LINK_INDEX, Q_MAX, Q_MIN, TCP, fk_frames
from craft_ros.panda_spheres import LINK_SPHERES
from msgs_py.contract import GRIPPER_OPEN_WIDTH

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

FINGER_LINKS: tuple[str, str] = ("panda_leftfinger", "panda_rightfinger")
GRIPPER_LINKS: tuple[str, ...] = ("panda_hand", *FINGER_LINKS)
ATTACHED = "attached"  # pseudo-link of a held object

# Every robot link, in the order of the generated sphere table (craft_ros/panda_spheres.py).
ROBOT_LINKS: tuple[str, ...] = tuple(LINK_SPHERES)

# Link pairs checked for self-collision: those whose pybullet collision hulls met in a sample of
# 3000 random configurations within the limits. Every other pair is adjacent (always touching)
# or never met. Over that sample the sphere model flagged every pair the hulls did (it is
# conservative); it also flags link5-link7 in some configurations where the hulls stay ~1 cm
# apart (near the joint-6 limits).
SELF_COLLISION_PAIRS: tuple[tuple[str, str], ...] = tuple(
    [(a, b) for a in ("panda_link0", "panda_link1", "panda_link2")
     for b in ("panda_link5", "panda_link6", "panda_link7", *GRIPPER_LINKS)]
    + [("panda_link5", b) for b in ("panda_link7", *GRIPPER_LINKS)]
)


@dataclass(frozen=True)
class Box:
    """An oriented box obstacle: half extents along its own axes, pose in the base frame."""

    name: str
    half_extents: Vec3
    pose: Pose = field(default_factory=Pose)

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("a box needs a name")
        if len(self.half_extents) != 3 or min(self.half_extents) <= 0:
            raise ValueError(f"box {self.name!r}: half extents must be 3 positive numbers, "
                             f"got {self.half_extents}")

    @staticmethod
    def on_table(name: str, size: Vec3, x: float, y: float, yaw: float = 0.0,
                 table_height: float = 0.0) -> Box:
        """A box of full `size` standing on the table at (x, y), turned by yaw."""
        half = (size[0] / 2, size[1] / 2, size[2] / 2)
        q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        return Box(name, half, Pose((x, y, table_height + half[2]), q))


@dataclass(frozen=True, eq=False)
class PlanningScene:
    """Obstacles in the base frame: boxes, optionally occupied voxels, and the table plane.

    `voxels` are centres (n, 3) of occupied cubes of edge `voxel_size` (e.g. from depth);
    `table_height` is the z of the table plane (None: no table).
    """

    boxes: tuple[Box, ...] = ()
    voxels: FloatArray | None = None
    voxel_size: float = 0.01
    table_height: float | None = 0.0

    def __post_init__(self) -> None:
        names = [b.name for b in self.boxes]
        if len(set(names)) != len(names):
            raise ValueError(f"box names must be unique, got {names}")
        if self.voxels is not None:
            v = np.asarray(self.voxels, dtype=np.float64)
            if v.ndim != 2 or v.shape[1] != 3:
                raise ValueError(f"voxels must have shape (n, 3), got {v.shape}")
            object.__setattr__(self, "voxels", v)
        if self.voxel_size <= 0:
            raise ValueError(f"voxel_size must be > 0, got {self.voxel_size}")

    def box(self, name: str) -> Box:
        """The box called name."""
        for b in self.boxes:
            if b.name == name:
                return b
        raise KeyError(f"no box {name!r} in the planning scene")

    def with_box(self, box: Box) -> PlanningScene:
        """A copy with `box` added (replacing a box of the same name)."""
        return PlanningScene((*(b for b in self.boxes if b.name != box.name), box),
                             self.voxels, self.voxel_size, self.table_height)

    def without(self, *names: str) -> PlanningScene:
        """A copy without the named boxes."""
        return PlanningScene(tuple(b for b in self.boxes if b.name not in names),
                             self.voxels, self.voxel_size, self.table_height)


@dataclass(frozen=True)
class Contact:
    """One colliding (robot link, obstacle) pair; obstacle is a box name, "table", "voxels"
    or another robot link. depth is the worst sphere overlap in metres, margin included."""

    link: str
    obstacle: str
    depth: float


def fingers_may_touch(*boxes: str) -> tuple[tuple[str, str], ...]:
    """Allowed-contact pairs letting both fingers touch the named boxes (e.g. at a grasp)."""
    return tuple((f, b) for b in boxes for f in FINGER_LINKS)


def box_spheres(box: Box, in_frame: Pose | None = None) -> FloatArray:
    """(n, 4) spheres (x, y, z, r) covering a box, in `in_frame` (default: the box's parent).

    The spheres lie on a grid of pitch at most the smallest half extent h and have radius
    sqrt(3) h, so they over-approximate the box by at most ~0.75 h beyond its faces.
    """
    h = np.asarray(box.half_extents, dtype=np.float64)
    r0 = float(h.min())
    counts = np.maximum(1, np.ceil(2 * h / r0 - 1).astype(int))
    axes = [np.linspace(-hi + r0, hi - r0, n) if n > 1 else np.zeros(1)
            for hi, n in zip(h, counts, strict=True)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    # Radius covering the box's corners from the nearest grid point.
    pitch = np.array([(2 * (hi - r0) / (n - 1)) if n > 1 else 0.0
                      for hi, n in zip(h, counts, strict=True)])
    corner = np.where(counts > 1, np.maximum(pitch / 2, r0), h)
    r = float(np.linalg.norm(np.minimum(corner, h)))
    t = box.pose if in_frame is None else in_frame.inverse() * box.pose
    centres = t.transform_point(pts)
    return np.hstack([centres, np.full((len(pts), 1), r)])


class _VoxelField:
    """Distances from grid cell centres to the nearest occupied voxel, up to a cap."""

    def __init__(self, centres: FloatArray, size: float, cap: float) -> None:
        self.size = size
        rc = math.ceil(cap / size) + 1
        lo = centres.min(axis=0) - rc * size
        self.origin = lo
        idx = np.round((centres - lo) / size).astype(np.int64)
        self.shape = tuple(int(v) for v in idx.max(axis=0) + rc + 1)
        big = np.float32(4.0 * rc * rc + 1.0)
        d2 = np.full(self.shape, big, dtype=np.float32)
        d2[idx[:, 0], idx[:, 1], idx[:, 2]] = 0.0
        # Exact squared EDT, one axis at a time, windowed to the cap.
        for axis in range(3):
            src = np.moveaxis(d2, axis, 0)
            out = src.copy()
            for o in range(1, rc + 1):
                add = np.float32(o * o)
                np.minimum(out[o:], src[:-o] + add, out=out[o:])
                np.minimum(out[:-o], src[o:] + add, out=out[:-o])
            d2 = np.moveaxis(out, 0, axis)
        self.dist = np.sqrt(d2) * np.float32(size)
        self.dist[d2 >= big] = np.inf

    def query(self, points: FloatArray) -> FloatArray:
        """Distance from the cell containing each point to the nearest voxel centre (inf far)."""
        idx = np.round((points - self.origin) / self.size).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < np.array(self.shape)), axis=-1)
        out = np.full(points.shape[:-1], np.inf)
        ii = idx[inside]
        out[inside] = self.dist[ii[:, 0], ii[:, 1], ii[:, 2]]
        return out


class CollisionChecker:
    """Compiled collision queries of one scene, margin, gripper opening and held object.

    margin inflates every robot sphere against boxes, voxels and the table; self_margin does
    the same between robot links. allowed lists (robot link, box name) pairs whose contact is
    ignored (see fingers_may_touch). attached is a held box given in the TCP frame
    (panda_grasptarget); it is checked against the scene (not against the robot).
    """

    def __init__(
        self,
        scene: PlanningScene,
        margin: float = 0.01,
        gripper_width: float = GRIPPER_OPEN_WIDTH,
        allowed: Iterable[tuple[str, str]] = (),
        attached: Box | None = None,
        self_collision: bool = True,
        self_margin: float = 0.0,
    ) -> None:
        if margin < 0 or self_margin < 0:
            raise ValueError("margins must be >= 0")
        if not 0.0 <= gripper_width <= GRIPPER_OPEN_WIDTH + 1e-9:
            raise ValueError(f"gripper_width {gripper_width} outside [0, {GRIPPER_OPEN_WIDTH}]")
        self.scene = scene
        self.margin = float(margin)
        self.gripper_width = float(gripper_width)
        self.links: tuple[str, ...] = ROBOT_LINKS + ((ATTACHED,) if attached else ())
        frame, local, radius, link = [], [], [], []
        half = gripper_width / 2
        for li, name in enumerate(ROBOT_LINKS):
            for x, y, z, r in LINK_SPHERES[name]:
                if name == "panda_leftfinger":
                    frame.append(HAND)
                    local.append((x, y + half, z + FINGER_OFFSET))
                elif name == "panda_rightfinger":
                    frame.append(HAND)
                    local.append((x, y - half, z + FINGER_OFFSET))
                else:
                    frame.append(LINK_INDEX[name])
                    local.append((x, y, z))
                radius.append(r)
                link.append(li)
        if attached is not None:
            for x, y, z, r in box_spheres(attached):
                frame.append(TCP)
                local.append((x, y, z))
                radius.append(r)
                link.append(len(ROBOT_LINKS))
        self._frame = np.array(frame)
        self._local = np.array(local)
        self.radius = np.array(radius)
        self._link = np.array(link)
        # link0 never moves: it only takes part in self-collision.
        env = self._link != ROBOT_LINKS.index("panda_link0")
        self._env = np.flatnonzero(env)
        r_env = self.radius[self._env] + self.margin
        self._r_env = r_env
        # Boxes.
        boxes = scene.boxes
        self._box_names = tuple(b.name for b in boxes)
        self._box_t = np.array([b.pose.position for b in boxes]).reshape(-1, 3)
        rot = [quat_to_matrix(b.pose.orientation) for b in boxes]
        self._box_r = np.array(rot).reshape(-1, 3, 3)
        self._box_h = np.array([b.half_extents for b in boxes]).reshape(-1, 3)
        allow = np.ones((len(self._env), len(boxes)), dtype=bool)
        names = set(self._box_names)
        for lname, bname in allowed:
            if lname not in self.links:
                raise ValueError(f"allowed: unknown robot link {lname!r}")
            if bname not in names:
                continue  # allowing contact with an absent box is harmless
            li, bi = self.links.index(lname), self._box_names.index(bname)
            allow[self._link[self._env] == li, bi] = False
        full = np.ones((len(self._link), len(boxes)), dtype=bool)
        full[self._env] = allow
        # Per robot link: (spheres of the link, B) masks, True = checked against the box.
        self._check_box_link = [full[self._link == li] for li in range(len(self.links))]
        # Voxels.
        self._voxels: _VoxelField | None = None
        if scene.voxels is not None and len(scene.voxels):
            vs = scene.voxel_size
            self._vox_slack = math.sqrt(3.0) * vs
            cap = float(r_env.max()) + self._vox_slack
            self._voxels = _VoxelField(scene.voxels, vs, cap)
        # Self-collision: sphere index pairs per link pair.
        self._self_pairs: list[tuple[int, int, NDArray[np.intp], NDArray[np.intp],
                                     FloatArray]] = []
        if self_collision:
            for a, b in SELF_COLLISION_PAIRS:
                la, lb = ROBOT_LINKS.index(a), ROBOT_LINKS.index(b)
                ia, ib = np.flatnonzero(self._link == la), np.flatnonzero(self._link == lb)
                r2 = (self.radius[ia][:, None] + self.radius[ib][None, :] + self_margin) ** 2
                self._self_pairs.append((la, lb, ia, ib, r2))
        self._self_margin = float(self_margin)
        # Per-link bounding spheres (in the links' parent frames) for a coarse first pass.
        self._lhom = np.vstack([self._local.T, np.ones(len(self._local))])  # (4, S)
        self._groups = [(int(f), np.flatnonzero(self._frame == f)) for f in np.unique(self._frame)]
        nl = len(self.links)
        self._members = [np.flatnonzero(self._link == li) for li in range(nl)]
        bframe, bcentre, bradius = [], [], []
        for idx in self._members:
            lo = (self._local[idx] - self.radius[idx, None]).min(axis=0)
            hi = (self._local[idx] + self.radius[idx, None]).max(axis=0)
            centre = 0.5 * (lo + hi)
            bframe.append(int(self._frame[idx[0]]))
            bcentre.append(centre)
            bradius.append(float(np.max(np.linalg.norm(self._local[idx] - centre, axis=1)
                                        + self.radius[idx])))
        self._bframe = np.array(bframe)
        self._bhom = np.vstack([np.array(bcentre).T, np.ones(nl)])  # (4, L)
        self._bradius = np.array(bradius)
        self._env_links = [li for li in range(nl) if self.links[li] != "panda_link0"]
        self._self_la = np.array([p[0] for p in self._self_pairs], dtype=np.intp)
        self._self_lb = np.array([p[1] for p in self._self_pairs], dtype=np.intp)
        self._self_coarse_r2 = (self._bradius[self._self_la] + self._bradius[self._self_lb]
                                + self._self_margin) ** 2

    # --- geometry -------------------------------------------------------------------------
    def _points(self, frames: FloatArray, frame: NDArray[np.intp], hom: FloatArray,
                groups: list[tuple[int, NDArray[np.intp]]] | None) -> FloatArray:
        n = frames.shape[0]
        if groups is None or n < 16:
            allp = frames[:, :, :3, :] @ hom  # (N, F, 3, K): every point in every frame
            return np.swapaxes(allp[:, frame, :, np.arange(hom.shape[1])], 0, 1)
        out = np.empty((n, hom.shape[1], 3))
        for f, idx in groups:
            out[:, idx] = np.swapaxes(frames[:, f, :3, :] @ hom[:, idx], 1, 2)
        return out

    def spheres(self, q: ArrayLike) -> FloatArray:
        """Sphere centres (N, S, 3) at q (N, 7) or (7,) -> (1, S, 3); radii are self.radius."""
        qa = np.atleast_2d(np.asarray(q, dtype=np.float64))
        return self._points(fk_frames(qa), self._frame, self._lhom, self._groups)

    # --- queries --------------------------------------------------------------------------
    def _box_gap2(self, c: FloatArray, boxes: NDArray[np.intp] | slice) -> FloatArray:
        """Squared distances (..., S, B) of points c (..., S, 3) to the selected boxes."""
        d = c[..., :, None, :] - self._box_t[boxes]
        local = np.einsum("...sbi,bij->...sbj", d, self._box_r[boxes])
        out = local - np.clip(local, -self._box_h[boxes], self._box_h[boxes])
        return np.einsum("...i,...i->...", out, out)

    def _collides(self, frames: FloatArray) -> BoolArray:
        """(N,) True where the configurations of fk frames (N, F, 4, 4) collide."""
        n = frames.shape[0]
        c = self._points(frames, self._frame, self._lhom, self._groups)
        bad = np.zeros(n, dtype=bool)
        ce = c[:, self._env]
        r = self._r_env
        th = self.scene.table_height
        if th is not None:
            bad |= np.any(ce[..., 2] - r < th, axis=1)
        if self._voxels is not None:
            bad |= np.any(self._voxels.query(ce) < r + self._vox_slack, axis=1)
        nb = len(self._box_names)
        need_boxes = nb > 0
        if need_boxes or self._self_pairs:
            bc = self._points(frames, self._bframe, self._bhom, None)  # (N, L, 3)
        if need_boxes:
            envl = self._env_links
            rb = self._bradius[envl] + self.margin
            coarse = self._box_gap2(bc[:, envl], slice(None)) < (rb * rb)[:, None]  # (N, Le, B)
            coarse &= ~bad[:, None, None]
            for k, bi in np.argwhere(coarse.any(axis=0)):
                rows = np.flatnonzero(coarse[:, k, bi] & ~bad)
                li = envl[k]
                sel = self._check_box_link[li][:, bi]
                if not len(rows) or not sel.any():
                    continue
                idx = self._members[li][sel]
                rr = self.radius[idx] + self.margin
                g2 = self._box_gap2(c[rows][:, idx], np.array([bi]))[..., 0]
                bad[rows[np.any(g2 < rr * rr, axis=1)]] = True
        if self._self_pairs:
            dd = bc[:, self._self_la] - bc[:, self._self_lb]  # (N, P, 3)
            coarse = (np.einsum("npi,npi->np", dd, dd) < self._self_coarse_r2) & ~bad[:, None]
            for k in np.flatnonzero(coarse.any(axis=0)):
                _, _, ia, ib, r2 = self._self_pairs[k]
                rows = np.flatnonzero(coarse[:, k] & ~bad)
                if not len(rows):
                    continue
                cr = c[rows]
                d = cr[:, ia, None, :] - cr[:, None, ib, :]
                hit = np.einsum("nabi,nabi->nab", d, d) < r2
                bad[rows[hit.any(axis=(1, 2))]] = True
        return bad

    def valid(self, q: ArrayLike) -> BoolArray:
        """(N,) True where configurations q (N, 7) are within limits and collision-free."""
        qa = np.atleast_2d(np.asarray(q, dtype=np.float64))
        ok = np.all((qa >= Q_MIN - 1e-9) & (qa <= Q_MAX + 1e-9), axis=1)
        return ok & ~self._collides(fk_frames(qa))

    def is_valid(self, q: ArrayLike) -> bool:
        """True if the single configuration q (7,) is within limits and collision-free."""
        return bool(self.valid(np.asarray(q, dtype=np.float64).reshape(1, 7))[0])

    def motion_valid(self, q0: ArrayLike, q1: ArrayLike,
                     resolution: float = math.radians(1.0)) -> bool:
        """True if the straight joint-space motion q0 -> q1 is valid at `resolution` (rad, max
        over joints between consecutive checked states), both ends included."""
        a, b = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
        n = max(1, math.ceil(float(np.max(np.abs(b - a))) / resolution))
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        return bool(self.valid(a + s * (b - a)).all())

    def path_valid(self, path: ArrayLike, resolution: float = math.radians(1.0)) -> bool:
        """True if every segment of a (n, 7) waypoint path is valid at `resolution`."""
        p = np.asarray(path, dtype=np.float64)
        return all(self.motion_valid(p[i], p[i + 1], resolution) for i in range(len(p) - 1)) \
            if len(p) > 1 else self.is_valid(p[0])

    def contacts(self, q: ArrayLike) -> list[Contact]:
        """The colliding (link, obstacle) pairs at q (7,), deepest first (for diagnostics)."""
        c = self.spheres(np.asarray(q, dtype=np.float64).reshape(1, 7))[0]
        worst: dict[tuple[str, str], float] = {}

        def add(link_idx: int, obstacle: str, depth: NDArray[np.float64]) -> None:
            if depth.size and float(depth.max()) > 0:
                key = (self.links[link_idx], obstacle)
                worst[key] = max(worst.get(key, -np.inf), float(depth.max()))

        th = self.scene.table_height
        vox = self._voxels.query(c) if self._voxels is not None else None
        for li in self._env_links:
            idx = self._members[li]
            rr = self.radius[idx] + self.margin
            if len(self._box_names):
                gap = np.sqrt(self._box_gap2(c[idx], slice(None)))  # (s, B)
                for bi, name in enumerate(self._box_names):
                    sel = self._check_box_link[li][:, bi]
                    add(li, name, (rr - gap[:, bi])[sel])
            if th is not None:
                add(li, "table", rr - (c[idx, 2] - th))
            if vox is not None:
                add(li, "voxels", rr + self._vox_slack - vox[idx])
        for la, lb, ia, ib, r2 in self._self_pairs:
            gap = np.linalg.norm(c[ia, None] - c[None, ib], axis=-1)
            add(la, self.links[lb], np.sqrt(r2) - gap)
        return [Contact(k[0], k[1], d) for k, d in sorted(worst.items(), key=lambda kv: -kv[1])]
