"""Policy steps from trajectories: acting frames, steps, chunk labels and masks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from craft_ros.mixing.states import (
    StepConfig,
    StepError,
    acting_frames,
    chunk_labels,
    outside_tail,
    step_frames,
)
from craft_ros.types import EpisodeKind


def straight_line_with_pause() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # 10 moving frames (1 cm each), 5 still frames while the gripper closes, 5 moving.
    x = np.r_[np.arange(10) * 0.01, np.full(5, 0.09), 0.09 + np.arange(1, 6) * 0.01]
    pos = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    quat = np.tile([0, 0, 0, 1.0], (len(x), 1))
    grip = np.r_[np.ones(10, bool), np.zeros(10, bool)]
    return pos, quat, grip


def test_still_frames_dropped_gripper_change_kept() -> None:
    pos, quat, grip = straight_line_with_pause()
    keep = acting_frames(pos, quat, grip, StepConfig())
    assert keep[:9].all()  # moving
    assert keep[9]  # the arm stops here, but the gripper command changes at frame 10
    assert not keep[10:14].any()  # still while closing
    assert keep[14:19].all()
    assert not keep[19]


def test_steps_restart_after_a_gripper_change() -> None:
    pos, quat, grip = straight_line_with_pause()
    keep = acting_frames(pos, quat, grip, StepConfig())
    steps = step_frames(keep, grip, 3)
    assert steps.tolist() == [0, 3, 6, 9, 14, 17, 19]


def test_chunk_labels_relative_and_masked() -> None:
    pos, quat, grip = straight_line_with_pause()
    steps = np.array([0, 3, 6, 9, 14, 17, 19])
    acts, mask = chunk_labels(pos, quat, grip, steps, 3)
    assert acts.shape == (7, 3, 7)
    assert mask.shape == (7, 3)
    np.testing.assert_allclose(acts[0, :, 0], [0.03, 0.06, 0.09], atol=1e-7)
    # Step 9 (close): the next step's command is closed, so the label says close.
    assert acts[3, 0, 6] == 0.0
    assert acts[2, 0, 6] == 1.0
    assert mask[4].tolist() == [True, True, False]
    assert not mask[6].any()
    np.testing.assert_allclose(acts[6, :, :6], 0.0, atol=1e-7)  # padding repeats the last pose


def test_rotation_labels_are_rotation_vectors() -> None:
    pos = np.zeros((3, 3))
    quat = Rotation.from_euler("z", [[0.0], [0.1], [0.3]]).as_quat()
    acts, _ = chunk_labels(pos, quat, np.ones(3, bool), np.arange(3), 2)
    np.testing.assert_allclose(acts[0, :, 5], [0.1, 0.3], atol=1e-6)


def test_bad_config() -> None:
    with pytest.raises(StepError, match="stride"):
        StepConfig(stride=0)


def test_srp_tail_leaves_out_only_an_srp_episodes_arrival_steps() -> None:
    n, chunk = 10, 4
    pos = np.stack([np.arange(n) * 0.01, np.zeros(n), np.zeros(n)], axis=1)
    quat = np.tile([0, 0, 0, 1.0], (n, 1))
    _, mask = chunk_labels(pos, quat, np.ones(n, bool), np.arange(n), chunk)
    keep = outside_tail(mask, EpisodeKind.SRP, 3)
    # Step k has min(chunk, n - 1 - k) labels inside: the last three steps have 2, 1 and 0.
    assert keep.tolist() == [True] * 7 + [False] * 3
    assert outside_tail(mask, EpisodeKind.FULL, 3).all()  # a demo goes on past g_app
    assert outside_tail(mask, EpisodeKind.SRP, 0).all()


def test_srp_tail_is_validated_and_old_step_configs_load() -> None:
    with pytest.raises(StepError, match=r"srp_tail_min in 0..chunk \(16\), got 17"):
        StepConfig(srp_tail_min=17)
    old = {"stride": 3, "chunk": 16, "still_m": 0.0005, "still_deg": 0.25}  # a checkpoint's
    assert StepConfig.from_dict(old) == StepConfig()
    cfg = StepConfig(srp_tail_min=8)
    assert StepConfig.from_dict(cfg.to_dict()) == cfg
