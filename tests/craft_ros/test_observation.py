"""The state observation and the target tracker (one builder for training and the node)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from craft_ros.observation import (
    OBS_DIM,
    OBS_FIELDS,
    TargetTracker,
    gripper_open_command,
    state_observation,
)


def test_layout_single_and_batched_agree() -> None:
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(5, 3))
    quat = Rotation.random(5, random_state=1).as_quat()
    grip = np.array([1, 0, 1, 1, 0], float)
    tgt = rng.normal(size=(5, 3))
    batch = state_observation(pos, quat, grip, tgt)
    assert batch.shape == (5, OBS_DIM) == (5, len(OBS_FIELDS))
    for i in range(5):
        np.testing.assert_allclose(state_observation(pos[i], quat[i], grip[i], tgt[i]), batch[i],
                                   atol=1e-6)
    m = Rotation.from_quat(quat[2]).as_matrix()
    np.testing.assert_allclose(batch[2, 3:9], np.r_[m[:, 0], m[:, 1]], atol=1e-6)
    np.testing.assert_allclose(batch[2, 13:16], tgt[2] - pos[2], atol=1e-6)
    assert batch[1, 9] == 0.0


def test_quaternion_sign_does_not_change_the_observation() -> None:
    q = Rotation.from_euler("xyz", [3.0, 0.1, 0.4]).as_quat()
    a = state_observation(np.zeros(3), q, 1.0, np.ones(3))
    b = state_observation(np.zeros(3), -q, 1.0, np.ones(3))
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_tracker_holds_while_closed_and_until_first_detection() -> None:
    t = TargetTracker()
    assert t.update(None, True) is None
    np.testing.assert_allclose(t.update((0.5, 0.0, 0.03), True), [0.5, 0.0, 0.03])
    np.testing.assert_allclose(t.update(None, True), [0.5, 0.0, 0.03])  # lost: held
    np.testing.assert_allclose(t.update((0.6, 0.1, 0.2), False), [0.5, 0.0, 0.03])  # closed
    np.testing.assert_allclose(t.update((0.6, 0.1, 0.2), True), [0.6, 0.1, 0.2])
    t.reset()
    assert t.position is None


def test_gripper_command_threshold() -> None:
    assert gripper_open_command([0.08, 0.0, 0.041, 0.039], 0.08).tolist() == [
        True, False, True, False]


@pytest.mark.parametrize("module", ["craft_ros.mixing.states", "craft_ros.policy_control"])
def test_training_and_node_share_the_builder(module: str) -> None:
    import importlib

    import craft_ros.observation as obs

    mod = importlib.import_module(module)
    assert mod.state_observation is obs.state_observation
    assert mod.TargetTracker is obs.TargetTracker
