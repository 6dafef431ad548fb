"""The state policy's pre-grasp augmentation: a moved sample is still a demonstration, i.e.
its observation and labels describe the original motion turned about the target and shifted."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from craft_ros.mixing.states import chunk_labels
from craft_ros.observation import state_observation
from craft_ros.rotations import quat_to_matrix, rotvec_to_matrix, rpy_to_quat
from policies.state_train import StateTrainConfig, _relocate
from policies.training import TrainError

CHUNK = 6


def _episode(rng: np.random.Generator, close_at: int) -> tuple[np.ndarray, ...]:
    """A hand path towards a target with turning orientation; gripper closes at close_at."""
    n = CHUNK + 4
    pos = np.array([0.45, -0.1, 0.3]) + np.cumsum(rng.normal(0, 0.02, (n, 3)), axis=0)
    quat = rpy_to_quat(np.stack([math.pi + rng.normal(0, 0.2, n), rng.normal(0, 0.2, n),
                                 np.linspace(-1.0, 1.0, n)], axis=1))
    grip = np.arange(n) < close_at
    steps = np.arange(n)
    actions, mask = chunk_labels(pos, quat, grip, steps, CHUNK)
    target = np.array([0.5, 0.05, 0.04])
    obs = state_observation(pos, quat, grip.astype(float), np.broadcast_to(target, (n, 3)))
    return pos, quat, obs, actions, mask


def _future(obs: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Absolute future TCP positions and rotations a sample's labels say."""
    x, y = obs[3:6], obs[6:9]
    r_now = np.stack([x, y, np.cross(x, y)], axis=1)
    pos = obs[0:3] + actions[:, 0:3]
    rots = np.stack([rotvec_to_matrix(a[3:6]) @ r_now for a in actions])
    return pos, rots


@pytest.mark.parametrize(("shift_m", "yaw_deg"), [(0.1, 0.0), (0.1, 180.0), (0.0, 180.0)])
def test_a_moved_sample_is_the_original_motion_turned_about_the_target_and_shifted(
        shift_m, yaw_deg):
    rng = np.random.default_rng(0)
    pos, quat, obs, actions, mask = _episode(rng, close_at=100)
    cfg = StateTrainConfig(shift_m=shift_m, shift_fraction=1.0, yaw_deg=yaw_deg)
    g = torch.Generator().manual_seed(1)
    o, a, m = (t.numpy().astype(np.float64) for t in _relocate(
        torch.from_numpy(obs), torch.from_numpy(actions), torch.from_numpy(mask),
        torch.ones(len(obs), dtype=torch.bool), cfg, g))
    assert (m == mask).all()  # the gripper never closes: nothing to mask
    target = obs[0, 10:13].astype(np.float64)
    turns = []
    for i in range(len(obs)):
        delta = o[i, 10:13] - target
        assert delta[2] == pytest.approx(0.0)
        assert np.abs(delta[:2]).max() <= shift_m + 1e-6
        np.testing.assert_allclose(o[i, 10:13] - o[i, 0:3], o[i, 13:16], atol=1e-5)
        rel, rel_new = obs[i, 13:16], o[i, 13:16]
        theta = math.atan2(rel_new[1], rel_new[0]) - math.atan2(rel[1], rel[0])
        turns.append(theta)
        c, s = math.cos(theta), math.sin(theta)
        rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        # Every future pose the labels name is the original one, turned and shifted.
        fut_pos, fut_rot = _future(o[i], a[i])
        k = np.minimum(i + np.arange(1, CHUNK + 1), len(obs) - 1)
        expect_pos = target + delta + (pos[k] - target) @ rz.T
        valid = mask[i]
        np.testing.assert_allclose(fut_pos[valid], expect_pos[valid], atol=1e-4)
        expect_rot = rz @ quat_to_matrix(quat[k])
        np.testing.assert_allclose(fut_rot[valid], expect_rot[valid], atol=1e-4)
        np.testing.assert_array_equal(a[i, :, 6], actions[i, :, 6])
    if yaw_deg == 0:
        np.testing.assert_allclose(turns, 0.0, atol=1e-5)
    else:  # the turns spread over the circle
        assert np.ptp(np.mod(np.array(turns) + math.pi, 2 * math.pi)) > 1.0


def test_labels_past_the_close_are_masked_in_moved_samples_only():
    rng = np.random.default_rng(2)
    _pos, _quat, obs, actions, mask = _episode(rng, close_at=4)
    cfg = StateTrainConfig(shift_m=0.1, shift_fraction=1.0, yaw_deg=90.0)
    pregrasp = torch.from_numpy(np.arange(len(obs)) < 4)
    _o, _a, m = _relocate(torch.from_numpy(obs), torch.from_numpy(actions),
                          torch.from_numpy(mask), pregrasp, cfg, torch.Generator().manual_seed(0))
    m = m.numpy()
    # Sample i labels frames i+1..i+6; the gripper is closed from frame 4: the close and
    # the next three steps of the lift are kept, what follows (towards the box) is dropped.
    assert m[0].tolist() == [True] * 6
    assert m[1].tolist() == [True] * 5 + [False]
    assert m[2].tolist() == [True] * 4 + [False] * 2
    assert m[3].tolist() == [True] * 3 + [False] * 3
    np.testing.assert_array_equal(m[4:], mask[4:])  # after the close: not moved


def test_yaw_range_is_validated():
    with pytest.raises(TrainError, match=r"yaw_deg must be in \[0, 180\], got 200"):
        StateTrainConfig(yaw_deg=200)
