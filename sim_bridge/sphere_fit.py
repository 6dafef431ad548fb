"""Fit the Panda's collision spheres (craft_ros.panda_spheres.LINK_SPHERES) to pybullet_data's
meshes.

PyBullet collides each link with the convex hull of its ``franka_panda`` collision mesh. For
every link this fits spheres that (1) together cover every mesh vertex, sampled mesh surface
point and sampled hull surface point, and (2) each stick out past the hull's face planes by at
most the link's tolerance (TOLERANCE_M). It is a greedy set cover: candidate centres are random
points inside the hull and the targets themselves, each with the largest radius the tolerance
allows there (its depth below the nearest face plane plus the tolerance); the candidate
covering most still-uncovered targets is taken until none is left. Centres are then rounded to
the millimetre and each radius set to the smallest whole millimetre covering the targets
assigned to it with PAD to spare, so rounding never opens a gap and points between targets
stay covered (the selection keeps ROUNDING_SLACK in reserve for both).

Deterministic (fixed seeds); `python -m sim_bridge.sphere_fit` prints the table as Python, the
literal of craft_ros/panda_spheres.py.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass

import numpy as np
import pybullet_data
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

FloatArray = NDArray[np.float64]
MESH_DIR = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
MESH_OF = {**{f"panda_link{i}": f"link{i}.obj" for i in range(8)},
           "panda_hand": "hand.obj", "panda_leftfinger": "finger.obj"}
# How far (m) a link's spheres may stick out past its hull's face planes: what the hand-fitted
# table of earlier versions allowed, link by link (its worst protrusion, to the millimetre).
TOLERANCE_M = {"panda_link0": 0.027, "panda_link1": 0.024, "panda_link2": 0.024,
               "panda_link3": 0.024, "panda_link4": 0.023, "panda_link5": 0.024,
               "panda_link6": 0.020, "panda_link7": 0.019, "panda_hand": 0.014,
               "panda_leftfinger": 0.008}
PAD = 0.001  # m added to every radius: covers points between the sampled targets
# Kept in reserve by the selection: the pad, and the worst growth of a radius from rounding
# its centre (<= 0.87 mm) and itself (< 1 mm) to the millimetre.
ROUNDING_SLACK = PAD + 0.002
CANDIDATES = 4000
HULL_SAMPLES = 1500
FACE_SAMPLES = 6  # per mesh triangle


@dataclass(frozen=True)
class Mesh:
    """A collision mesh: vertices (n, 3) and triangles (m, 3) in its link frame."""

    vertices: FloatArray
    faces: NDArray[np.intp]


def load_obj(path: str) -> Mesh:
    """Vertices and (fan-triangulated) faces of a Wavefront .obj file."""
    verts: list[list[float]] = []
    faces: list[list[int]] = []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
                faces += [[idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1)]
    return Mesh(np.array(verts, np.float64), np.array(faces, np.intp))


def surface_samples(vertices: FloatArray, faces: NDArray[np.intp], per_face: int,
                    rng: np.random.Generator) -> FloatArray:
    """per_face uniform points on each triangle, (m * per_face, 3)."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    u, v = rng.random((2, len(faces), per_face))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    pts = a[:, None] + u[..., None] * (b - a)[:, None] + v[..., None] * (c - a)[:, None]
    return pts.reshape(-1, 3)


def area_samples(vertices: FloatArray, faces: NDArray[np.intp], n: int,
                 rng: np.random.Generator) -> FloatArray:
    """n points spread over the triangles in proportion to their areas."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    k = rng.choice(len(faces), size=n, p=area / area.sum())
    u, v = rng.random((2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return a[k] + u[:, None] * (b - a)[k] + v[:, None] * (c - a)[k]


def hull_depth(equations: FloatArray, points: FloatArray) -> FloatArray:
    """Distance below the nearest hull face plane (> 0 inside, < 0 outside)."""
    return -(points @ equations[:, :3].T + equations[:, 3]).max(axis=1)


def _distances(a: FloatArray, b: FloatArray) -> FloatArray:
    """(len(a), len(b)) Euclidean distances."""
    d2 = (a**2).sum(1)[:, None] + (b**2).sum(1)[None] - 2 * a @ b.T
    return np.sqrt(np.maximum(d2, 0.0))


def targets_of(mesh: Mesh, hull: ConvexHull, seed: int) -> FloatArray:
    """The points the spheres must cover: mesh vertices and surface, hull surface."""
    rng = np.random.default_rng(seed)
    return np.vstack([mesh.vertices,
                      surface_samples(mesh.vertices, mesh.faces, FACE_SAMPLES, rng),
                      area_samples(hull.points, hull.simplices, HULL_SAMPLES, rng)])


def fit_link(mesh: Mesh, tolerance: float, seed: int = 0) -> FloatArray:
    """(k, 4) spheres (x, y, z, r), metres rounded to 1 mm, sorted by z, covering the mesh."""
    hull = ConvexHull(mesh.vertices)
    targets = targets_of(mesh, hull, seed)
    rng = np.random.default_rng(seed + 1)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    centres = np.empty((0, 3))
    while len(centres) < CANDIDATES:  # uniform inside the hull, by rejection
        c = lo + (hi - lo) * rng.random((CANDIDATES, 3))
        centres = np.vstack([centres, c[hull_depth(hull.equations, c) > 0]])
    # Besides random interior points, every target nudged inwards: each can cover itself
    # (nothing random lands close enough to a sharp corner or a thin part).
    inward = targets + 1e-6 * (mesh.vertices.mean(axis=0) - targets)
    centres = np.vstack([centres[:CANDIDATES], inward])
    radii = np.maximum(hull_depth(hull.equations, centres), 0.0) + tolerance - ROUNDING_SLACK
    covers = np.vstack([_distances(centres[k:k + 1000], targets) <= radii[k:k + 1000, None]
                        for k in range(0, len(centres), 1000)])
    uncovered = np.ones(len(targets), bool)
    chosen: list[int] = []
    while uncovered.any():
        gain = (covers & uncovered).sum(axis=1)
        best = int(np.argmax(gain))
        if gain[best] == 0:
            raise RuntimeError("the candidates cannot cover the mesh")
        chosen.append(best)
        uncovered &= ~covers[best]
    c = np.round(centres[chosen], 3)
    owner = np.argmin(np.where(covers[chosen], _distances(centres[chosen], targets), np.inf),
                      axis=0)
    reach = np.linalg.norm(targets - c[owner], axis=1)
    r = np.array([math.ceil(round((reach[owner == k].max() + PAD) * 1000, 6)) / 1000
                  for k in range(len(chosen))])
    spheres = np.column_stack([c, r])
    return spheres[np.lexsort((spheres[:, 1], spheres[:, 0], spheres[:, 2]))]


def fit_all(seed: int = 0) -> dict[str, FloatArray]:
    """Spheres of every link with a mesh (the right finger mirrors the left one)."""
    return {link: fit_link(load_obj(os.path.join(MESH_DIR, name)), TOLERANCE_M[link], seed)
            for link, name in MESH_OF.items()}


def protrusion(mesh: Mesh, spheres: FloatArray) -> float:
    """How far (m) the spheres stick out past the hull's face planes at worst."""
    hull = ConvexHull(mesh.vertices)
    return float((spheres[:, 3] - hull_depth(hull.equations, spheres[:, :3])).max())


def as_python(table: dict[str, FloatArray]) -> str:
    """The table as the LINK_SPHERES literal of craft_ros/panda_spheres.py."""
    lines = ["LINK_SPHERES: dict[str, tuple[tuple[float, float, float, float], ...]] = {"]
    for link, spheres in table.items():
        lines.append(f'    "{link}": (')
        cells = ["(" + ", ".join(f"{v:.3f}" for v in s) + ")," for s in spheres]
        for k in range(0, len(cells), 2):
            lines.append("        " + " ".join(cells[k:k + 2]))
        lines.append("    ),")
    lines.append("}")
    return "\n".join(lines).replace("-0.000", "0.000")


def main() -> None:
    """Print the fitted table."""
    print(as_python(fit_all()))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
