"""`craft annotate OBJECT...`: force-closure grasp labels per catalog object, cached on disk."""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from craft_ros.catalog import CATALOG, CatalogObject, get_object
from craft_ros.errors import ConfigError
from craft_ros.grasp_cache import CacheStatus, GraspCache, annotation_params, label_seed
from craft_ros.grasps import AnnotationResult, Grasp
from sim_bridge.annotation import annotate_object
from sim_bridge.surface import SurfaceCloud, sample_surface

DEFAULT_CACHE = Path("bags/grasp_cache")
PLOT_LABELS = 40  # best labels drawn per object


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = sub.add_parser("annotate", help="annotate force-closure grasp labels (cached)",
                       description="Sample each object's surface with PyBullet ray casts and "
                       "annotate force-closure grasp labels; results are cached per model and "
                       "parameters.")
    p.add_argument("objects", nargs="+", metavar="OBJECT",
                   help="catalog object names, or 'all' for every catalog object")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE, metavar="DIR",
                   help=f"cache directory (default: {DEFAULT_CACHE})")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE",
                   help="draw surface points and the best labels of every object into FILE.png")
    p.add_argument("--force", action="store_true", help="re-annotate even if cached")
    p.set_defaults(func=run)


def _objects(names: list[str]) -> list[CatalogObject]:
    if "all" in names:
        return list(CATALOG)
    seen: dict[str, CatalogObject] = {}
    for n in names:
        seen.setdefault(n, get_object(n))
    return list(seen.values())


def run(args: argparse.Namespace) -> int:
    """Annotate (or load) every object's labels; print one line per object."""
    objects = _objects(list(args.objects))
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise ConfigError(f"--plot must name a .png file, got {str(args.plot)!r}")
    cache = GraspCache(args.cache)
    drawn: list[tuple[CatalogObject, SurfaceCloud, AnnotationResult]] = []
    for obj in objects:
        params = annotation_params(obj)
        clouds: list[SurfaceCloud] = []
        compute = functools.partial(annotate_object, obj, params, clouds)
        t0 = time.perf_counter()
        out = cache.get_or_annotate(obj, params, compute, force=args.force)
        elapsed = time.perf_counter() - t0
        if out.status is CacheStatus.CORRUPT:
            print(f"warning: {out.problem}; re-annotated", file=sys.stderr)
        res = out.result
        print(f"{obj.name}: {res.candidates} candidates, {len(res.grasps)} labels, "
              f"{res.points} surface points, {elapsed:.2f} s ({out.status.value}"
              + (f", annotated in {res.seconds:.2f} s" if out.status is CacheStatus.HIT else "")
              + ")", flush=True)
        if args.plot is not None:
            cloud = clouds[0] if clouds else sample_surface(
                obj, np.random.default_rng(label_seed(obj, params)), params.surface_spacing)
            drawn.append((obj, cloud, res))
    if args.plot is not None:
        plot_labels(args.plot, drawn)
        print(f"plot: {args.plot}")
    return 0


def plot_labels(path: Path,
                items: list[tuple[CatalogObject, SurfaceCloud, AnnotationResult]]) -> None:
    """One row per object: 3-D view, top (x-y) and side (x-z) views of points and labels.

    Up to PLOT_LABELS labels spread over the quality ranking are drawn: an approach arrow
    ending at the TCP and the two finger pads at the label's width (blue = best quality).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = max(1, len(items))
    fig = Figure(figsize=(13, 4.2 * rows))
    FigureCanvasAgg(fig)
    for row, (obj, cloud, res) in enumerate(items):
        pts = np.asarray(cloud.points)
        pick = np.unique(np.linspace(0, len(res.grasps) - 1, PLOT_LABELS).astype(int)) \
            if res.grasps else np.zeros(0, int)
        shown = [res.grasps[k] for k in pick]
        lo, hi = pts.min(0) - 0.035, pts.max(0) + 0.035
        title = f"{obj.name}: {len(res.grasps)} labels, {len(shown)} shown"
        ax3: Any = fig.add_subplot(rows, 3, row * 3 + 1, projection="3d")
        ax3.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.5, c="0.55", alpha=0.5)
        for g in shown:
            _draw_grasp(ax3, g, None)
        ax3.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]), title=title)
        ax3.set_box_aspect(tuple(hi - lo))
        for col, (u, v) in enumerate(((0, 1), (0, 2)), start=2):
            ax = fig.add_subplot(rows, 3, row * 3 + col)
            ax.scatter(pts[:, u], pts[:, v], s=0.5, c="0.55", alpha=0.5)
            for g in shown:
                _draw_grasp(ax, g, (u, v))
            ax.set(xlim=(lo[u], hi[u]), ylim=(lo[v], hi[v]), aspect="equal",
                   xlabel=f"{'xyz'[u]} [m]", ylabel=f"{'xyz'[v]} [m]",
                   title=f"{obj.name}: {'xyz'[u]}-{'xyz'[v]} view")
    fig.tight_layout()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=80)
    except OSError as e:
        raise ConfigError(f"cannot write the plot {path}: {e}") from None


def _draw_grasp(ax: Any, g: Grasp, uv: tuple[int, int] | None) -> None:
    """Approach arrow (ending at the TCP) and the two finger pads at the label's width."""
    m = g.pose.matrix()
    t, y, z = m[:3, 3], m[:3, 1], m[:3, 2]
    tail, shaft = t - 0.03 * z, 0.03 * z
    pads = np.array([t + y * g.width / 2, t - y * g.width / 2])
    colour = (1.0 - g.quality, 0.25, g.quality)
    if uv is None:
        ax.quiver(*tail, *shaft, color=colour, lw=0.7, arrow_length_ratio=0.25)
        ax.plot(pads[:, 0], pads[:, 1], pads[:, 2], color=colour, lw=1.2, marker="o", ms=2)
        return
    u, v = uv
    ax.quiver(tail[u], tail[v], shaft[u], shaft[v], color=colour, angles="xy",
              scale_units="xy", scale=1, width=0.004)
    ax.plot(pads[:, u], pads[:, v], color=colour, lw=1.2, marker="o", ms=2)
