"""Rigid transforms: quaternion/matrix conversions, Pose algebra and the REP-103 look_at."""

from __future__ import annotations

import math

import numpy as np
import pytest

from craft_ros.geometry import Pose, look_at, matrix_to_quat, quat_from_euler, quat_to_matrix

ATOL = 1e-9


def random_quat(rng: np.random.Generator) -> tuple[float, float, float, float]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def random_pose(rng: np.random.Generator) -> Pose:
    p = rng.uniform(-2.0, 2.0, 3)
    return Pose((float(p[0]), float(p[1]), float(p[2])), random_quat(rng))


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of an axis-angle, built independently of any quaternion."""
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def assert_same_rotation_quat(a, b) -> None:
    """Quaternions q and -q are the same rotation."""
    a, b = np.asarray(a), np.asarray(b)
    assert min(np.abs(a - b).max(), np.abs(a + b).max()) < 1e-9, (a, b)


def assert_rotation_matrix(m: np.ndarray) -> None:
    assert m.shape == (3, 3)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=ATOL)
    assert np.linalg.det(m) == pytest.approx(1.0, abs=ATOL)


# --- quaternion <-> matrix ------------------------------------------------------------------


def test_quat_to_matrix_matches_axis_angle_construction():
    rng = np.random.default_rng(1)
    for _ in range(200):
        axis = rng.normal(size=3)
        angle = float(rng.uniform(-math.pi, math.pi))
        k = axis / np.linalg.norm(axis)
        s = math.sin(angle / 2)
        q = (k[0] * s, k[1] * s, k[2] * s, math.cos(angle / 2))
        m = quat_to_matrix(q)
        assert_rotation_matrix(m)
        np.testing.assert_allclose(m, rodrigues(axis, angle), atol=ATOL)


def test_quat_to_matrix_of_identity_and_of_scaled_quaternion():
    np.testing.assert_allclose(quat_to_matrix((0.0, 0.0, 0.0, 1.0)), np.eye(3), atol=0)
    q = random_quat(np.random.default_rng(2))
    # The 2/|q|^2 factor makes a non-unit quaternion represent the same rotation.
    np.testing.assert_allclose(quat_to_matrix(tuple(3.0 * v for v in q)), quat_to_matrix(q),
                               atol=ATOL)


def test_quat_to_matrix_rejects_zero_quaternion():
    with pytest.raises(ValueError, match="zero quaternion"):
        quat_to_matrix((0.0, 0.0, 0.0, 0.0))


def test_quat_matrix_quat_round_trip_on_random_rotations():
    rng = np.random.default_rng(12345)
    for _ in range(1000):
        q = random_quat(rng)
        back = matrix_to_quat(quat_to_matrix(q))
        assert back[3] >= 0.0
        assert math.fsum(v * v for v in back) == pytest.approx(1.0, abs=1e-12)
        assert_same_rotation_quat(back, q)


def test_matrix_quat_matrix_round_trip_on_random_rotations():
    rng = np.random.default_rng(54321)
    for _ in range(1000):
        a, r = np.linalg.qr(rng.normal(size=(3, 3)))
        m = a @ np.diag(np.sign(np.diag(r)))
        if np.linalg.det(m) < 0:
            m[:, 0] = -m[:, 0]
        assert_rotation_matrix(m)
        np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(m)), m, atol=ATOL)


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (0, 1, -1),
                                  (1, -1, 1)])
@pytest.mark.parametrize("angle", [math.pi, math.pi - 1e-3, -(math.pi - 0.3), 2.5])
def test_matrix_to_quat_near_half_turn_uses_every_branch_correctly(axis, angle):
    # Traces <= 0 exercise the three non-trace branches of matrix_to_quat.
    m = rodrigues(np.asarray(axis, np.float64), angle)
    q = matrix_to_quat(m)
    assert q[3] >= 0.0
    np.testing.assert_allclose(quat_to_matrix(q), m, atol=ATOL)
    k = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    s = math.sin(angle / 2)
    assert_same_rotation_quat(q, (k[0] * s, k[1] * s, k[2] * s, math.cos(angle / 2)))


def test_matrix_to_quat_half_turns_about_axes_exactly():
    assert_same_rotation_quat(matrix_to_quat(np.diag([1.0, -1.0, -1.0])), (1, 0, 0, 0))
    assert_same_rotation_quat(matrix_to_quat(np.diag([-1.0, 1.0, -1.0])), (0, 1, 0, 0))
    assert_same_rotation_quat(matrix_to_quat(np.diag([-1.0, -1.0, 1.0])), (0, 0, 1, 0))
    assert matrix_to_quat(np.eye(3)) == (0.0, 0.0, 0.0, 1.0)


# --- Euler ----------------------------------------------------------------------------------


def test_quat_from_euler_matches_rz_ry_rx():
    rng = np.random.default_rng(7)
    for _ in range(500):
        roll, yaw = (float(v) for v in rng.uniform(-math.pi, math.pi, 2))
        pitch = float(rng.uniform(-math.pi / 2, math.pi / 2))
        q = quat_from_euler(roll, pitch, yaw)
        assert math.fsum(v * v for v in q) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(quat_to_matrix(q), rot_z(yaw) @ rot_y(pitch) @ rot_x(roll),
                                   atol=ATOL)


@pytest.mark.parametrize(("rpy", "expected"), [
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ((math.pi / 2, 0.0, 0.0), (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))),
    ((0.0, math.pi / 2, 0.0), (0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))),
    ((0.0, 0.0, math.pi / 2), (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))),
    ((0.0, 0.0, math.pi), (0.0, 0.0, 1.0, 0.0)),
])
def test_quat_from_euler_single_axis(rpy, expected):
    np.testing.assert_allclose(quat_from_euler(*rpy), expected, atol=1e-12)


# --- Pose -----------------------------------------------------------------------------------


def test_default_pose_is_identity_and_neutral():
    ident = Pose()
    np.testing.assert_array_equal(ident.matrix(), np.eye(4))
    pose = random_pose(np.random.default_rng(3))
    for composed in (ident * pose, pose * ident):
        np.testing.assert_allclose(composed.position, pose.position, atol=ATOL)
        assert_same_rotation_quat(composed.orientation, pose.orientation)


def test_pose_matrix_layout_and_from_matrix_round_trip():
    rng = np.random.default_rng(4)
    for _ in range(100):
        pose = random_pose(rng)
        t = pose.matrix()
        assert t.shape == (4, 4)
        np.testing.assert_array_equal(t[3], [0.0, 0.0, 0.0, 1.0])
        np.testing.assert_array_equal(t[:3, 3], pose.position)
        np.testing.assert_allclose(t[:3, :3], quat_to_matrix(pose.orientation), atol=0)
        back = Pose.from_matrix(t)
        assert all(isinstance(v, float) for v in back.position + back.orientation)
        np.testing.assert_allclose(back.position, pose.position, atol=ATOL)
        assert_same_rotation_quat(back.orientation, pose.orientation)


def test_pose_composition_is_matrix_product_and_associative():
    rng = np.random.default_rng(5)
    for _ in range(100):
        a, b, c = random_pose(rng), random_pose(rng), random_pose(rng)
        np.testing.assert_allclose((a * b).matrix(), a.matrix() @ b.matrix(), atol=ATOL)
        np.testing.assert_allclose(((a * b) * c).matrix(), (a * (b * c)).matrix(), atol=ATOL)


def test_pose_composition_is_not_commutative():
    a = Pose((1.0, 0.0, 0.0), quat_from_euler(0.0, 0.0, math.pi / 2))
    b = Pose((0.0, 2.0, 0.0))
    np.testing.assert_allclose((a * b).position, (-1.0, 0.0, 0.0), atol=ATOL)
    np.testing.assert_allclose((b * a).position, (1.0, 2.0, 0.0), atol=ATOL)


def test_pose_inverse_identities():
    rng = np.random.default_rng(6)
    for _ in range(100):
        a, b = random_pose(rng), random_pose(rng)
        for ident in (a * a.inverse(), a.inverse() * a):
            np.testing.assert_allclose(ident.matrix(), np.eye(4), atol=ATOL)
        np.testing.assert_allclose(a.inverse().matrix(), np.linalg.inv(a.matrix()), atol=ATOL)
        np.testing.assert_allclose((a * b).inverse().matrix(),
                                   (b.inverse() * a.inverse()).matrix(), atol=ATOL)
        np.testing.assert_allclose(a.inverse().inverse().matrix(), a.matrix(), atol=ATOL)


def test_transform_point_single_point():
    pose = Pose((1.0, 2.0, 3.0), quat_from_euler(0.0, 0.0, math.pi / 2))
    out = pose.transform_point(np.array([1.0, 0.0, 0.0]))
    assert out.shape == (3,)
    np.testing.assert_allclose(out, [1.0, 3.0, 3.0], atol=ATOL)
    # A plain sequence works too.
    np.testing.assert_allclose(pose.transform_point([0.0, 0.0, 1.0]), [1.0, 2.0, 4.0],
                               atol=ATOL)


def test_transform_point_single_and_batch_agree_with_homogeneous_matrix():
    rng = np.random.default_rng(8)
    for _ in range(50):
        pose = random_pose(rng)
        pts = rng.uniform(-1.0, 1.0, (17, 3))
        homog = np.c_[pts, np.ones(len(pts))] @ pose.matrix().T
        batch = pose.transform_point(pts)
        assert batch.shape == (17, 3)
        np.testing.assert_allclose(batch, homog[:, :3], atol=ATOL)
        for p, expected in zip(pts, homog[:, :3], strict=True):
            single = pose.transform_point(p)
            assert single.shape == (3,)
            np.testing.assert_allclose(single, expected, atol=ATOL)


def test_transform_point_respects_composition_and_inverse():
    rng = np.random.default_rng(9)
    for _ in range(50):
        a, b = random_pose(rng), random_pose(rng)
        pts = rng.uniform(-1.0, 1.0, (5, 3))
        np.testing.assert_allclose((a * b).transform_point(pts),
                                   a.transform_point(b.transform_point(pts)), atol=ATOL)
        np.testing.assert_allclose(a.inverse().transform_point(a.transform_point(pts)), pts,
                                   atol=ATOL)


def test_transform_point_preserves_distances():
    rng = np.random.default_rng(10)
    pose = random_pose(rng)
    pts = rng.uniform(-1.0, 1.0, (30, 3))
    out = pose.transform_point(pts)
    d_in = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    d_out = np.linalg.norm(out[:, None] - out[None], axis=-1)
    np.testing.assert_allclose(d_out, d_in, atol=ATOL)


# --- look_at --------------------------------------------------------------------------------


LOOK_CASES = [
    ((1.2, 0.0, 0.8), (0.5, 0.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, -1.0, 0.5), (0.5, 0.3, 0.0), (0.0, 0.0, 1.0)),
    ((0.5, 0.0, 1.5), (0.5, 0.01, 0.0), (0.0, 0.0, 1.0)),  # nearly top-down
    ((-1.0, 2.0, -0.5), (3.0, -1.0, 2.0), (0.0, 0.0, 1.0)),
    ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 5.0)),  # up need not be unit length
    ((0.3, 0.2, 1.0), (0.3, 0.2, 0.0), (1.0, 0.0, 0.0)),  # top-down with x as "up"
    ((2.0, 1.0, 0.0), (0.0, 0.0, 0.0), (0.0, 1.0, 1.0)),
]


@pytest.mark.parametrize(("eye", "target", "up"), LOOK_CASES)
def test_look_at_is_rep103_optical_frame(eye, target, up):
    pose = look_at(eye, target, up)
    m = quat_to_matrix(pose.orientation)
    x, y, z = m[:, 0], m[:, 1], m[:, 2]
    e, t, u = (np.asarray(v, np.float64) for v in (eye, target, up))

    np.testing.assert_allclose(pose.position, eye, atol=ATOL)
    assert_rotation_matrix(m)
    # z forward, towards the target.
    np.testing.assert_allclose(z, (t - e) / np.linalg.norm(t - e), atol=1e-9)
    # x is horizontal with respect to up and the frame is right-handed.
    assert float(x @ u) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(np.cross(x, y), z, atol=1e-9)
    # y points down (against up) and x to the right: z x up is along +x.
    assert float(y @ u) < 0.0
    assert float(np.cross(z, u) @ x) > 0.0
    # The target lies on the optical axis, in front of the camera.
    in_cam = pose.inverse().transform_point(t)
    np.testing.assert_allclose(in_cam[:2], [0.0, 0.0], atol=1e-9)
    assert in_cam[2] == pytest.approx(np.linalg.norm(t - e), abs=1e-9)


def test_look_at_horizontal_view_axes_exactly():
    # Looking along +x with z up: right is -y, down is -z (REP-103).
    m = quat_to_matrix(look_at((0.0, 0.0, 1.0), (2.0, 0.0, 1.0)).orientation)
    np.testing.assert_allclose(m[:, 0], [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(m[:, 1], [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(m[:, 2], [1.0, 0.0, 0.0], atol=1e-12)


def test_look_at_points_above_the_target_project_up_in_the_image():
    pose = look_at((1.0, 0.0, 0.5), (0.0, 0.0, 0.5))
    above = pose.inverse().transform_point(np.array([0.0, 0.0, 0.7]))
    left_of_view = pose.inverse().transform_point(np.array([0.0, -0.2, 0.5]))
    assert above[1] < 0  # image y grows downwards
    assert left_of_view[0] < 0  # looking along -x, base -y is on the camera's left


@pytest.mark.parametrize(("eye", "target", "up"), [
    ((0.5, 0.0, 1.0), (0.5, 0.0, 0.0), (0.0, 0.0, 1.0)),  # straight down
    ((0.5, 0.0, 0.0), (0.5, 0.0, 1.0), (0.0, 0.0, 1.0)),  # straight up
    ((0.0, 0.0, 0.0), (0.0, 3.0, 0.0), (0.0, -2.0, 0.0)),  # anti-parallel, non-unit up
])
def test_look_at_rejects_view_parallel_to_up(eye, target, up):
    with pytest.raises(ValueError, match="parallel to up"):
        look_at(eye, target, up)
