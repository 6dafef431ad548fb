"""craft_ros.rotations against rotations built by hand: elementary matrices, half turns, batches."""

from __future__ import annotations

import math

import numpy as np
import pytest

from craft_ros import rotations as rot

RNG = np.random.default_rng(7)


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def random_quats(*shape: int) -> np.ndarray:
    q = RNG.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def test_quarter_turn_about_z_is_xyzw():
    q = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
    np.testing.assert_allclose(rot.quat_to_matrix(q), rz(math.pi / 2), atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_quat(rz(math.pi / 2)), q, atol=1e-12)
    np.testing.assert_allclose(rot.z_axes(q), (0, 0, 1), atol=1e-12)


def test_rpy_is_fixed_axis_rz_ry_rx():
    for r, p, y in RNG.uniform(-1.5, 1.5, size=(20, 3)):
        m = rz(y) @ ry(p) @ rx(r)
        np.testing.assert_allclose(rot.quat_to_matrix(rot.rpy_to_quat((r, p, y))), m, atol=1e-12)
        np.testing.assert_allclose(rot.quat_to_rpy(rot.matrix_to_quat(m)), (r, p, y), atol=1e-9)


def test_product_is_matrix_product_and_conjugate_inverts():
    a, b = random_quats(5), random_quats(5)
    np.testing.assert_allclose(rot.quat_to_matrix(rot.quat_multiply(a, b)),
                               rot.quat_to_matrix(a) @ rot.quat_to_matrix(b), atol=1e-12)
    identity = rot.quat_multiply(a, rot.quat_conjugate(a))
    np.testing.assert_allclose(identity, np.tile([0, 0, 0, 1.0], (5, 1)), atol=1e-12)


def test_batches_of_any_shape_round_trip_canonically():
    q = random_quats(3, 4)
    m = rot.quat_to_matrix(q)
    assert m.shape == (3, 4, 3, 3)
    back = rot.matrix_to_quat(m)
    assert back.shape == (3, 4, 4)
    assert np.all(back[..., 3] >= 0)
    np.testing.assert_allclose(back, q * np.sign(q[..., 3:]), atol=1e-12)  # q and -q: one R
    v = rot.quat_to_rotvec(q)
    assert np.all(np.linalg.norm(v, axis=-1) <= math.pi + 1e-12)
    np.testing.assert_allclose(rot.rotvec_to_matrix(v), m, atol=1e-12)
    np.testing.assert_allclose(rot.rotvec_to_quat(v), back, atol=1e-12)
    np.testing.assert_allclose(rot.matrix_to_rotvec(m), v, atol=1e-9)


def test_rotation_vector_of_axis_angle_and_of_half_turns():
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    for angle in (1e-8, 0.3, 2.0, math.pi - 1e-7, math.pi):
        v = rot.quat_to_rotvec(np.r_[axis * math.sin(angle / 2), math.cos(angle / 2)])
        assert np.linalg.norm(v) == pytest.approx(angle, abs=1e-9)
        assert abs(float(v @ axis)) == pytest.approx(angle, abs=1e-9)  # along +-axis
    e = rot.rotation_error(rz(math.pi), np.eye(3))
    np.testing.assert_allclose(np.abs(e), (0, 0, math.pi), atol=1e-9)
    e = rot.rotation_error(rz(0.2) @ ry(0.1), ry(0.1))  # left-multiplied: base frame
    np.testing.assert_allclose(e, (0, 0, 0.2), atol=1e-12)


def test_bad_shapes_and_zero_quaternions_raise():
    with pytest.raises(ValueError, match="zero quaternion"):
        rot.quat_to_matrix((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4\)"):
        rot.quat_to_matrix((0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3, 3\)"):
        rot.matrix_to_quat(np.eye(4))


def test_slerp_runs_the_shortest_arc_at_constant_rate():
    q0 = rot.rpy_to_quat((0.0, 0.0, 0.0))
    q1 = -rot.rpy_to_quat((0.0, 0.0, 1.2))  # the same orientation as +q1: still the short way
    s = np.linspace(0.0, 1.0, 7)
    path = rot.quat_slerp(q0, q1, s)
    np.testing.assert_allclose(rot.quat_to_rpy(path)[:, 2], 1.2 * s, atol=1e-12)
    np.testing.assert_allclose(rot.quat_angle(q0, path), 1.2 * s, atol=1e-7)
    assert rot.quat_angle(q0, q1) == pytest.approx(1.2)
    assert rot.quat_angle(q1, -q1) == pytest.approx(0.0, abs=1e-7)
