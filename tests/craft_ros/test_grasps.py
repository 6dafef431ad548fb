"""Grasp label annotation on analytic point clouds."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from craft_ros.errors import ConfigError, CraftError
from craft_ros.geometry import Pose
from craft_ros.grasps import (
    PANDA_GRIPPER,
    AnnotationParams,
    Grasp,
    GraspError,
    annotate,
    check_grasp,
    fibonacci_approaches,
    grasp_rotations,
)

Cloud = tuple[NDArray[np.float64], NDArray[np.float64]]
PARAMS = AnnotationParams()


# --- analytic clouds ---------------------------------------------------------------------------
def box_cloud(size: tuple[float, float, float], h: float = 0.0025) -> Cloud:
    """Grid points on the six faces of a centred box, with face normals."""
    half = np.asarray(size) / 2
    pts, nrm = [], []
    for ax in range(3):
        o = [k for k in range(3) if k != ax]
        u = [((np.arange(m) + 0.5) / m * 2 - 1) * half[k]
             for k in o for m in [max(2, round(2 * half[k] / h))]]
        uu, vv = np.meshgrid(u[0], u[1], indexing="ij")
        for sign in (1.0, -1.0):
            p = np.zeros((uu.size, 3))
            p[:, o[0]], p[:, o[1]], p[:, ax] = uu.ravel(), vv.ravel(), sign * half[ax]
            n = np.zeros_like(p)
            n[:, ax] = sign
            pts.append(p)
            nrm.append(n)
    return np.concatenate(pts), np.concatenate(nrm)


def sphere_cloud(r: float, h: float = 0.0025) -> Cloud:
    """Fibonacci points on a centred sphere."""
    u = fibonacci_approaches(int(4 * math.pi * r * r / h / h))
    return u * r, u


def cylinder_cloud(r: float, height: float, h: float = 0.0025) -> Cloud:
    """Points on the side and caps of a centred cylinder with its axis along z."""
    nt, nz = int(2 * math.pi * r / h), max(2, int(height / h))
    tt, zz = np.meshgrid((np.arange(nt) + 0.5) / nt * 2 * math.pi,
                         (np.arange(nz) + 0.5) / nz * height - height / 2, indexing="ij")
    t, z = tt.ravel(), zz.ravel()
    pts = [np.stack([r * np.cos(t), r * np.sin(t), z], 1)]
    nrm = [np.stack([np.cos(t), np.sin(t), 0 * t], 1)]
    rings = max(1, int(r / h))
    for i in range(rings):
        rad = (i + 0.5) / rings * r
        m = max(1, int(2 * math.pi * rad / h))
        a = np.arange(m) / m * 2 * math.pi
        for sign in (1.0, -1.0):
            pts.append(np.stack([rad * np.cos(a), rad * np.sin(a), np.full(m, sign * height / 2)],
                                1))
            nrm.append(np.tile([0.0, 0.0, sign], (m, 1)))
    return np.concatenate(pts), np.concatenate(nrm)


def top_down(tcp: tuple[float, float, float], yaw: float = 0.0) -> Pose:
    """Gripper pose approaching along -z with the closing axis along x rotated by yaw."""
    y = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = np.cross(y, z), y, z, tcp
    return Pose.from_matrix(m)


@pytest.fixture(scope="module")
def cube() -> Cloud:
    return box_cloud((0.04, 0.04, 0.04))


@pytest.fixture(scope="module")
def cube_labels(cube: Cloud) -> tuple[Grasp, ...]:
    return annotate(*cube, PARAMS, np.random.default_rng(0))


@pytest.fixture(scope="module")
def sphere() -> Cloud:
    return sphere_cloud(0.025)


@pytest.fixture(scope="module")
def sphere_labels(sphere: Cloud) -> tuple[Grasp, ...]:
    return annotate(*sphere, PARAMS, np.random.default_rng(0))


# --- candidates --------------------------------------------------------------------------------
def test_fibonacci_lattice_follows_the_paper() -> None:
    n = 64
    a = fibonacci_approaches(n)
    assert a.shape == (n, 3)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-12)
    k = np.arange(1, n + 1)
    np.testing.assert_allclose(a[:, 2], (2 * k - 1) / n - 1)
    phi = (math.sqrt(5) - 1) / 2
    ang = 2 * math.pi * phi
    xy = math.sqrt(1 - a[0, 2] ** 2) * np.array([math.cos(ang), math.sin(ang)])
    np.testing.assert_allclose(a[0, :2], xy)
    assert np.abs(fibonacci_approaches(500).mean(axis=0)).max() < 0.01  # even over the sphere


def test_fibonacci_rejects_nonpositive_counts() -> None:
    with pytest.raises(ConfigError, match="positive integer"):
        fibonacci_approaches(0)


def test_rotations_are_proper_with_z_along_the_approach() -> None:
    a = fibonacci_approaches(10)
    rots = grasp_rotations(a, 6)
    assert rots.shape == (60, 3, 3)
    eye = np.broadcast_to(np.eye(3), rots.shape)
    np.testing.assert_allclose(rots @ rots.transpose(0, 2, 1), eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rots), 1.0, atol=1e-12)
    np.testing.assert_allclose(rots[:, :, 2], np.repeat(a, 6, axis=0), atol=1e-12)
    # the K closing axes of one approach are evenly spaced over a semicircle
    y = rots[:6, :, 1]
    np.testing.assert_allclose(np.einsum("ij,ij->i", y[:-1], y[1:]), math.cos(math.pi / 6),
                               atol=1e-12)
    assert np.dot(y[0], y[5]) == pytest.approx(math.cos(5 * math.pi / 6))


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"approaches": 0}, "approaches"),
    ({"rotations": 2.5}, "rotations must be an integer"),
    ({"seeds": True}, "seeds must be an integer"),
    ({"friction": 0.0}, "friction"),
    ({"depth_range": (0.02, 0.01)}, r"depth_range\[1\]"),
    ({"depth_range": (0.0,)}, "pair"),
    ({"min_bite": -0.01}, "min_bite"),
    ({"contact_radius": 0.05}, "contact_radius"),
    ({"surface_spacing": float("nan")}, "surface_spacing"),
])
def test_params_are_validated(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        AnnotationParams(**kwargs)


def test_gripper_geometry_is_validated() -> None:
    with pytest.raises(ConfigError, match="finger_length"):
        dataclasses.replace(PANDA_GRIPPER, finger_length=0.0)


def test_params_defaults() -> None:
    assert PARAMS.n_candidates == 64 * 6 * 128 * 3
    assert PARAMS.candidates_for(50) == 64 * 6 * 50 * 3
    np.testing.assert_allclose(PARAMS.depth_values(), [0.005, 0.0175, 0.03])
    assert PARAMS.friction == 0.2
    assert PARAMS.gripper.max_width == 0.08


# --- the three-box collision model, bite depth and force closure on hand-built poses -----------
def test_centred_top_grasp_of_a_cube_is_valid(cube: Cloud) -> None:
    c = check_grasp(*cube, top_down((0.0, 0.0, 0.0)))
    assert c.valid, c.reason
    assert not c.palm_collision
    assert not c.finger_collision
    assert c.width == pytest.approx(0.04, abs=1e-6)
    assert c.bite_depth == pytest.approx(0.02 + PANDA_GRIPPER.tip_offset, abs=1e-6)
    assert c.min_friction < 1e-6


def test_palm_collision_is_detected(cube: Cloud) -> None:
    # TCP 25 mm below the centre: the top face is behind the hand face (z < -38.8 mm).
    c = check_grasp(*cube, top_down((0.0, 0.0, -0.025)))
    assert c.palm_collision
    assert not c.finger_collision
    assert c.reason == "palm collision"


def test_finger_collision_is_detected(cube: Cloud) -> None:
    pts, nrm = cube
    # one stray point inside the +y finger box of the open gripper (finger y in [0.04, 0.06])
    stray = np.array([[0.05, 0.0, 0.0]])
    c = check_grasp(np.vstack([pts, stray]), np.vstack([nrm, [[0.0, 0.0, 1.0]]]),
                    top_down((0.0, 0.0, 0.0)))
    assert c.finger_collision
    assert not c.palm_collision
    assert c.reason == "finger collision"
    wide = box_cloud((0.09, 0.04, 0.04))  # faces at x = +-0.045, inside both fingers
    assert check_grasp(*wide, top_down((0.0, 0.0, 0.0))).reason == "finger collision"


def test_shallow_grasp_fails_the_bite_depth(cube: Cloud) -> None:
    c = check_grasp(*cube, top_down((0.0, 0.0, 0.018)))  # 2 mm below the top face
    assert c.bite_depth == pytest.approx(0.002 + PANDA_GRIPPER.tip_offset, abs=1e-6)
    assert c.reason == "bite depth too small"


def test_oblique_closing_axis_is_not_force_closure(cube: Cloud) -> None:
    c = check_grasp(*cube, top_down((0.0, 0.0, 0.0), yaw=math.radians(30)))
    assert c.min_friction == pytest.approx(math.tan(math.radians(30)), abs=0.1)
    assert not c.valid
    ok = check_grasp(*cube, top_down((0.0, 0.0, 0.0), yaw=math.radians(8)))
    assert ok.valid, ok.reason


def test_closing_line_off_the_sphere_centre_is_not_force_closure(sphere: Cloud) -> None:
    # 10 mm above the centre: normals at the contacts tilt by asin(10/25) = 23.6 deg > atan(0.2)
    c = check_grasp(*sphere, top_down((0.0, 0.0, 0.01)))
    assert not c.palm_collision
    assert not c.finger_collision
    assert c.min_friction == pytest.approx(math.tan(math.asin(0.4)), abs=0.08)
    assert c.reason == "not force-closure"
    assert check_grasp(*sphere, top_down((0.0, 0.0, 0.0))).valid


def test_off_centre_grasp_reports_the_offset(cube: Cloud) -> None:
    c = check_grasp(*cube, top_down((0.01, 0.0, 0.0)))
    assert c.valid, c.reason
    assert c.offset == pytest.approx(-0.01, abs=1e-6)


# --- annotation --------------------------------------------------------------------------------
def test_cube_labels_close_along_a_face_normal(cube_labels: tuple[Grasp, ...]) -> None:
    assert len(cube_labels) > 200
    dev = np.degrees(np.arccos(np.array([np.abs(g.closing_axis).max() for g in cube_labels])))
    assert dev.max() < 20.0
    assert np.median(dev) < 6.0
    widths = np.array([g.width for g in cube_labels])
    assert widths.min() > 0.0399
    assert widths.max() < 0.0425
    assert min(g.bite_depth for g in cube_labels) >= PARAMS.min_bite
    q = np.array([g.quality for g in cube_labels])
    assert ((q > 0) & (q <= 1)).all()
    assert (np.diff([g.min_friction for g in cube_labels]) >= 0).all()  # best first


def test_labels_pass_the_check_and_are_centred(cube: Cloud,
                                               cube_labels: tuple[Grasp, ...]) -> None:
    for g in cube_labels[:: max(1, len(cube_labels) // 40)]:
        c = check_grasp(*cube, g.pose)
        assert c.valid, c.reason
        assert abs(c.offset) < PARAMS.contact_radius
        assert c.min_friction == pytest.approx(g.min_friction, abs=1e-6)
        assert c.width == pytest.approx(g.width, abs=1e-6)
        pi, pj = (np.array(p) for p in g.contacts)
        assert np.dot(pi - pj, g.closing_axis) == pytest.approx(g.width, abs=1e-6)


def test_sphere_labels_close_through_the_centre(sphere_labels: tuple[Grasp, ...]) -> None:
    assert len(sphere_labels) > 200
    widths = np.array([g.width for g in sphere_labels])
    assert widths.min() > 0.048
    assert widths.max() < 0.0502
    dist = []
    for g in sphere_labels:
        t, y = np.array(g.pose.position), g.closing_axis
        dist.append(np.linalg.norm(t - np.dot(t, y) * y))  # centre to the closing line
    assert max(dist) < 0.007  # friction cone: 25 mm * sin(atan(0.2)) = 4.9 mm, + sampling
    assert np.median(dist) < 0.005


def test_cylinder_is_grasped_across_its_diameter() -> None:
    labels = annotate(*cylinder_cloud(0.022, 0.08), PARAMS, np.random.default_rng(0))
    assert len(labels) > 100
    widths = np.array([g.width for g in labels])
    assert widths.min() > 0.043
    assert widths.max() < 0.047  # never along the 8 cm axis
    axial = np.abs(np.array([g.closing_axis[2] for g in labels]))
    assert axial.max() < math.sin(math.radians(25))


def test_box_wider_than_the_gripper_has_no_labels() -> None:
    assert annotate(*box_cloud((0.12, 0.12, 0.12), h=0.003), PARAMS,
                    np.random.default_rng(0)) == ()


def test_annotation_is_deterministic_given_the_rng(sphere: Cloud) -> None:
    params = dataclasses.replace(PARAMS, approaches=16, seeds=32)
    a = annotate(*sphere, params, np.random.default_rng(7))
    b = annotate(*sphere, params, np.random.default_rng(7))
    assert a == b
    assert len(a) > 0


@pytest.mark.parametrize(("points", "normals", "message"), [
    (np.zeros((5, 2)), np.zeros((5, 2)), r"\(n, 3\)"),
    (np.zeros((1, 3)), np.ones((1, 3)), "at least 2"),
    (np.full((4, 3), np.nan), np.ones((4, 3)), "NaN"),
    (np.ones((4, 3)), np.zeros((4, 3)), "non-zero"),
])
def test_bad_clouds_raise_grasp_errors(points: NDArray[np.float64], normals: NDArray[np.float64],
                                       message: str) -> None:
    with pytest.raises(GraspError, match=message):
        annotate(points, normals, PARAMS, np.random.default_rng(0))


def test_grasp_error_is_a_craft_error() -> None:
    assert issubclass(GraspError, CraftError)
