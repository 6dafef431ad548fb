"""Ray-cast surface clouds of catalog objects (real PyBullet), their labels and `craft annotate`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

import craft_cli.main
from craft_ros.catalog import CATALOG, CatalogObject, Shape, get_object
from craft_ros.grasp_cache import CacheStatus, GraspCache
from craft_ros.grasps import AnnotationParams, annotate, check_grasp
from sim_bridge.surface import SurfaceCloud, SurfaceError, sample_surface

SPACING = 0.004  # coarser than the default: the geometry checks do not need density
PRIMITIVES = [o for o in CATALOG if o.shape in (Shape.BOX, Shape.CYLINDER, Shape.SPHERE)]


def analytic(shape: Shape, size: tuple[float, float, float], p: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per point: distance to the exact surface, the exact outward normal, distance to an edge."""
    k = np.arange(len(p))
    if shape is Shape.SPHERE:
        r = np.linalg.norm(p, axis=1)
        return np.abs(r - size[0]), p / r[:, None], np.full(len(p), np.inf)
    if shape is Shape.BOX:
        gap = np.asarray(size) / 2 - np.abs(p)  # 0 on the face the point lies on
        face = np.argmin(gap, axis=1)
        n = np.zeros_like(p)
        n[k, face] = np.sign(p[k, face])
        inside = gap.min(axis=1) >= 0
        dist = np.where(inside, gap.min(axis=1), np.linalg.norm(np.clip(-gap, 0, None), axis=1))
        return dist, n, np.sort(gap, axis=1)[:, 1]
    radius, half_h = size[0], size[1] / 2
    rho = np.linalg.norm(p[:, :2], axis=1)
    gap_side, gap_cap = radius - rho, half_h - np.abs(p[:, 2])
    on_side = gap_side < gap_cap
    side_n = np.column_stack([p[:, :2] / np.maximum(rho, 1e-12)[:, None], np.zeros(len(p))])
    cap_n = np.column_stack([np.zeros((len(p), 2)), np.sign(p[:, 2])])
    normal = np.where(on_side[:, None], side_n, cap_n)
    inside = (gap_side >= 0) & (gap_cap >= 0)
    dist = np.where(inside, np.minimum(gap_side, gap_cap),
                    np.hypot(np.clip(-gap_side, 0, None), np.clip(-gap_cap, 0, None)))
    return dist, normal, np.maximum(gap_side, gap_cap)


@pytest.mark.parametrize("obj", PRIMITIVES, ids=lambda o: o.name)
def test_ray_cast_points_lie_on_the_analytic_surface(obj: CatalogObject) -> None:
    o = obj
    cloud = sample_surface(o, np.random.default_rng(0), spacing=SPACING)
    p, n = cloud.points, cloud.normals
    assert p.shape == n.shape
    assert p.shape[0] > 100
    dist, exact_n, edge = analytic(o.shape, o.size, p)
    assert dist.max() < 1e-3
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    assert (np.einsum("ij,ij->i", n, p) > 0).all()  # outward (convex, centred at the origin)
    cos = np.einsum("ij,ij->i", n, exact_n)
    assert cos.min() > 0.5
    # away from edges (the collision margin rounds them) normals are the exact ones
    assert cos[edge > 1.5e-3].min() > np.cos(np.radians(5))
    assert (edge > 1.5e-3).mean() > 0.6


def test_every_box_face_is_covered() -> None:
    o = get_object("blue_block")
    p = sample_surface(o, np.random.default_rng(1), spacing=SPACING).points
    half = np.asarray(o.size) / 2
    for ax in range(3):
        for sign in (1, -1):
            on_face = np.abs(p[:, ax] - sign * half[ax]) < 1e-3
            face_area = np.prod([o.size[k] for k in range(3) if k != ax])
            assert on_face.sum() > 0.5 * face_area / SPACING**2


def test_capsule_points_are_in_the_body_frame_with_the_axis_along_z() -> None:
    o = get_object("pink_capsule")
    p = sample_surface(o, np.random.default_rng(0), spacing=SPACING).points
    radius, half = o.size[0], o.size[1] / 2
    core = np.clip(p[:, 2], -half, half)  # nearest point of the axis segment
    dist = np.linalg.norm(p - np.column_stack([np.zeros((len(p), 2)), core]), axis=1)
    assert np.abs(dist - radius).max() < 1e-3
    assert p[:, 2].max() == pytest.approx(half + radius, abs=1e-3)


def test_sampling_is_deterministic_given_the_rng() -> None:
    o = get_object("yellow_duck")
    a = sample_surface(o, np.random.default_rng(3), spacing=SPACING)
    b = sample_surface(o, np.random.default_rng(3), spacing=SPACING)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.normals, b.normals)
    assert len(a.points) > 100


def test_bad_spacing_is_rejected() -> None:
    with pytest.raises(SurfaceError, match="spacing"):
        sample_surface(get_object("red_cube"), np.random.default_rng(0), spacing=0.5)


@pytest.fixture(scope="module")
def cube_cloud() -> SurfaceCloud:
    return sample_surface(get_object("red_cube"), np.random.default_rng(0))


def test_labels_of_a_real_catalog_object_are_force_closure(cube_cloud: SurfaceCloud) -> None:
    params = AnnotationParams()
    labels = annotate(cube_cloud.points, cube_cloud.normals, params, np.random.default_rng(0))
    assert len(labels) > 100
    p, n = cube_cloud.points, cube_cloud.normals
    for g in labels[:: max(1, len(labels) // 30)]:
        c = check_grasp(p, n, g.pose, params)
        assert c.valid, c.reason
        i, j = c.contacts
        v = p[i] - p[j]
        v /= np.linalg.norm(v)
        for normal, direction in ((n[i], v), (n[j], -v)):
            cos = float(np.dot(normal, direction))
            assert cos > 0
            assert np.sqrt(1 - cos**2) / cos < params.friction
        assert g.width < 0.08
        assert g.bite_depth >= params.min_bite
        dev = np.degrees(np.arccos(np.abs(g.closing_axis).max()))
        assert dev < 20  # a 4.5 cm cube is grasped across two opposite faces


# --- the CLI -----------------------------------------------------------------------------------
@pytest.fixture
def craft(monkeypatch: pytest.MonkeyPatch) -> None:
    """`craft` with the annotate subcommand registered."""
    if "craft_cli.commands.annotate" not in craft_cli.main.COMMANDS:
        monkeypatch.setattr(craft_cli.main, "COMMANDS",
                            (*craft_cli.main.COMMANDS, "craft_cli.commands.annotate"))


@pytest.mark.usefixtures("craft")
def test_cli_annotates_caches_and_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cache, png = tmp_path / "cache", tmp_path / "plots" / "x.png"
    with pytest.raises(SystemExit) as done:
        craft_cli.main.main(["annotate", "red_cube", "--cache", str(cache), "--plot", str(png)])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert "red_cube: 147456 candidates" in out
    assert "(annotated)" in out
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    stored = GraspCache(cache).load(get_object("red_cube"), AnnotationParams())
    assert stored is not None
    assert len(stored.grasps) > 100
    assert f"{len(stored.grasps)} labels" in out
    with pytest.raises(SystemExit) as again:
        craft_cli.main.main(["annotate", "red_cube", "--cache", str(cache)])
    assert again.value.code == 0
    assert CacheStatus.HIT.value in capsys.readouterr().out


@pytest.mark.usefixtures("craft")
def test_cli_unknown_object_is_a_one_line_error(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        craft_cli.main.main(["annotate", "red_cube", "no_such_thing", "--cache", str(tmp_path)])
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "no_such_thing" in err
    assert err.startswith("craft annotate: error: unknown object")
    assert not list(tmp_path.iterdir())  # nothing was annotated


@pytest.mark.usefixtures("craft")
def test_cli_rejects_a_plot_that_is_not_png(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        craft_cli.main.main(["annotate", "red_cube", "--cache", str(tmp_path),
                             "--plot", str(tmp_path / "x.jpg")])
    assert done.value.code == 2
    assert ".png" in capsys.readouterr().err


def test_catalog_bounds_match_pybullet_collision_shapes():
    """CatalogObject.bounds (used by planners without PyBullet) equals PyBullet's AABB."""
    import pybullet as pb
    from pybullet_utils.bullet_client import BulletClient

    from craft_ros.catalog import CATALOG
    from sim_bridge.shapes import create_object_shape

    client = BulletClient(pb.DIRECT)
    try:
        for obj in CATALOG:
            shape = create_object_shape(client, obj, visual=False)
            body = client.createMultiBody(0.1, shape.collision, -1)
            lo, hi = client.getAABB(body)
            want_lo, want_hi = obj.bounds()
            # PyBullet pads AABBs by its collision margin (~1 mm on primitives).
            assert np.allclose(lo, want_lo, atol=2.5e-3), (obj.name, lo, want_lo)
            assert np.allclose(hi, want_hi, atol=2.5e-3), (obj.name, hi, want_hi)
    finally:
        client.disconnect()
