"""Temporal ensembling and the gripper wait."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from craft_ros.ensemble import GripperWait, TemporalEnsembler, gripper_decision


def chunk(dx: float, n: int = 4, p_open: float = 1.0) -> np.ndarray:
    c = np.zeros((n, 7))
    c[:, 0] = dx * np.arange(1, n + 1)
    c[:, 6] = p_open
    return c


def test_absolute_targets_and_average() -> None:
    e = TemporalEnsembler(m=0.0)
    q = np.array([0, 0, 0, 1.0])
    e.add(0, np.zeros(3), q, chunk(0.01))
    t1 = e.target(1)
    assert t1 is not None
    assert t1.votes == 1
    np.testing.assert_allclose(t1.position, [0.01, 0, 0])
    # From x = 0.02 at step 1 the next chunk predicts step 2 at 0.04; the first said 0.02.
    e.add(1, np.array([0.02, 0, 0]), q, chunk(0.02))
    t2 = e.target(2)
    assert t2 is not None
    assert t2.votes == 2
    np.testing.assert_allclose(t2.position, [0.03, 0, 0])
    assert e.target(1) is None  # the past is dropped
    e.clear()
    assert e.target(2) is None


def test_oldest_weighs_most_and_rotations_average() -> None:
    e = TemporalEnsembler(m=1.0)
    q = np.array([0, 0, 0, 1.0])
    c = chunk(0.0)
    c[:, 3:6] = [0, 0, 0.2]
    e.add(0, np.zeros(3), q, c)
    c2 = chunk(0.1)
    e.add(0, np.zeros(3), q, c2)  # same step: the second is younger
    t = e.target(1)
    assert t is not None
    w = np.exp(-np.arange(2.0))
    w /= w.sum()
    assert abs(t.position[0] - w[1] * 0.1) < 1e-9
    yaw = Rotation.from_quat(t.quat).as_euler("xyz")[2]
    assert 0.0 < yaw < 0.2


def test_gripper_hysteresis() -> None:
    assert gripper_decision(True, 0.45) is True
    assert gripper_decision(True, 0.35) is False
    assert gripper_decision(False, 0.55) is False
    assert gripper_decision(False, 0.65) is True


def test_wait_until_the_fingers_settle_or_timeout() -> None:
    w = GripperWait(min_s=0.2, max_s=1.0)
    assert not w.update(0, 0.08)
    w.start(0, 0.08)
    assert w.update(int(0.1e9), 0.06)  # moving
    assert w.update(int(0.15e9), 0.06)  # still, but before min_s
    assert not w.update(int(0.3e9), 0.0601)  # settled
    w.start(0, 0.08)
    assert not w.update(int(1.1e9), 0.0)  # moving, but the timeout passed


def test_window_drops_stale_predictions() -> None:
    e = TemporalEnsembler(m=0.0, window=2)
    q = np.array([0, 0, 0, 1.0])
    e.add(0, np.zeros(3), q, chunk(0.01, n=6))  # predicts steps 1..6
    e.add(3, np.array([0.1, 0, 0]), q, chunk(0.0, n=6))  # predicts steps 4..9 at x = 0.1
    t = e.target(4)
    assert t is not None
    assert t.votes == 1  # step 0's prediction for step 4 is older than the window
    np.testing.assert_allclose(t.position, [0.1, 0, 0])
