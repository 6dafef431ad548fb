"""Force-closure grasp labels of an object model, annotated offline and cached per model.

The method follows "Grasp Label Annotation" of the paper (after GraspNet-1Billion):

1. Rotations: N approach vectors a_n on a Fibonacci lattice times K in-plane rotations evenly
   over a semicircle [0, pi) (a parallel gripper is symmetric under a half turn).
2. Positions: M seeds s sampled on the surface and D offsets d along the approach,
   t = s + a_n d, giving N x K x M x D candidates. Pairs whose approach leaves the surface at
   the seed (a_n . n_s >= 0) are skipped: the approach must enter the object at its seed.
3. A candidate is kept if no surface point lies inside the three boxes of the simplified
   gripper (two fingers at full opening, the hand), the bite depth is at least d_min, the
   width at the contacts is below the maximum opening, and the two contacts are force-closure
   with friction mu: tan<n_i, p_i - p_j> < mu and tan<n_j, p_j - p_i> < mu (outward normals).

Gripper frame (matches the Panda TCP, ``panda_grasptarget``)::

    z  approach direction, pointing from the gripper into the object
    y  finger closing axis (the fingers move along +-y)
    x  = y cross z (right-handed)
    origin: the tool centre point between the finger pads, tip_offset behind the fingertips

In this frame the fingers occupy |x| <= finger_width/2, z in [tip_offset - finger_length,
tip_offset] and |y| in [max_width/2, max_width/2 + finger_thickness]; the hand (palm) is the box
behind them, z < tip_offset - finger_length. The *closing region* is the space the fingers sweep
when closing: |x| <= finger_width/2, |y| < max_width/2, same z range as the fingers.

Contacts: the fingers act along the closing line (x = 0, z = 0) as in Dex-Net/GraspNet. The
candidates for the +y contact are closing-region points within contact_radius of that line
(|x|, |z| <= contact_radius); of those in the layer nearest the +y finger (within
contact_radius of the largest y) the one nearest the line is the contact, likewise for -y.
It must also be, within contact_tolerance, the point of the whole closing region closest to
that finger ("the points closest to the two fingers": nothing else touches a pad first).
Labels are re-centred along y so the TCP lies midway between the contacts (the Panda closes
symmetrically); the re-centred pose is checked again and kept only if it still passes.

Everything here is numpy only; the surface point cloud comes from elsewhere
(sim_bridge.surface casts PyBullet rays at the same collision shape the simulator uses).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from craft_ros.errors import ConfigError, CraftError
from craft_ros.geometry import Pose, Vec3

FloatArray = NDArray[np.float64]

_MIN_WIDTH = 1e-3  # m; two contacts closer than this are the same contact


class GraspError(CraftError):
    """Grasp annotation failed or its inputs are unusable."""


def _check_number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False,
                  integer: bool = False) -> None:
    """ConfigError unless lo <= value <= hi (lo < value if lo_open), of the right type."""
    if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{name} must be {kind}, got {value!r}")
    if not math.isfinite(value) or value > hi or value < lo or (lo_open and value == lo):
        left = "(" if lo_open else "["
        raise ConfigError(f"{name} = {value!r} out of range {left}{lo}, {hi}]")


@dataclass(frozen=True)
class GripperGeometry:
    """The parallel gripper simplified to three boxes; defaults are the Franka Hand.

    Dimensions are from pybullet_data's franka_panda (collision meshes): fingers 17.5 mm
    (pad) to 21 mm wide, 14-26 mm thick, 53.8 mm long of which 46 mm stick out below the hand;
    the TCP sits 0.105 m from the hand frame, 7.2 mm before the fingertips; the hand is
    63 x 204 x 92 mm. Boxes are slightly rounded up to stay conservative.
    """

    max_width: float = 0.08  # opening between the finger inner faces, m
    finger_width: float = 0.02  # along x
    finger_thickness: float = 0.02  # along y
    finger_length: float = 0.046  # along z, from the hand to the fingertip
    tip_offset: float = 0.0072  # fingertip beyond the TCP along z
    palm_width: float = 0.064  # along x
    palm_length: float = 0.204  # along y
    palm_height: float = 0.092  # along z, behind the fingers

    def __post_init__(self) -> None:
        for name in ("max_width", "finger_width", "finger_thickness", "finger_length",
                     "palm_width", "palm_length", "palm_height"):
            _check_number(f"gripper.{name}", getattr(self, name), 0.0, 1.0, lo_open=True)
        _check_number("gripper.tip_offset", self.tip_offset, 0.0, self.finger_length)
        if self.palm_length < self.max_width + 2 * self.finger_thickness:
            raise ConfigError("gripper.palm_length must cover both open fingers")

    @property
    def palm_z(self) -> float:
        """z of the hand face the fingers stick out of (negative: behind the TCP)."""
        return self.tip_offset - self.finger_length

    def boxes(self, width: float | None = None) -> dict[str, tuple[Vec3, Vec3]]:
        """The three boxes as name -> (centre, half extents) in the gripper frame.

        width: finger opening (default max_width, the pose collisions are checked at).
        """
        w = self.max_width if width is None else width
        fz = self.tip_offset - self.finger_length / 2
        fy = w / 2 + self.finger_thickness / 2
        fh = (self.finger_width / 2, self.finger_thickness / 2, self.finger_length / 2)
        return {
            "finger+y": ((0.0, fy, fz), fh),
            "finger-y": ((0.0, -fy, fz), fh),
            "palm": ((0.0, 0.0, self.palm_z - self.palm_height / 2),
                     (self.palm_width / 2, self.palm_length / 2, self.palm_height / 2)),
        }


PANDA_GRIPPER = GripperGeometry()


@dataclass(frozen=True)
class AnnotationParams:
    """Parameters of the annotation; all of them are part of the cache key. The defaults
    serve every object but those in craft_ros.grasp_cache.ANNOTATION_OVERRIDES."""

    approaches: int = 64  # N, Fibonacci approach vectors
    rotations: int = 6  # K, in-plane rotations over [0, pi)
    seeds: int = 128  # M, surface seeds
    depths: int = 3  # D, offsets along the approach
    depth_range: tuple[float, float] = (0.005, 0.03)  # m, d of t = s + a d
    min_bite: float = 0.01  # d_min, m
    friction: float = 0.2  # mu
    contact_radius: float = 0.003  # m, points this close to the closing line can be contacts
    contact_tolerance: float = 0.003  # m, how much closer another point may be to a pad
    surface_spacing: float = 0.0025  # m, spacing of the surface point cloud to annotate on
    gripper: GripperGeometry = field(default_factory=GripperGeometry)

    def __post_init__(self) -> None:
        _check_number("approaches", self.approaches, 1, 4096, integer=True)
        _check_number("rotations", self.rotations, 1, 64, integer=True)
        _check_number("seeds", self.seeds, 1, 100_000, integer=True)
        _check_number("depths", self.depths, 1, 64, integer=True)
        if not isinstance(self.gripper, GripperGeometry):
            raise ConfigError(f"gripper must be a GripperGeometry, got {self.gripper!r}")
        if not (isinstance(self.depth_range, tuple) and len(self.depth_range) == 2):
            raise ConfigError(f"depth_range must be a pair (lo, hi), got {self.depth_range!r}")
        lo, hi = self.depth_range
        _check_number("depth_range[0]", lo, 0.0, self.gripper.finger_length)
        _check_number("depth_range[1]", hi, lo, self.gripper.finger_length)
        _check_number("min_bite", self.min_bite, 0.0, self.gripper.finger_length)
        _check_number("friction", self.friction, 0.0, 10.0, lo_open=True)
        _check_number("contact_radius", self.contact_radius, 0.0,
                      min(self.gripper.finger_width / 2, self.gripper.tip_offset), lo_open=True)
        _check_number("contact_tolerance", self.contact_tolerance, 0.0, 0.05)
        _check_number("surface_spacing", self.surface_spacing, 0.0002, 0.02)

    @property
    def n_candidates(self) -> int:
        """N x K x M x D, the number of candidates generated."""
        return self.approaches * self.rotations * self.seeds * self.depths

    def candidates_for(self, n_points: int) -> int:
        """Candidates for a cloud of n_points (fewer seeds than M if there are fewer points)."""
        return self.approaches * self.rotations * min(self.seeds, n_points) * self.depths

    def depth_values(self) -> FloatArray:
        """The D offsets d, evenly over depth_range."""
        lo, hi = self.depth_range
        return np.linspace(lo, hi, self.depths) if self.depths > 1 else np.array([lo])

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-able)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Grasp:
    """One grasp label in the object frame."""

    pose: Pose  # gripper (TCP) frame in the object frame, see the module docstring
    width: float  # m, distance of the contacts along the closing axis
    bite_depth: float  # m, how deep the object reaches between the fingers
    min_friction: float  # smallest mu for which the contacts are force-closure
    quality: float  # 1 - min_friction / mu, in (0, 1]; higher is better
    contacts: tuple[Vec3, Vec3]  # on the +y finger, on the -y finger (object frame)

    @property
    def approach(self) -> FloatArray:
        """Unit approach vector (gripper z) in the object frame."""
        return self.pose.matrix()[:3, 2]

    @property
    def closing_axis(self) -> FloatArray:
        """Unit closing axis (gripper y) in the object frame."""
        return self.pose.matrix()[:3, 1]


@dataclass(frozen=True)
class AnnotationResult:
    """The labels of one model and how they were obtained."""

    grasps: tuple[Grasp, ...]
    candidates: int  # candidates generated
    points: int  # surface points annotated on
    seconds: float  # wall time of sampling + annotation


class GraspCheck(NamedTuple):
    """Every criterion of one candidate, for diagnostics and tests."""

    valid: bool
    reason: str  # "" if valid, else the first criterion that failed
    palm_collision: bool
    finger_collision: bool
    bite_depth: float  # m; 0 if nothing is between the fingers
    width: float  # m; 0 without contacts
    min_friction: float  # inf without contacts
    offset: float  # m, midpoint of the contacts along y (0 = centred)
    contacts: tuple[int, int]  # point indices (+y, -y); (-1, -1) without contacts


# --- candidate rotations ---------------------------------------------------------------------
def fibonacci_approaches(n: int) -> FloatArray:
    """(n, 3) unit approach vectors on the paper's Fibonacci lattice, n = 1..N.

    z_n = (2n - 1)/N - 1, x_n = sqrt(1 - z_n^2) cos(2 pi n phi), y_n = ... sin, phi = (sqrt5-1)/2.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"number of approaches must be a positive integer, got {n!r}")
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    k = np.arange(1, n + 1, dtype=np.float64)
    z = (2 * k - 1) / n - 1
    r = np.sqrt(np.clip(1 - z * z, 0.0, None))
    ang = 2 * math.pi * k * phi
    return np.stack([r * np.cos(ang), r * np.sin(ang), z], axis=1)


def grasp_rotations(approaches: FloatArray, k: int) -> FloatArray:
    """(N*K, 3, 3) rotations: columns x, y, z with z = approach, K angles over [0, pi).

    Row n*K + j is approach n rotated by j*pi/K about itself.
    """
    a = np.asarray(approaches, dtype=np.float64)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    ref = np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    y0 = np.cross(a, ref)
    y0 /= np.linalg.norm(y0, axis=1, keepdims=True)
    b = np.cross(a, y0)
    ang = np.arange(k) * math.pi / k
    y = (np.cos(ang)[None, :, None] * y0[:, None, :]
         + np.sin(ang)[None, :, None] * b[:, None, :]).reshape(-1, 3)
    z = np.repeat(a, k, axis=0)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=2)


# --- evaluation --------------------------------------------------------------------------------
class _Eval(NamedTuple):
    """Per-candidate results of _evaluate (arrays of length B)."""

    valid: NDArray[Any]
    reason: NDArray[Any]
    palm: NDArray[Any]
    finger: NDArray[Any]
    bite: NDArray[Any]
    width: NDArray[Any]
    min_friction: NDArray[Any]
    offset: NDArray[Any]
    i: NDArray[Any]
    j: NDArray[Any]


_REASONS = ("", "palm collision", "finger collision", "no contact on the closing line",
            "bite depth too small", "width out of range", "another point touches first",
            "not force-closure")


def _line_contacts(closing: NDArray[np.bool_], x: NDArray[np.float32],
                   y: NDArray[np.float32], z: NDArray[np.float32],
                   rc: float) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any]]:
    """Contacts on the closing line, per row: (i, j, any contact).

    Candidates are closing-region points within rc of the line (|x|, |z| <= rc); of those
    within a band of the largest y (the layer the +y finger meets first) the one nearest the
    line is i; likewise j for the smallest y. The band is rc, at most half the width.
    """
    tube = closing & (np.abs(x) <= rc) & (np.abs(z) <= rc)
    has = np.asarray(tube.any(axis=1))
    ymax = np.where(tube, y, -np.inf).max(axis=1, keepdims=True)
    ymin = np.where(tube, y, np.inf).min(axis=1, keepdims=True)
    band = np.minimum(rc, np.where(has[:, None], (ymax - ymin) / 2, 0.0))
    r2 = x * x + z * z
    i = np.argmin(np.where(tube & (y >= ymax - band), r2, np.inf), axis=1)
    j = np.argmin(np.where(tube & (y <= ymin + band), r2, np.inf), axis=1)
    return i, j, has


def _friction(p: FloatArray, nrm: FloatArray, i: NDArray[np.intp],
              j: NDArray[np.intp]) -> NDArray[np.float64]:
    """max(tan<n_i, p_i - p_j>, tan<n_j, p_j - p_i>); inf where a cone is missed entirely."""
    v = p[i] - p[j]
    length = np.linalg.norm(v, axis=1)
    v = v / np.maximum(length, 1e-12)[:, None]
    ci = np.einsum("ij,ij->i", nrm[i], v)
    cj = -np.einsum("ij,ij->i", nrm[j], v)
    c = np.minimum(ci, cj)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.sqrt(np.clip(1 - c * c, 0.0, None)) / c
    return np.where((c > 1e-9) & (length > 0), t, np.inf)


def _evaluate(x: NDArray[np.float32], y: NDArray[np.float32], z: NDArray[np.float32],
              p: FloatArray, nrm: FloatArray, params: AnnotationParams) -> _Eval:
    """All criteria for rows of local point coordinates (TCP at the origin), shape (B, n)."""
    g = params.gripper
    hw, zt, zp = g.max_width / 2, g.tip_offset, g.palm_z
    ax, ay = np.abs(x), np.abs(y)
    in_fx = ax <= g.finger_width / 2
    zin = (z >= zp) & (z <= zt)
    palm = np.asarray(((ax <= g.palm_width / 2) & (ay <= g.palm_length / 2) & (z < zp)
                       & (z >= zp - g.palm_height)).any(axis=1))
    finger = np.asarray((in_fx & (ay >= hw) & (ay <= hw + g.finger_thickness) & zin).any(axis=1))
    closing = in_fx & (ay < hw) & zin
    zmin = np.where(closing, z, np.inf).min(axis=1)
    bite = np.where(np.isfinite(zmin), zt - zmin, 0.0).astype(np.float64)
    ymax = np.where(closing, y, -np.inf).max(axis=1)
    ymin = np.where(closing, y, np.inf).min(axis=1)
    i, j, has = _line_contacts(closing, x, y, z, params.contact_radius)
    rows = np.arange(x.shape[0])
    yi, yj = y[rows, i].astype(np.float64), y[rows, j].astype(np.float64)
    width = np.where(has, yi - yj, 0.0)
    offset = np.where(has, (yi + yj) / 2, 0.0)
    first = (ymax - yi <= params.contact_tolerance) & (yj - ymin <= params.contact_tolerance)
    mu = np.where(has, _friction(p, nrm, i, j), np.inf)
    checks = (~palm, ~finger, has, bite >= params.min_bite,
              (width > _MIN_WIDTH) & (width < g.max_width), first, mu < params.friction)
    reason = np.zeros(x.shape[0], np.int8)
    for code in range(len(checks), 0, -1):
        reason[~checks[code - 1]] = code
    return _Eval(reason == 0, reason, palm, finger, bite, width, mu, offset, i, j)


def _local(p32: NDArray[np.float32], rot: FloatArray, tcp: FloatArray
           ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """Point coordinates in each candidate's gripper frame: (B, n) arrays x, y, z."""
    r32 = rot.astype(np.float32)
    loc = np.matmul(p32[None, :, :], r32) - np.einsum("bk,bkj->bj", tcp, rot)[:, None, :].astype(
        np.float32)
    return loc[..., 0], loc[..., 1], loc[..., 2]


def _as_cloud(points: Any, normals: Any) -> tuple[FloatArray, FloatArray]:
    """Validated (n, 3) float64 points and unit normals."""
    p = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or nrm.shape != p.shape:
        raise GraspError(f"points and normals must both be (n, 3), got {p.shape} and {nrm.shape}")
    if p.shape[0] < 2:
        raise GraspError(f"need at least 2 surface points, got {p.shape[0]}")
    if not (np.isfinite(p).all() and np.isfinite(nrm).all()):
        raise GraspError("surface points or normals contain NaN/inf")
    length = np.linalg.norm(nrm, axis=1)
    if (length < 1e-6).any():
        raise GraspError("surface normals must be non-zero")
    return p, nrm / length[:, None]


def check_grasp(points: Any, normals: Any, pose: Pose,
                params: AnnotationParams | None = None) -> GraspCheck:
    """Evaluate one gripper pose (TCP in the object frame) against a surface point cloud."""
    params = params or AnnotationParams()
    p, nrm = _as_cloud(points, normals)
    m = pose.matrix()
    x, y, z = _local(p.astype(np.float32), m[None, :3, :3], m[None, :3, 3])
    e = _evaluate(x, y, z, p, nrm, params)
    has = bool(e.width[0] > 0)
    return GraspCheck(bool(e.valid[0]), _REASONS[int(e.reason[0])], bool(e.palm[0]),
                      bool(e.finger[0]), float(e.bite[0]), float(e.width[0]),
                      float(e.min_friction[0]), float(e.offset[0]),
                      (int(e.i[0]), int(e.j[0])) if has else (-1, -1))


def _closing_line_pairs(q: NDArray[np.float32], sq: NDArray[np.float32], rc: float,
                        hw: float) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any],
                                            NDArray[Any], NDArray[Any]]:
    """(seed row, point, x, y, z) for points within rc of each seed's closing line in x, |y| < hw.

    q: points in the rotated frame, sq: the seeds in it. Uses one sort by x instead of a
    seeds x points array: each seed's x-band is a contiguous slice of the sorted points.
    """
    order = np.argsort(q[:, 0], kind="stable")
    xs = q[order, 0]
    lo = np.searchsorted(xs, sq[:, 0] - rc, side="left")
    hi = np.searchsorted(xs, sq[:, 0] + rc, side="right")
    cnt = hi - lo
    seg = np.repeat(np.arange(sq.shape[0]), cnt)
    k = order[np.arange(seg.size) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(lo, cnt)]
    py = q[k, 1] - sq[seg, 1]
    inside = np.abs(py) < hw
    seg, k, py = seg[inside], k[inside], py[inside]
    return seg, k, q[k, 0] - sq[seg, 0], py, q[k, 2] - sq[seg, 2]


def _group_pick(group: NDArray[Any], value: NDArray[Any], mask: NDArray[Any]) -> NDArray[Any]:
    """Per group (ascending), the masked element with the smallest value (each group has one)."""
    idx = np.flatnonzero(mask)
    o = idx[np.lexsort((value[idx], group[idx]))]
    return o[np.r_[True, group[o][1:] != group[o][:-1]]]


def _prefilter(seg: NDArray[Any], k: NDArray[Any], px: NDArray[Any], py: NDArray[Any],
               pz: NDArray[Any], d: float, p: FloatArray, nrm: FloatArray, rc: float,
               cone: float) -> NDArray[np.intp]:
    """Seed rows whose closing-line contacts at depth d are distinct and inside both cones.

    The same contact rule as _line_contacts, on the sparse (seed, point) pairs.
    """
    zd = pz - np.float32(d)
    t = np.abs(zd) <= rc
    if not t.any():
        return np.zeros(0, np.intp)
    ts, tk, ty, r2 = seg[t], k[t], py[t], px[t] ** 2 + zd[t] ** 2
    starts = np.r_[True, ts[1:] != ts[:-1]]  # pairs are grouped by seed row already
    group = np.cumsum(starts) - 1
    rows = ts[starts]
    ymax = np.maximum.reduceat(ty, np.flatnonzero(starts))
    ymin = np.minimum.reduceat(ty, np.flatnonzero(starts))
    band = np.minimum(rc, (ymax - ymin) / 2)[group]
    i = tk[_group_pick(group, r2, ty >= ymax[group] - band)]
    j = tk[_group_pick(group, r2, ty <= ymin[group] + band)]
    v = p[i] - p[j]
    length = np.linalg.norm(v, axis=1)
    v /= np.maximum(length, 1e-12)[:, None]
    ok = ((length > _MIN_WIDTH) & (np.einsum("ij,ij->i", nrm[i], v) > cone)
          & (-np.einsum("ij,ij->i", nrm[j], v) > cone))
    return np.asarray(rows[ok], np.intp)


def annotate(points: Any, normals: Any, params: AnnotationParams,
             rng: np.random.Generator) -> tuple[Grasp, ...]:
    """Force-closure grasp labels of a surface point cloud (object frame), best first.

    points, normals: (n, 3), normals pointing outward. Seeds are drawn from rng only; a seed
    is used with an approach only if the approach enters the surface there (a . n_s < 0).
    """
    p, nrm = _as_cloud(points, normals)
    seeds = np.sort(rng.choice(p.shape[0], size=min(params.seeds, p.shape[0]), replace=False))
    rots = grasp_rotations(fibonacci_approaches(params.approaches), params.rotations)
    rc, hw = params.contact_radius, params.gripper.max_width / 2
    cone = 1.0 / math.sqrt(1.0 + params.friction**2)
    p32 = p.astype(np.float32)
    found_r: list[NDArray[np.intp]] = []
    found_t: list[FloatArray] = []
    for r, rot in enumerate(rots):
        a = rot[:, 2]
        sel = seeds[nrm[seeds] @ a < 0]
        if sel.size == 0:
            continue
        q = p32 @ rot.astype(np.float32)
        sq = q[sel]
        pairs = _closing_line_pairs(q, sq, rc, hw)
        for d in params.depth_values():
            rows = _prefilter(*pairs, float(d), p, nrm, rc, cone)
            if rows.size == 0:
                continue
            e = _evaluate(q[None, :, 0] - sq[rows, 0][:, None],
                          q[None, :, 1] - sq[rows, 1][:, None],
                          q[None, :, 2] - (sq[rows, 2] + np.float32(d))[:, None], p, nrm, params)
            keep = rows[e.valid]
            if keep.size:  # re-centre the TCP between the contacts
                found_r.append(np.full(keep.size, r, np.intp))
                found_t.append(p[sel[keep]] + a * d + rot[:, 1] * e.offset[e.valid][:, None])
    if not found_r:
        return ()
    ridx, tcps = np.concatenate(found_r), np.concatenate(found_t)
    kept: list[tuple[FloatArray, FloatArray, _Eval]] = []
    for s in range(0, ridx.size, 256):  # check the re-centred poses again
        rot_b, t_b = rots[ridx[s:s + 256]], tcps[s:s + 256]
        e = _evaluate(*_local(p32, rot_b, t_b), p, nrm, params)
        good = e.valid & (np.abs(e.offset) <= params.contact_radius)
        kept.append((rot_b[good], t_b[good], _Eval(*(np.asarray(f)[good] for f in e))))
    rot_all = np.concatenate([c[0] for c in kept])
    t_all = np.concatenate([c[1] for c in kept])
    ev = _Eval(*(np.concatenate([getattr(c[2], f) for c in kept]) for f in _Eval._fields))
    order = np.argsort(ev.min_friction, kind="stable")
    return tuple(_make_grasp(rot_all[k], t_all[k], ev.width[k], ev.bite[k], ev.min_friction[k],
                             params.friction, p[ev.i[k]], p[ev.j[k]]) for k in order)


def _vec(v: Any) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _make_grasp(rot: FloatArray, t: FloatArray, width: float, bite: float, mu: float,
                friction: float, ci: FloatArray, cj: FloatArray) -> Grasp:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, t
    return Grasp(Pose.from_matrix(m), float(width), float(bite), float(mu),
                 float(1.0 - mu / friction), (_vec(ci), _vec(cj)))


def timed_annotation(compute: Callable[[], tuple[tuple[Grasp, ...], int]],
                     params: AnnotationParams) -> AnnotationResult:
    """Run compute() -> (grasps, number of points) and wrap it with its wall time."""
    t0 = time.perf_counter()
    grasps, points = compute()
    return AnnotationResult(grasps, params.candidates_for(points), points,
                            time.perf_counter() - t0)
